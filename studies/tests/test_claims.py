"""The paper's claims, each as a test on the batched core driven by the paper's policies (docs/claims.md).

Where a claim does not hold as stated, the test pins the counterexample (a concrete initial state, phases and
parameters) instead of loosening the claim; the verdicts and numbers are in docs/claims.md.

Units: radians, seconds. tau = omega / rad = 0.1 rad/s at Table 1; one tick lambda = 0.1 s; planning period
Delta_t = 5 ticks = 0.5 s; psi = 0.2 rad; delta = 0.2 rad (delta is our choice: the paper gives no value).

Every claims test must fail on a plausible wrong implementation: ``tests/mutants.py`` holds named mutants of the
policies and the metrics, and ``test_every_mutant_fails_a_claims_test`` (expensive) checks that each of them makes
this module fail.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from studies.claims_numbers import (
    angles_from_gaps,
    ring_variance,
    sequential_move_changes,
    theorem5_psi_range,
    theorem5_range,
    worst_stop_profile,
)
from studies.reproduce import rollout
from swarm_env.baselines.paper import Alg1CappedPolicy, Alg1Policy, Alg2Policy, MidpointPolicy, ThresholdWarning
from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.goal import EPS_RAD
from swarm_env.lower_bound import goal_targets, lower_bound_s
from swarm_env.observations import GAP_SCALE_RAD
from swarm_env.task import layout_for

TWO_PI = 2.0 * math.pi
FLOAT_EPS = 1e-12  # rounding slack on variances and angles
ALG1 = {"synchronous": True, "period_ticks": 1, "privileged_obs": True}  # Algorithm 1's idealised assumptions
FEW = settings(max_examples=20, deadline=None, database=None)
SOME = settings(max_examples=40, deadline=None, database=None)


def alg2(cfg: EnvConfig, psi_rad: float = 0.2) -> Alg2Policy:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThresholdWarning)  # Table 1 sits on the boundary: tested in test_baselines
        return Alg2Policy(cfg, psi_rad=psi_rad)


def tau_dt(cfg: EnvConfig) -> float:
    """tau * Delta_t, Delta_t the longest planning period in seconds."""
    return cfg.tau_radps * cfg.period_range_ticks[1] * cfg.tick_s


def reset_each(core: Core, seeds, angles_per_env=None, phases_per_env=None) -> None:
    """Reset env b with seed seeds[b] and, where given, its own pinned angles / phases."""
    core.reset(seed=list(seeds))
    for b in range(core.B):
        opts = {}
        if angles_per_env is not None and angles_per_env[b] is not None:
            opts["angles"] = angles_per_env[b]
        if phases_per_env is not None and phases_per_env[b] is not None:
            opts["phases"] = phases_per_env[b]
        if opts:
            core.reset(seed=[seeds[b]], options=opts, env_ids=[b])


def own_diffs_rad(core: Core) -> np.ndarray:
    """(B, N) gap ahead - gap behind of every robot, from the observations (0 for absent slots)."""
    o = core.observe()
    lay = core.layout
    return (o[..., lay.own_gap_ahead].astype(np.float64) - o[..., lay.own_gap_behind]) * GAP_SCALE_RAD


class Tracker:
    """on_tick callback for ``rollout``: the last tick outside G, every tick the state was safe, moves and var."""

    def __init__(self, core: Core) -> None:
        self.core = core
        self.t = 0
        self.last_outside_goal = np.where(core.metrics.goal, -1, 0)
        self.ever_safe = core.metrics.safe.copy()
        self.prev_var = core.metrics.gap_var.copy()
        self.prev_angle = core.angle_rad.copy()
        self.var_rise = []  # (tick, env, rise, sum of squared displacements)
        self.min_drop_ratio = np.inf  # min over moving ticks of -dvar / sum(d^2)

    def __call__(self, core: Core, moved: np.ndarray) -> None:
        self.t += 1
        m = core.metrics
        self.last_outside_goal[~m.goal] = self.t
        self.ever_safe |= m.safe
        d = core.angle_rad - self.prev_angle
        d = np.where(d > math.pi, d - TWO_PI, np.where(d < -math.pi, d + TWO_PI, d))
        sq = np.sum(np.where(core.live, d * d, 0.0), axis=1)
        dv = m.gap_var - self.prev_var
        for b in np.nonzero(moved & (dv > FLOAT_EPS))[0]:
            self.var_rise.append((self.t, int(b), float(dv[b]), float(sq[b])))
        if moved.any():
            self.min_drop_ratio = min(self.min_drop_ratio, float(np.min(-dv[moved] / sq[moved])))
        self.prev_var = m.gap_var.copy()
        self.prev_angle = core.angle_rad.copy()


def run(cfg, policy, core, ticks, **kw):
    tr = Tracker(core)
    r = rollout(core, policy, ticks, on_tick=tr, **kw)
    return r, tr


# ================================================================================================ Theorem 1
# "Given any initial state, Algorithm 1 can stabilize within time pi / tau."
# Stabilised at time T: the state is in G(delta) at T and at every tick after it until the end of the run
# (closure, run to 1.6 x the bound). delta = 0.2 rad (the config default). The global even state proper (all
# robots LocalEven within the tolerance) is tested separately: it is not reached in discrete time.

HORIZON_S = 50.0


def bunched(n: int, cfg: EnvConfig, spread: float) -> np.ndarray:
    """n robots packed at ``spread`` times the least separation: the farthest start from even."""
    return np.arange(n) * cfg.min_separation_rad * spread


@pytest.mark.parametrize("n,batch", [(2, 100), (3, 100), (5, 100), (10, 100), (20, 60), (39, 40)])
def test_theorem1_alg1_stabilises_within_pi_over_tau(n, batch):
    cfg = EnvConfig(n_robots=n, episode_s=HORIZON_S, **ALG1)
    bound_s = math.pi / cfg.tau_radps  # 31.4 s
    # random starts plus three adversarial ones: a tight bunch, a looser bunch, two bunches half a turn apart
    half = n // 2
    special = [
        bunched(n, cfg, 1.0 + 1e-9),
        bunched(n, cfg, 1.5),
        np.r_[bunched(half, cfg, 1.01), math.pi + bunched(n - half, cfg, 1.01)] if half else None,
    ]
    core = Core(cfg, batch_size=batch + 3)
    reset_each(core, range(batch + 3), [None] * batch + special)
    r, tr = run(cfg, Alg1Policy(cfg), core, cfg.max_ticks, stop_early=False)
    assert r.goal_end.all()
    last = tr.last_outside_goal  # tick count of the last state outside G (-1: never outside)
    stabilised_s = np.where(last >= 0, last + 1, 0) * cfg.tick_s
    assert stabilised_s.max() <= bound_s, (stabilised_s.max(), bound_s)
    # the tight bunch is the slowest start: the two end robots have to travel about pi (1 - 1/n) each
    assert stabilised_s[batch] >= 0.5 * stabilised_s.max()


@st.composite
def any_start(draw):
    n = draw(st.integers(2, 8))
    gaps = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    assume(gaps.sum() > 0)
    return n, gaps, draw(st.floats(0.0, TWO_PI))


@FEW
@given(any_start())
def test_theorem1_from_any_state(case):
    n, raw, start = case
    cfg = EnvConfig(n_robots=n, episode_s=HORIZON_S, **ALG1)
    sep = cfg.min_separation_rad * (1 + 1e-9)
    gaps = sep + raw / raw.sum() * (TWO_PI - n * sep)  # any configuration with every gap >= the separation
    core = Core(cfg)
    core.reset(seed=0, options={"angles": angles_from_gaps(gaps, start)})
    r, tr = run(cfg, Alg1Policy(cfg), core, cfg.max_ticks, stop_early=False)
    assert r.goal_end[0]
    assert (tr.last_outside_goal[0] + 1) * cfg.tick_s <= math.pi / cfg.tau_radps


def test_theorem1_global_even_state_is_not_reached_in_discrete_time():
    """Finding: the global even state (every robot LocalEven within tol = 1e-3 rad) is a fixed point, but a UE
    robot moves tau * lambda ~ 0.01 rad per tick, 10 x the tolerance, so the ring chatters around it."""
    n = 10
    cfg = EnvConfig(n_robots=n, episode_s=HORIZON_S, **ALG1)
    pol = Alg1Policy(cfg)
    # closure: started exactly even, nobody moves
    core = Core(cfg)
    core.reset(seed=0, options={"angles": np.arange(n) * TWO_PI / n})
    r, _ = run(cfg, pol, core, 20, stop_early=False)
    assert r.stop_tick[0] == 0
    # from random starts: never all LocalEven, yet within G(delta), chattering by less than 0.1 rad
    B = 40
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    ever_even = np.zeros(B, bool)
    worst_late = np.zeros(B)
    for t in range(cfg.max_ticks):
        ever_even |= np.all(np.abs(own_diffs_rad(core)) <= pol.tol_rad, axis=1)
        act, _ = pol.predict(core.observe().reshape(B * core.N, -1))
        core.step(act)
        if t * cfg.tick_s > math.pi / cfg.tau_radps:
            worst_late = np.maximum(worst_late, core.metrics.max_gap_rad - TWO_PI / n)
    assert not ever_even.any()
    assert 0.0 < worst_late.max() < 0.1


def test_theorem1_localeven_chain_opens_like_a_fan():
    """What makes Algorithm 1 Algorithm 1 (bang-bang lacks it): a LocalEven robot moves at the linear interpolation,
    at its position, of the speeds of the nearest UnEven robots, so an evenly spaced chain between two UnEven ends
    moving apart opens like a fan and stays evenly spaced until the ring is even.

    k robots 0.1 rad apart: the two ends are UnEven (the rest of the circle is on their outer side), the k - 2 inner
    robots LocalEven. Robot j moves at tau (2 j - (k - 1)) / (k - 1); every inner gap grows at 2 tau / (k - 1), the
    outer gap shrinks at 2 tau, so all gaps meet at t* = (G0 - g0) (k - 1) / (2 tau k). The robots have radius 0
    here, so that they reach tau exactly, as the theorem's shadow robots do (the core's 5 cm robots reach 0.976 tau,
    docs/claims.md, and the ends then lag the interpolation)."""
    k, g0 = 10, 0.1
    cfg = EnvConfig(n_robots=k, robot_radius_m=0.0, episode_s=30.0, **ALG1)
    tau = cfg.tau_radps
    pol = Alg1Policy(cfg)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": math.pi + (np.arange(k) - (k - 1) / 2) * g0})  # centred on pi
    ramp = tau * (2 * np.arange(k) - (k - 1)) / (k - 1)
    t_star = (TWO_PI - k * g0) * (k - 1) / (2 * tau * k)  # G0 - g0 = 2 pi - k g0
    ticks = int(t_star / cfg.tick_s)
    for _ in range(ticks - 1):
        np.testing.assert_allclose(pol.speeds_radps(core.observe()[0]), ramp, atol=1e-9)
        core.step(pol.predict(core.observe())[0])
        inner = np.diff(core.angle_rad[0])  # the ends stay clear of angle 0 until t*
        assert inner.max() - inner.min() < 1e-6  # evenly spaced, at every tick
        np.testing.assert_allclose(core.speed_radps[0], ramp, atol=1e-9)
    for _ in range(3):
        core.step(pol.predict(core.observe())[0])
    # the fan has closed the ring: every gap within one step of 2 pi / k (the discrete-time chatter)
    assert core.metrics.max_gap_rad[0] - TWO_PI / k <= 2 * tau * cfg.tick_s


def test_theorem1_localeven_chain_closes_at_the_interpolated_speeds():
    """The interpolation once more, with unequal distances and opposite speeds. Gaps ahead of robots 0..5: x, x, x,
    g3, g4, x with g3 < g4 < x. Robots 0, 1, 2 see equal gaps (LocalEven); robot 5 (D = x - g4 > 0) and robot 4
    (D = g4 - g3 > 0) move at +tau, robot 3 (D = g3 - x < 0) at -tau. For robot 0 the nearest UnEven robot behind
    is 1 hop away (s_L = +tau), ahead 3 hops (s_R = -tau): s_0 = (minL s_R + minR s_L) / (minL + minR) =
    (1 (-tau) + 3 tau) / 4 = tau / 2; robot 1 moves at 0, robot 2 at -tau / 2, and the chain r5 .. r3 closes
    evenly. Pairing each distance with its own side's speed gives robot 0 -tau / 2; stopping, bang-bang or
    flipped LocalEven speeds give 0 or -tau / 2. Radius-0 robots reach tau exactly (as in the fan test)."""
    n, x, g3 = 6, 1.2, 0.6
    gaps = np.array([x, x, x, g3, TWO_PI - 4 * x - g3, x])
    assert g3 < gaps[4] < x
    cfg = EnvConfig(n_robots=n, robot_radius_m=0.0, episode_s=5.0, **ALG1)
    tau = cfg.tau_radps
    pol = Alg1Policy(cfg)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": angles_from_gaps(gaps, 0.5)})
    want = tau * np.array([0.5, 0.0, -0.5, -1.0, 1.0, 1.0])
    for _ in range(10):
        np.testing.assert_allclose(pol.speeds_radps(core.observe()[0]), want, atol=1e-9)
        core.step(pol.predict(core.observe())[0])
        np.testing.assert_allclose(core.speed_radps[0], want, atol=1e-9)
        g = np.mod(np.roll(core.angle_rad[0], -1) - core.angle_rad[0], TWO_PI)
        chain = g[[5, 0, 1, 2]]  # the four gaps of the chain r5 .. r3 shrink alike: it stays evenly spaced
        assert chain.max() - chain.min() < 1e-9


# Theorem 1 on polygons. The paper maps any convex body to its enclosing circle and plans on the shadows' angles;
# on a polygon a robot's fastest angular speed is omega * h / d^2 (docs/paper.md, slip 1), below tau = omega / rad
# near the vertices (0.068 rad/s at a square's corners, 0.084 at a hexagon's) and capped at tau elsewhere.
POLYGONS = ["square", "ngon"]  # ngon: the regular hexagon (body_sides = 6)


class SpeedMapCheck:
    """on_tick callback: the largest travel time of one robot's move in one tick, in ticks, on the body's exact
    travel-time map (``ConvexBody.travel_time``: the speed limit min(tau, omega h / d^2) integrated along the
    path), and how many moves ran at the limit yet covered less than 0.9 tau lambda (the speed map binding)."""

    def __init__(self, core: Core, then=None) -> None:
        cfg = core.config
        self.travel = cfg.body_geometry.travel_time(cfg.max_speed_mps, cfg.tau_radps)
        self.tick_s, self.tau = cfg.tick_s, cfg.tau_radps
        self.prev = core.angle_rad.copy()
        self.worst_ticks = 0.0
        self.slowed = 0
        self.then = then

    def __call__(self, core: Core, moved: np.ndarray) -> None:
        d = core.angle_rad - self.prev
        d = np.where(d > math.pi, d - TWO_PI, np.where(d < -math.pi, d + TWO_PI, d))
        t = np.abs(self.travel.forward(self.prev + d) - self.travel.forward(self.prev)) / self.tick_s
        self.worst_ticks = max(self.worst_ticks, float(t[core.live].max()))
        self.slowed += int(np.sum(core.live & (t > 0.99) & (np.abs(d) < 0.9 * self.tau * self.tick_s)))
        self.prev = core.angle_rad.copy()
        if self.then is not None:
            self.then(core, moved)


@pytest.mark.parametrize("body", POLYGONS)
@pytest.mark.parametrize("n,batch", [(3, 40), (10, 40), (39, 20)])
def test_theorem1_on_a_polygon_within_pi_over_tau(body, n, batch):
    """Algorithm 1 on a square and a hexagon: random starts and the tight bunch at three places (on a vertex, on an
    edge, between): every run stabilises in G(0.2) within pi / tau although the robots are slower than tau near
    the vertices. No move covers more than the body's speed map allows in one tick (the core integrates the limit
    along the path within the tick, ``path_motion="integrated"``, the default: exact up to rounding), and the map
    binds (moves at the limit that cover less than 0.9 tau lambda): the core runs the paper's model on the
    polygon, not on its enclosing circle."""
    cfg = EnvConfig(n_robots=n, body=body, episode_s=HORIZON_S, **ALG1)
    starts = [None] * batch + [bunched(n, cfg, 1.0 + 1e-9) + a for a in (0.0, math.pi / 8, math.pi / 4)]
    core = Core(cfg, batch_size=len(starts))
    reset_each(core, range(len(starts)), starts)
    tr = Tracker(core)
    check = SpeedMapCheck(core, then=tr)
    r = rollout(core, Alg1Policy(cfg), cfg.max_ticks, stop_early=False, on_tick=check)
    assert r.goal_end.all()
    last = tr.last_outside_goal
    assert (np.where(last >= 0, last + 1, 0) * cfg.tick_s).max() <= math.pi / cfg.tau_radps
    assert check.worst_ticks <= 1.0 + 1e-9
    assert check.slowed > 0


@pytest.mark.parametrize("body", POLYGONS)
def test_theorem3_on_a_polygon_small_delta_needs_a_small_step(body):
    """Theorem 3 on a polygon, as on the circle: at tick 0.01 s Algorithm 1 stabilises n = 10 and n = 39 in
    G(0.02) within pi / tau; at the benchmark's tick 0.1 s the chatter keeps n = 39 outside G(0.02) at the end."""
    B, delta = 3, 0.02
    for n, tick, reached in ((10, 0.01, True), (39, 0.01, True), (39, 0.1, False)):
        cfg = EnvConfig(n_robots=n, body=body, delta_rad=delta, episode_s=35.0, tick_s=tick, **ALG1)
        core = Core(cfg, batch_size=B)
        core.reset(seed=list(range(B)))
        tr = Tracker(core)
        r = rollout(core, Alg1Policy(cfg), cfg.max_ticks, stop_early=False, on_tick=tr)
        if reached:
            assert r.goal_end.all() and (tr.last_outside_goal.max() + 1) * tick <= math.pi / cfg.tau_radps
        else:
            assert not r.goal_end.any()


# Theorem 1 in continuous time: shrink the tick. Algorithm 1 plans every tick (its assumption 2: planning is
# instantaneous), so a smaller tick is a smaller step tau * lambda. The full study (tick 0.1 / 0.01 / 0.001 s):
# python -m studies.continuous_time (docs/continuous_time.md).


def alg1_late_excess(n: int, tick_s: float, period_s: float, policy=Alg1Policy, B: int = 10, horizon_s=30.0, **kw):
    """Largest max gap - 2 pi / n over the last 20 % of a run, per env, and the runs' reversals per robot-second
    over the same window."""
    cfg = EnvConfig(n_robots=n, episode_s=horizon_s, tick_s=tick_s, period_ticks=max(1, round(period_s / tick_s)),
                    synchronous=True, privileged_obs=True, **kw)
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    late = int(0.8 * cfg.max_ticks)
    worst = np.zeros(B)
    rev = np.zeros(B)

    def on_tick(c, moved):
        nonlocal rev
        if c.tick[0] == late:
            rev = c.reversals.sum(axis=1).astype(float)
        if c.tick[0] > late:
            np.maximum(worst, c.metrics.max_gap_rad - TWO_PI / n, out=worst)

    rollout(core, policy(cfg), cfg.max_ticks, stop_early=False, on_tick=on_tick)
    window_s = (cfg.max_ticks - late) * tick_s
    return worst, (core.reversals.sum(axis=1) - rev) / (n * window_s)


def test_theorem1_chatter_is_the_step_size():
    """The residual excess over 2 pi / n and the chattering shrink with the step: tick 0.1 s -> 0.01 s (planning
    every tick) cuts the excess by more than 5x and the reversals stop; keeping the planning period at 0.1 s while
    the tick shrinks does not help: the excess stays above half the coarse one (in the tick study its worst case is
    larger) and the chattering goes on (the step is tau times the planning period)."""
    n = 10
    coarse, rev_coarse = alg1_late_excess(n, 0.1, 0.1)
    fine, rev_fine = alg1_late_excess(n, 0.01, 0.01)
    held, rev_held = alg1_late_excess(n, 0.01, 0.1)
    assert coarse.max() > 0.02 and rev_coarse.mean() > 5.0  # ~9 direction changes per robot-second
    assert fine.max() < coarse.max() / 5 and rev_fine.mean() < 0.1
    assert held.max() > 0.5 * coarse.max() and rev_held.mean() > 5.0


def test_theorem1_capped_variant_removes_the_chatter_at_the_benchmark_tick():
    """Alg1CappedPolicy (ours: UnEven steps capped at |D| / 4 near equality) at tick 0.1 s: the excess drops by more
    than 5x, the chattering stops, and it still stabilises in G(0.2) within pi / tau."""
    for n in (10, 39):
        paper, _ = alg1_late_excess(n, 0.1, 0.1)
        capped, rev = alg1_late_excess(n, 0.1, 0.1, policy=Alg1CappedPolicy)
        assert capped.max() < paper.max() / 5 and capped.max() < 0.01
        assert rev.mean() < 0.1
    cfg = EnvConfig(n_robots=10, episode_s=HORIZON_S, **ALG1)
    core = Core(cfg, batch_size=20)
    core.reset(seed=list(range(20)))
    r, tr = run(cfg, Alg1CappedPolicy(cfg), core, cfg.max_ticks, stop_early=False)
    assert r.goal_end.all() and (tr.last_outside_goal.max() + 1) * cfg.tick_s <= math.pi / cfg.tau_radps


def test_capped_variant_is_algorithm1_far_from_equality_and_steps_d_over_4_near_it():
    cfg = EnvConfig(n_robots=6, **ALG1)
    with pytest.raises(ValueError, match="cap_ticks"):
        Alg1CappedPolicy(cfg, cap_ticks=0.0)
    core = Core(cfg, batch_size=50)
    core.reset(seed=list(range(50)))
    obs = core.observe()
    paper, capped = Alg1Policy(cfg).speeds_radps(obs), Alg1CappedPolicy(cfg).speeds_radps(obs)
    d = own_diffs_rad(core).reshape(-1)
    far = np.abs(d) > 4 * cfg.tick_s * cfg.tau_radps + 1e-6
    np.testing.assert_array_equal(capped[far], paper[far])  # UnEven robots far from equality: tau, as the paper
    near = (np.abs(d) > Alg1Policy(cfg).tol_rad) & ~far
    assert near.any()
    np.testing.assert_allclose(capped[near], d[near] / (4 * cfg.tick_s), rtol=1e-5)  # a step of D / 4 per tick


def test_theorem1_a_lone_unEven_robot_drags_the_ring_round():
    """Finding (pinned): with a small tick the chatter stops, but not the robots. The equality tolerance lets the
    ring settle with one UnEven robot (its D is minus the sum of the others' sub-tolerance D's: in exact arithmetic
    the D's sum to 0 and a lone UnEven robot cannot exist); every LocalEven robot then copies its speed (both nearest
    UnEven robots are that one), so the whole ring turns rigidly at full speed for ever, its shape frozen."""
    n, B = 39, 4
    cfg = EnvConfig(n_robots=n, episode_s=40.0, tick_s=0.01, **ALG1)
    pol = Alg1Policy(cfg)
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    rollout(core, pol, cfg.max_ticks, stop_early=False)
    d = own_diffs_rad(core)[:, :n]
    assert np.all(np.sum(np.abs(d) > pol.tol_rad, axis=1) == 1)  # one UnEven robot per ring
    assert np.all(np.abs(d).max(axis=1) <= (n - 1) * pol.tol_rad)
    sp = core.speed_radps[:, :n]
    assert np.all(np.abs(sp) > 0.9 * cfg.tau_radps) and np.all(sp.max(axis=1) - sp.min(axis=1) < 1e-9)
    assert np.all(core.metrics.max_gap_rad - TWO_PI / n < 0.01)  # in G(0.01) nonetheless


# ================================================================================================ Theorem 3
# "The system can reach a goal state" (Algorithm 1): G(delta) for the delta one asks for.


def test_theorem3_small_delta_needs_a_small_step():
    """At the benchmark's tick the chatter keeps n = 39 out of G(0.02) for ever; with a 0.01 s tick, or with the
    capped variant at 0.1 s, every run stabilises in G(0.02) within pi / tau."""
    n, B, delta = 39, 3, 0.02
    for tick, policy, reached in ((0.1, Alg1Policy, False), (0.01, Alg1Policy, True), (0.1, Alg1CappedPolicy, True)):
        cfg = EnvConfig(n_robots=n, delta_rad=delta, episode_s=35.0, tick_s=tick, **ALG1)
        core = Core(cfg, batch_size=B)
        core.reset(seed=list(range(B)))
        last_outside = np.zeros(B, dtype=np.int64)

        def on_tick(c, moved, last_outside=last_outside):
            last_outside[~c.metrics.goal] = c.tick[0]

        r = rollout(core, policy(cfg), cfg.max_ticks, stop_early=False, on_tick=on_tick)
        if reached:
            assert r.goal_end.all() and last_outside.max() * tick <= math.pi / cfg.tau_radps
        else:
            assert np.all(r.goal_tick < 0)  # not one tick in G(0.02)


# ================================================================================================ Theorem 2
# "The system can reach a safe state if theta >= theta_i, 1 <= i <= n, that is n >= 2 pi / theta." The paper states
# "if" only (theta_i is never defined; the theorem is read by its "that is" clause). The "only if" half tested
# first is ours: it holds for any controller, by pigeonhole.
# On the boundary n = 2 pi / theta only the exactly even state is safe, and the safe test allows 1e-9 rad
# (swarm_env.goal.EPS_RAD) while the observations are float32 (a gap of 2 pi / 6 resolves to about 1e-7 rad): no
# controller that acts on the observations can aim at that state, so the "never safe" assertions there say nothing
# about Algorithm 1 itself. What the boundary tests show about it is the excess, and how it shrinks.


@pytest.mark.parametrize("policy", ["alg1", "alg2"])
def test_theorem2_too_few_robots_are_never_safe(policy):
    n, theta = 5, 1.2  # 2 pi / 5 = 1.257 > theta: the largest of 5 gaps summing to 2 pi exceeds theta
    cfg = EnvConfig(n_robots=n, theta_rad=theta, episode_s=20.0, **(ALG1 if policy == "alg1" else {}))
    pol = Alg1Policy(cfg) if policy == "alg1" else alg2(cfg)
    B = 20
    core = Core(cfg, batch_size=B)
    reset_each(core, range(B), [np.arange(n) * TWO_PI / n] + [None] * (B - 1))  # env 0 starts exactly even
    r, tr = run(cfg, pol, core, cfg.max_ticks, stop_early=False)
    assert not tr.ever_safe.any()
    assert np.all(r.max_gap_end_rad >= TWO_PI / n - FLOAT_EPS)


@pytest.mark.parametrize("n", [3, 5, 10, 20])
def test_theorem2_enough_robots_reach_safety(n):
    theta = TWO_PI / n + 0.1  # n > 2 pi / theta, with a margin above Algorithm 1's chatter
    cfg = EnvConfig(n_robots=n, theta_rad=min(theta, math.pi), episode_s=35.0, **ALG1)
    B = 30
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    r, tr = run(cfg, Alg1Policy(cfg), core, cfg.max_ticks, stop_early=False)
    assert r.safe_end.all() and tr.ever_safe.all()


def test_theorem2_boundary_n_equal_2pi_over_theta():
    """At n = 2 pi / theta exactly only the exactly even state is safe: reachable (an oracle that knows the
    exact float64 angles and the optimal targets of swarm_env.lower_bound gets there), but Algorithm 1, which the
    theorem is about, never is: not at the benchmark's tick, not with a 0.01 s tick, not capped (each stops short
    of exact evenness by its step or its equality tolerance). The "never safe" half is uninformative about
    Algorithm 1: the safe test's 1e-9 rad slack is below what float32 observations resolve (~1e-7 rad), so no
    controller acting on observations could aim at the safe state either; the excess it keeps is what counts
    (the next test)."""
    n = 6
    cfg = EnvConfig(n_robots=n, theta_rad=TWO_PI / n, episode_s=40.0, **ALG1)
    B = 8
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    start = core.angle_rad.copy()
    # what the observations resolve of a gap of 2 pi / n is far coarser than the safe test's slack
    resolution_rad = float(np.spacing(np.float32(TWO_PI / n / GAP_SCALE_RAD))) * GAP_SCALE_RAD
    assert core.observe().dtype == np.float32 and resolution_rad > 10 * EPS_RAD
    # Algorithm 1: never safe
    r, tr = run(cfg, Alg1Policy(cfg), core, cfg.max_ticks, stop_early=False)
    assert not tr.ever_safe.any()
    for fine, policy in ((cfg.replace(tick_s=0.01, episode_s=35.0), Alg1Policy), (cfg, Alg1CappedPolicy)):
        c = Core(fine, batch_size=B)
        c.reset(seed=list(range(B)))
        _, tr = run(fine, policy(fine), c, fine.max_ticks, stop_early=False)
        assert not tr.ever_safe.any()
    core.reset(seed=list(range(B)))
    # the oracle: drive every robot straight to the lower-bound module's even targets at <= 0.09 rad/s
    np.testing.assert_array_equal(core.angle_rad, start)
    v = 0.09
    targets = np.stack(
        [goal_targets(start[b, :n], delta_rad=0.0, travel=v, min_sep_rad=cfg.min_separation_rad)[1] for b in range(B)]
    )
    travelled = np.zeros((B, n))
    safe_at = np.full(B, -1)
    for t in range(cfg.max_ticks):
        cmd = np.clip((targets - start[:, :n] - travelled) / cfg.tick_s, -v, v)
        core.step_commands(cmd)
        travelled += core.speed_radps[:, :n] * cfg.tick_s
        safe_at[(safe_at < 0) & core.metrics.safe] = t + 1
    assert np.all(safe_at > 0)
    assert np.all(core.metrics.max_gap_rad <= TWO_PI / n + 1e-9)


def test_theorem2_alg1_just_above_the_boundary_needs_a_small_step():
    """n = 10 > 2 pi / theta with theta = 2 pi / 10 + 0.01: Algorithm 1 at the benchmark's tick never gets there
    (its chatter is 0.02-0.03 rad), with a 0.01 s tick (or capped) every run does and stays."""
    n, B = 10, 10
    for tick, policy, reached in ((0.1, Alg1Policy, False), (0.01, Alg1Policy, True), (0.1, Alg1CappedPolicy, True)):
        cfg = EnvConfig(n_robots=n, theta_rad=TWO_PI / n + 0.01, episode_s=35.0, tick_s=tick, **ALG1)
        assert n > TWO_PI / cfg.theta_rad
        core = Core(cfg, batch_size=B)
        core.reset(seed=list(range(B)))
        r, tr = run(cfg, policy(cfg), core, cfg.max_ticks, stop_early=False)
        if reached:
            assert r.safe_end.all()
        else:
            assert not tr.ever_safe.any()


def boundary_excess(tick_s: float, tol_rad: float, n: int = 6, B: int = 8, horizon_s: float = 40.0):
    """Theorem 2's boundary n = 2 pi / theta under Algorithm 1 at a tick and an equality tolerance: (the largest
    gap's excess over 2 pi / n at the end of the run, per env; whether any tick of any run was safe)."""
    cfg = EnvConfig(n_robots=n, theta_rad=TWO_PI / n, episode_s=horizon_s, tick_s=tick_s, **ALG1)
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    ever_safe = np.zeros(B, dtype=bool)

    def on_tick(c, moved):
        ever_safe[:] |= c.metrics.safe

    rollout(core, Alg1Policy(cfg, tol_rad=tol_rad), cfg.max_ticks, stop_early=False, on_tick=on_tick)
    return core.metrics.max_gap_rad - TWO_PI / n, bool(ever_safe.any())


def test_theorem2_boundary_excess_shrinks_as_the_tick_and_the_tolerance_shrink():
    """At n = 2 pi / theta the only safe state is the exactly even one, and Algorithm 1 misses it by what the
    discretisation leaves: the step tau * lambda (chatter) and the equality tolerance. Both shrinking, the excess
    shrinks with them (0.021 rad at tick 0.1 s and tolerance 1e-3 rad, 0.0016 at 0.01 s, 0.0002 at 0.001 s with
    tolerance 1e-6, worst of 8 runs). Three shrinking points show shrinkage, not a limit of zero: they are
    consistent with the continuous, exact-equality limit the theorem is stated in reaching the boundary, and do
    not prove it. The tick alone is not enough: at 0.01 s a tolerance of 1e-6 rad (below the step 1e-3)
    chatters. (The "never safe" assertion is uninformative here too: float32 observations cannot resolve the
    1e-9 rad slack of the safe test.)"""
    coarse, safe_coarse = boundary_excess(0.1, 1e-3)
    fine, safe_fine = boundary_excess(0.01, 1e-3)
    finest, safe_finest = boundary_excess(0.001, 1e-6, horizon_s=30.0)
    assert not (safe_coarse or safe_fine or safe_finest)  # exactly even (within 1e-9 rad) is never reached
    assert np.all(coarse > 0) and np.all(fine > 0) and np.all(finest > 0)
    assert fine.max() < coarse.max() / 5 and finest.max() < fine.max() / 5
    assert finest.max() < 3 * 0.1 * 0.001  # a few steps tau * lambda of the finest tick


# ================================================================================================ Lemma 1
# "If xi_i(t) > xi_{i+1}(t) + psi then ... xi_i(t0 + Delta_t) > xi_{i+1}(t0)": garbled as printed; its proof shows
# what is meant: a robot that plans a move (|D| > psi) keeps the sign of its gap difference D for its whole round,
# because its neighbours and itself change D by at most 4 tau Delta_t in that time, and psi > 4 tau Delta_t.


def lemma1_flips(cfg: EnvConfig, psi: float, core: Core, ticks: int) -> list[tuple[int, int, int]]:
    """Run Algorithm 2 and return every (tick, env, robot) at which a robot inside a moving round saw its D with
    the opposite sign to the direction it chose at the start of the round (D = 0 counts as a flip)."""
    pol = alg2(cfg, psi)
    n = cfg.n_robots
    direction = np.zeros((core.B, n))
    left = np.zeros((core.B, n), dtype=np.int64)
    flips = []
    for t in range(ticks):
        planning = core.plans[:, :n]
        core.step(pol.predict(core.observe())[0])
        started = planning & (core.cmd_radps[:, :n] != 0.0)
        direction[started] = np.sign(core.cmd_radps[:, :n][started])
        left[started] = core.countdown_ticks[:, :n][started] + 1  # the round: until it plans again
        left[planning & ~started] = 0
        d = own_diffs_rad(core)[:, :n]
        bad = (left > 0) & (d * direction <= 0.0)
        flips += [(t + 1, int(b), int(i)) for b, i in zip(*np.nonzero(bad))]
        left = np.maximum(left - 1, 0)
    return flips


@pytest.mark.parametrize("psi", [0.2, 0.25])
@pytest.mark.parametrize("n,batch", [(2, 100), (5, 60), (39, 20)])
def test_lemma1_a_moving_robot_keeps_its_gap_order_for_its_round(n, batch, psi):
    """At Table 1 (psi = 4 tau Delta_t: the boundary, and it still holds since the robots reach only 0.976 tau) and
    inside the hypothesis (psi = 0.25), random starts and phases: no robot ever sees its D flip during a round."""
    cfg = EnvConfig(n_robots=n, episode_s=20.0)
    core = Core(cfg, batch_size=batch)
    core.reset(seed=list(range(batch)))
    assert lemma1_flips(cfg, psi, core, cfg.max_ticks) == []


def test_lemma1_counterexample_below_the_constraint():
    """psi = 0.16 < 4 tau Delta_t: two robots with D = 0.165 both move a whole period, and on its 5th tick D has
    changed sign (the overshoot that makes Lemma 2's variance rise, below)."""
    cfg = EnvConfig(n_robots=2, episode_s=1.0)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": [0.0, math.pi + 0.165 / 2], "phases": [0, 0]})
    assert lemma1_flips(cfg, 0.16, core, cfg.max_ticks) == [(5, 0, 0), (5, 0, 1)]


def test_alg2_stopped_robot_plans_again_next_tick():
    """Algorithm 2 as written: "else Wait(lambda)": a stopped robot plans on every tick, so it starts moving on the
    tick after its D first exceeds psi (here pushed over by a moving neighbour), not a period later."""
    cfg = EnvConfig(n_robots=5, episode_s=2.0)
    psi = 0.2
    # gaps ahead of robots 0..4; D_i = gap_i - gap_{i-1}: D0 = 0.185 (stops), D1 = 0.3 (moves +tau, widening robot
    # 0's gap ahead), D2 = D3 = -0.162, D4 = -0.161 (stop, and stay stopped)
    gaps = np.array([1.185, 1.485, 1.323, 1.161, 1.0])
    gaps *= TWO_PI / gaps.sum()
    core = Core(cfg)
    core.reset(seed=0, options={"angles": angles_from_gaps(gaps), "phases": [0] * 5})
    pol = alg2(cfg, psi)
    crossed = moved = None
    for t in range(cfg.max_ticks):
        before = core.angle_rad[0, 0]
        core.step(pol.predict(core.observe())[0])
        if moved is None and core.angle_rad[0, 0] != before:
            moved = t + 1
        if crossed is None and own_diffs_rad(core)[0, 0] > psi:
            crossed = t + 1
    assert crossed is not None and crossed < cfg.period_ticks - 1
    assert moved == crossed + 1


def test_alg2_threshold_is_strict_at_d_equal_psi():
    """Algorithm 2 moves only if the larger gap beats the other by *more* than psi: at |D| = psi exactly it stops.
    The gaps are 0.75 and 0.5 in the observation's units (pi rad), exact in float32; psi is their difference in
    radians, exact too (Sterbenz: the two are within a factor of 2), so the policy's ``behind + psi`` equals
    ``ahead`` bit for bit; the next smaller psi the sum can resolve makes both robots move."""
    cfg = EnvConfig(n_robots=3, episode_s=1.0)
    lay = layout_for(cfg)
    core = Core(cfg)
    core.reset(seed=0)
    rows = np.repeat(core.observe()[0, :1], 2, axis=0)
    big, small = np.float32(0.75), np.float32(0.5)
    rows[0, lay.own_gap_ahead], rows[0, lay.own_gap_behind] = big, small  # D = +psi
    rows[1, lay.own_gap_ahead], rows[1, lay.own_gap_behind] = small, big  # D = -psi
    ahead, behind = float(big) * GAP_SCALE_RAD, float(small) * GAP_SCALE_RAD
    psi = ahead - behind
    assert behind + psi == ahead and ahead - psi == behind
    np.testing.assert_array_equal(alg2(cfg, psi).predict(rows)[0], [0.0, 0.0])
    below = math.nextafter(ahead, 0.0) - behind  # the next psi down that the sum resolves: behind + psi < ahead
    assert below < psi and behind + below < ahead and ahead - below > behind
    np.testing.assert_array_equal(alg2(cfg, below).predict(rows)[0], [1.0, -1.0])


# Algorithm 2's Wait(Delta_t) with unequal periods. The paper is ambiguous: read literally, Delta_t is the largest
# period of all the robots (kappa_max: "the maximum time interval ...", "the largest period of all the robots is
# Delta_t"); other passages point to each robot's own period ("Different robots may have different periods", "each
# robot's period time is an integer of clock ticks, these robots will keep moving", kappa_min in Theorem 4's
# bound). The core's default holds a move for the robot's own period, moving_wait="longest_period" (the literal
# reading) for kappa_max. The two agree when the periods are equal (Table 1); here the periods are 3 .. 7 ticks.
MIXED = {"period_ticks": 3, "period_max_ticks": 7}
WAITS = ["own_period", "longest_period"]


@pytest.mark.parametrize("wait", WAITS)
def test_alg2_wait_delta_t_with_unequal_periods(wait):
    """A robot that moves plans again after its own period (the default) or after kappa_max (the literal reading
    of Delta_t); a stopped one on the next tick either way; and in every window of kappa_max ticks every robot plans
    at least once (the paper's line before Theorem 4, which makes 2 Delta_t of stillness mean termination)."""
    cfg = EnvConfig(n_robots=3, episode_s=20.0, moving_wait=wait, **MIXED)
    kmax = cfg.period_range_ticks[1]
    core = Core(cfg)
    # D = (0.4, -0.2, -0.2): robot 0 (period 3) moves, robots 1, 2 (periods 7, 5) stay inside the dead band
    g2 = (TWO_PI - 0.6) / 3
    core.reset(seed=0, options={"angles": angles_from_gaps(np.array([g2 + 0.4, g2 + 0.2, g2])),
                                "periods": [3, 7, 5], "phases": [0, 0, 0]})
    pol = alg2(cfg, 0.3)
    plan_ticks = [[] for _ in range(3)]
    for t in range(60):
        for i in np.flatnonzero(core.plans[0, :3]):
            plan_ticks[i].append(t)
        core.step(pol.predict(core.observe())[0])
    first_move_hold = plan_ticks[0][1] - plan_ticks[0][0]
    assert first_move_hold == (3 if wait == "own_period" else kmax)
    for ticks in plan_ticks:
        assert np.diff(ticks).max() <= kmax and ticks[0] == 0
    assert plan_ticks[2][:3] == [0, 1, 2]  # stopped: Wait(lambda)


@pytest.mark.parametrize("wait", WAITS)
@pytest.mark.parametrize("n,batch", [(2, 150), (3, 150), (5, 100), (10, 60), (39, 40)])
def test_lemma2_theorem4_unequal_periods_inside_the_hypothesis(n, batch, wait):
    """Periods of 3 .. 7 ticks (kappa_min < kappa_max) and psi = 0.3 > 4 tau Delta_t = 0.28 (Delta_t = kappa_max
    = 0.7 s), random phases, both readings of Wait(Delta_t): no robot's D flips inside a moving round (Lemma 1),
    every run terminates, the variance drops on every moving tick by more than the printed 2 sum d^2 (Lemma 2),
    and the slowest stop is far inside Theorem 4's bound, which now depends on kappa:
    2 (7 + 3) pi^2 / (3 tau^2 lambda) = 65797 s."""
    cfg = EnvConfig(n_robots=n, episode_s=60.0, moving_wait=wait, **MIXED)
    psi = 0.3
    assert psi > 4 * tau_dt(cfg) and theorem4_bound_s(cfg) == pytest.approx(65797, abs=1)
    core = Core(cfg, batch_size=batch)
    core.reset(seed=list(range(batch)))
    assert len(np.unique(core.period_ticks[:, :n])) > 1 or n == 2
    r, tr = run(cfg, alg2(cfg, psi), core, cfg.max_ticks)
    assert r.terminated.all() and r.stop_tick.max() * cfg.tick_s < 25.0
    assert tr.var_rise == [] and tr.min_drop_ratio >= 2.0
    core.reset(seed=list(range(batch)))
    assert lemma1_flips(cfg, psi, core, 200) == []


@pytest.mark.parametrize("wait", WAITS)
def test_lemma2_unequal_periods_below_the_hypothesis(wait):
    """Finding: with periods of 3 .. 7 ticks Table 1's psi = 0.2 is below 4 tau Delta_t = 0.28, and the variance
    does rise on some ticks (two robots, 150 random starts; more often when every move lasts kappa_max ticks),
    while every run still terminates."""
    cfg = EnvConfig(n_robots=2, episode_s=60.0, moving_wait=wait, **MIXED)
    core = Core(cfg, batch_size=150)
    core.reset(seed=list(range(150)))
    r, tr = run(cfg, alg2(cfg, 0.2), core, cfg.max_ticks)
    assert r.terminated.all()
    assert len(tr.var_rise) > 0


# ================================================================================================ Lemma 2
# "Algorithm 2 terminates", and its proof: the variance var = sum (xi_i - epsilon)^2 (epsilon undefined; its
# expansion holds only for epsilon = 2 pi / n) drops with every move. The proof prints "var' - var < -2 eta^2"
# (eta = the step of one robot in one tick), but with its algebra corrected (+eta for -eta) its argument gives
# only var' - var < 0. Both are checked: the stronger per tick, per batch of environments, as
# var(t+1) - var(t) <= -2 * sum_i d_i^2 over the robots' displacements d_i in the tick; the argument's own bound
# per move, in the sequential decomposition the proof uses (test_lemma2_every_move_lowers_the_variance_*).


def theorem4_bound_s(cfg: EnvConfig) -> float:
    """Theorem 4: 2 (kappa_max + kappa_min) pi^2 / (kappa_min tau^2 gamma), gamma = the tick."""
    kmin, kmax = cfg.period_range_ticks
    return 2 * (kmax + kmin) * math.pi**2 / (kmin * cfg.tau_radps**2 * cfg.tick_s)


@pytest.mark.parametrize("n,batch", [(2, 150), (3, 150), (4, 150), (6, 100), (10, 100), (20, 60), (39, 60)])
def test_lemma2_table1_terminates_and_variance_drops_every_move(n, batch):
    cfg = EnvConfig(n_robots=n, episode_s=60.0)  # Table 1, random phases
    core = Core(cfg, batch_size=batch)
    core.reset(seed=list(range(1000 * n, 1000 * n + batch)))
    r, tr = run(cfg, alg2(cfg), core, cfg.max_ticks)
    assert r.terminated.all()
    assert r.stop_tick.max() * cfg.tick_s < min(theorem4_bound_s(cfg), cfg.episode_s)
    assert tr.var_rise == []
    assert tr.min_drop_ratio >= 2.0  # the printed "var' - var < -2 eta^2" per moving robot (more than the proof gives)


@SOME
@given(
    st.integers(2, 6).flatmap(
        lambda n: st.tuples(
            st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n),
            st.lists(st.integers(0, 4), min_size=n, max_size=n),
            st.floats(0.0, TWO_PI),
        )
    )
)
def test_lemma2_table1_from_any_state_and_phases(case):
    raw, phases, start = case
    n = len(raw)
    raw = np.asarray(raw)
    assume(raw.sum() > 0)
    cfg = EnvConfig(n_robots=n, episode_s=60.0)
    sep = cfg.min_separation_rad * (1 + 1e-9)
    gaps = sep + raw / raw.sum() * (TWO_PI - n * sep)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": angles_from_gaps(gaps, start), "phases": phases})
    r, tr = run(cfg, alg2(cfg), core, cfg.max_ticks)
    assert r.terminated[0]
    assert tr.var_rise == []
    assert tr.min_drop_ratio >= 2.0 or tr.min_drop_ratio == np.inf


@pytest.mark.parametrize("n,batch", [(2, 150), (3, 150), (5, 100), (10, 60), (39, 40)])
def test_lemma2_every_move_lowers_the_variance_as_the_proof_argues(n, batch):
    """The bound Lemma 2's own argument supports: var' - var < 0 for every move.

    The proof takes a tick's concurrent moves one robot at a time; a move of eta into the larger gap changes var
    by 2 eta (xi'_{mi+1} - xi_{mi}) (the printed algebra has -eta for +eta), and Lemma 1 makes that negative.
    It does not give the printed "< -2 eta^2": that stronger bound is the ratio check of
    ``test_lemma2_table1_terminates_and_variance_drops_every_move``. Here, at Table 1 from random starts and
    phases: on every tick in which some robot moved, each robot's own move lowers var when the tick's moves are
    applied one at a time (in index order and in reverse), and the core's metric ``gap_var`` falls."""
    cfg = EnvConfig(n_robots=n, episode_s=60.0)  # Table 1, random phases
    core = Core(cfg, batch_size=batch)
    core.reset(seed=list(range(5000 + 1000 * n, 5000 + 1000 * n + batch)))
    prev = {"angle": core.angle_rad[:, :n].copy(), "var": core.metrics.gap_var.copy()}
    worst_move, worst_tick, moves = -np.inf, -np.inf, 0

    def on_tick(c: Core, moved: np.ndarray) -> None:
        nonlocal worst_move, worst_tick, moves
        angle = c.angle_rad[:, :n].copy()
        d = np.mod(angle - prev["angle"] + math.pi, TWO_PI) - math.pi
        mover = np.abs(d) > FLOAT_EPS
        for order in (range(n), range(n - 1, -1, -1)):
            change = sequential_move_changes(prev["angle"], d, order)
            np.testing.assert_allclose(change.sum(axis=1), ring_variance(angle) - ring_variance(prev["angle"]),
                                       atol=1e-12)  # the decomposition is exact
            if mover.any():
                worst_move = max(worst_move, float(change[mover].max()))
        moves += int(mover.sum())
        if moved.any():
            worst_tick = max(worst_tick, float((c.metrics.gap_var - prev["var"])[moved].max()))
        prev["angle"], prev["var"] = angle, c.metrics.gap_var.copy()

    r = rollout(core, alg2(cfg), cfg.max_ticks, on_tick=on_tick)
    assert r.terminated.all() and moves > 0
    assert worst_move < 0.0, f"a single move raised var by {worst_move:.3g} rad^2"
    assert worst_tick < 0.0, f"a tick with moves raised the metric's var by {worst_tick:.3g} rad^2"


@pytest.mark.parametrize("body", ["square", "ngon", "triangle"])
@pytest.mark.parametrize("n,batch", [(2, 100), (5, 60), (10, 60), (39, 30)])
def test_lemma1_lemma2_on_a_polygon(body, n, batch):
    """Algorithm 2 at Table 1 on a square, a hexagon and a triangle: the robots' speeds now vary with their
    position (omega h / d^2, below tau near the vertices), so the steps of one tick differ from robot to robot;
    still no D flips inside a moving round, every run terminates, and the variance drops on every moving tick
    by more than 2 sum d^2."""
    cfg = EnvConfig(n_robots=n, body=body, episode_s=60.0)
    core = Core(cfg, batch_size=batch)
    core.reset(seed=list(range(batch)))
    tr = Tracker(core)
    check = SpeedMapCheck(core, then=tr)
    r = rollout(core, alg2(cfg), cfg.max_ticks, on_tick=check)
    assert r.terminated.all()
    assert tr.var_rise == [] and tr.min_drop_ratio >= 2.0
    assert check.worst_ticks <= 1.0 + 1e-9
    core.reset(seed=list(range(batch)))
    assert lemma1_flips(cfg, 0.2, core, 200) == []


def test_lemma2_counterexample_variance_rises_below_the_constraint():
    """Finding (pinned): with psi below the constraint the variance can rise during a move.

    Two robots, synchronous, psi = 0.16 rad < 4 tau Delta_t = 0.2: the gap difference D = 0.165 rad makes both
    robots move into the larger gap for a whole period (5 ticks). Each tick D shrinks by 4 x the per-tick step
    (~0.039 rad); after 4 ticks D ~ 0.009, and the 5th tick overshoots to D ~ -0.030: var = D^2 / 2 rises.
    """
    cfg = EnvConfig(n_robots=2, episode_s=5.0)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": [0.0, math.pi + 0.165 / 2], "phases": [0, 0]})
    r, tr = run(cfg, alg2(cfg, psi_rad=0.16), core, cfg.max_ticks)
    assert [t for t, *_ in tr.var_rise] == [5]  # the 5th tick of the first period
    assert r.terminated[0]
    # at Table 1 (psi = 0.2) the same start does not move at all (D < psi)
    core.reset(seed=0, options={"angles": [0.0, math.pi + 0.165 / 2], "phases": [0, 0]})
    r, _ = run(cfg, alg2(cfg), core, cfg.max_ticks)
    assert r.stop_tick[0] == 0


def test_lemma2_counterexample_asynchronous_phases():
    """Finding (pinned): the same with random-looking asynchronous phases, 3 robots, psi = 0.1 rad."""
    cfg = EnvConfig(n_robots=3, episode_s=10.0)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": [3.247, 5.397, 1.116], "phases": [0, 0, 1]})
    r, tr = run(cfg, alg2(cfg, psi_rad=0.1), core, cfg.max_ticks)
    assert len(tr.var_rise) == 1 and tr.var_rise[0][0] == 6
    assert r.terminated[0]


def test_lemma2_variance_drops_down_to_the_discrete_time_threshold():
    """In discrete time the decrease needs only psi >= 4 tau' (Delta_t - lambda) + 2 tau' lambda (tau' the
    reachable speed): ~0.176 rad at Table 1. psi = 0.18 shows no rise where psi = 0.16 does. The drop of at least
    2 sum d^2 needs 3 tau' lambda in place of 2 tau' lambda (~0.185 rad): at psi = 0.18 two robots show the two
    bounds apart, every moving tick lowers var (the "< 0" of the proof's argument) but some by less than 2 sum d^2
    (the printed "< -2 eta^2"). psi = 0.18 is below the paper's constraint: a finding about the bounds, not about
    the lemma."""
    for n, batch, psis in ((2, 1000, (0.16, 0.18)), (3, 300, (0.18,)), (5, 200, (0.18,))):
        cfg = EnvConfig(n_robots=n, episode_s=40.0)
        rises, ratio = {}, {}
        for psi in psis:
            core = Core(cfg, batch_size=batch)
            core.reset(seed=list(range(batch)))
            _, tr = run(cfg, alg2(cfg, psi_rad=psi), core, cfg.max_ticks)
            rises[psi], ratio[psi] = len(tr.var_rise), tr.min_drop_ratio
        assert rises[0.18] == 0
        if 0.16 in rises:
            assert rises[0.16] > 0  # seeded: a few of the 1000 two-robot episodes overshoot
            assert 0.0 < ratio[0.18] < 2.0  # strict decrease everywhere, the printed bound not everywhere


def test_lemma2_counterexample_no_termination_far_below_the_constraint():
    """Finding (pinned): with psi = 0.05 rad two robots overshoot each other forever (a 2-period cycle).

    D = 0.09 rad > psi: both move for a period, D changes by ~0.195 rad to ~-0.105 (|D| > psi): both move back.
    """
    cfg = EnvConfig(n_robots=2, episode_s=300.0)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": [0.0, math.pi + 0.09 / 2], "phases": [0, 0]})
    r, _ = run(cfg, alg2(cfg, psi_rad=0.05), core, cfg.max_ticks)
    assert not r.terminated[0]
    assert r.stop_tick[0] == cfg.max_ticks  # still moving after 300 s


# ================================================================================================ Theorems 5, 6
# Stop states of Algorithm 2: every |xi_i - xi_{i-1}| <= psi. The paper's worst case (a staircase) gives
# max gap <= 2 pi / n + n psi / 4 = 2 pi / n + n tau Delta_t (psi = 4 tau Delta_t), hence Theorem 5 (safe if
# theta >= that) and Theorem 6 (in G if delta > n tau Delta_t).


def test_paper_staircase_bounds_every_stop_state():
    cfg = EnvConfig(n_robots=2)
    psi = 4 * tau_dt(cfg)  # = 0.2 = Table 1's psi
    for n in range(2, 61):
        m_star, gaps = worst_stop_profile(n, psi, cfg.min_separation_rad)
        assert np.all(np.abs(gaps - np.roll(gaps, 1)) <= psi + 1e-9)
        assert m_star <= TWO_PI / n + n * tau_dt(cfg) + 1e-9
    # tight where the staircase fits (even n up to 10 at these values)
    for n in (2, 4, 6, 8, 10):
        assert worst_stop_profile(n, psi, cfg.min_separation_rad)[0] == pytest.approx(TWO_PI / n + n * tau_dt(cfg))


@pytest.mark.parametrize("n", [2, 5, 39])
def test_worst_stop_states_are_where_alg2_stays(n):
    cfg = EnvConfig(n_robots=n, episode_s=5.0)
    psi = 0.2
    m_star, gaps = worst_stop_profile(n, 0.995 * psi, cfg.min_separation_rad)  # strictly inside the stop set
    B = 6
    core = Core(cfg, batch_size=B)
    reset_each(core, range(B), [angles_from_gaps(gaps, 0.3 * b) for b in range(B)])
    r, _ = run(cfg, alg2(cfg, psi), core, cfg.max_ticks)
    assert r.stop_tick.max() == 0
    np.testing.assert_allclose(r.max_gap_end_rad, m_star, rtol=1e-9)
    goal = TWO_PI / n + cfg.delta_rad
    if n == 2:
        assert m_star > math.pi and not r.safe_end.any()  # unsafe at theta = pi: Theorem 5's range excludes n = 2
    else:
        assert m_star > goal and not r.goal_end.any()  # outside G(0.2): Theorem 6 only covers n <= 3


def test_theorem5_as_printed_does_not_follow_from_its_derivation():
    td = 0.05  # Table 1: tau Delta_t = 0.1 * 0.5
    for theta in (1.2, 2.0, math.pi):
        lo, hi = theorem5_range(theta, td, printed=False)
        for n in (lo, hi):  # the corrected roots solve theta = 2 pi / n + n tau Delta_t
            assert TWO_PI / n + n * td == pytest.approx(theta)
        plo, phi = theorem5_range(theta, td, printed=True)
        assert TWO_PI / plo + plo * td != pytest.approx(theta)
    lo, hi = theorem5_range(math.pi, td, printed=False)
    assert (lo, hi) == (pytest.approx(2.07, abs=0.01), pytest.approx(60.76, abs=0.01))
    plo, phi = theorem5_range(math.pi, td, printed=True)
    assert (plo, phi) == (pytest.approx(33.48, abs=0.01), pytest.approx(92.18, abs=0.01))


@pytest.mark.parametrize("n", [8, 12, 16])
def test_theorem5_corrected_safe_inside_its_range(n):
    theta = 1.2
    lo, hi = theorem5_range(theta, 0.05, printed=False)  # [7.7, 16.3]
    assert lo <= n <= hi
    cfg = EnvConfig(n_robots=n, theta_rad=theta, episode_s=40.0)
    B = 60
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    r, _ = run(cfg, alg2(cfg), core, cfg.max_ticks)
    assert r.terminated.all() and r.safe_end.all()
    assert worst_stop_profile(n, 0.2, cfg.min_separation_rad)[0] <= theta


def test_theorem5_conservative_above_its_range():
    """Above the upper root the staircase no longer fits (gaps cannot go below the separation), so every stop
    state is still safe: e.g. theta = 1.2, n = 20 > 16.3."""
    cfg = EnvConfig(n_robots=20)
    assert 20 > theorem5_range(1.2, 0.05, printed=False)[1]
    assert worst_stop_profile(20, 0.2, cfg.min_separation_rad)[0] < 1.2


@pytest.mark.parametrize("n", [2, 3])
def test_theorem6_goal_when_delta_exceeds_n_tau_dt(n):
    cfg = EnvConfig(n_robots=n, episode_s=40.0)  # delta = 0.2 > n * 0.05 for n <= 3
    assert cfg.delta_rad > n * tau_dt(cfg)
    _alg2_reaches_the_goal_from_every_start(cfg)


def test_theorem6_larger_delta_covers_more_robots():
    n, delta = 10, 0.55  # delta > n tau Delta_t = 0.5
    cfg = EnvConfig(n_robots=n, delta_rad=delta, episode_s=40.0)
    assert worst_stop_profile(n, 0.2, cfg.min_separation_rad)[0] <= TWO_PI / n + delta
    _alg2_reaches_the_goal_from_every_start(cfg)


def _alg2_reaches_the_goal_from_every_start(cfg: EnvConfig, starts: int = 100) -> None:
    """Algorithm 2 ends every one of ``starts`` seeded episodes of ``cfg`` in the goal."""
    core = Core(cfg, batch_size=starts)
    core.reset(seed=list(range(starts)))
    r, _ = run(cfg, alg2(cfg), core, cfg.max_ticks)
    assert r.terminated.all() and r.goal_end.all()


# Inside the paper's hypothesis psi > 4 tau Delta_t the staircase's steps are psi, not 4 tau Delta_t: the bound is
# max gap <= 2 pi / n + n psi / 4, and Theorems 5 and 6 as printed fail.


def test_stop_states_are_bounded_by_n_psi_over_4_and_no_better():
    """Every stop state has max gap <= 2 pi / n + n psi / 4 (psi from Table 1's 0.2 to 0.6, n = 2..60), with
    equality for even n wherever the staircase fits; for psi > 4 tau Delta_t that exceeds the paper's
    2 pi / n + n tau Delta_t."""
    sep = EnvConfig().min_separation_rad
    td = tau_dt(EnvConfig())
    for psi in (0.2, 0.21, 0.25, 0.3, 0.4, 0.6):
        for n in range(2, 61):
            m_star, gaps = worst_stop_profile(n, psi, sep)
            assert np.all(np.abs(gaps - np.roll(gaps, 1)) <= psi + 1e-9)
            assert m_star <= TWO_PI / n + n * psi / 4 + 1e-9
        for n in (2, 4, 6, 8):
            if TWO_PI / n - n * psi / 4 < sep:
                continue  # the staircase's lowest gap would be below the separation: it does not fit
            m_star = worst_stop_profile(n, psi, sep)[0]
            assert m_star == pytest.approx(TWO_PI / n + n * psi / 4)
            if psi > 4 * td:
                assert m_star > TWO_PI / n + n * td + 1e-6


def test_theorem6_counterexample_inside_its_hypothesis():
    """Pinned: n = 2, psi = 0.3 > 4 tau Delta_t, delta = 0.11 > n tau Delta_t = 0.1: Theorem 6 promises G. The
    state [0, pi + 0.14] has D = 0.28 <= psi, so nobody ever moves, and its gap pi + 0.14 > pi + delta: outside G.
    From 200 random starts, 63 (31.5 %) end outside G."""
    cfg = EnvConfig(n_robots=2, delta_rad=0.11, episode_s=20.0)
    psi = 0.3
    assert psi > 4 * tau_dt(cfg) and cfg.delta_rad > 2 * tau_dt(cfg)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": [0.0, math.pi + 0.14]})
    r, _ = run(cfg, alg2(cfg, psi), core, cfg.max_ticks)
    assert r.stop_tick[0] == 0 and not r.goal_end[0]
    B = 200
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    r, _ = run(cfg, alg2(cfg, psi), core, cfg.max_ticks)
    assert r.terminated.all()
    assert int((~r.goal_end).sum()) == 63


def test_theorem5_corrected_counterexample_inside_its_hypothesis():
    """Pinned: theta = 1.2, n = 8 lies in the (corrected) Theorem 5 range [7.7, 16.3] computed with tau Delta_t;
    with psi = 0.21 > 4 tau Delta_t the stop state of largest gap 2 pi / 8 + 8 psi / 4 = 1.205 > theta never
    moves and is unsafe; with psi = 0.25, 16 of 300 random starts (5.3 %) end unsafe."""
    theta, n = 1.2, 8
    lo, hi = theorem5_range(theta, 0.05, printed=False)
    assert lo <= n <= hi
    cfg = EnvConfig(n_robots=n, theta_rad=theta, episode_s=40.0)
    m_star, gaps = worst_stop_profile(n, 0.21, cfg.min_separation_rad)
    assert m_star == pytest.approx(1.2054, abs=1e-4)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": angles_from_gaps(gaps)})
    r, _ = run(cfg, alg2(cfg, 0.21 + 1e-6), core, cfg.max_ticks)  # a hair above: float rounding of the profile
    assert r.stop_tick[0] == 0 and not r.safe_end[0]
    B = 300
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    r, _ = run(cfg, alg2(cfg, 0.25), core, cfg.max_ticks)
    assert r.terminated.all()
    assert int((~r.safe_end).sum()) == 16


@pytest.mark.parametrize("n", [9, 12, 14])
def test_theorem5_with_n_psi_over_4_holds_inside_the_hypothesis(n):
    """Corrected: safe if theta >= 2 pi / n + n psi / 4. theta = 1.2, psi = 0.21: n in [8.1, 14.7] (n = 8, the
    counterexample above, is now outside); every random start of n = 9, 12, 14 terminates safe."""
    theta, psi = 1.2, 0.21
    lo, hi = theorem5_psi_range(theta, psi)
    assert lo <= n <= hi and not lo <= 8 <= hi
    cfg = EnvConfig(n_robots=n, theta_rad=theta, episode_s=40.0)
    assert worst_stop_profile(n, psi, cfg.min_separation_rad)[0] <= theta
    B = 60
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    r, _ = run(cfg, alg2(cfg, psi), core, cfg.max_ticks)
    assert r.terminated.all() and r.safe_end.all()


@pytest.mark.parametrize("n,psi", [(2, 0.3), (4, 0.25), (10, 0.22)])
def test_theorem6_with_n_psi_over_4_holds_inside_the_hypothesis(n, psi):
    """Corrected: in G(delta) at termination if delta >= n psi / 4 (tight: for even n a stop state sits on it)."""
    delta = n * psi / 4
    cfg = EnvConfig(n_robots=n, delta_rad=delta, episode_s=40.0)
    assert psi > 4 * tau_dt(cfg)
    B = 100
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    r, tr = run(cfg, alg2(cfg, psi), core, cfg.max_ticks)
    assert r.terminated.all() and r.goal_end.all()
    assert tr.var_rise == [] and tr.min_drop_ratio >= 2.0  # and Lemma 2's variance argument holds here too


def test_alg2_stops_early_and_uneven_at_n39():
    """Table 1's psi = 0.2 with n = 39: the ideal gap 2 pi / 39 = 0.161 rad is below psi, so
    Algorithm 2 stops in uneven structures outside G(0.2) (max gap > 0.361 rad)."""
    n = 39
    cfg = EnvConfig(n_robots=n, episode_s=60.0)
    assert TWO_PI / n < 0.2
    B = 100
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    r, _ = run(cfg, alg2(cfg), core, cfg.max_ticks)
    assert r.terminated.all()
    outside = ~r.goal_end
    assert outside.mean() >= 0.3  # about half of the seeded episodes
    assert np.all(np.abs(own_diffs_rad(core)[:, :n]) <= 0.2 + 1e-6)  # all genuinely stopped: a stop state
    assert r.max_gap_end_rad.max() <= worst_stop_profile(n, 0.2, cfg.min_separation_rad)[0]
    assert r.stop_tick.max() * cfg.tick_s < 10.0  # and early: the largest n stop within seconds


# ================================================================================================ Section 3.2
# "The simplest strategy ... move to the relative center of its two neighbours ... can result in oscillation."


def test_midpoint_rule_oscillates_and_half_gain_damps_it():
    n = 10
    cfg = EnvConfig(n_robots=n, synchronous=True, episode_s=30.0)
    zigzag = TWO_PI / n + 0.04 * np.array([1, -1] * (n // 2))  # speeds stay below the limit: no clipping
    for gain, lasting in ((1.0, True), (0.5, False)):
        core = Core(cfg)
        core.reset(seed=0, options={"angles": angles_from_gaps(zigzag)})
        v0 = core.metrics.gap_var[0]
        pol = MidpointPolicy(cfg, gain=gain)
        for _ in range(cfg.max_ticks):
            core.step(pol.predict(core.observe()[0])[0][None])
        ratio = core.metrics.gap_var[0] / v0
        if lasting:
            assert ratio > 0.99  # the alternating mode swaps a, b every period, forever
        else:
            assert ratio < 1e-6


# ================================================================================================ the study scripts
def test_reproduction_report_states_its_denominators_and_sensitivity(tmp_path):
    """The reproduction report on a small run: it says "closest start found", gives the paper's and our
    denominators, marks delta as our choice and has a sweep row per start and definition."""
    from studies import reproduce

    sizes = range(2, 5)
    results = {name: reproduce.run_experiment(2, sizes, 60.0, progress=False, arc_rad=arc)
               for name, (_label, arc) in reproduce.PROTOCOLS.items()}
    summaries = {name: reproduce.summarise(res) for name, res in results.items()}
    sweep = reproduce.run_sweep(1, sizes, 60.0, progress=False)
    text = reproduce.markdown(summaries, seeds=2, horizon_s=60.0, runtime_s=0.0, out=tmp_path / "rep",
                              doc=tmp_path / "rep.md", sweep=sweep, sweep_seeds=1)
    assert "## The closest start found" in text and "reproduces" not in text
    assert "3585 / 4000" in text and "/ 6)" in text  # 3 sizes x 2 seeds
    assert "delta = 0.2 rad is our choice" in text
    assert text.count("| 0.75 pi |") == len(reproduce.DEFINITIONS)
    assert "fig9_convergence.png" in text and "sensitivity.png" in text


def test_half_circle_spreading_bound_is_pi_over_2_minus_pi_over_n_and_is_tight():
    """The reproduction's bound for starts inside a half circle: spreading evenly takes at least
    (pi/2 - pi/n) / v, not (pi/2) / v whatever n is. Checked against the exact least time to the even state
    (``swarm_env.lower_bound``, delta = 0): never above it from random half-circle starts, and equal to it from n
    robots evenly spaced over exactly pi, where only the two ends have that far to go."""
    from studies.reproduce import arc_angles, travel_bound_s

    v = 0.0976
    rng = np.random.default_rng(0)
    for n in (2, 3, 4, 6, 10, 39):
        bound = travel_bound_s(n, v)
        assert bound == pytest.approx((math.pi / 2 - math.pi / n) / v)
        spread = np.arange(n) * math.pi / (n - 1)  # first and last robot exactly pi apart
        assert lower_bound_s(spread, delta_rad=0.0, travel=v) == pytest.approx(bound, abs=1e-6)
        for _ in range(5):
            start = arc_angles(n, math.pi, 0.049, rng)
            assert lower_bound_s(start, delta_rad=0.0, travel=v) >= bound - 1e-6
    assert travel_bound_s(2, v) == 0.0 and travel_bound_s(3, v) < travel_bound_s(39, v) < math.pi / 2 / v


def test_the_papers_12_14_share_is_closest_to_35_of_38():
    """92.106 % is nearest, with the smallest denominator, to 35 / 38, and 38 is the number of the paper's group
    sizes that have a structure to form (n = 2 .. 39): the reading the reproduction report names. 89.625 % is
    exactly 717 / 800 (3585 / 4000 runs)."""
    from studies.reproduce import SIZES, smallest_fraction

    assert smallest_fraction(92.106) == (35, 38) == (35, len(SIZES))
    assert smallest_fraction(89.625, tol_points=1e-9) == (717, 800)


@pytest.mark.expensive
def test_study_commands_write_their_reports(tmp_path):
    from studies import continuous_time, reproduce

    out = tmp_path / "rep"
    assert reproduce.main(["--seeds", "2", "--sweep-seeds", "1", "--max-n", "4", "--out", str(out), "--quiet"]) == 0
    for name in ("fig9_convergence.png", "fig10_mean_std.png", "sensitivity.png", "summary.json"):
        assert (out / name).stat().st_size > 0
    assert "--max-n 4" in (tmp_path / "rep.md").read_text()
    out = tmp_path / "ct"
    args = ["--seeds", "1", "--sizes", "3", "--ticks", "0.1", "0.05", "--out", str(out), "--quiet"]
    assert continuous_time.main(args) == 0
    text = (tmp_path / "ct.md").read_text()
    assert "* **Theorem 1**" in text and "* **Theorem 3**" in text and "--ticks 0.1 0.05" in text
    assert (out / "continuous_time.png").stat().st_size > 0


# ================================================================================================ full sweeps
@pytest.mark.expensive
def test_full_sweep_theorem1_and_lemma2_every_group_size():
    """Theorem 1 (Algorithm 1) and Lemma 2 (Algorithm 2, Table 1) for every n = 2 .. 39, 100 seeds each."""
    for n in range(2, 40):
        cfg = EnvConfig(n_robots=n, episode_s=HORIZON_S, **ALG1)
        core = Core(cfg, batch_size=100)
        core.reset(seed=list(range(100)))
        r, tr = run(cfg, Alg1Policy(cfg), core, cfg.max_ticks, stop_early=False)
        last = tr.last_outside_goal
        assert r.goal_end.all() and (np.where(last >= 0, last + 1, 0) * cfg.tick_s).max() <= math.pi / cfg.tau_radps
        cfg = EnvConfig(n_robots=n, episode_s=60.0)
        core = Core(cfg, batch_size=100)
        core.reset(seed=list(range(100)))
        r, tr = run(cfg, alg2(cfg), core, cfg.max_ticks)
        assert r.terminated.all() and tr.var_rise == [] and tr.min_drop_ratio >= 2.0


# ================================================================================================ mutants
MUTANT_NAMES = [
    "alg1_localeven_bang_bang", "alg1_localeven_stop", "alg1_localeven_sign_flipped", "alg1_sign_flipped",
    "alg1_pairing_swapped", "alg2_sign_flipped", "alg2_threshold_unscaled", "alg2_lower_threshold_sign",
    "alg2_dropped_wait", "alg2_stopped_waits_full_period", "alg2_threshold_not_strict", "alg2_wait_longest_period",
    "core_ignores_speed_map", "metrics_goal_without_delta",
    "metrics_max_gap_skips_wrap", "metrics_variance_unsquared",
]


def run_claims_under_mutant(name: str, tmp_path) -> tuple[int, list[tuple[str, str]]]:
    """This module's default tests in a fresh interpreter with mutant ``name`` (``studies/tests/mutants.py``) in place,
    stopping at the first failure; returns pytest's exit code and the (test, message) of each failure."""
    import os
    import subprocess
    import sys
    import xml.etree.ElementTree as ET
    from pathlib import Path

    here = Path(__file__).resolve().parent
    report = tmp_path / f"{name or 'none'}.xml"
    env = {**os.environ, "SWARM_ENV_MUTANT": name, "PYTHONPATH": str(here)}
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "mutants", str(here / "test_claims.py"), "-x", "-q",
         "-p", "no:cacheprovider", "-p", "no:xdist", f"--junitxml={report}"],
        env=env, cwd=here.parent, capture_output=True, text=True, timeout=900,
    )
    failures = [
        (case.get("name"), fail.get("message", ""))
        for case in ET.parse(report).getroot().iter("testcase")
        for fail in case.findall("failure")
    ]
    return proc.returncode, failures


@pytest.mark.expensive
@pytest.mark.parametrize("name", MUTANT_NAMES)
def test_every_mutant_fails_a_claims_test(name, tmp_path):
    import mutants

    assert set(MUTANT_NAMES) == set(mutants.MUTANTS)
    code, failures = run_claims_under_mutant(name, tmp_path)
    assert code == 1, f"mutant {name} survived every claims test (pytest exit code {code})"
    assert failures and all(f[0].startswith("test_") for f in failures)


@pytest.mark.expensive
def test_claims_pass_under_the_mutant_plugin_without_a_mutant(tmp_path):
    """The control: the plugin itself changes nothing."""
    code, failures = run_claims_under_mutant("", tmp_path)
    assert code == 0 and failures == []
