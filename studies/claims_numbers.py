"""The measured numbers behind docs/claims.md, regenerated: the bounds of Theorems 5 and 6 and the runs that
illustrate each verdict (the verdicts themselves are tested in studies/tests/test_claims.py).

    python -m studies.claims_numbers [--out docs/claims_numbers.md]

Writes the markdown tables (and ``<out stem>.json`` beside it) atomically. Also the one home of the stop-state
geometry of Algorithm 2 (``worst_stop_profile``) and of the Theorem 5 ranges, which the tests import.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from studies.reproduce import rollout
from studies.templating import render
from swarm_env.baselines.paper import Alg1CappedPolicy, Alg1Policy, Alg2Policy, MidpointPolicy, ThresholdWarning
from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.goal import EPS_RAD
from swarm_env.io import atomic_write_text
from swarm_env.lower_bound import goal_targets
from swarm_env.observations import GAP_SCALE_RAD
from swarm_env.ring import TWO_PI

COMMAND = "python -m studies.claims_numbers"
ALG1 = {"synchronous": True, "period_ticks": 1, "privileged_obs": True}
"""Algorithm 1's idealised assumptions: every robot plans every tick, from the same snapshot, seeing the ring."""


# ---------------------------------------------------------------------------------------------------- geometry
def worst_stop_profile(n: int, psi: float, min_sep: float) -> tuple[float, np.ndarray]:
    """The largest max gap M* of any Algorithm 2 stop state (every |xi_i - xi_{i-1}| <= psi, every gap >=
    ``min_sep``, summing to 2 pi), and a stop state that attains it.

    If the largest gap is M, the gap d hops away is >= max(M - psi d, min_sep), so M* solves
    sum_d max(M* - psi d, min_sep) = 2 pi with d = min(k, n - k); that profile is itself a stop state. Where it fits
    (all above ``min_sep``) M* = 2 pi / n + n psi / 4 for even n, 2 pi / n + (n^2 - 1) psi / (4 n) for odd n.
    """
    d = np.minimum(np.arange(n), n - np.arange(n))
    lo, hi = min_sep, TWO_PI
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.maximum(mid - psi * d, min_sep).sum() > TWO_PI:
            hi = mid
        else:
            lo = mid
    gaps = np.maximum(lo - psi * d, min_sep)
    gaps *= TWO_PI / gaps.sum()
    return float(gaps.max()), gaps


def angles_from_gaps(gaps: np.ndarray, start: float = 0.0) -> np.ndarray:
    """Angles (n,) of robots whose consecutive gaps are ``gaps``, the first at ``start``, radians."""
    return np.mod(start + np.concatenate([[0.0], np.cumsum(gaps)[:-1]]), TWO_PI)


def ring_variance(angles: np.ndarray) -> np.ndarray:
    """Lemma 2's var = sum_i (xi_i - 2 pi/n)^2 of robots at ``angles`` (B, n), counter-clockwise in column
    order, radians; returns (B,) rad^2."""
    n = angles.shape[-1]
    gaps = np.mod(np.roll(angles, -1, axis=-1) - angles, TWO_PI)
    return np.sum((gaps - TWO_PI / n) ** 2, axis=-1)


def sequential_move_changes(before: np.ndarray, move: np.ndarray, order: Sequence[int]) -> np.ndarray:
    """Lemma 2's proof as a computation: one tick's concurrent moves taken one robot at a time, in ``order``.

    ``before`` (B, n): the angles at the start of the tick, counter-clockwise in column order, radians; ``move``
    (B, n): each robot's displacement in the tick, radians. Returns (B, n): the change of :func:`ring_variance`
    that each robot's own move makes when applied after the moves before it in ``order`` (0 for a robot that does
    not move). The rows sum to the tick's change of var. The proof's claim is that every entry of a moving robot
    is negative.
    """
    cur = np.array(before, dtype=np.float64, copy=True)
    out = np.zeros_like(cur)
    v = ring_variance(cur)
    for j in order:
        cur[:, j] += move[:, j]
        w = ring_variance(cur)
        out[:, j] = w - v
        v = w
    return out


def theorem5_range(theta: float, td: float, printed: bool) -> tuple[float, float]:
    """Theorem 5's range of n with tau Delta_t = ``td``: as printed ((2 theta -+ root) / (2 td)) or as its own
    derivation theta >= 2 pi / n + n td gives it ((theta -+ root) / (2 td)), root = sqrt(theta^2 - 8 pi td)."""
    root = math.sqrt(theta**2 - 8 * math.pi * td)
    a = 2 * theta if printed else theta
    return (a - root) / (2 * td), (a + root) / (2 * td)


def theorem5_psi_range(theta: float, psi: float) -> tuple[float, float]:
    """n with theta >= 2 pi / n + n psi / 4 (the bound that holds for psi > 4 tau Delta_t):
    (theta -+ sqrt(theta^2 - 2 pi psi)) / (psi / 2)."""
    root = math.sqrt(theta**2 - 2 * math.pi * psi)
    return (theta - root) / (psi / 2), (theta + root) / (psi / 2)


# ---------------------------------------------------------------------------------------------------- runs
def _alg2(cfg: EnvConfig, psi: float) -> Alg2Policy:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThresholdWarning)
        return Alg2Policy(cfg, psi_rad=psi)


def _bunch(n: int, cfg: EnvConfig, spread: float) -> np.ndarray:
    return np.arange(n) * cfg.min_separation_rad * spread


def theorem1_rows(horizon_s: float = 50.0) -> list[dict[str, Any]]:
    """Algorithm 1 at the benchmark's tick: stabilisation times in G(0.2) (last tick outside it) from random starts
    and three adversarial ones, and the final excess over 2 pi / n."""
    rows = []
    for n, batch in ((2, 100), (3, 100), (5, 100), (10, 100), (20, 60), (39, 40)):
        cfg = EnvConfig(n_robots=n, episode_s=horizon_s, **ALG1)
        half = n // 2
        special = [_bunch(n, cfg, 1.0 + 1e-9), _bunch(n, cfg, 1.5)]
        if half:
            special.append(np.r_[_bunch(half, cfg, 1.01), math.pi + _bunch(n - half, cfg, 1.01)])
        core = Core(cfg, batch_size=batch + len(special))
        core.reset(seed=list(range(batch + len(special))))
        for k, ang in enumerate(special):
            core.reset(seed=[batch + k], options={"angles": ang}, env_ids=[batch + k])
        last = np.zeros(core.B, dtype=np.int64)

        def on_tick(c: Core, moved: np.ndarray, last: np.ndarray = last) -> None:
            last[~c.metrics.goal] = c.tick[0]

        rollout(core, Alg1Policy(cfg), cfg.max_ticks, stop_early=False, on_tick=on_tick)
        t = last * cfg.tick_s
        rows.append({
            "n": n,
            "random_max_s": float(t[:batch].max()),
            "random_mean_s": float(t[:batch].mean()),
            "tight_bunch_s": float(t[batch]),
            "loose_bunch_s": float(t[batch + 1]),
            "two_bunches_s": float(t[batch + 2]) if half else math.nan,
            "final_excess_rad": float(np.max(core.metrics.max_gap_rad - TWO_PI / n)),
        })
    return rows


def theorem2_boundary(n: int = 6, B: int = 8) -> dict[str, Any]:
    """n = 2 pi / theta: the oracle's time to S(theta) and the least excess Algorithm 1 keeps after 40 s."""
    cfg = EnvConfig(n_robots=n, theta_rad=TWO_PI / n, episode_s=40.0, **ALG1)
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    start = core.angle_rad.copy()
    rollout(core, Alg1Policy(cfg), cfg.max_ticks, stop_early=False)
    alg1_excess = float(np.min(core.metrics.max_gap_rad - TWO_PI / n))
    core.reset(seed=list(range(B)))
    v = 0.09
    targets = np.stack([goal_targets(start[b, :n], delta_rad=0.0, travel=v, min_sep_rad=cfg.min_separation_rad)[1]
                        for b in range(B)])
    travelled = np.zeros((B, n))
    safe_at = np.full(B, -1)
    for t in range(cfg.max_ticks):
        core.step_commands(np.clip((targets - start[:, :n] - travelled) / cfg.tick_s, -v, v))
        travelled += core.speed_radps[:, :n] * cfg.tick_s
        safe_at[(safe_at < 0) & core.metrics.safe] = t + 1
    # the safe test's slack against what an observation (float32, in units of GAP_SCALE_RAD) resolves of the gap
    resolution = float(np.spacing(np.float32(TWO_PI / n / GAP_SCALE_RAD))) * GAP_SCALE_RAD
    return {"n": n, "oracle_safe_min_s": float(safe_at.min() * cfg.tick_s),
            "oracle_safe_max_s": float(safe_at.max() * cfg.tick_s), "alg1_least_excess_rad": alg1_excess,
            "safe_slack_rad": EPS_RAD, "observation_resolution_rad": resolution,
            "observation_dtype": str(core.observe().dtype)}


def lemma2_table1(B: int = 100) -> dict[str, Any]:
    """Algorithm 2 at Table 1: the smallest variance drop per unit of squared steps, per tick and per move of the
    proof's sequential decomposition (robots taken in index order), and the slowest stop."""
    ratios = {}
    move_ratios = {}
    moves = 0
    slowest = 0.0
    for n in range(2, 40, 1):
        cfg = EnvConfig(n_robots=n, episode_s=60.0)
        core = Core(cfg, batch_size=B)
        core.reset(seed=list(range(B)))
        prev_var = core.metrics.gap_var.copy()
        prev = core.angle_rad.copy()
        worst = [np.inf, np.inf, 0]  # per tick, per move, moves seen

        def on_tick(c: Core, moved: np.ndarray, prev_var=prev_var, prev=prev, worst=worst, n=n) -> None:
            d = np.mod(c.angle_rad - prev + math.pi, TWO_PI) - math.pi
            sq = np.sum(np.where(c.live, d * d, 0.0), axis=1)
            dv = c.metrics.gap_var - prev_var
            if moved.any():
                worst[0] = min(worst[0], float(np.min(-dv[moved] / sq[moved])))
                change = sequential_move_changes(prev[:, :n], d[:, :n], range(n))
                mover = np.abs(d[:, :n]) > 1e-12
                worst[1] = min(worst[1], float(np.min(-change[mover] / d[:, :n][mover] ** 2)))
                worst[2] += int(mover.sum())
            prev_var[:] = c.metrics.gap_var
            prev[:] = c.angle_rad

        r = rollout(core, _alg2(cfg, 0.2), cfg.max_ticks, on_tick=on_tick)
        ratios[n], move_ratios[n] = worst[0], worst[1]
        moves += worst[2]
        slowest = max(slowest, float(r.stop_tick.max() * cfg.tick_s))
    kmin, kmax = EnvConfig().period_range_ticks
    cfg = EnvConfig()
    bound = 2 * (kmax + kmin) * math.pi**2 / (kmin * cfg.tau_radps**2 * cfg.tick_s)
    return {"min_drop_ratio_n2": ratios[2], "min_drop_ratio_n_ge_3": min(v for k, v in ratios.items() if k >= 3),
            "min_move_drop_ratio": min(move_ratios.values()), "moves": moves,
            "slowest_stop_s": slowest, "theorem4_bound_s": bound, "seeds": B}


def no_termination_share(B: int = 500, psi: float = 0.05) -> dict[str, Any]:
    cfg = EnvConfig(n_robots=2, episode_s=300.0)
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    r = rollout(core, _alg2(cfg, psi), cfg.max_ticks)
    return {"psi": psi, "runs": B, "still_moving": int(np.sum(~r.terminated))}


def alg2_goal_shares() -> dict[str, Any]:
    """Share of random starts that end in G(0.2) under Algorithm 2 at Table 1 (100 seeds), and the n = 39 runs."""
    out: dict[str, Any] = {}
    for n in (6, 10, 20, 39):
        cfg = EnvConfig(n_robots=n, episode_s=60.0)
        core = Core(cfg, batch_size=100)
        core.reset(seed=list(range(100)))
        r = rollout(core, _alg2(cfg, 0.2), cfg.max_ticks)
        out[str(n)] = {"goal_end_pct": 100.0 * float(r.goal_end.mean()),
                       "slowest_stop_s": float(r.stop_tick.max() * cfg.tick_s),
                       "median_max_gap_end_rad": float(np.median(r.max_gap_end_rad)),
                       "worst_max_gap_end_rad": float(r.max_gap_end_rad.max())}
    return out


def counterexample_shares() -> dict[str, Any]:
    """Theorems 6 and 5 inside psi > 4 tau Delta_t: runs ending outside G / unsafe from random starts."""
    cfg = EnvConfig(n_robots=2, delta_rad=0.11, episode_s=20.0)
    core = Core(cfg, batch_size=200)
    core.reset(seed=list(range(200)))
    r6 = rollout(core, _alg2(cfg, 0.3), cfg.max_ticks)
    cfg = EnvConfig(n_robots=8, theta_rad=1.2, episode_s=40.0)
    core = Core(cfg, batch_size=300)
    core.reset(seed=list(range(300)))
    r5 = rollout(core, _alg2(cfg, 0.25), cfg.max_ticks)
    return {"theorem6_n2_psi0.3_delta0.11": {"runs": 200, "outside_goal": int(np.sum(~r6.goal_end))},
            "theorem5_n8_theta1.2_psi0.25": {"runs": 300, "unsafe": int(np.sum(~r5.safe_end))}}


def midpoint_ratio(n: int = 10) -> dict[str, float]:
    cfg = EnvConfig(n_robots=n, synchronous=True, episode_s=30.0)
    zigzag = TWO_PI / n + 0.04 * np.array([1, -1] * (n // 2))
    out = {}
    for gain in (1.0, 0.5):
        core = Core(cfg)
        core.reset(seed=0, options={"angles": angles_from_gaps(zigzag)})
        v0 = core.metrics.gap_var[0]
        rollout(core, MidpointPolicy(cfg, gain=gain), cfg.max_ticks, stop_early=False)
        out[f"gain_{gain:g}"] = float(core.metrics.gap_var[0] / v0)
    return out


def capped_excess() -> dict[str, float]:
    """Final excess (last 20 % of 30 s, worst of 10 random starts) of Algorithm 1 and of the capped variant."""
    out = {}
    for n in (10, 39):
        for name, cls in (("alg1", Alg1Policy), ("capped", Alg1CappedPolicy)):
            cfg = EnvConfig(n_robots=n, episode_s=30.0, **ALG1)
            core = Core(cfg, batch_size=10)
            core.reset(seed=list(range(10)))
            late = int(0.8 * cfg.max_ticks)
            worst = np.zeros(10)

            def on_tick(c: Core, moved: np.ndarray, n=n, late=late, worst=worst) -> None:
                if c.tick[0] > late:
                    np.maximum(worst, c.metrics.max_gap_rad - TWO_PI / n, out=worst)

            rollout(core, cls(cfg), cfg.max_ticks, stop_early=False, on_tick=on_tick)
            out[f"{name}_n{n}"] = float(worst.max())
    return out


def theorem2_limit(n: int = 6, B: int = 8) -> list[dict[str, Any]]:
    """n = 2 pi / theta under Algorithm 1: the largest gap's excess over 2 pi / n at the end of 40 s (30 s at the
    finest tick), by tick and equality tolerance (the test: test_theorem2_boundary_excess_shrinks_*)."""
    rows = []
    for tick_s, tol, horizon_s in ((0.1, 1e-3, 40.0), (0.01, 1e-3, 40.0), (0.01, 1e-6, 40.0), (0.001, 1e-3, 30.0),
                                   (0.001, 1e-6, 30.0)):
        cfg = EnvConfig(n_robots=n, theta_rad=TWO_PI / n, episode_s=horizon_s, tick_s=tick_s, **ALG1)
        core = Core(cfg, batch_size=B)
        core.reset(seed=list(range(B)))
        ever_safe = np.zeros(B, dtype=bool)

        def on_tick(c: Core, moved: np.ndarray, ever_safe: np.ndarray = ever_safe) -> None:
            ever_safe[:] |= c.metrics.safe

        rollout(core, Alg1Policy(cfg, tol_rad=tol), cfg.max_ticks, stop_early=False, on_tick=on_tick)
        ex = core.metrics.max_gap_rad - TWO_PI / n
        rows.append({"tick_s": tick_s, "tol_rad": tol, "horizon_s": horizon_s, "excess_max_rad": float(ex.max()),
                     "excess_min_rad": float(ex.min()), "ever_safe": bool(ever_safe.any())})
    return rows


def _alg2_sweep(cfg_of, psi: float, B: int, sizes: Sequence[int]) -> dict[str, Any]:
    """Algorithm 2 over group sizes: terminated share, slowest stop, variance rises, smallest drop ratio."""
    rises, worst, slowest, terminated, runs = 0, np.inf, 0.0, 0, 0
    for n in sizes:
        cfg = cfg_of(n)
        core = Core(cfg, batch_size=B)
        core.reset(seed=list(range(B)))
        prev_var = core.metrics.gap_var.copy()
        prev = core.angle_rad.copy()
        acc = {"rises": 0, "worst": np.inf}

        def on_tick(c: Core, moved: np.ndarray, prev_var=prev_var, prev=prev, acc=acc) -> None:
            d = np.mod(c.angle_rad - prev + math.pi, TWO_PI) - math.pi
            sq = np.sum(np.where(c.live, d * d, 0.0), axis=1)
            dv = c.metrics.gap_var - prev_var
            acc["rises"] += int(np.sum(moved & (dv > 1e-12)))
            if moved.any():
                acc["worst"] = min(acc["worst"], float(np.min(-dv[moved] / sq[moved])))
            prev_var[:] = c.metrics.gap_var
            prev[:] = c.angle_rad

        r = rollout(core, _alg2(cfg, psi), cfg.max_ticks, on_tick=on_tick)
        rises += acc["rises"]
        worst = min(worst, acc["worst"])
        slowest = max(slowest, float(r.stop_tick.max() * cfg.tick_s))
        terminated += int(r.terminated.sum())
        runs += B
    return {"runs": runs, "terminated": terminated, "slowest_stop_s": slowest, "variance_rises": rises,
            "min_drop_ratio": worst}


UNEQUAL = {"period_ticks": 3, "period_max_ticks": 7}
"""Unequal planning periods for Algorithm 2: 3 .. 7 ticks, so Delta_t = kappa_max = 0.7 s and 4 tau Delta_t = 0.28."""


def unequal_periods(B: int = 100) -> dict[str, Any]:
    """Algorithm 2 with periods of 3 .. 7 ticks under both readings of Wait(Delta_t), psi = 0.3 (inside
    psi > 4 tau Delta_t) and 0.2 (Table 1's, below it), every n = 2..39; and how far the two readings' runs drift
    apart from the same starts."""
    out: dict[str, Any] = {}
    for wait in ("own_period", "longest_period"):
        for psi in (0.3, 0.2):
            out[f"{wait}_psi{psi:g}"] = _alg2_sweep(
                lambda n, wait=wait: EnvConfig(n_robots=n, episode_s=60.0, moving_wait=wait, **UNEQUAL),
                psi, B, range(2, 40))
    cfg = EnvConfig(n_robots=10, episode_s=20.0, **UNEQUAL)
    kmin, kmax = cfg.period_range_ticks
    out["theorem4_bound_s"] = 2 * (kmax + kmin) * math.pi**2 / (kmin * cfg.tau_radps**2 * cfg.tick_s)
    return out


def polygons(B: int = 40) -> list[dict[str, Any]]:
    """Algorithm 1 (slowest stabilisation in G(0.2), random starts and tight bunches) and Algorithm 2 at Table 1
    (smallest variance drop ratio, slowest stop) on a square, a hexagon and a triangle."""
    rows = []
    for body in ("square", "ngon", "triangle"):
        for n in (3, 10, 39):
            cfg = EnvConfig(n_robots=n, body=body, episode_s=50.0, **ALG1)
            starts = [None] * B + [_bunch(n, cfg, 1.0 + 1e-9) + a for a in (0.0, math.pi / 8, math.pi / 4)]
            core = Core(cfg, batch_size=len(starts))
            core.reset(seed=list(range(len(starts))))
            for k, ang in enumerate(starts):
                if ang is not None:
                    core.reset(seed=[k], options={"angles": ang}, env_ids=[k])
            last = np.zeros(core.B, dtype=np.int64)

            def on_tick(c: Core, moved: np.ndarray, last: np.ndarray = last) -> None:
                last[~c.metrics.goal] = c.tick[0]

            r = rollout(core, Alg1Policy(cfg), cfg.max_ticks, stop_early=False, on_tick=on_tick)
            lim = cfg.body_geometry.speed_limit_radps(np.linspace(0.0, TWO_PI, 4096), cfg.max_speed_mps)
            a2 = _alg2_sweep(lambda n, body=body: EnvConfig(n_robots=n, body=body, episode_s=60.0), 0.2, 100, [n])
            rows.append({"body": body, "n": n, "alg1_goal_end": bool(r.goal_end.all()),
                         "alg1_stabilised_max_s": float(last.max() * cfg.tick_s),
                         "slowest_limit_radps": float(min(lim.min(), cfg.tau_radps)),
                         "alg2_min_drop_ratio": a2["min_drop_ratio"], "alg2_slowest_stop_s": a2["slowest_stop_s"],
                         "alg2_variance_rises": a2["variance_rises"]})
    return rows


# ---------------------------------------------------------------------------------------------------- output
def stop_state_table(psis: Sequence[float] = (0.2, 0.25)) -> list[dict[str, Any]]:
    cfg = EnvConfig()
    td = cfg.tau_radps * cfg.period_range_ticks[1] * cfg.tick_s
    rows = []
    for psi in psis:
        for n in (2, 3, 4, 5, 6, 8, 10, 20, 39, 60):
            m_star = worst_stop_profile(n, psi, cfg.min_separation_rad)[0]
            rows.append({"psi": psi, "n": n, "worst_stop_rad": m_star, "paper_bound_rad": TWO_PI / n + n * td,
                         "n_psi_4_bound_rad": TWO_PI / n + n * psi / 4, "goal_bound_rad": TWO_PI / n + 0.2})
    return rows


def markdown(data: dict[str, Any], runtime_s: float) -> str:
    t1 = "\n".join(
        f"| {r['n']} | {r['random_max_s']:.1f} / {r['random_mean_s']:.1f} | {r['tight_bunch_s']:.1f} | "
        f"{r['loose_bunch_s']:.1f} | {r['two_bunches_s']:.1f} | {r['final_excess_rad']:.3f} |"
        for r in data["theorem1"]
    )
    stop = data["stop_states"]
    psis = sorted({r["psi"] for r in stop})
    ns = [r["n"] for r in stop if r["psi"] == psis[0]]
    head = "| quantity (rad) | " + " | ".join(f"n = {n}" for n in ns) + " |\n|" + " --- |" * (len(ns) + 1)
    lines = []
    for psi in psis:
        rs = [r for r in stop if r["psi"] == psi]
        lines.append(f"| psi = {psi:g}: worst stop state M* | " + " | ".join(f"{r['worst_stop_rad']:.3f}" for r in rs)
                     + " |")
        lines.append(f"| psi = {psi:g}: 2 pi/n + n psi/4 | " + " | ".join(f"{r['n_psi_4_bound_rad']:.3f}" for r in rs)
                     + " |")
    rs = [r for r in stop if r["psi"] == psis[0]]
    lines.append("| paper: 2 pi/n + n tau Delta_t | " + " | ".join(f"{r['paper_bound_rad']:.3f}" for r in rs) + " |")
    lines.append("| goal bound 2 pi/n + 0.2 | " + " | ".join(f"{r['goal_bound_rad']:.3f}" for r in rs) + " |")
    b2, l2, nt, sh = data["theorem2_boundary"], data["lemma2"], data["no_termination"], data["alg2_goal"]
    ce, mp, cx = data["counterexamples"], data["midpoint"], data["capped"]
    t6, t5 = ce["theorem6_n2_psi0.3_delta0.11"], ce["theorem5_n8_theta1.2_psi0.25"]
    r5p, r5c = theorem5_range(math.pi, 0.05, printed=True), theorem5_range(math.pi, 0.05, printed=False)
    r12, r12psi = theorem5_range(1.2, 0.05, printed=False), theorem5_psi_range(1.2, 0.21)
    sh = {int(k): v for k, v in sh.items()}  # keyed by n ("6" in the JSON): a template field {sh[6]} looks up int 6
    t2 = "\n".join(
        f"| {r['tick_s']:g} | {r['tol_rad']:g} | {r['horizon_s']:g} | {r['excess_max_rad']:.2e} | "
        f"{r['excess_min_rad']:.2e} | {'yes' if r['ever_safe'] else 'no'} |"
        for r in data["theorem2_limit"]
    )
    up = data["unequal_periods"]
    tu = "\n".join(
        f"| {wait} | {psi:g} | {up[f'{wait}_psi{psi:g}']['terminated']} / {up[f'{wait}_psi{psi:g}']['runs']} | "
        f"{up[f'{wait}_psi{psi:g}']['slowest_stop_s']:.1f} | {up[f'{wait}_psi{psi:g}']['variance_rises']} | "
        f"{up[f'{wait}_psi{psi:g}']['min_drop_ratio']:.2f} |"
        for wait in ("own_period", "longest_period") for psi in (0.3, 0.2)
    )
    tp = "\n".join(
        f"| {r['body']} | {r['n']} | {r['slowest_limit_radps']:.4f} | "
        f"{r['alg1_stabilised_max_s']:.1f}{'' if r['alg1_goal_end'] else ' (not all in G)'} | "
        f"{r['alg2_min_drop_ratio']:.1f} | {r['alg2_slowest_stop_s']:.1f} | {r['alg2_variance_rises']} |"
        for r in data["polygons"]
    )
    return render(
        "claims_numbers.md", COMMAND=COMMAND, runtime_s=runtime_s, t1=t1, stop_rows="\n".join(lines), head=head,
        b2=b2, l2=l2, nt=nt, sh=sh, ce=ce, mp=mp, cx=cx, t6=t6, t5=t5, r5p=r5p, r5c=r5c, r12=r12, r12psi=r12psi,
        t2=t2, tu=tu, tp=tp, up=up,
    )


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=COMMAND, description=(__doc__ or "").split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("docs/claims_numbers.md"), help="markdown file to write")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    data = {
        "theorem1": theorem1_rows(),
        "capped": capped_excess(),
        "theorem2_boundary": theorem2_boundary(),
        "theorem2_limit": theorem2_limit(),
        "unequal_periods": unequal_periods(),
        "polygons": polygons(),
        "lemma2": lemma2_table1(),
        "no_termination": no_termination_share(),
        "stop_states": stop_state_table(),
        "counterexamples": counterexample_shares(),
        "alg2_goal": alg2_goal_shares(),
        "midpoint": midpoint_ratio(),
    }
    runtime = time.perf_counter() - t0
    atomic_write_text(args.out.with_suffix(".json"), json.dumps({"command": COMMAND, **data}, indent=1) + "\n")
    atomic_write_text(args.out, markdown(data, runtime))
    print(f"Wrote {args.out} in {runtime:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
