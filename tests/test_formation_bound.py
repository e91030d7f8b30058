"""The formation event's bound: the least tick at which every robot can be at rest in G(delta).

References independent of the sweep: a lone robot's exact at-rest reach by dynamic programming over its choices at
its planning ticks, scanned tick by tick with a linear program (HiGHS); and an exhaustive search over the commands
of every robot on the core itself, which no run may beat.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.lower_bound import Clock, goal_targets, lower_bound_s

TWO_PI = 2.0 * math.pi
EPS = 1e-9  # the core's goal tolerance, radians
MEDIUM = settings(max_examples=40, deadline=None, database=None)


def lone_rest_reach(start: int, hold: int, replan: bool, ticks: int, step_rad: float) -> list[float]:
    """Farthest a lone robot on the circle, without a ramp, gets from its start and is at rest (command 0) at the
    end of tick k, for k = 0..ticks: dynamic programming over (countdown, command) with its choice of command 0 or
    full speed at each planning tick (the farthest point decides, and the future does not depend on the position).
    ``step_rad``: a tick at full speed."""
    best = [0.0] * (ticks + 1)
    states = {(start, 0): 0.0}  # (countdown, moving) -> farthest position, after tick t
    for t in range(1, ticks + 1):
        nxt: dict[tuple[int, int], float] = {}
        for (cd, moving), x in states.items():
            options = [0, 1] if cd == 0 else [moving]
            for c in options:
                if cd == 0:
                    cd2 = (1 if (c == 0 and replan) else hold) - 1
                else:
                    cd2 = cd - 1
                key = (cd2, c)
                nxt[key] = max(nxt.get(key, -1.0), x + c * step_rad)
        states = nxt
        best[t] = max((x for (_cd, c), x in states.items() if c == 0), default=0.0)
    return best


def lp_feasible(a, b, g, s, g_close=None) -> bool:
    """A goal configuration with q in [a, b] (sorted robots), every cyclic gap in [s, g] (the closing one in
    [s, g_close])? (HiGHS)"""
    n = a.size
    g_close = g if g_close is None else g_close
    rows, rhs = [], []
    for i in range(n - 1):
        r = np.zeros(n)
        r[i], r[i + 1] = 1.0, -1.0
        rows += [r.copy(), -r]
        rhs += [-s, g]
    r = np.zeros(n)
    r[n - 1], r[0] = 1.0, -1.0
    rows += [r.copy(), -r]
    rhs += [TWO_PI - s, g_close - TWO_PI]
    res = linprog(np.zeros(n), A_ub=np.array(rows), b_ub=np.array(rhs), bounds=list(zip(a, b)), method="highs")
    return res.status == 0


def sorted_mod(theta):
    p = np.mod(np.asarray(theta, dtype=np.float64), TWO_PI)
    order = np.argsort(p, kind="stable")
    return p[order], order


formation_case = {
    "theta": st.lists(st.floats(0.0, TWO_PI, exclude_max=True), min_size=2, max_size=6),
    "delta_frac": st.floats(0.0, 0.6),
    "sep_frac": st.one_of(st.just(0.0), st.floats(1e-3, 0.5)),
    "starts": st.lists(st.integers(0, 4), min_size=6, max_size=6),
    "holds": st.lists(st.integers(1, 4), min_size=6, max_size=6),
}


@MEDIUM
@given(**formation_case, replan=st.booleans())
def test_formation_bound_matches_a_lone_robot_program_and_an_lp(theta, delta_frac, sep_frac, starts, holds, replan):
    """Without a ramp: the bound's tick is the first at which HiGHS finds a goal configuration inside every robot's
    exact at-rest reach (its planning ticks and holds rolled out one by one), for any start ticks, holds and
    either stopping rule."""
    n = len(theta)
    dt, v = 0.1, 1.0
    delta, s = delta_frac * TWO_PI / n, sep_frac * TWO_PI / n
    p, order = sorted_mod(theta)
    start, hold = np.array(starts[:n]), np.array(holds[:n])
    got = lower_bound_s(theta, delta_rad=delta, travel=v, min_sep_rad=s,
                        clock=Clock(dt, start, hold_ticks=hold), at_rest=True)
    horizon = 200
    reach = [lone_rest_reach(int(start[k]), int(hold[k]), replan, horizon, v * dt) for k in order]
    g = TWO_PI / n + delta + EPS
    gaps = np.diff(p, append=p[0] + TWO_PI)
    if np.all(gaps <= g) and np.all(gaps >= s):
        want = 0
    else:
        want = next(k for k in range(1, horizon + 1)
                    if lp_feasible(p - np.array([r[k] for r in reach]), p + np.array([r[k] for r in reach]), g, s))
    assert got == pytest.approx(want * dt, abs=1e-12)
    # The targets lie in every robot's at-rest reach by that tick.
    t_s, q = goal_targets(theta, delta_rad=delta, travel=v, min_sep_rad=s, clock=Clock(dt, start, hold_ticks=hold),
                          at_rest=True)
    assert t_s == got
    k = round(t_s / dt)
    moved = np.abs(q - np.asarray(theta))[order]
    assert np.all(moved <= np.array([r[k] for r in reach]) + 1e-9)


def ramp_reach(m: int, u: float, v: float, dt: float, brake: bool) -> float:
    """Farthest in m moving ticks from rest, speeds stepped tick by tick: up the ramp only, or (``brake``) also
    down it to rest on the tick after them."""
    return dt * sum(min(j * u, (m + 1 - j) * u if brake else math.inf, v) for j in range(1, m + 1))


@MEDIUM
@given(**formation_case, accel=st.floats(0.5, 20.0))
def test_formation_bound_with_a_ramp_matches_an_lp_scan(theta, delta_frac, sep_frac, starts, holds, accel):
    """With a ramp on the circle: the bound is the braking reach's first feasible tick, unless a goal configuration
    with a gap of at most s + (2 ceil(v / u) + 2) v dt lies in the ramp-only reach sooner (a robot stopped by a
    neighbour): an LP scan of both, per closing gap for the second."""
    n = len(theta)
    dt, v = 0.1, 1.0
    u = accel * dt
    delta, s = delta_frac * TWO_PI / n, sep_frac * TWO_PI / n
    p, order = sorted_mod(theta)
    start = np.array(starts[:n])
    got = lower_bound_s(theta, delta_rad=delta, travel=v, min_sep_rad=s, at_rest=True,
                        clock=Clock(dt, start, accel, v, hold_ticks=np.array(holds[:n]), steady_cap=True))
    g = TWO_PI / n + delta + EPS
    gaps = np.diff(p, append=p[0] + TWO_PI)
    if np.all(gaps <= g) and np.all(gaps >= s):
        assert got == 0.0
        return
    c = start[order]
    g_small = min(s + (2 * math.ceil(v / u - 1e-12) + 2) * v * dt, g)

    def intervals(k: int, brake: bool):
        m = np.maximum(k - 1 - c, 0)
        r = np.array([ramp_reach(int(mi), u, v, dt, brake) for mi in m])
        return p - r, p + r

    def small(k: int) -> bool:
        a, b = intervals(k, False)
        return any(lp_feasible(np.concatenate([a[e + 1:], a[:e + 1] + TWO_PI]),
                               np.concatenate([b[e + 1:], b[:e + 1] + TWO_PI]), g, s, g_small) for e in range(n))

    want = next(k for k in range(1, 10_000) if lp_feasible(*intervals(k, True), g, s) or small(k))
    assert got == pytest.approx(want * dt, abs=1e-12)


def test_a_ramp_without_a_steady_cap_charges_no_braking():
    """On a map whose speed limit changes (a polygon), the speed can fall at once, so the bound is the ramp-only
    one: one tick without motion at the end, and no braking distance."""
    theta, dt, v, accel = [0.0, 0.3, 2.5], 0.1, 1.0, 2.0
    kw = dict(delta_rad=0.0, travel=v, min_sep_rad=0.0)
    steady = lower_bound_s(theta, **kw, clock=Clock(dt, np.zeros(3, int), accel, v, steady_cap=True), at_rest=True)
    ramp = lower_bound_s(theta, **kw, clock=Clock(dt, np.zeros(3, int), accel, v), at_rest=True)
    reach = lower_bound_s(theta, **kw, clock=Clock(dt, np.zeros(3, int), accel, v))
    assert ramp == pytest.approx(reach + dt)
    assert steady > ramp  # n = 3 and delta = 0: no gap can be small, so braking is charged


# --------------------------------------------------------------------------------------------------------------
# Exhaustive search over commands, on the core
# --------------------------------------------------------------------------------------------------------------


def search_least_formed_tick(cfg: EnvConfig, angles, phases, periods, max_ticks: int, actions,
                             prune: bool = False) -> int | None:
    """The least tick at which some sequence of commands (every planning robot picks one of ``actions``, as
    fractions of tau, at each of its planning ticks) leaves the core in G(delta) with every robot at rest;
    breadth-first over the core's own step, states merged when equal to 1e-12. None within ``max_ticks``.
    ``prune``: drop states from which G(delta) itself (at rest or not) cannot be reached by ``max_ticks``, by the
    goal's clock-aware bound from that state (a moving robot may move at once at full speed)."""
    n = cfg.n_robots
    probe = Core(cfg, 1)
    probe.reset(seed=0, options={"angles": angles, "phases": phases, "periods": periods})
    frontier = {0: tuple(np.copy(a[0]) for a in (probe.angle_rad, probe.cmd_radps, probe.speed_radps,
                                                  probe.countdown_ticks))}
    for t in range(1, max_ticks + 1):
        states = list(frontier.values())
        branches = []
        for st_ in states:
            planners = np.flatnonzero(st_[3] == 0)
            for combo in itertools.product(actions, repeat=len(planners)):
                act = np.zeros(n)
                act[planners] = combo
                branches.append((st_, act))
        core = Core(cfg, len(branches))
        core.reset(seed=0, options={"angles": angles, "phases": phases, "periods": periods})
        for b, (st_, _act) in enumerate(branches):
            core.angle_rad[b], core.cmd_radps[b], core.speed_radps[b], core.countdown_ticks[b] = st_
        core.tick[:] = t - 1
        core.relink()
        core.step(np.stack([a for _s, a in branches]))
        rest = np.all((core.cmd_radps == 0.0) & (core.speed_radps == 0.0), axis=1)
        if np.any(core.metrics.goal & rest):
            return t
        frontier = {}
        for b in range(len(branches)):
            st_ = (core.angle_rad[b].copy(), core.cmd_radps[b].copy(), core.speed_radps[b].copy(),
                   core.countdown_ticks[b].copy())
            key = tuple(np.round(np.concatenate([st_[0], st_[1], st_[2]]), 12)) + tuple(st_[3])
            frontier[key] = st_
        if prune:
            def hopeful(st_, t: int = t) -> bool:
                start = np.where((st_[1] == 0.0) & (st_[2] == 0.0), st_[3], 0)
                lb = probe.monitor.bounds.lower_bound_of(st_[0], start, from_rest=False)
                return t + round(lb / cfg.tick_s) <= max_ticks
            frontier = {k: v for k, v in frontier.items() if hopeful(v)}
    return None


def formed_bound_ticks(cfg: EnvConfig, angles, phases, periods) -> int:
    core = Core(cfg, 1)
    core.reset(seed=0, options={"angles": angles, "phases": phases, "periods": periods})
    return round(core.monitor.formed_bound_s(core)[0] / cfg.tick_s)


SEARCH_CASES = [
    # (config overrides, angles, phases, periods)
    (dict(n_robots=3, delta_rad=0.3), [0.1, 1.3, 3.0], [1, 0, 2], [2, 3, 3]),
    (dict(n_robots=3, delta_rad=0.2, replan_when_stopped=False), [0.0, 1.5, 2.6], [0, 1, 1], [2, 2, 2]),
    (dict(n_robots=2, delta_rad=0.1), [0.0, 2.6], [0, 1], [3, 2]),
]


@pytest.mark.parametrize("over, angles, phases, periods", SEARCH_CASES)
def test_no_sequence_of_commands_forms_before_the_bound_and_one_meets_it(over, angles, phases, periods):
    """Without a ramp: full speed either way or a stop at every planning tick, searched exhaustively on the core;
    the first formed state comes exactly at the bound's tick."""
    cfg = EnvConfig(max_speed_mps=4.0, tick_s=0.1, period_ticks=2, period_max_ticks=3, episode_s=3.0, **over)
    k = formed_bound_ticks(cfg, angles, phases, periods)
    assert 1 <= k <= 6
    assert search_least_formed_tick(cfg, angles, phases, periods, k, (-1.0, 0.0, 1.0)) == k


RAMP_CASES = [
    pytest.param(dict(n_robots=3, delta_rad=0.3), [0.0, 1.7, 3.2], [0, 1, 0], [1, 2, 1], 4, id="n3-4-ticks"),
    pytest.param(dict(n_robots=3, delta_rad=1.2), [0.0, 0.3, 1.9], [0, 1, 0], [1, 2, 1], 5, id="n3-small-gap-allowed",
                 marks=pytest.mark.expensive),
    pytest.param(dict(n_robots=3, delta_rad=0.3), [0.0, 1.4, 2.6], [0, 1, 0], [1, 2, 1], 6, id="n3-braking-charged",
                 marks=pytest.mark.expensive),
]


@pytest.mark.parametrize("over, angles, phases, periods, ticks", RAMP_CASES)
def test_with_a_ramp_no_sequence_of_commands_forms_before_the_bound(over, angles, phases, periods, ticks):
    """With a ramp of half the top speed per tick: the exhaustive search (neighbours that stop each other through
    the order rule included) forms first exactly at the bound's tick. In the last case the bound charges braking
    (one tick more than the ramp-only bound), and the search confirms that no run does better."""
    cfg = EnvConfig(max_speed_mps=4.0, tick_s=0.1, period_ticks=1, period_max_ticks=2, episode_s=3.0,
                    max_accel_radps2=10.0, **over)
    assert formed_bound_ticks(cfg, angles, phases, periods) == ticks
    assert search_least_formed_tick(cfg, angles, phases, periods, ticks, (-1.0, 0.0, 1.0), prune=True) == ticks


def test_slow_robots_count_in_the_bound_and_the_rest_oracle_meets_it():
    """With per-robot speed factors the bound uses each robot's own speed: above the nominal-speed bound, and met
    by the rest oracle (which knows the factors) in every episode."""
    from swarm_env.baselines.oracle import OraclePolicy
    from swarm_env.evaluation.harness import run_episodes

    n = 16
    cfg = EnvConfig(n_robots=n, speed_factor_range=(0.4, 1.0), period_ticks=2, period_max_ticks=6,
                    delta_rad=0.05 * TWO_PI / n, episode_s=30.0)
    recs = run_episodes(OraclePolicy(cfg, rest=True), cfg, [0, 1, 2, 3])
    assert all(r["formed_at_s"] == pytest.approx(r["formed_bound_s"]) for r in recs)
    nominal = run_episodes(OraclePolicy(cfg, rest=True), cfg.replace(speed_factor_range=(1.0, 1.0)), [0, 1, 2, 3])
    assert sum(r["formed_bound_s"] for r in recs) > sum(r["formed_bound_s"] for r in nominal)


def test_beside_adversaries_the_rest_oracle_forms_the_honest_ring_at_the_bound():
    """The goal is the honest robots'; the rest oracle plans for them and spreads the adversaries between their
    targets: formed at the bound's tick in every episode."""
    from swarm_env.baselines.oracle import OraclePolicy
    from swarm_env.evaluation.harness import run_episodes

    n = 16
    cfg = EnvConfig(n_robots=n, k_hops=1, adversary_share=(0.1, 0.2), adversary_behaviours=("lie_speed", "lie_gaps"),
                    delta_rad=0.1 * TWO_PI / n, episode_s=30.0)
    recs = run_episodes(OraclePolicy(cfg, rest=True), cfg, [0, 1, 2, 3])
    assert all(r["formed_at_s"] == pytest.approx(r["formed_bound_s"]) for r in recs)


# --------------------------------------------------------------------------------------------------------------
# Episodes that draw their parameters, and the rest oracle's staggered plan
# --------------------------------------------------------------------------------------------------------------

DRAWN = EnvConfig(n_robots=5, period_ticks=3, max_speed_mps=0.25, delta_rad=0.05, episode_s=10.0,
                  draw=(("n_robots", 3, 6), ("period_ticks", 1, 4), ("max_speed_mps", 0.1, 0.4),
                        ("delta_rad", 0.02, 0.3)))


@pytest.mark.parametrize("seed", range(6))
def test_a_drawn_episode_s_bound_is_the_lp_reference_of_its_own_drawn_values(seed):
    """An episode that draws its robots, period, speed limit and delta: the record's formation bound is the lone
    robot program and LP reference built from the values the episode drew (read from ``drawn``), not from the
    nominal ones the policy's public view shows."""
    from swarm_env.core import make_core

    episode = DRAWN.resolve(seed)
    drawn = dict(episode.drawn)
    core = make_core(episode, batch_size=1)
    core.reset(seed=[seed])
    live = core.live[0]
    theta, start = core.angle_rad[0][live], core.countdown_ticks[0][live]
    hold = core.period_ticks[0][live]  # moving_wait="own_period"
    got = core.monitor.formed_bound_s(core)[0]

    def reference(n: int, delta: float, speed_mps: float) -> float:
        v = min(episode.tau_radps, speed_mps / episode.body_geometry.path_h_m[0]) if speed_mps else episode.tau_radps
        p, order = sorted_mod(theta)
        g, s = TWO_PI / n + delta + EPS, episode.min_separation_rad
        gaps = np.diff(p, append=p[0] + TWO_PI)
        if np.all(gaps <= g) and np.all(gaps >= s):
            return 0.0
        reach = [lone_rest_reach(int(start[k]), int(hold[k]), episode.replan_when_stopped, 300, v * episode.tick_s)
                 for k in order]
        k = next(k for k in range(1, 301) if lp_feasible(p - np.array([r[k] for r in reach]),
                                                          p + np.array([r[k] for r in reach]), g, s))
        return k * episode.tick_s

    assert theta.size == drawn["n_robots"] and np.all(hold == drawn["period_ticks"])
    assert got == pytest.approx(reference(int(drawn["n_robots"]), drawn["delta_rad"], drawn["max_speed_mps"]),
                                abs=1e-12)


def test_drawn_values_change_the_bound():
    """The bound follows the drawn values: over a few seeds, the nominal delta and speed would give another bound
    (so a bound built from the scenario's config instead of the episode's is caught above)."""
    from swarm_env.bounds import Bounds
    from swarm_env.core import make_core

    differ = 0
    for seed in range(6):
        episode = DRAWN.resolve(seed)
        core = make_core(episode, batch_size=1)
        core.reset(seed=[seed])
        live = core.live[0]
        args = (core.angle_rad[0][live], core.countdown_ticks[0][live], core.period_ticks[0][live])
        nominal = Bounds(episode.replace(delta_rad=DRAWN.delta_rad, max_speed_mps=DRAWN.max_speed_mps, drawn=()))
        differ += core.monitor.formed_bound_s(core)[0] != nominal.formed_bound_of(*args)
    assert differ >= 3


# Episodes of the hidden track's test draws (41 to 52 robots, periods of 11 to 14 ticks) in which moving every robot
# at once to the bound's targets meets the order rule: the first is solved by a staggered schedule that no robot is
# held back in, the second only by allowing for the robots that are.
STAGGERED = [1531106392874940055, 365519473147255820]


@pytest.mark.parametrize("seed", STAGGERED)
def test_the_rest_oracle_meets_the_bound_where_the_plain_plan_is_held_back(seed, monkeypatch):
    """On a drawn episode where the plain plan is held back by the order rule (and then forms a period late), the
    rest oracle's staggered plan forms at the bound's tick."""
    from swarm_env.baselines import oracle as oracle_mod
    from swarm_env.baselines.oracle import OraclePolicy
    from swarm_env.evaluation.harness import run_episodes
    from swarm_env.evaluation.scenarios import get_scenario

    cfg = dict(get_scenario("hidden-test-v3").configs())["n41to52-k11to14-speed0.42to0.5"]
    pol = OraclePolicy(cfg, rest=True)
    rec = run_episodes(pol, cfg, [seed])[0]
    assert pol.scheduled[0]
    assert rec["formed_at_s"] == pytest.approx(rec["formed_bound_s"])
    # Without the schedule the same episode forms late.
    monkeypatch.setattr(oracle_mod, "rest_schedule", lambda *a, **k: None)
    late = run_episodes(OraclePolicy(cfg, rest=True), cfg, [seed])[0]
    assert late["formed_at_s"] > rec["formed_bound_s"] + 0.5 * cfg.resolve(seed).tick_s


def test_a_staggered_schedule_is_never_held_back_and_ends_in_the_goal():
    """``rest_schedule``'s exact plan, rolled out with the order rule, moves every robot by its planned step on
    every tick of its window and ends with every gap in [sep, g]; ``held_commands`` on it changes nothing."""
    from swarm_env.baselines.oracle import held_commands, rest_schedule

    rng = np.random.default_rng(3)
    n, sep, step = 12, 0.3, 0.05
    p = np.sort(rng.uniform(0, TWO_PI, n))
    p = p[np.concatenate([[True], np.diff(p) > sep + 1e-3])]  # a start that keeps the separation
    n = p.size
    start, hold = rng.integers(0, 4, n), np.full(n, 4)
    g = TWO_PI / n + 0.02
    for k in range(5, 60):
        found = rest_schedule(p, start, hold, k, np.full(n, step), sep, g)
        if found is not None and found[2]:
            break
    d, first, _exact = found
    moves = (np.maximum(k - 1 - start, 0) // hold) * hold
    w = np.where(moves > 0, d / np.maximum(moves, 1), 0.0)
    assert np.all(np.abs(w) <= step + 1e-12)
    assert np.all((first >= start + 1) & (first + moves <= k))
    np.testing.assert_allclose(held_commands(p, first, moves, d, np.full(n, step), sep), w, atol=1e-15)
    q = p + d
    gaps = np.diff(q, append=q[0] + TWO_PI)
    assert np.all(gaps >= sep) and np.all(gaps <= g + 1e-12)
