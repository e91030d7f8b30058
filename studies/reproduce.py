"""Reproduce the paper's experiment (Section 4, Figs. 9 and 10): Algorithm 2 with Table 1 on random starts.

    python -m studies.reproduce [--seeds 100] [--out docs/reproduction]

The protocol: for every group size n = 2 .. 39 and every seed s = 0 .. seeds-1, n robots start at uniformly random
angles (the core's random reset, seeded with s, the same seed for every n as in the paper's "for each round ... the
same random seed"), with random planning phases, and run Algorithm 2 (``swarm_env.baselines.paper.Alg2Policy``, psi =
0.2 rad) with the Table 1 parameters (``EnvConfig()`` defaults: rad 2 m, omega 0.2 m/s so tau = 0.1 rad/s, tick 0.1 s,
planning period 5 ticks, delta 0.2 rad). All the seeds of one group size run in one batch of the core.

Two times are recorded per episode, because the paper's "convergence time" can mean either:

* ``stop_s``: when Algorithm 2 stops moving for good (Lemma 2's termination): the end of the last tick in which any
  robot moved, confirmed by no robot moving for 2 planning periods afterwards (0 if no robot ever moves);
* ``goal_s``: the first time the structure is in the goal state G(delta) (every gap <= 2*pi/n + delta); never
  (``inf``) if the algorithm stops outside G, which it does often (docs/claims.md, Theorem 6).

Two more first-passage times are recorded for the sensitivity sweep: ``goal_wide_s`` (first time in G(0.5), a
looser goal: the paper gives no delta, 0.2 rad is our choice) and ``safe_s`` (first time in S(theta)).

The sensitivity sweep (``--sweep-seeds`` seeds per size) repeats the experiment from starts inside random arcs of
several widths and from uniform starts, and reports each definition of convergence time for each.

Outputs (all written atomically: a temp file in the same folder, then ``os.replace``), in ``--out``:
``episodes_<protocol>.csv`` (one row per episode), ``summary.json``, ``fig9_convergence.png`` (per round, like the
paper's Fig. 9, beside a histogram), ``fig10_mean_std.png``, ``sensitivity.png``; and ``--doc`` (default
``docs/reproduction.md``): our numbers beside the paper's claims.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import sys
import textwrap
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from studies.templating import render
from swarm_env.baselines.paper import Alg2Policy, ThresholdWarning
from swarm_env.config import EnvConfig
from swarm_env.core import Core, make_core
from swarm_env.io import atomic_savefig, atomic_write_text
from swarm_env.rollout import Phase
from swarm_env.rollout import rollout as run_rollout

COMMAND = "python -m studies.reproduce"
SIZES = tuple(range(2, 40))
PAPER_EPISODES = 4000
"""The paper's denominator: 100 rounds x 40 group sizes ("0 to 39"); 89.625 % of it is 3585 runs."""
DELTA_RAD = 0.2
"""delta of the goal state G(delta): our choice (the paper gives no value); the config default."""
WIDE_DELTA_RAD = 0.5
"""A looser goal for the sensitivity sweep."""
SWEEP_WIDTHS = (0.75, 1.0, 1.25, 1.5, 1.75, None)
"""Start arcs of the sweep, in units of pi (39 robots need 0.6 pi); None: the uniform random start."""
DEFINITIONS = {
    "stop_s": "stop: Algorithm 2 terminates",
    "goal_s": f"goal: first in G({DELTA_RAD:g})",
    "goal_wide_s": f"goal: first in G({WIDE_DELTA_RAD:g})",
    "safe_s": "safe: first in S(pi)",
}
PAPER = {
    "within_8_18_pct": 89.625,
    "max_s": 25.0,
    "mean_below_s": 14.0,
    "std_below_s": 0.5,
    "bound_s": math.pi / 0.1,
    "within_12_14_pct": 92.106,
}
MOVE_EPS_RAD = 1e-12  # a displacement smaller than this in one tick is "not moving"


# ---------------------------------------------------------------------------------------------------- rollout
@dataclass
class Rollout:
    """Per-episode results of :func:`rollout` ((B,) arrays; times in ticks since reset)."""

    stop_tick: np.ndarray
    """End of the last tick in which any live robot moved (0 if none ever moved)."""
    terminated: np.ndarray
    """No robot moved during the last ``still_ticks`` ticks of the run (the algorithm has stopped for good)."""
    goal_tick: np.ndarray
    """First tick count at which the state was in G(delta) (0 if it started there), -1 if never."""
    goal_end: np.ndarray
    """In G(delta) at the end of the run."""
    safe_end: np.ndarray
    """In S(theta) at the end of the run."""
    max_gap_end_rad: np.ndarray
    max_gap_start_rad: np.ndarray
    ticks: int
    """Ticks simulated."""


def rollout(
    core: Core,
    policy: Any,
    max_ticks: int,
    *,
    still_ticks: int | None = None,
    stop_early: bool = True,
    on_tick: Callable[[Core, np.ndarray], None] | None = None,
) -> Rollout:
    """Drive an already reset ``core`` with ``policy`` for up to ``max_ticks`` ticks (``swarm_env.rollout``).

    ``still_ticks`` (default 2 longest planning periods) is the stillness that confirms termination; with
    ``stop_early`` the run ends as soon as every episode has terminated (nothing can change afterwards for a
    policy that is a function of the current observation, such as Algorithm 2). ``on_tick(core, moved)`` is
    called after every step with ``moved`` (B,) bool.
    """
    cfg = core.config
    watch = _UntilStill(max_ticks, 2 * cfg.period_range_ticks[1] if still_ticks is None else still_ticks, stop_early,
                        on_tick)
    t = run_rollout(core, policy, [watch])
    return Rollout(
        stop_tick=watch.stop_tick,
        terminated=(t - watch.stop_tick) >= watch.still_ticks,
        goal_tick=watch.goal_tick,
        goal_end=core.metrics.goal.copy(),
        safe_end=core.metrics.safe.copy(),
        max_gap_end_rad=core.metrics.max_gap_rad.copy(),
        max_gap_start_rad=watch.start_gap,
        ticks=t,
    )


class _UntilStill(Phase):
    """The policy acts; after every tick, which episodes moved and which reached G; with ``stop_early`` the phase
    ends once no robot of any episode has moved for ``still_ticks`` ticks."""

    def __init__(
        self, ticks: int, still_ticks: int, stop_early: bool, on_tick: Callable[[Core, np.ndarray], None] | None
    ) -> None:
        super().__init__(ticks)
        self.still_ticks, self.stop_early, self.on_tick = still_ticks, stop_early, on_tick
        self.t = 0

    def begin(self, core: Core) -> None:
        self.goal_tick = np.where(core.metrics.goal, 0, -1).astype(np.int64)
        self.stop_tick = np.zeros(core.B, dtype=np.int64)
        self.start_gap = core.metrics.max_gap_rad.copy()
        self.before = core.angle_rad.copy()

    def done(self, core: Core) -> bool:
        t = self.t
        return self.stop_early and t >= self.still_ticks and bool(np.all(t - self.stop_tick >= self.still_ticks))

    def after_tick(self, core: Core) -> None:
        self.t += 1
        d = np.abs(core.angle_rad - self.before)
        d = np.minimum(d, 2.0 * math.pi - d)
        self.before = core.angle_rad.copy()
        moved = np.any(core.live & (d > MOVE_EPS_RAD), axis=1)
        self.stop_tick[moved] = self.t
        newly = (self.goal_tick < 0) & core.metrics.goal
        self.goal_tick[newly] = self.t
        if self.on_tick is not None:
            self.on_tick(core, moved)


def table1_config(n_robots: int, **overrides: Any) -> EnvConfig:
    """The paper's scenario (Table 1: the ``EnvConfig`` defaults) for ``n_robots`` robots."""
    return EnvConfig(n_robots=n_robots, **overrides)


def arc_angles(n: int, width_rad: float, min_sep_rad: float, rng: np.random.Generator) -> np.ndarray:
    """n angles uniform among configurations inside an arc of ``width_rad`` (randomly rotated), gaps >= min_sep."""
    free = width_rad - (n - 1) * min_sep_rad
    if free < 0:
        raise ValueError(f"{n} robots do not fit in an arc of {width_rad:g} rad")
    u = np.sort(rng.uniform(0.0, free, n)) + min_sep_rad * np.arange(n)
    return np.mod(u + rng.uniform(0.0, 2.0 * math.pi), 2.0 * math.pi)


def run_group(
    n: int, seeds: Sequence[int], horizon_s: float, psi_rad: float = 0.2, arc_rad: float | None = None
) -> dict[str, np.ndarray]:
    """Algorithm 2 on ``len(seeds)`` random starts of ``n`` robots, in one batch. Times in seconds.

    ``arc_rad`` None: the core's uniform random reset (the paper's protocol); a width: every episode starts with
    its robots uniformly inside an arc of that width (seeded by the episode's seed; the sensitivity study).
    """
    cfg = table1_config(n, episode_s=horizon_s, delta_rad=DELTA_RAD)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThresholdWarning)  # psi = 4 tau Delta_t exactly: reported in the docs
        policy = Alg2Policy(cfg, psi_rad=psi_rad)
    core = make_core(cfg, batch_size=len(seeds))
    if arc_rad is None:
        core.reset(seed=list(seeds))
    else:
        for b, s in enumerate(seeds):  # one reset per episode: each gets its own pinned angles
            ang = arc_angles(n, arc_rad, cfg.min_separation_rad, np.random.default_rng([int(s), n]))
            core.reset(seed=[int(s)], options={"angles": ang}, env_ids=[b])
    wide = 2.0 * math.pi / n + WIDE_DELTA_RAD + 1e-9
    first_safe = np.where(core.metrics.safe, 0, -1)
    first_wide = np.where(core.metrics.max_gap_rad <= wide, 0, -1)

    def on_tick(c: Core, moved: np.ndarray) -> None:
        t = int(c.tick[0])
        first_safe[(first_safe < 0) & c.metrics.safe] = t
        first_wide[(first_wide < 0) & (c.metrics.max_gap_rad <= wide)] = t

    r = rollout(core, policy, cfg.max_ticks, on_tick=on_tick)
    dt = cfg.tick_s

    def seconds(first: np.ndarray) -> np.ndarray:
        return np.where(first >= 0, first * dt, np.inf)

    return {
        "n": np.full(len(seeds), n),
        "seed": np.asarray(seeds),
        "stop_s": r.stop_tick * dt,
        "terminated": r.terminated,
        "goal_s": seconds(r.goal_tick),
        "goal_wide_s": seconds(first_wide),
        "safe_s": seconds(first_safe),
        "goal_end": r.goal_end,
        "safe_end": r.safe_end,
        "max_gap_start_rad": r.max_gap_start_rad,
        "max_gap_end_rad": r.max_gap_end_rad,
        "ideal_gap_rad": np.full(len(seeds), 2.0 * math.pi / n),
    }


def run_experiment(
    seeds: int = 100,
    sizes: Sequence[int] = SIZES,
    horizon_s: float = 120.0,
    progress: bool = True,
    arc_rad: float | None = None,
) -> dict[str, np.ndarray]:
    """Every group size in ``sizes`` x seeds 0 .. seeds-1; returns the concatenated per-episode columns."""
    from tqdm import tqdm

    parts = []
    desc = "uniform starts" if arc_rad is None else f"starts in a {arc_rad / math.pi:.2f} pi arc"
    bar = tqdm(sizes, desc=desc, unit="n", disable=not progress, file=sys.stderr)
    for n in bar:
        bar.set_postfix(n=n)
        parts.append(run_group(n, list(range(seeds)), horizon_s, arc_rad=arc_rad))
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


# ---------------------------------------------------------------------------------------------------- stats
def _stats(t: np.ndarray) -> dict[str, float]:
    """Headline numbers of one set of times (inf = never)."""
    fin = np.isfinite(t)
    tf = t[fin]

    def pct(mask: np.ndarray) -> float:
        return 100.0 * float(mask.mean()) if mask.size else math.nan

    return {
        "episodes": int(t.size),
        "reached_pct": pct(fin),
        "within_8_18_pct": pct(fin & (t >= 8.0) & (t <= 18.0)),
        "within_12_14_pct": pct(fin & (t >= 12.0) & (t <= 14.0)),
        "max_s": float(tf.max()) if tf.size else math.nan,
        "mean_s": float(tf.mean()) if tf.size else math.nan,
        "std_s": float(tf.std()) if tf.size else math.nan,
        "over_bound_pct": pct(t > PAPER["bound_s"]),
    }


def _sem(t: np.ndarray) -> float:
    """Standard error of the mean of the finite times in ``t`` (sample std / sqrt(count)); NaN below 2 of them."""
    tf = t[np.isfinite(t)]
    return float(tf.std(ddof=1) / math.sqrt(tf.size)) if tf.size > 1 else math.nan


def smallest_fraction(pct: float, tol_points: float = 0.001) -> tuple[int, int]:
    """The fraction k / m with the smallest denominator m whose percentage is within ``tol_points`` percentage
    points of ``pct`` (for 92.106 %: 35 / 38)."""
    for m in range(1, 100_001):
        k = round(pct * m / 100.0)
        if abs(100.0 * k / m - pct) <= tol_points:
            return k, m
    raise ValueError(f"no fraction with a denominator up to 100000 is within {tol_points} points of {pct} %")


def travel_bound_s(n: int, speed_radps: float, width_rad: float = math.pi) -> float:
    """Least time for n robots that start inside an arc of ``width_rad`` to spread evenly, at ``speed_radps``.

    Evenly spread, the robots span 2 pi - 2 pi / n from the first to the last; inside the arc they span at most
    ``width_rad``. The two end robots together must cover the difference, so one of them travels at least half of
    it: (pi - pi / n - width_rad / 2) / speed, (pi/2 - pi/n) / speed for a half circle. Seconds; 0 if the arc is
    wide enough already.
    """
    return max(0.0, math.pi - math.pi / n - width_rad / 2.0) / speed_radps


def _nan_agg(fn: Callable[[np.ndarray], Any], x: np.ndarray) -> float:
    """fn over the non-NaN entries of x; NaN if there are none."""
    return float(fn(x)) if np.any(~np.isnan(x)) else math.nan


def summarise(res: dict[str, np.ndarray]) -> dict[str, Any]:
    """Overall and per-group-size statistics for both definitions of convergence time."""
    out: dict[str, Any] = {"per_n": {}}
    for key in DEFINITIONS:
        out[key] = _stats(res[key])
        out[key]["within_8_18_count"] = int(np.sum(np.isfinite(res[key]) & (res[key] >= 8.0) & (res[key] <= 18.0)))
        big = res["n"] > 5
        per = []
        for n in np.unique(res["n"]):
            sel = res["n"] == n
            s = _stats(res[key][sel])
            per.append((int(n), s["mean_s"], s["std_s"], s["reached_pct"]))
        out["per_n"][key] = per
        means = np.array([p[1] for p in per if p[0] > 5])
        stds = np.array([p[2] for p in per if p[0] > 5])
        out[key]["n_gt5"] = _stats(res[key][big])
        out[key]["n_gt5"]["max_mean_s"] = _nan_agg(np.nanmax, means)
        out[key]["n_gt5"]["min_mean_s"] = _nan_agg(np.nanmin, means)
        out[key]["n_gt5"]["max_std_s"] = _nan_agg(np.nanmax, stds)
        sems = np.array([_sem(res[key][res["n"] == n]) for n in np.unique(res["n"]) if n > 5])
        out[key]["n_gt5"]["max_sem_s"] = _nan_agg(np.nanmax, sems)
        out[key]["sizes"] = len(per)
        out[key]["sizes_mean_within_12_14"] = int(sum(1 for p in per if 12.0 <= p[1] <= 14.0))
    out["terminated_pct"] = 100.0 * float(res["terminated"].mean())
    out["goal_end_pct"] = 100.0 * float(res["goal_end"].mean())
    out["safe_end_pct"] = 100.0 * float(res["safe_end"].mean())
    unsafe = ~res["safe_end"]
    out["unsafe_end_by_n"] = {int(n): int(np.sum(unsafe & (res["n"] == n))) for n in np.unique(res["n"][unsafe])}
    n39 = res["n"] == res["n"].max()
    out["largest_n"] = {
        "n": int(res["n"].max()),
        "goal_end_pct": 100.0 * float(res["goal_end"][n39].mean()),
        "median_max_gap_end_rad": float(np.median(res["max_gap_end_rad"][n39])),
        "ideal_gap_rad": float(res["ideal_gap_rad"][n39][0]),
    }
    return out


# ---------------------------------------------------------------------------------------------------- output
def write_csv(res: dict[str, np.ndarray], path: Path) -> None:
    keys = list(res)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for i in range(res["n"].size):
        row = []
        for k in keys:
            v = res[k][i]
            if isinstance(v, (bool, np.bool_)):
                row.append(int(v))
            elif isinstance(v, (float, np.floating)):
                row.append("inf" if np.isinf(v) else f"{float(v):.6g}")
            else:
                row.append(int(v))
        w.writerow(row)
    atomic_write_text(path, buf.getvalue())


PROTOCOLS = {
    "uniform": ("uniform random starts (the paper's stated protocol)", None),
    "half_circle": ("starts inside a random half circle (the closest start found)", math.pi),
}


def width_label(width_pi: float | None) -> str:
    return "uniform" if width_pi is None else f"{width_pi:g} pi"


def run_sweep(seeds: int, sizes: Sequence[int], horizon_s: float, progress: bool = True) -> dict[str, Any]:
    """The experiment from starts in arcs of every width of ``SWEEP_WIDTHS`` (and uniform starts), seeds 0 ..
    seeds-1 per size: for each start and each definition of convergence time, the headline statistics."""
    out: dict[str, Any] = {}
    for w in SWEEP_WIDTHS:
        res = run_experiment(seeds, sizes, horizon_s, progress, arc_rad=None if w is None else w * math.pi)
        summary = summarise(res)
        out[width_label(w)] = {
            key: {
                "episodes": summary[key]["episodes"],
                "within_8_18_pct": summary[key]["within_8_18_pct"],
                "within_12_14_pct": summary[key]["within_12_14_pct"],
                "reached_pct": summary[key]["reached_pct"],
                "mean_s": summary[key]["mean_s"],
                "max_s": summary[key]["max_s"],
                "max_std_n_gt5_s": summary[key]["n_gt5"]["max_std_s"],
            }
            for key in DEFINITIONS
        }
    return out


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_fig9(results: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    """Per start protocol: the convergence time of every episode against its round (seed), all group sizes, like
    the paper's Fig. 9 (left), and histograms of both definitions (right)."""
    plt = _plt()
    k = len(results)
    fig, axes = plt.subplots(k, 2, figsize=(13, 4.2 * k), squeeze=False, gridspec_kw={"width_ratios": [1.4, 1]})
    for (ax_r, ax_h), (name, res) in zip(axes, results.items()):
        n_sizes = len(np.unique(res["n"]))
        n_seeds = res["n"].size // max(n_sizes, 1)
        title = f"{PROTOCOLS[name][0]}: {n_seeds} rounds x n = {res['n'].min()}..{res['n'].max()}"
        sc = ax_r.scatter(res["seed"], res["stop_s"], c=res["n"], s=4, cmap="viridis", alpha=0.7)
        ax_r.axhspan(8, 18, color="grey", alpha=0.12, label="paper: 89.625 % within 8-18 s")
        ax_r.axhline(25, color="tab:red", lw=0.8, ls=":", label="paper: maximum 25 s")
        ax_r.set_xlabel("round (seed)")
        ax_r.set_ylabel("stop time (s)")
        ax_r.set_title(title, fontsize=9)
        ax_r.legend(fontsize=7, loc="upper right")
        fig.colorbar(sc, ax=ax_r, label="group size n", pad=0.01)
        bins = np.arange(0.0, 33.0, 1.0)
        ax_h.hist(res["stop_s"], bins=bins, alpha=0.6, label="Algorithm 2 stops moving (termination)")
        gs = res["goal_s"][np.isfinite(res["goal_s"])]
        never = 100.0 * float(np.mean(~np.isfinite(res["goal_s"])))
        ax_h.hist(gs, bins=bins, alpha=0.6, label=f"first time in G({DELTA_RAD:g}) ({never:.1f} % never)")
        ax_h.axvspan(8, 18, color="grey", alpha=0.12, label="paper: 89.625 % within 8-18 s")
        ax_h.axvline(math.pi / 0.1, color="k", ls="--", lw=1, label="bound pi/tau = 31.4 s")
        ax_h.set_xlabel("convergence time (s)")
        ax_h.set_ylabel("episodes")
        ax_h.set_title("histogram (not in the paper)", fontsize=9)
        ax_h.legend(fontsize=7)
    fig.suptitle("Algorithm 2 with Table 1 (cf. the paper's Fig. 9: time against round)", fontsize=10)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def plot_fig10(summaries: dict[str, dict[str, Any]], path: Path) -> None:
    """Mean and standard deviation of the convergence time per group size (the paper's Fig. 10)."""
    plt = _plt()
    k = len(summaries)
    fig, axes = plt.subplots(1, k + 1, figsize=(5.2 * (k + 1), 4.2), squeeze=False)
    labels = {"stop_s": "stops moving", "goal_s": "first in G (if reached)"}
    for ax, (name, summary) in zip(axes[0], summaries.items()):
        for key, lab in labels.items():
            per = np.array(summary["per_n"][key], dtype=float)
            ax.plot(per[:, 0], per[:, 1], marker="o", ms=3, label=f"mean, {lab}")
            ax.plot(per[:, 0], per[:, 2], marker="s", ms=3, ls=":", label=f"std, {lab}")
        ax.axhline(14, color="grey", lw=0.8, ls="--", label="paper: mean < 14 s")
        ax.axhline(0.5, color="grey", lw=0.8, ls="-.", label="paper: std < 0.5 s")
        ax.set_xlabel("group size n")
        ax.set_ylabel("time (s)")
        ax.set_title(PROTOCOLS[name][0], fontsize=9)
        ax.legend(fontsize=7)
    ax = axes[0][k]
    for name, summary in summaries.items():
        per = np.array(summary["per_n"]["goal_s"], dtype=float)
        ax.plot(per[:, 0], per[:, 3], marker="o", ms=3, label=PROTOCOLS[name][0])
    ax.set_ylim(0, 105)
    ax.set_xlabel("group size n")
    ax.set_ylabel("% of episodes")
    ax.set_title(f"episodes that ever reach the goal G({DELTA_RAD:g})", fontsize=9)
    ax.legend(fontsize=7)
    fig.suptitle("Algorithm 2 with Table 1 (cf. the paper's Fig. 10)", fontsize=10)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=120)
    plt.close(fig)


def plot_sensitivity(sweep: dict[str, Any], path: Path) -> None:
    """The sweep: share within 8-18 s, within 12-14 s and the largest per-size std, against the start's width."""
    plt = _plt()
    labels = list(sweep)
    x = np.arange(len(labels))
    panels = (
        ("within_8_18_pct", "% of runs within 8-18 s", PAPER["within_8_18_pct"], "paper: 89.625 %"),
        ("within_12_14_pct", "% of runs within 12-14 s", PAPER["within_12_14_pct"], "paper: 92.106 %"),
        ("max_std_n_gt5_s", "largest per-size std, n > 5 (s)", PAPER["std_below_s"], "paper: < 0.5 s"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, (field, ylabel, paper, paper_label) in zip(axes, panels):
        for key, lab in DEFINITIONS.items():
            ax.plot(x, [sweep[w][key][field] for w in labels], marker="o", ms=4, label=lab)
        ax.axhline(paper, color="k", lw=0.9, ls="--", label=paper_label)
        ax.set_xticks(x, labels, fontsize=8)
        ax.set_xlabel("start: robots uniform inside a random arc of this width")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    n_eps = next(iter(next(iter(sweep.values())).values()))["episodes"]
    fig.suptitle(f"How the reproduction depends on the start and on the definition of convergence ({n_eps} runs "
                 "per point)", fontsize=10)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def _fmt(x: float | None, unit: str = "", digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return f"{x:.{digits}f}{unit}"


def _unsafe_text(summary: dict[str, Any]) -> str:
    by_n = summary["unsafe_end_by_n"]
    return ", ".join(f"n = {n}: {c}" for n, c in sorted(by_n.items())) if by_n else "none"


def _claim_rows(summaries: dict[str, dict[str, Any]]) -> str:
    k1214, m1214 = smallest_fraction(PAPER["within_12_14_pct"])
    def cells(fn: Callable[[dict[str, Any], dict[str, Any]], str]) -> str:
        out = []
        for summary in summaries.values():
            for key in ("stop_s", "goal_s"):
                out.append(fn(summary[key], summary))
        return " | ".join(out)

    rows = [
        (
            "runs converging within 8-18 s",
            f"89.625 % (3585 / {PAPER_EPISODES})",
            lambda d, _s: f"{d['within_8_18_pct']:.1f} % ({d['within_8_18_count']} / {d['episodes']})",
        ),
        ("maximum convergence time", "25 s", lambda d, _s: _fmt(d["max_s"], " s")),
        ("runs that converge at all (within the horizon)", "100 %", lambda d, _s: f"{d['reached_pct']:.1f} %"),
        (
            "mean time per group size, n > 5 (min-max over sizes)",
            "< 14 s",
            lambda d, _s: f"{_fmt(d['n_gt5']['min_mean_s'])}-{_fmt(d['n_gt5']['max_mean_s'], ' s')}",
        ),
        ("std per group size, n > 5 (largest)", "< 0.5 s", lambda d, _s: _fmt(d["n_gt5"]["max_std_s"], " s", 2)),
        (
            "standard error of the per-size mean, n > 5 (largest; Fig. 10's \"deviation of the average time\" read so)",
            "< 0.5 s",
            lambda d, _s: _fmt(d["n_gt5"]["max_sem_s"], " s", 2),
        ),
        ("overall mean / std", "-", lambda d, _s: f"{_fmt(d['mean_s'], ' s', 2)} / {_fmt(d['std_s'], ' s', 2)}"),
        (
            "within 12-14 s (Fig. 10's \"[120, 140]\", read as ticks)",
            "92.106 %",
            lambda d, _s: f"{d['within_12_14_pct']:.1f} %",
        ),
        (
            "group sizes whose mean is within 12-14 s (92.106 % read as a share of sizes)",
            f"92.106 % (~ {k1214} / {m1214})",
            lambda d, _s: f"{100.0 * d['sizes_mean_within_12_14'] / d['sizes']:.1f} % "
                          f"({d['sizes_mean_within_12_14']} / {d['sizes']})",
        ),
        ("beyond pi/tau = 31.4 s (never counts as beyond)", "0 %", lambda d, _s: f"{d['over_bound_pct']:.1f} %"),
    ]
    return "\n".join(f"| {a} | {b} | {cells(fn)} |" for a, b, fn in rows)


def _sweep_rows(sweep: dict[str, Any]) -> str:
    rows = []
    for w, per in sweep.items():
        for key, lab in DEFINITIONS.items():
            d = per[key]
            rows.append(
                f"| {w} | {lab} | {d['within_8_18_pct']:.1f} % | {d['within_12_14_pct']:.1f} % | "
                f"{_fmt(d['max_std_n_gt5_s'], ' s', 2)} | {_fmt(d['mean_s'], ' s', 2)} | {_fmt(d['max_s'], ' s')} | "
                f"{d['reached_pct']:.1f} % |"
            )
    return "\n".join(rows)


def _distance_to_paper(per: dict[str, Any]) -> float:
    """How far one start's stop times are from the paper: the sum of the distances to its two shares, points."""
    d = per["stop_s"]
    return abs(d["within_8_18_pct"] - PAPER["within_8_18_pct"]) + abs(d["within_12_14_pct"] - PAPER["within_12_14_pct"])


def _closest_start(sweep: dict[str, Any]) -> str:
    return min(sweep, key=lambda w: _distance_to_paper(sweep[w]))


def _sweep_verdict(sweep: dict[str, Any]) -> str:
    """What the sweep shows, from its numbers: the best row for each of the paper's three figures, and the start
    closest to the paper by the sum of the distances to its two shares (stop times)."""
    cells = [(w, key, d) for w, per in sweep.items() for key, d in per.items()]
    b818 = max(cells, key=lambda c: c[2]["within_8_18_pct"])
    b1214 = max(cells, key=lambda c: c[2]["within_12_14_pct"])
    stds = [c for c in cells if not math.isnan(c[2]["max_std_n_gt5_s"])]
    bstd = min(stds, key=lambda c: c[2]["max_std_n_gt5_s"]) if stds else None

    closest = _closest_start(sweep)
    dist = _distance_to_paper
    all_three = [
        (w, key)
        for w, key, d in cells
        if d["within_8_18_pct"] >= PAPER["within_8_18_pct"] - 5
        and d["within_12_14_pct"] >= PAPER["within_12_14_pct"] - 5
        and d["max_std_n_gt5_s"] <= PAPER["std_below_s"]
    ]
    text = (
        f"Best of the sweep on each of the paper's figures: within 8-18 s, {b818[2]['within_8_18_pct']:.1f} % "
        f"({DEFINITIONS[b818[1]]}, start {b818[0]}); within 12-14 s, {b1214[2]['within_12_14_pct']:.1f} % "
        f"({DEFINITIONS[b1214[1]]}, start {b1214[0]})"
    )
    if bstd:
        text += (f"; the smallest largest per-size std, {bstd[2]['max_std_n_gt5_s']:.2f} s ({DEFINITIONS[bstd[1]]}, "
                 f"start {bstd[0]})")
    text += (
        f". By the sum of the distances to the paper's two shares (stop times), the closest start is {closest} "
        f"({dist(sweep[closest]):.1f} percentage points away; the half circle: {dist(sweep[width_label(1.0)]):.1f}). "
        if width_label(1.0) in sweep else f". The closest start by the paper's two shares is {closest}. "
    )
    if all_three:
        text += "Within 5 points of both shares and with a per-size std < 0.5 s: " + ", ".join(
            f"{DEFINITIONS[k]} from {w}" for w, k in all_three) + "."
    else:
        text += ("No start and no definition comes within 5 points of both of the paper's shares with a per-size "
                 "std below 0.5 s: the paper's numbers are not reproduced, and how close one gets depends on a start "
                 "the paper does not describe.")
    return textwrap.fill(text, width=116)


def markdown(
    summaries: dict[str, dict[str, Any]],
    *,
    seeds: int,
    horizon_s: float,
    runtime_s: float,
    out: Path,
    doc: Path,
    sweep: dict[str, Any] | None = None,
    sweep_seeds: int = 0,
    command: str = COMMAND,
) -> str:
    uni, arc = summaries["uniform"], summaries.get("half_circle")
    st, gl = uni["stop_s"], uni["goal_s"]
    big = uni["largest_n"]
    per_u = {p[0]: p for p in uni["per_n"]["stop_s"]}
    per_g = {p[0]: p for p in uni["per_n"]["goal_s"]}
    per_a = {p[0]: p for p in arc["per_n"]["stop_s"]} if arc else {}
    per_ag = {p[0]: p for p in arc["per_n"]["goal_s"]} if arc else {}
    rows = []
    cfg = table1_config(2)
    path_m = float(np.max(cfg.body_geometry.path_h_m))
    v_real = cfg.max_speed_mps / path_m
    tau = cfg.tau_radps
    for n in sorted(per_u):
        u, g = per_u[n], per_g[n]
        line = f"| {n} | {_fmt(u[1], digits=2)} | {_fmt(u[2], digits=2)} | {_fmt(g[1], digits=2)} | {g[3]:.0f} % |"
        if arc:
            a, ag = per_a[n], per_ag[n]
            line += (f" {_fmt(a[1], digits=2)} | {_fmt(a[2], digits=2)} | {ag[3]:.0f} % | "
                     f"{travel_bound_s(n, v_real):.1f} |")
        rows.append(line)
    rel = os.path.relpath(out, doc.parent).replace(os.sep, "/")
    frac = smallest_fraction(PAPER["within_12_14_pct"])
    sizes = sorted(per_u)
    n_sizes = len(sizes)
    episodes = st["episodes"]
    s5 = st["n_gt5"]
    top = max(per_u.values(), key=lambda p: p[1])
    a_st = arc["stop_s"] if arc else None
    arc_text = ""
    if arc:
        a5 = a_st["n_gt5"]
        shown = sorted({n for n in (2, 3, 4, sizes[-1]) if n in per_a})
        closest = _closest_start(sweep) if sweep else None
        if closest is None:
            closeness = "close to the paper's"
        elif closest == width_label(1.0):
            closeness = "closest to the paper's of all the starts we tried (the sweep below)"
        else:
            closeness = f"close to the paper's (the sweep below finds a start of {closest} closer)"
        arc_text = render(
            "reproduction_half_circle.md", closeness=closeness, a_st=a_st, arc=arc, DELTA_RAD=DELTA_RAD,
            half_max=_fmt(a_st["max_s"], " s"), half_min_mean=_fmt(a5["min_mean_s"]),
            half_max_mean=_fmt(a5["max_mean_s"], " s"), half_max_std=_fmt(a5["max_std_s"], " s", 2),
            half_std_largest_n=_fmt(per_a[max(per_a)][2], " s", 2), half_largest_n=max(per_a),
            quarter_turn_tau_s=(math.pi / 2) / tau, quarter_turn_real_s=(math.pi / 2) / v_real, v_real=v_real,
            bound_examples=", ".join(f"{travel_bound_s(n, tau):.1f} s at n = {n}" for n in shown),
            bound_examples_real=", ".join(f"{travel_bound_s(n, v_real):.1f}" for n in shown),
            below_bound=sum(1 for n, p in per_a.items() if p[1] < travel_bound_s(n, v_real)), n_sizes=n_sizes,
            half_max_sem=_fmt(a5["max_sem_s"], " s", 2), uni_max_sem=_fmt(st["n_gt5"]["max_sem_s"], " s", 2),
            sem_verdict=("within the paper's < 0.5 s" if a5["max_sem_s"] < PAPER["std_below_s"]
                         else "still above the paper's < 0.5 s"),
        )
    sweep_text = ""
    if sweep:
        sweep_text = render(
            "reproduction_sweep.md", sweep_seeds=sweep_seeds, sizes=sizes, n_max=sizes[-1],
            sweep_runs=sweep_seeds * n_sizes, DELTA_RAD=DELTA_RAD, WIDE_DELTA_RAD=WIDE_DELTA_RAD,
            sweep_rows=_sweep_rows(sweep), rel=rel, sweep_verdict=_sweep_verdict(sweep),
        )
    return render(
        "reproduction.md", command=command, out_path=out.as_posix(), runtime_s=runtime_s, rel=rel,
        DELTA_RAD=DELTA_RAD, seeds=seeds, sizes=sizes, n_max=sizes[-1], n_sizes=n_sizes, episodes=episodes,
        horizon_s=horizon_s, uni=uni, st=st, gl=gl, big=big, s5=s5, top=top,
        claim_rows=_claim_rows(summaries), unsafe_text=_unsafe_text(uni),
        top_mean=_fmt(top[1], " s"), mean_largest_n=_fmt(per_u[max(per_u)][1], " s"), largest_n=max(per_u),
        max_std_gt5=_fmt(s5["max_std_s"], " s", 2), goal_gap_rad=big["ideal_gap_rad"] + DELTA_RAD,
        never_goal_pct=100 - gl["reached_pct"],
        longest_stop=_fmt(max(st["max_s"], a_st["max_s"] if a_st else 0.0), " s"),
        slower_pct=100 * (1 - v_real / tau), standoff_cm=100 * cfg.body_geometry.standoff_m, path_m=path_m,
        v_real=v_real, tau=tau, slow_pct=100 * (tau / v_real - 1),
        arc_head=" half circle: stop | half circle: goal |" if arc else "", arc_sep=" --- | --- |" if arc else "",
        arc_head2=(" half circle: stop mean (s) | half circle: stop std (s) | half circle: reach G | half circle: "
                   "(pi/2 - pi/n) / v (s) |") if arc else "",
        arc_sep2=" --- | --- | --- | --- |" if arc else "", arc_text=arc_text, sweep_text=sweep_text,
        size_rows="\n".join(rows), frac_k=frac[0], frac_m=frac[1], frac_pct=100.0 * frac[0] / frac[1],
        frac_off=abs(100.0 * frac[0] / frac[1] - PAPER["within_12_14_pct"]), paper_sizes=len(SIZES),
    )


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=COMMAND, description=(__doc__ or "").split("\n")[0])
    p.add_argument("--seeds", type=int, default=100, help="seeds (episodes) per group size (paper: 100)")
    p.add_argument("--sweep-seeds", type=int, default=30, help="seeds per size and start of the sensitivity sweep "
                   "(0: no sweep)")
    p.add_argument("--out", type=Path, default=Path("docs/reproduction"), help="folder for figures and data")
    p.add_argument("--doc", type=Path, default=None, help="markdown report (default: <out>.md, docs/reproduction.md)")
    p.add_argument("--horizon", type=float, default=120.0, help="longest simulated time per episode, seconds")
    p.add_argument("--min-n", type=int, default=2, help="smallest group size")
    p.add_argument("--max-n", type=int, default=39, help="largest group size")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if args.seeds < 1 or args.sweep_seeds < 0 or not (2 <= args.min_n <= args.max_n) or not args.horizon > 0:
        p.error("need --seeds >= 1, --sweep-seeds >= 0, 2 <= --min-n <= --max-n and --horizon > 0")
    t0 = time.perf_counter()
    sizes = range(args.min_n, args.max_n + 1)
    results = {
        name: run_experiment(args.seeds, sizes, args.horizon, progress=not args.quiet, arc_rad=arc)
        for name, (_label, arc) in PROTOCOLS.items()
    }
    summaries = {name: summarise(res) for name, res in results.items()}
    sweep = run_sweep(args.sweep_seeds, sizes, args.horizon, not args.quiet) if args.sweep_seeds else None
    runtime = time.perf_counter() - t0
    out: Path = args.out
    doc: Path = args.doc if args.doc is not None else out.with_suffix(".md")
    command = f"{COMMAND} --seeds {args.seeds} --sweep-seeds {args.sweep_seeds} --out {out.as_posix()}"
    if (args.min_n, args.max_n, args.horizon) != (2, 39, 120.0):
        command += f" --min-n {args.min_n} --max-n {args.max_n} --horizon {args.horizon:g}"
    meta = {
        "command": command,
        "seeds": args.seeds,
        "sweep_seeds": args.sweep_seeds,
        "sizes": [args.min_n, args.max_n],
        "horizon_s": args.horizon,
        "delta_rad": DELTA_RAD,
        "runtime_s": runtime,
        "paper": {**PAPER, "episodes": PAPER_EPISODES},
        "protocols": {k: v[0] for k, v in PROTOCOLS.items()},
        "definitions": DEFINITIONS,
    }
    for name, res in results.items():
        write_csv(res, out / f"episodes_{name}.csv")
    atomic_write_text(out / "summary.json", json.dumps({**meta, **summaries, "sweep": sweep}, indent=1) + "\n")
    plot_fig9(results, out / "fig9_convergence.png")
    plot_fig10(summaries, out / "fig10_mean_std.png")
    if sweep:
        plot_sensitivity(sweep, out / "sensitivity.png")
    text = markdown(summaries, seeds=args.seeds, horizon_s=args.horizon, runtime_s=runtime, out=out, doc=doc,
                    sweep=sweep, sweep_seeds=args.sweep_seeds, command=command)
    atomic_write_text(doc, text)
    st, gl = summaries["uniform"]["stop_s"], summaries["uniform"]["goal_s"]
    print(
        f"{results['uniform']['n'].size} episodes per protocol in {runtime:.1f} s. uniform starts: stop "
        f"{st['within_8_18_pct']:.1f} % in 8-18 s, max {st['max_s']:.1f} s, mean {st['mean_s']:.2f} s; goal "
        f"reached in {gl['reached_pct']:.1f} %. Wrote {doc} and {out}/"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
