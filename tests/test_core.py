"""The batched kernel: order, separation, speed limits, planning periods, determinism, batching."""

import copy
import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env.config import EnvConfig
from swarm_env.core import Core

TWO_PI = 2 * math.pi


def cyclic_order(core, b=0):
    """Slots of present robots in counter-clockwise order, starting at the lowest slot index."""
    order = [i for i in np.argsort(core.angle_rad[b]) if core.present[b, i]]
    k = order.index(min(order))
    return order[k:] + order[:k]


@settings(max_examples=25)
@given(
    n=st.integers(1, 12),
    body=st.sampled_from(["circle", "square", "triangle", "rectangle", "random"]),
    seed=st.integers(0, 10_000),
    accel=st.sampled_from([None, 0.05]),
    actions=st.sampled_from(["random", "converge", "push"]),
    motion=st.sampled_from(["integrated", "euler"]),
)
def test_invariants_hold_under_any_actions(n, body, seed, accel, actions, motion):
    """Cyclic order kept, gaps sum to 2*pi, speed limits respected, separation kept, robots at the standoff.

    The speed limit: ``integrated`` motion never covers more of the travel-time map than a tick (it follows the
    limit along the path); ``euler`` motion never exceeds the start-of-tick limit."""
    core = Core(n_robots=n, body=body, max_accel_radps2=accel, robot_radius_m=0.1, batch_size=3, path_motion=motion)
    core.reset(seed=seed)
    rng = np.random.default_rng(seed)
    orders = [cyclic_order(core, b) for b in range(3)]
    tau = core.tau_radps
    for _ in range(60):
        if actions == "random":
            a = rng.uniform(-1.5, 1.5, (3, n))
        elif actions == "converge":  # everyone toward robot 0: the hardest case for separation
            a = np.where(np.arange(n) < n // 2, -1.0, 1.0) * np.ones((3, 1))
        else:
            a = np.ones((3, n))
        before = core.angle_rad.copy()
        limit = np.minimum(tau, core.body.speed_limit_radps(before, core.config.max_speed_mps))
        core.step(a)
        step = np.mod(core.angle_rad - before + math.pi, TWO_PI) - math.pi
        if motion == "euler":
            assert np.all(np.abs(step) <= limit * core.config.tick_s + 1e-12)
        else:
            f = core.monitor.bounds.travel.forward
            assert np.all(np.abs(f(before + step) - f(before)) <= core.config.tick_s + 1e-12)
        for b in range(3):
            assert cyclic_order(core, b) == orders[b]
            if n > 1:
                s = np.sort(core.angle_rad[b])
                gaps = np.diff(np.append(s, s[0] + TWO_PI))
                assert gaps.sum() == pytest.approx(TWO_PI)
                assert gaps.min() >= core.min_sep_rad - 1e-9
    pos = core.body.robot_position_m(core.angle_rad)
    d = np.hypot(*(pos - core.body.gc).transpose(2, 0, 1))
    assert np.allclose(d, core.body.path_distance_m(core.angle_rad))


def test_reset_options_pin_angles_phases_periods_exactly():
    core = Core(n_robots=4, batch_size=2)
    angles = [3.0, 1.0, 2.0, 0.5]
    core.reset(seed=1, options={"angles": angles, "phases": [0, 1, 2, 3], "periods": [5, 5, 6, 7]})
    assert np.allclose(core.angle_rad, angles)
    assert np.array_equal(core.countdown_ticks[0], [0, 1, 2, 3])
    assert np.array_equal(core.period_ticks[1], [5, 5, 6, 7])
    # Ring links follow the angles, not the slot order.
    assert core.nxt[0, 3] == 1 and core.nxt[0, 1] == 2 and core.nxt[0, 2] == 0 and core.nxt[0, 0] == 3


def test_random_reset_is_sorted_counter_clockwise_and_uniform():
    core = Core(n_robots=5, batch_size=2000)
    core.reset(seed=0)
    # robot index increases counter-clockwise: the next robot of i is i+1 (cyclically)
    assert np.all(core.nxt[:, :] == (np.arange(5) + 1) % 5)
    # the first robot's angle is uniform on the circle
    hist, _ = np.histogram(core.angle_rad[:, 0], bins=8, range=(0, TWO_PI))
    assert hist.min() > 180 and hist.max() < 320


def test_planning_periods_and_replan_when_stopped():
    core = Core(n_robots=2, period_ticks=5, synchronous=True)
    core.reset(seed=0, options={"angles": [0.0, math.pi]})
    ones = np.ones((1, 2))
    core.step(ones)  # both plan at tick 0 and start moving
    assert np.allclose(core.cmd_radps, core.tau_radps)
    for _ in range(4):  # next plan at tick 5: a stop command before that is ignored
        core.step(np.zeros((1, 2)))
        assert np.allclose(core.cmd_radps, core.tau_radps)
    assert np.all(core.plans)
    core.step(np.zeros((1, 2)))  # tick 5: they take the stop
    assert np.allclose(core.cmd_radps, 0)
    assert np.all(core.plans)  # stopped robots replan on the next tick (Alg. 2's Wait(lambda))
    core2 = Core(n_robots=2, period_ticks=5, synchronous=True, replan_when_stopped=False)
    core2.reset(seed=0, options={"angles": [0.0, math.pi]})
    core2.step(np.zeros((1, 2)))
    assert not np.any(core2.plans)


def test_moving_wait_own_period_or_longest_period():
    """A moving robot holds its command for its own period by default, for the longest period with
    moving_wait="longest_period" (the paper's Delta_t = kappa_max); a stopped one replans next tick either way."""
    for wait, hold in (("own_period", 3), ("longest_period", 7)):
        core = Core(n_robots=2, period_ticks=3, period_max_ticks=7, moving_wait=wait)
        core.reset(seed=0, options={"angles": [0.0, math.pi], "periods": [3, 7], "phases": [0, 0]})
        core.step(np.array([[1.0, 0.0]]))
        ticks = 1
        while not core.plans[0, 0]:
            assert core.plans[0, 1]  # the stopped robot plans on every tick
            core.step(np.zeros((1, 2)))
            ticks += 1
        assert ticks == hold
    with pytest.raises(ValueError, match="moving_wait"):
        Core(n_robots=2, moving_wait="kappa_max")


def test_heterogeneous_periods_and_phases_are_drawn_in_range():
    core = Core(n_robots=50, period_ticks=3, period_max_ticks=7, batch_size=4)
    core.reset(seed=2)
    assert core.period_ticks.min() >= 3 and core.period_ticks.max() <= 7
    assert len(np.unique(core.period_ticks)) == 5
    assert np.all(core.countdown_ticks < core.period_ticks) and np.all(core.countdown_ticks >= 0)


def test_bounded_acceleration():
    core = Core(n_robots=2, max_accel_radps2=0.1, synchronous=True)
    core.reset(seed=0, options={"angles": [0.0, math.pi]})
    speeds = []
    for _ in range(5):
        core.step(np.ones((1, 2)))
        speeds.append(core.speed_radps[0, 0])
    assert np.allclose(np.diff(speeds[:2]), 0.1 * 0.1)  # 0.01 rad/s per tick
    assert speeds[-1] <= core.tau_radps + 1e-12


@pytest.mark.parametrize("motion", ["integrated", "euler"])
def test_speed_is_limited_by_geometry_on_a_polygon(motion):
    # A long thin rectangle: at the ends of its long sides a robot turns slower than tau.
    core = Core(n_robots=1, body="rectangle", body_aspect=4.0, synchronous=True, period_ticks=1, path_motion=motion)
    phi = 0.3
    core.reset(seed=0, options={"angles": [phi]})
    core.step(np.ones((1, 1)))
    start_limit = min(core.tau_radps, float(core.body.speed_limit_radps(phi, 0.2)))
    assert start_limit < core.tau_radps
    if motion == "euler":  # the limit of the start-of-tick angle, all tick long
        assert core.speed_radps[0, 0] == pytest.approx(start_limit)
    else:  # the limit followed along the path (it rises towards the middle of the short side): the travel-time map
        f = core.monitor.bounds.travel
        assert core.angle_rad[0, 0] == pytest.approx(float(f.inverse(f.forward(phi) + 0.1)), abs=1e-14)
        assert start_limit < core.speed_radps[0, 0] < core.tau_radps


def test_same_seed_same_trajectory_different_seed_differs():
    def run(seed):
        core = Core(n_robots=8, period_max_ticks=8, batch_size=2)
        core.reset(seed=seed)
        rng = np.random.default_rng(99)
        traj = []
        for _ in range(250):
            core.step(rng.uniform(-1, 1, (2, 8)))
            traj.append(core.angle_rad.copy())
        return np.array(traj)

    a, b, c = run(5), run(5), run(6)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_an_env_does_not_depend_on_its_batch_neighbours():
    """Each env has its own generator: env 0 of a batch of 3 equals a batch of 1 seeded the same way."""
    big = Core(n_robots=6, batch_size=3)
    big.reset(seed=[11, 12, 13])
    small = Core(n_robots=6, batch_size=1)
    small.reset(seed=[12])
    assert np.array_equal(big.angle_rad[1], small.angle_rad[0])
    assert np.array_equal(big.countdown_ticks[1], small.countdown_ticks[0])


def test_partial_reset_touches_only_the_given_envs():
    core = Core(n_robots=4, batch_size=3)
    core.reset(seed=0)
    for _ in range(10):
        core.step(np.ones((3, 4)))
    before = core.angle_rad.copy()
    core.reset(env_ids=[1])
    assert np.array_equal(core.angle_rad[[0, 2]], before[[0, 2]])
    assert core.tick[1] == 0 and core.tick[0] == 10


def test_pickle_and_deepcopy_round_trip_continue_identically():
    core = Core(n_robots=5, body="square", batch_size=2)
    core.reset(seed=3)
    for clone in (pickle.loads(pickle.dumps(core)), copy.deepcopy(core)):
        a = np.full((2, 5), 0.7)
        c2 = copy.deepcopy(core)
        for _ in range(20):
            clone.step(a)
            c2.step(a)
        assert np.array_equal(clone.angle_rad, c2.angle_rad)


def test_observe_returns_fresh_arrays():
    core = Core(n_robots=4, synchronous=True)
    core.reset(seed=0)
    o1 = core.observe()
    core.step(np.ones((1, 4)))
    o2 = core.observe()
    assert not np.shares_memory(o1, o2)
    assert not np.array_equal(o1, o2)


def test_observation_layout_on_a_hand_made_ring():
    core = Core(n_robots=4, k_hops=1, synchronous=True)
    angles = [0.0, 1.0, 2.5, 4.0]  # gaps ahead: 1.0, 1.5, 1.5, 2pi - 4
    core.reset(seed=0, options={"angles": angles})
    o = core.observe()[0]
    L = core.layout
    last = TWO_PI - 4.0
    # robot 1: ring r_-2 .. r_2 = 3, 0, 1, 2, 3 -> gaps (3,0), (0,1), (1,2), (2,3)
    assert np.allclose(o[1, L.gaps] * math.pi, [last, 1.0, 1.5, 1.5], atol=1e-6)
    assert o[1, L.own_gap_behind] * math.pi == pytest.approx(1.0, abs=1e-6)
    assert o[1, L.own_gap_ahead] * math.pi == pytest.approx(1.5, abs=1e-6)
    assert o[1, L.plans] == 1.0
    assert np.all(o[:, L.neighbour_live] == 1.0)
    assert L.dim == 6 * 1 + 4


def test_privileged_observation_lists_the_whole_ring():
    core = Core(n_robots=3, n_spare=2, privileged_obs=True)
    core.reset(seed=0, options={"angles": [0.0, 2.0, 4.0]})
    o = core.observe()[0]
    L = core.layout
    assert np.allclose(o[1, L.ring_gaps][:3] * math.pi, [2.0, TWO_PI - 4.0, 2.0], atol=1e-6)
    assert np.all(o[1, L.ring_gaps][3:] == -1.0)
    assert np.all(o[3:] == 0.0)  # spare slots observe zeros


def test_one_and_two_robots():
    core = Core(n_robots=1)
    core.reset(seed=0)
    assert core.metrics.max_gap_rad[0] == pytest.approx(TWO_PI)
    assert core.metrics.goal[0] and not core.metrics.safe[0]
    core.step(np.ones((1, 1)))
    core2 = Core(n_robots=2, theta_rad=math.pi)
    core2.reset(seed=0, options={"angles": [0.0, math.pi]})
    assert core2.metrics.safe[0] and core2.metrics.goal[0]  # a gap of exactly theta is safe


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise(bad):
    core = Core(n_robots=3)
    core.reset(seed=0)
    a = np.zeros((1, 3))
    a[0, 1] = bad
    with pytest.raises(ValueError, match="NaN or inf"):
        core.step(a)


def test_out_of_range_actions_are_clipped_and_shapes_checked():
    core = Core(n_robots=3, synchronous=True)
    core.reset(seed=0, options={"angles": [0.0, 2.0, 4.0]})
    core.step(np.full((1, 3), 7.0))
    assert np.allclose(core.cmd_radps, core.tau_radps)
    with pytest.raises(ValueError, match="shape"):
        core.step(np.zeros((2, 3)))


def test_discrete_actions():
    core = Core(n_robots=3, action_type="discrete", synchronous=True)
    core.reset(seed=0, options={"angles": [0.0, 2.0, 4.0]})
    core.step(np.array([[0, 1, 2]]))
    assert np.allclose(core.cmd_radps[0], [-core.tau_radps, 0.0, core.tau_radps])
    with pytest.raises(ValueError, match="discrete"):
        core.step(np.array([[0, 3, 1]]))


@pytest.mark.parametrize(
    "options, words",
    [
        ({"angles": [0.0, 1.0]}, "one value per robot"),
        ({"angles": [0.0, 0.001, 3.0]}, "closer than the least separation"),
        ({"angles": [0.0, np.nan, 3.0]}, "finite"),
        ({"phases": [0, 0, 9]}, "phases"),
        ({"periods": [0, 1, 1]}, "periods"),
        ({"speeds": [0, 1, 1]}, "unknown reset option"),
    ],
)
def test_bad_reset_options_raise(options, words):
    core = Core(n_robots=3)
    with pytest.raises(ValueError, match=words):
        core.reset(seed=0, options=options)


def test_rewards_are_finite_and_favour_even_structures():
    core = Core(n_robots=6, batch_size=2)
    even = np.arange(6) * TWO_PI / 6
    core.reset(seed=0, options={"angles": even})
    r_even = core.rewards()
    core.reset(env_ids=[1], options={"angles": np.linspace(0, 1.5, 6)})
    r = core.rewards()
    assert np.all(np.isfinite(r))
    assert np.all(r[0] > r[1])
    assert np.allclose(r_even[0], core.config.reward_goal)


def test_memory_is_small():
    core = Core(n_robots=16, batch_size=4096)
    total = sum(v.nbytes for v in vars(core).values() if isinstance(v, np.ndarray))
    assert total < 100e6


def test_reset_options_can_give_each_env_its_own_row():
    core = Core(n_robots=3, batch_size=2)
    rows = [[0.0, 2.0, 4.0], [1.0, 3.0, 5.0]]
    core.reset(seed=0, options={"angles": rows, "phases": [0, 1, 2]})
    assert np.allclose(core.angle_rad, rows)
    assert np.array_equal(core.countdown_ticks, [[0, 1, 2], [0, 1, 2]])
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        core.reset(seed=0, options={"angles": [rows[0]] * 3})


def test_every_view_builds_its_core_through_make_core_and_the_backend_is_validated():
    pytest.importorskip("pymunk")
    pytest.importorskip("stable_baselines3")
    from swarm_env.core import Backend, KinematicBackend, make_core
    from swarm_env.physics import PymunkBackend
    from swarm_env.train.vec_env import SwarmVecEnv

    with pytest.raises(ValueError, match="unknown backend 'pymnuk'"):
        EnvConfig(backend="pymnuk")
    with pytest.raises(ValueError, match="make_core"):
        Core(EnvConfig(n_robots=3, backend="pymunk"))
    venv = SwarmVecEnv([EnvConfig(n_robots=3, backend="pymunk"), EnvConfig(n_robots=3)], [1, 2])
    assert [type(c.backend) for c in venv.cores] == [PymunkBackend, KinematicBackend]
    env = swarm_env.parallel_env(n_robots=3, backend="pymunk")
    assert isinstance(env.core.backend, PymunkBackend) and isinstance(env.core.backend, Backend)
    assert isinstance(make_core(n_robots=3).backend, KinematicBackend)


@pytest.mark.parametrize("motion", ["euler", "integrated"])
@pytest.mark.parametrize("body", ["triangle", "square", "rectangle", "random"])
def test_speed_is_exactly_the_geometric_limit_at_sampled_angles_and_vertices(body, motion):
    # The limit is measured from the path itself, not from the formula the kernel uses: driving at omega along the
    # path, the shadow turns at omega / |dp/dphi| (p: the robot's centre on the path at angle phi). The euler motion
    # holds the start-of-tick limit for the tick; the integrated motion follows it, so its mean speed over a short
    # tick (1 microsecond) is the limit where it starts.
    tick, rel = (0.1, 1e-6) if motion == "euler" else (1e-6, 1e-5)
    cfg = EnvConfig(n_robots=1, body=body, period_ticks=1, synchronous=True, max_speed_mps=0.2, tick_s=tick,
                    episode_s=1.0, path_motion=motion)
    core = Core(cfg)
    geo = core.body
    rng = np.random.default_rng(7)
    vertices = geo.path_vertex_angle
    samples = [(a, +1) for a in vertices]  # at a vertex the robot heads onto the edge that starts there
    samples += [(float(np.nextafter(a, 7.0)), +1) for a in vertices]
    samples += [(float(a), s) for a in rng.uniform(0, TWO_PI, 40) for s in (+1, -1)]
    eps = 1e-7
    binding = 0
    for phi, sign in samples:
        if sign > 0:
            step = np.linalg.norm(geo.robot_position_m(phi + eps) - geo.robot_position_m(phi)) / eps
        else:
            if np.min(np.abs(np.mod(phi - vertices + math.pi, TWO_PI) - math.pi)) < 1e-4:
                continue  # a central difference across a corner is not a speed
            step = np.linalg.norm(geo.robot_position_m(phi + eps) - geo.robot_position_m(phi - eps)) / (2 * eps)
        expected = min(core.tau_radps, cfg.max_speed_mps / step)
        binding += expected < core.tau_radps
        core.reset(seed=0, options={"angles": [phi]})
        core.step(np.array([[float(sign)]]))
        assert core.speed_radps[0, 0] == pytest.approx(sign * expected, rel=rel), (body, phi, sign)
    assert binding >= len(vertices)  # the limit binds at the corners at least (else this would test nothing)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_integrated_motion_follows_the_travel_time_map_across_vertices(sign):
    """At full command a lone robot on the 5:1 rectangle is where the exact travel-time map puts it, tick after tick,
    across every vertex (starting a hair before one, where the limit drops); at half command it moves as a fine
    integration of min(|w|, limit where it is) says. The euler motion overshoots at that vertex."""
    cfg = dict(n_robots=1, body="rectangle", body_aspect=5.0, period_ticks=1, synchronous=True)
    core = Core(**cfg)
    f = core.monitor.bounds.travel
    # The vertex where the limit drops most in the direction of travel, and a start just before it.
    vs = core.body.path_vertex_angle
    before = core.body.speed_limit_radps(vs - 1e-9, 0.2)
    after = core.body.speed_limit_radps(vs, 0.2)
    vertex = float(vs[np.argmax(before / after if sign > 0 else after / before)])
    phi = vertex - 1e-6 if sign > 0 else vertex
    core.reset(seed=0, options={"angles": [phi]})
    for k in range(1, 301):
        core.step(np.full((1, 1), sign))
        want = float(np.mod(f.inverse(f.forward(phi) + sign * k * 0.1), TWO_PI))
        assert abs(np.mod(core.angle_rad[0, 0] - want + math.pi, TWO_PI) - math.pi) < 1e-12, k
    euler = Core(**cfg, path_motion="euler")
    euler.reset(seed=0, options={"angles": [phi]})
    euler.step(np.full((1, 1), sign))
    first = float(f.inverse(f.forward(phi) + sign * 0.1))
    assert sign * (euler.angle_rad[0, 0] - first) > 1e-3  # it crossed at the old edge's limit
    # Half command, against a fine integration of the speed the motion allows.
    core.reset(seed=0, options={"angles": [phi]})
    w = 0.5 * core.tau_radps
    x, h = phi, 1e-5
    for k in range(1, 41):
        core.step(np.full((1, 1), sign * 0.5))
        for _ in range(round(0.1 / h)):
            x += sign * min(w, float(core.body.speed_limit_radps(np.mod(x, TWO_PI), 0.2))) * h
        assert abs(np.mod(core.angle_rad[0, 0] - x + math.pi, TWO_PI) - math.pi) < 1e-6, k
