"""The pymunk backend: same contract as the kinematic core, real contacts, faults in sync, transport and loads."""

import copy
import math
import pickle
import warnings

import numpy as np
import pytest

pytest.importorskip("pymunk")


import swarm_env  # noqa: E402
from swarm_env.core import Core, make_core  # noqa: E402
from swarm_env.observations import ObsLayout  # noqa: E402
from swarm_env.physics import PhysicsError, PhysicsParams  # noqa: E402
from swarm_env.physics import kernels as K  # noqa: E402
from swarm_env.physics.core import PymunkBackend, record_layout  # noqa: E402
from swarm_env.physics.loads import supported, vertical_loads  # noqa: E402
from swarm_env.physics.transport import run_transport  # noqa: E402


def clustered_angles(n: int, seed: int, sep_rad: float, width_rad: float = 1.5) -> np.ndarray:
    """n angles bunched in an arc: consecutive ones ``sep_rad`` apart plus a random share of ``width_rad`` (rad)."""
    rng = np.random.default_rng(seed)
    u = np.sort(rng.uniform(0.0, width_rad, n))
    return np.mod(u + sep_rad * np.arange(n) + rng.uniform(0.0, 2 * np.pi), 2 * np.pi)


TWO_PI = 2.0 * math.pi


def alg2(config, psi=0.2):
    """Algorithm 2 (baselines.paper.Alg2Policy; a local copy of its rule if that is not importable)."""
    try:
        from swarm_env.baselines.paper import Alg2Policy
    except ImportError:
        return _LocalAlg2(config, psi)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the Table 1 psi sits on the paper's bound: a documented warning
        return Alg2Policy(config, psi_rad=psi)


class _LocalAlg2:
    def __init__(self, config, psi):
        self.layout = ObsLayout(config.k_hops, config.n_slots, config.privileged_obs, config.tau_radps)
        self.psi = psi

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        ahead = obs[:, self.layout.own_gap_ahead] * math.pi
        behind = obs[:, self.layout.own_gap_behind] * math.pi
        return np.where(ahead > behind + self.psi, 1.0, np.where(ahead < behind - self.psi, -1.0, 0.0)), state


def path_error_m(core, b):
    """(N,) distance of each present robot's centre from the body, minus the robot radius (0: touching it)."""
    geo = core.body
    p = core.backend.position_m[b]
    if geo.is_circle:
        return np.hypot(*(p - geo.gc).T) - geo.rad_m - core.config.robot_radius_m
    v = geo.vertices
    a, e = v, np.roll(v, -1, axis=0) - v
    u = np.clip(np.einsum("nij,ij->ni", p[:, None, :] - a[None], e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
    q = a[None] + u[..., None] * e[None]
    return np.hypot(*(p[:, None, :] - q).transpose(2, 0, 1)).min(axis=1) - core.config.robot_radius_m


def pymunk_core(config=None, batch_size=1, *, params=None, **overrides):
    """A core on the pymunk backend (``make_core`` with ``backend="pymunk"``)."""
    return make_core(config, batch_size, physics=params, **{**overrides, "backend": "pymunk"})

# ----------------------------------------------------------------------------------------------- construction
def test_make_core_and_the_env_build_the_pymunk_backend():
    core = make_core(n_robots=3, backend="pymunk")
    assert type(core) is Core and isinstance(core.backend, PymunkBackend)
    assert type(make_core(n_robots=3).backend) is not PymunkBackend
    env = swarm_env.parallel_env(n_robots=3, backend="pymunk")
    assert isinstance(env.core.backend, PymunkBackend)
    with pytest.raises(AttributeError):
        core.position_m  # noqa: B018  (the backend's own attributes are on core.backend, not forwarded)


def test_bad_parameters_raise_value_errors():
    with pytest.raises(ValueError, match="robot_radius_m >= 0.001 m"):
        pymunk_core(n_robots=3, robot_radius_m=0.0)
    with pytest.raises(ValueError, match="substeps"):
        PhysicsParams(substeps=0)
    with pytest.raises(ValueError, match="drive_force_n"):
        PhysicsParams(drive_force_n=float("nan"))
    with pytest.raises(ValueError, match="unknown PhysicsParams"):
        pymunk_core(n_robots=3, params={"substep": 3})
    core = pymunk_core(n_robots=3)
    core.reset(seed=0)
    with pytest.raises(ValueError, match="target_m"):
        core.backend.start_transport(target_m=(float("nan"), 0.0))


@pytest.mark.parametrize("body", ["circle", "square", "triangle"])
def test_reset_puts_robots_on_the_path_at_their_angles_heading_along_it(body):
    core = pymunk_core(n_robots=7, body=body, batch_size=2)
    core.reset(seed=1)
    for b in range(2):
        assert core.backend.check_sync(b) == []
        assert np.allclose(core.backend.position_m[b], core.body.robot_position_m(core.angle_rad[b]), atol=1e-12)
        # heading along the counter-clockwise tangent: perpendicular to the ray on a circle, to the edge's normal
        k = np.searchsorted(core.body.path_vertex_angle, core.angle_rad[b], side="right") - 1
        normal = core.angle_rad[b] if core.body.is_circle else core.body.path_normal_angle[k]
        assert np.allclose(np.mod(core.backend.heading_rad[b] - normal - math.pi / 2 + math.pi, TWO_PI) - math.pi, 0.0)


def test_reset_of_some_envs_rebuilds_only_their_spaces():
    core = pymunk_core(n_robots=5, batch_size=3)
    core.reset(seed=0)
    for _ in range(10):
        core.step(np.ones((3, 5)))
    kept = [core.backend._worlds[0].space, core.backend._worlds[2].space]
    before = core.angle_rad.copy()
    core.reset(env_ids=[1])
    assert [core.backend._worlds[0].space, core.backend._worlds[2].space] == kept
    assert np.array_equal(core.angle_rad[[0, 2]], before[[0, 2]])
    assert all(core.backend.check_sync(b) == [] for b in range(3))


# ----------------------------------------------------------------------------------------------- motion
@pytest.mark.parametrize("body", ["circle", "square", "triangle"])
def test_robots_follow_the_path_and_the_bookkeeping_is_the_measured_motion(body):
    core = pymunk_core(n_robots=4, body=body)
    core.reset(seed=0, options={"angles": np.arange(4) * TWO_PI / 4 + 0.1})
    kin = Core(n_robots=4, body=body)
    kin.reset(seed=0, options={"angles": np.arange(4) * TWO_PI / 4 + 0.1})
    prev = core.angle_rad.copy()
    for t in range(300):
        a = np.ones((1, 4)) if t < 150 else -np.ones((1, 4))
        core.step(a)
        kin.step(a)
        d = np.mod(core.angle_rad - prev + math.pi, TWO_PI) - math.pi
        # speed = angle change / tick, clipped to +/- tau (the observation's bound), which it beats by < 1 %
        assert np.allclose(core.speed_radps, np.clip(d / core.config.tick_s, -core.tau_radps, core.tau_radps))
        assert np.all(np.abs(d / core.config.tick_s) <= 1.01 * core.tau_radps)
        prev = core.angle_rad.copy()
        # On the path (the body's true offset curve: edges and corner arcs) within 0.5 mm on the circle and 5 mm on
        # polygons, where the heading lags for a moment when the curvature jumps to 1 / r at a corner arc.
        assert np.abs(path_error_m(core, 0)).max() < (5e-4 if body == "circle" else 5e-3)
    assert np.all(core.reversals == 1)  # one reversal at t = 150, none from corners or solver noise
    # Slower than the kinematic core, but not by much: the outer wheel saturates first (circle: by r / R), robots
    # slow down on the corner arcs (a wheel stops on an arc of radius r).
    ratio = core.distance_rad / kin.distance_rad
    assert np.all((ratio > 0.9) & (ratio <= 1.0))


def test_alg2_time_to_goal_agrees_with_the_kinematic_core_within_15_percent():
    """The agreement test (the full table: python -m studies.agreement, docs/physics.md): same
    initial state (robots bunched in an arc, far from the goal), both backends, Algorithm 2."""
    for body in ("circle", "square"):
        for seed in range(3):
            times = []
            for backend in ("kinematic", "pymunk"):
                core = make_core(n_robots=6, body=body, delta_rad=0.3, backend=backend)
                pol = alg2(core.config)
                start = clustered_angles(6, seed, 1.2 * core.min_sep_rad)
                core.reset(seed=seed, options={"angles": start})
                for _ in range(400):
                    a, _ = pol.predict(core.observe().reshape(-1, core.layout.dim))
                    core.step(np.asarray(a).reshape(1, core.N))
                    if not math.isnan(core.episode.time_to_goal_s[0]):
                        break
                times.append(core.episode.time_to_goal_s[0])
            kin, phys = times
            assert math.isfinite(kin) and math.isfinite(phys), (body, seed, times)
            assert abs(phys - kin) <= 0.15 * kin, (body, seed, times)


def _pushing(t: int, batch: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Tick t's (B, N) actions of the pushing schedule: 20 ticks of neighbours driving head-on (turning round every
    40), then 20 of random full-speed pushes."""
    if t % 40 < 20:
        return np.tile(np.where(np.arange(n) % 2 == 0, 1.0, -1.0), (batch, 1)) * (1 if t % 80 < 40 else -1)
    return rng.choice([-1.0, 1.0], size=(batch, n))


@pytest.mark.parametrize(("body", "n"), [("circle", 20), ("square", 20), ("triangle", 20), ("square", 40)])
def test_robots_never_pass_each_other_under_adversarial_commands(body, n):
    """Pairs driven head-on, then random full-speed pushing, every tick: the cyclic order never changes."""
    B = 2
    core = pymunk_core(n_robots=n, body=body, batch_size=B, synchronous=True, period_ticks=1)
    core.reset(seed=1)
    rng = np.random.default_rng(0)
    order = np.argsort(core.angle_rad, axis=1)
    unwrapped = core.angle_rad.copy()
    prev = core.angle_rad.copy()
    r = core.config.robot_radius_m
    closest = np.inf
    for t in range(160):
        core.step(_pushing(t, B, n, rng))
        unwrapped += np.mod(core.angle_rad - prev + math.pi, TWO_PI) - math.pi
        prev = core.angle_rad.copy()
        for b in range(B):
            p = core.backend.position_m[b, order[b]]
            closest = min(closest, np.hypot(*(np.roll(p, -1, axis=0) - p).T).min())
            assert np.abs(path_error_m(core, b)).max() < r  # nobody climbs out of the ring
    assert np.all(core.order_violations == 0)
    for b in range(B):
        u = unwrapped[b, order[b]]
        gaps = np.diff(np.append(u, u[0] + TWO_PI))
        assert np.all(gaps > 0) and np.all(gaps < TWO_PI)
    # Contacts: a head-on impact at 2 * omega overlaps at most 2 * omega * substep before pymunk pushes apart
    dt = core.config.tick_s / core.backend.params.substeps
    assert closest > 2 * r - 2 * core.config.max_speed_mps * dt - 2e-3


def test_a_robot_cannot_push_a_live_neighbour_that_holds_still():
    core = pymunk_core(n_robots=2, synchronous=True, period_ticks=1)
    core.reset(seed=0, options={"angles": [0.0, 0.2]})
    for _ in range(60):
        core.step(np.array([[1.0, 0.0]]))
    assert abs(core.angle_rad[0, 1] - 0.2) < 5e-3  # traction against traction: the pusher stalls
    gap = core.angle_rad[0, 1] - core.angle_rad[0, 0]
    assert gap == pytest.approx(core.min_sep_rad, abs=2e-3)


# ----------------------------------------------------------------------------------------------- NaN guard
def test_non_finite_commands_are_refused_before_anything_changes():
    core = pymunk_core(n_robots=4, synchronous=True, period_ticks=1)
    core.reset(seed=0)
    core.step(np.ones((1, 4)))
    angle, pos, tick = core.angle_rad.copy(), core.backend.position_m.copy(), core.tick.copy()
    cmd = np.full((1, 4), 0.05)
    cmd[0, 2] = np.nan
    with pytest.raises(ValueError, match="robot 2"):  # Core.step_commands refuses it before the backend runs
        core.step_commands(cmd)
    with pytest.raises(ValueError):  # PhysicsError is a ValueError too
        core.step_commands(cmd * np.inf)
    assert np.array_equal(core.angle_rad, angle) and np.array_equal(core.backend.position_m, pos)
    assert np.array_equal(core.tick, tick)
    core.step(np.ones((1, 4)))  # still usable
    assert np.all(np.isfinite(core.backend.position_m))
    with pytest.raises(ValueError, match="NaN"):
        core.step(np.full((1, 4), np.nan))  # the action path is the base class's check


def test_the_kernels_report_non_finite_state_instead_of_passing_it_on():
    core = pymunk_core(n_robots=3)
    core.reset(seed=0)
    core.step(np.zeros((1, 3)))
    state = core.backend._state.copy()
    robot = int(np.flatnonzero(core.backend._rec[0, :, 0] == K.KIND_ROBOT)[0])
    offsets, stride = record_layout()
    assert stride == 6 and sorted(offsets) == list(range(6))
    state[0, robot, offsets[1]] = np.nan  # a robot's x
    be = core.backend
    out = np.zeros_like(be._out)
    bad = K.drive_kernel(
        state, be._n_rec, be._rec, offsets, be._mode, np.zeros((1, 3)), be._par, be._path, be._seg,
        be.transporting, be.carry.rec, be.carry.target_m, be.carry.speed_mps, np.zeros((1, 3, 3)), out,
    )
    assert bad > 0
    with pytest.raises(PhysicsError, match="not finite"):
        core.backend._path_pose(0, float("nan"))


# ----------------------------------------------------------------------------------------------- pickling
def test_pickle_and_deepcopy_continue_identically():
    core = pymunk_core(n_robots=8, body="square", batch_size=2, fault_events=((1.0, "crash", 2), (1.5, "stuck", 4)))
    core.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        core.step(rng.uniform(-1, 1, (2, 8)))
    clones = [pickle.loads(pickle.dumps(core)), copy.deepcopy(core)]
    for a in rng.uniform(-1, 1, (30, 2, 8)):
        for c in (core, *clones):
            c.step(a)
    for c in clones:
        assert np.array_equal(c.angle_rad, core.angle_rad)
        assert np.array_equal(c.backend.position_m, core.backend.position_m)
        assert all(c.backend.check_sync(b) == [] for b in range(2))
    env = swarm_env.parallel_env(n_robots=4, backend="pymunk", seed=0)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    acts = {a: np.array([0.5], dtype=np.float32) for a in env.agents}
    assert np.array_equal(env.step(acts)[0]["robot_1"], clone.step(acts)[0]["robot_1"])


# ----------------------------------------------------------------------------------------------- faults
def test_crash_stuck_join_and_corrupt_keep_the_spaces_in_sync():
    events = ((0.5, "crash", 1), (1.0, "stuck", 3), (1.5, "join", 6), (2.0, "corrupt", 1))
    core = pymunk_core(n_robots=6, n_spare=1, batch_size=2, fault_events=events, synchronous=True)
    core.reset(seed=4)
    rng = np.random.default_rng(1)
    stuck_at = None
    for t in range(40):
        core.step(rng.uniform(-1, 1, (2, 7)))
        for b in range(2):
            assert core.backend.check_sync(b) == [], (t, b)
        w = core.backend._worlds[0]
        if t >= 5:  # crashed: gone from the space
            assert w.robot[1] is None and not core.present[0, 1]
        if t >= 10:  # stuck: a kinematic obstacle that never moves
            assert w.robot[3].body_type == w.robot[3].KINEMATIC
            stuck_at = core.backend.position_m[0, 3].copy() if stuck_at is None else stuck_at
            assert np.array_equal(core.backend.position_m[0, 3], stuck_at)
        if t == 14:  # joined this tick (tick 15 = 1.5 s), put down at its angle
            assert core.live[0, 6] and core.joined[0, 6]
            on_path = core.body.robot_position_m(core.angle_rad[0, 6])
            assert np.allclose(core.backend.position_m[0, 6], on_path, atol=1e-12)
    kinds = [e["kind"] for e in core.episode.event_records(core, 0)]
    assert kinds == ["crash", "stuck", "join", "corrupt"]
    assert np.all(core.order_violations == 0)


def test_a_stuck_robot_is_an_obstacle_its_neighbours_cannot_pass():
    core = pymunk_core(n_robots=3, synchronous=True, period_ticks=1, fault_events=((0.1, "stuck", 1),))
    core.reset(seed=0, options={"angles": [0.0, 0.5, 3.0]})
    for _ in range(150):
        core.step(np.array([[1.0, 0.0, -1.0]]))  # robot 0 drives into the stuck robot 1
    assert not core.live[0, 1] and core.present[0, 1]
    assert core.angle_rad[0, 1] == pytest.approx(0.5, abs=1e-12)
    assert core.angle_rad[0, 0] < 0.5 - 0.9 * core.min_sep_rad
    assert core.order_violations[0] == 0


# ----------------------------------------------------------------------------------------------- loads
def test_vertical_loads_are_the_least_norm_non_negative_equilibrium():
    from scipy.optimize import minimize

    rng = np.random.default_rng(0)
    solved = 0
    for _ in range(30):
        k = int(rng.integers(3, 12))
        ang = rng.uniform(0, TWO_PI, k)
        p = np.stack([np.cos(ang), np.sin(ang)], axis=1) * rng.uniform(1.0, 2.5, (k, 1))
        gc = rng.normal(0.0, 0.3, 2)
        weight = 98.1
        f = vertical_loads(p, gc, weight)
        assert (f is None) == (not supported(p, gc))
        if f is None:
            continue
        solved += 1
        assert f.min() >= 0.0
        assert f.sum() == pytest.approx(weight, rel=1e-12)
        assert np.abs(f @ (p - gc)).max() < 1e-9 * weight
        cons = {"type": "eq", "fun": lambda x, p=p, gc=gc, w=weight: np.concatenate([[x.sum() - w], x @ (p - gc)])}
        qp = minimize(lambda x: 0.5 * x @ x, np.full(k, weight / k), jac=lambda x: x, bounds=[(0, None)] * k,
                      constraints=[cons], method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
        assert np.linalg.norm(f) <= np.linalg.norm(qp.x) * (1 + 1e-7)
    assert solved >= 10
    # Symmetric grippers share evenly; two opposite ones carry half each (gc on the hull's edge); two close ones
    # on one side cannot (tip-over).
    ring = np.stack([np.cos(np.arange(6) * TWO_PI / 6), np.sin(np.arange(6) * TWO_PI / 6)], axis=1)
    assert np.allclose(vertical_loads(ring, (0, 0), 60.0), 10.0)
    assert np.allclose(vertical_loads([[1.0, 0.0], [-1.0, 0.0]], (0, 0), 10.0), 5.0)
    assert vertical_loads([[1.0, 0.0], [1.0, 0.5]], (0, 0), 10.0) is None


# ----------------------------------------------------------------------------------------------- transport
@pytest.mark.parametrize("body", ["circle", "square"])
def test_transport_with_a_crash_reports_loads_that_sum_to_the_weight(body):
    res = run_transport(
        n_robots=8, body=body, seed=0, target_m=(0.6, 0.3), delta_rad=0.4, transport_events=[(2.0, "crash", 3)]
    )
    assert res["formed"] and res["success"] and not res["tipped"]
    assert res["n_grippers_start"] == 8 and res["n_grippers"][-1] == 7  # the crash released one grip
    assert res["final_distance_m"] <= 0.05
    assert 0.0 < res["transport_time_s"] < 30.0
    loads = res["loads_n"]
    ok = ~res["tipped_per_tick"]
    assert ok.all()
    assert np.allclose(np.nansum(loads[ok], axis=1), res["weight_n"], rtol=1e-9)
    assert np.all(np.nan_to_num(loads) >= 0.0)
    after = res["time_s"] > 2.1
    assert np.all(np.isnan(loads[after, 3]))  # the crashed robot carries nothing
    assert 1 / 8 <= res["max_load_share"] < 0.5
    assert res["events"][0]["kind"] == "crash"
    assert abs(res["body_angle_rad"]).max() < 0.05  # carried without spinning


def test_transport_tips_over_when_gc_leaves_the_grippers_hull():
    res = run_transport(
        n_robots=3, seed=0, target_m=(1.0, 0.0), delta_rad=0.5, transport_events=[(0.5, "crash", 0)]
    )
    assert res["formed"] and res["tipped"] and not res["success"]
    assert res["tip_time_s"] == pytest.approx(0.5, abs=0.15)
    assert res["tipped_per_tick"][-1] and np.all(np.isnan(res["loads_n"][-1]))
    untipped = ~res["tipped_per_tick"]
    assert np.allclose(np.nansum(res["loads_n"][untipped], axis=1), res["weight_n"])


def test_transport_keeps_the_structure_in_the_bodys_frame():
    core = pymunk_core(n_robots=6)
    core.reset(seed=0, options={"angles": np.arange(6) * TWO_PI / 6})
    core.step(np.zeros((1, 6)))
    gaps = core.metrics.max_gap_rad.copy()
    core.backend.start_transport(target_m=(0.5, -0.4))
    assert core.backend.gripping[0].all() and core.backend.check_sync(0) == []
    for _ in range(60):
        core.step_commands(np.zeros((1, 6)))
    assert np.hypot(*(core.backend.body_pose[0, :2] - core.body.gc)) > 0.2  # it moved
    assert core.metrics.max_gap_rad == pytest.approx(gaps, abs=1e-3)
    assert np.allclose(np.nansum(core.backend.load_n[0]), 10.0 * 9.81)
    assert not core.backend.tipped[0]


# ----------------------------------------------------------------------------------------------- expensive
@pytest.mark.expensive
@pytest.mark.parametrize("body", ["circle", "square", "triangle", "random"])
def test_crowded_adversarial_pushing_keeps_the_order(body):
    """60 robots (half the perimeter covered), 400 ticks of head-on and random pushing: no robot gets past."""
    n, B = 60, 2
    core = pymunk_core(n_robots=n, body=body, batch_size=B, synchronous=True, period_ticks=1)
    core.reset(seed=1)
    rng = np.random.default_rng(0)
    for t in range(400):
        core.step(_pushing(t, B, n, rng))
    assert np.all(core.order_violations == 0)
    assert all(np.abs(path_error_m(core, b)).max() < core.config.robot_radius_m for b in range(B))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_robots": 20, "max_speed_mps": 5.0},  # 12.5 cm per substep: more than a robot's diameter
        {"n_robots": 200, "robot_radius_m": 0.01, "body": "square"},  # 5 mm per substep: half a robot's radius
    ],
)
def test_outside_the_envelope_robots_pass_and_the_count_reaches_infos_and_records(kwargs):
    """docs/physics.md: pymunk keeps the order only while a robot moves well under its radius per substep. Outside,
    the violations are counted in ``order_violations``, the env's infos and the episode record; the kinematic core,
    same commands, keeps the order by construction."""

    cfg = dict(period_ticks=1, episode_s=10.0, **kwargs)
    counts = {}
    for backend in ("pymunk", "kinematic"):
        env = swarm_env.parallel_env(backend=backend, **cfg)
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        for _ in range(100):
            _, _, _, _, infos = env.step({a: rng.choice([-1.0, 1.0], size=1) for a in env.agents})
        core = env.core
        counts[backend] = int(core.order_violations[0])
        assert next(iter(infos.values()))["order_violations"] == counts[backend]
        assert core.records([0])[0]["order_violations"] == counts[backend]
    assert counts["pymunk"] > 0 and counts["kinematic"] == 0
    # Inside the envelope again (omega * tick_s / substeps <= r / 10): the same commands keep the order.
    c = swarm_env.EnvConfig(backend="pymunk", **cfg)
    substeps = math.ceil(10 * c.max_speed_mps * c.tick_s / c.robot_radius_m)
    core = make_core(c, physics={"substeps": substeps})
    core.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(100):
        core.step(rng.choice([-1.0, 1.0], size=(1, core.N)))
    assert core.order_violations[0] == 0


def test_run_transport_hands_the_plan_its_keywords_and_the_config_the_rest():
    from swarm_env.physics.transport import PLAN_KEYWORDS, TransportPlan

    assert "form_s" in PLAN_KEYWORDS and "n_robots" not in PLAN_KEYWORDS
    r = run_transport(n_robots=6, body="square", delta_rad=0.05, seed=0, form_s=0.1)  # no time to form
    assert r["formed"] is False and r["record"]["n_robots"] == 6
    with pytest.raises(ValueError, match="form_ss"):
        run_transport(n_robots=3, form_ss=1.0)  # a misspelt plan keyword is no config field either
    with pytest.raises(ValueError):
        TransportPlan(form_s=-1.0)
