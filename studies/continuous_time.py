"""Algorithm 1 as the tick shrinks: is the discrete-time chatter (docs/claims.md, Theorem 1) a property of the
algorithm or of the 0.1 s step?

    python -m studies.continuous_time [--seeds 10] [--out docs/continuous_time]

The paper's Algorithm 1 assumes instantaneous planning and exact, instantaneous actuation: continuous time. The
benchmark steps at lambda = 0.1 s. This study runs Algorithm 1 (``swarm_env.baselines.paper.Alg1Policy``) with the
tick lambda = 0.1, 0.01 and 0.001 s, everything else at Table 1, in three variants:

* ``alg1``: Algorithm 1 planning every tick (its assumption 2), so the step per plan tau * lambda shrinks with the
  tick: the limit the paper assumes;
* ``alg1_period_0.1s``: Algorithm 1 with its planning period held at 0.1 s in seconds (``period_ticks`` =
  0.1 s / lambda): the tick shrinks, the step per plan does not;
* ``capped``: our discrete-time variant ``Alg1CappedPolicy`` (UnEven steps capped at |D| / 4 per tick near
  equality), planning every tick. Not the paper's algorithm.

For each: ``seeds`` random starts plus the tight bunch (every robot at the least separation: the slowest start), for
n = 10 and n = 39, 40 s each (the bound pi / tau is 31.4 s). Outputs (atomically) in ``--out``: ``summary.json`` and
``continuous_time.png``; and ``--doc`` (default ``<out>.md``), the report with the verdicts for Theorems 1 and 3.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from studies.reproduce import rollout
from studies.templating import render
from swarm_env.baselines.paper import Alg1CappedPolicy, Alg1Policy
from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.io import atomic_savefig, atomic_write_text
from swarm_env.ring import TWO_PI

COMMAND = "python -m studies.continuous_time"
TICKS_S = (0.1, 0.01, 0.001)
SIZES = (10, 39)
HORIZON_S = 40.0
LATE_S = 8.0
"""The final window: excess and chatter are measured over the last 8 s of the run."""
SMALL_DELTA_RAD = 0.02
VARIANTS = {
    "alg1": "Algorithm 1, planning every tick (the paper's limit)",
    "alg1_period_0.1s": "Algorithm 1, planning period held at 0.1 s",
    "capped": "capped variant (ours), planning every tick",
}


def config_for(n: int, tick_s: float, variant: str) -> EnvConfig:
    period_ticks = max(1, round(0.1 / tick_s)) if variant == "alg1_period_0.1s" else 1
    return EnvConfig(n_robots=n, tick_s=tick_s, period_ticks=period_ticks, synchronous=True, privileged_obs=True,
                     episode_s=HORIZON_S)


def _own_diffs_rad(core: Core) -> np.ndarray:
    """(B, N) gap ahead minus gap behind of every robot, from the exact angles."""
    a = core.angle_rad
    ahead = np.mod(np.take_along_axis(a, core.nxt, axis=1) - a, TWO_PI)
    behind = np.take_along_axis(ahead, core.prv, axis=1)
    return ahead - behind


def run_case(n: int, tick_s: float, variant: str, seeds: int) -> dict[str, Any]:
    """One (n, tick, variant): ``seeds`` random starts + the tight bunch (the last env), in one batch."""
    cfg = config_for(n, tick_s, variant)
    policy = Alg1CappedPolicy(cfg) if variant == "capped" else Alg1Policy(cfg)
    B = seeds + 1
    core = Core(cfg, batch_size=B)
    core.reset(seed=list(range(B)))
    bunch = np.arange(n) * cfg.min_separation_rad * (1.0 + 1e-9)
    core.reset(seed=[seeds], options={"angles": bunch}, env_ids=[seeds])
    late_tick = cfg.max_ticks - round(LATE_S / tick_s)
    last_out = np.zeros(B, dtype=np.int64)  # tick count of the last state outside G(0.2)
    last_out_small = np.zeros(B, dtype=np.int64)
    late_excess = np.zeros(B)
    even_ever = np.zeros(B, dtype=bool)
    rev_late = np.zeros(B)
    small_bound = TWO_PI / n + SMALL_DELTA_RAD + 1e-9

    def on_tick(c: Core, moved: np.ndarray) -> None:
        t = int(c.tick[0])
        m = c.metrics
        last_out[~m.goal] = t
        last_out_small[m.max_gap_rad > small_bound] = t
        even_ever[:] |= np.all(np.abs(_own_diffs_rad(c)) <= policy.tol_rad, axis=1)
        if t == late_tick:
            rev_late[:] = c.reversals.sum(axis=1)
        if t > late_tick:
            np.maximum(late_excess, m.max_gap_rad - TWO_PI / n, out=late_excess)

    rollout(core, policy, cfg.max_ticks, stop_early=False, on_tick=on_tick)
    never = last_out_small >= cfg.max_ticks  # outside G(small delta) at the end of the run
    stab_small = np.where(never, np.inf, last_out_small * tick_s)
    speed = np.abs(core.speed_radps[:, :n])
    moving_end = speed.max(axis=1) > 1e-9
    uneven_end = np.sum(np.abs(_own_diffs_rad(core)[:, :n]) > policy.tol_rad, axis=1)  # UnEven robots per run
    return {
        "n": n,
        "tick_s": tick_s,
        "variant": variant,
        "period_s": cfg.period_ticks * tick_s,
        "runs": B,
        "late_excess_max_rad": float(late_excess.max()),
        "late_excess_median_rad": float(np.median(late_excess)),
        "reversals_per_robot_s": float(np.mean((core.reversals.sum(axis=1) - rev_late) / (n * LATE_S))),
        "stabilised_g02_max_s": float(last_out.max() * tick_s),
        "stabilised_g02_bunch_s": float(last_out[-1] * tick_s),
        "stabilised_small_max_s": float(stab_small.max()),
        "stabilised_small_pct": 100.0 * float(np.mean(~never)),
        "even_ever_pct": 100.0 * float(even_ever.mean()),
        "moving_at_end_pct": 100.0 * float(np.mean(moving_end)),
        "moving_at_end_runs": int(moving_end.sum()),
        "moving_one_uneven_runs": int(np.sum(moving_end & (uneven_end == 1))),
        "moving_most_uneven": int(uneven_end[moving_end].max()) if moving_end.any() else 0,
        "end_speed_max_radps": float(speed.max()),
    }


def run_study(seeds: int, sizes: Sequence[int] = SIZES, ticks: Sequence[float] = TICKS_S,
              progress: bool = True) -> list[dict[str, Any]]:
    from tqdm import tqdm

    cases = [(n, t, v) for n in sizes for t in ticks for v in VARIANTS if not (v == "alg1_period_0.1s" and t >= 0.1)]
    out = []
    bar = tqdm(cases, desc="continuous-time study", unit="case", disable=not progress, file=sys.stderr)
    for n, t, v in bar:
        bar.set_postfix(n=n, tick=t, variant=v)
        out.append(run_case(n, t, v, seeds))
    return out


# ---------------------------------------------------------------------------------------------------- output
def _get(rows: list[dict[str, Any]], n: int, tick: float, variant: str) -> dict[str, Any]:
    if variant == "alg1_period_0.1s" and tick >= 0.1:
        variant = "alg1"  # at a 0.1 s tick the two are the same runs
    return next(r for r in rows if r["n"] == n and r["tick_s"] == tick and r["variant"] == variant)


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted({r["n"] for r in rows})
    ticks = sorted({r["tick_s"] for r in rows})
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    styles = {"alg1": "o-", "alg1_period_0.1s": "s--", "capped": "^:"}
    for n in sizes:
        for v, label in VARIANTS.items():
            pts = [_get(rows, n, t, v) for t in ticks]
            kw = {"label": f"n = {n}: {label}"}
            axes[0].loglog(ticks, [max(p["late_excess_max_rad"], 1e-6) for p in pts], styles[v], **kw)
            axes[1].semilogx(ticks, [p["reversals_per_robot_s"] for p in pts], styles[v], **kw)
            axes[2].semilogx(ticks, [p["stabilised_g02_max_s"] for p in pts], styles[v], **kw)
    axes[0].set_ylabel("final excess: max gap - 2 pi/n, worst run (rad)")
    axes[1].set_ylabel("direction changes per robot-second, last 8 s")
    axes[2].set_ylabel("stabilised in G(0.2), slowest run (s)")
    axes[2].axhline(math.pi / 0.1, color="k", lw=0.8, ls="--", label="bound pi/tau = 31.4 s")
    for ax in axes:
        ax.set_xlabel("clock tick lambda (s)")
        ax.invert_xaxis()
        ax.grid(True, which="both", alpha=0.3)
    axes[2].legend(fontsize=6.5)
    fig.suptitle("Algorithm 1 as the tick shrinks (right: towards continuous time)", fontsize=10)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


TABLE_HEAD = (
    "| n | variant | tick (s) | planning period (s) | final excess, worst (rad) | final excess, median (rad) | "
    "chatter (1/s) | stabilised in G(0.2), slowest (s) | tight bunch (s) | stabilised in G({small:g}), slowest "
    "(share) | global even ever | moving at end |\n" + "| --- " * 12 + "|"
)


def _cell(x: float, digits: int = 4) -> str:
    return "never" if math.isinf(x) else f"{x:.{digits}f}"


def markdown(rows: list[dict[str, Any]], *, command: str, runtime_s: float, out: Path, doc: Path) -> str:
    import os

    rel = os.path.relpath(out, doc.parent).replace(os.sep, "/")
    lines = []
    for r in sorted(rows, key=lambda r: (r["n"], list(VARIANTS).index(r["variant"]), -r["tick_s"])):
        lines.append(
            f"| {r['n']} | {r['variant']} | {r['tick_s']:g} | {r['period_s']:g} | {_cell(r['late_excess_max_rad'])} | "
            f"{_cell(r['late_excess_median_rad'])} | {r['reversals_per_robot_s']:.2f} | "
            f"{r['stabilised_g02_max_s']:.1f} | {r['stabilised_g02_bunch_s']:.1f} | "
            f"{_cell(r['stabilised_small_max_s'], 1)} ({r['stabilised_small_pct']:.0f} %) | "
            f"{r['even_ever_pct']:.0f} % | {r['moving_at_end_pct']:.0f} % |"
        )
    sizes = sorted({r["n"] for r in rows})
    ticks = sorted({r["tick_s"] for r in rows})
    a = {(n, t): _get(rows, n, t, "alg1") for n in sizes for t in ticks}
    h = {(n, t): _get(rows, n, t, "alg1_period_0.1s") for n in sizes for t in ticks}
    c = {(n, t): _get(rows, n, t, "capped") for n in sizes for t in ticks}
    small, big, fine, coarse = sizes[0], sizes[-1], ticks[0], ticks[-1]
    bound = math.pi / 0.1
    worst_g = max(r["stabilised_g02_max_s"] for r in rows if r["variant"] != "alg1_period_0.1s")
    cells = {f"{name}_{sz[0]}{tk[0]}": rows_of[n, t]
             for name, rows_of in (("a", a), ("c", c), ("h", h))
             for sz, n in (("small", small), ("big", big)) for tk, t in (("coarse", coarse), ("fine", fine))}
    held = [(h[n, fine]["late_excess_max_rad"], a[n, coarse]["late_excess_max_rad"]) for n in (small, big)]
    held_verdict = ("does not help, and its worst case is worse" if all(x > y for x, y in held)
                    else "does not help")
    small_ticks = [t for t in sorted(ticks, reverse=True) if t < coarse]
    lone = [(t, n, a[n, t]) for t in small_ticks for n in (big, small)]

    def _count(n: int, r: dict[str, Any]) -> str:
        most = f", at most {r['moving_most_uneven']} in a run" if r["moving_most_uneven"] > 1 else ""
        return f"{r['moving_one_uneven_runs']} of {r['moving_at_end_runs']} (n = {n}{most})"

    lone_text = "; ".join(
        f"at {t:g} s, " + " and ".join(_count(n, r) for tt, n, r in lone if tt == t) for t in small_ticks
    )
    lone_verdict = ("So the lone UnEven robot is the common end, not the only one."
                    if any(r["moving_most_uneven"] > 1 for *_, r in lone)
                    else "Every run that still moves has a single UnEven robot.")
    return render(
        "continuous_time.md", command=command, held_verdict=held_verdict, lone_text=lone_text,
        lone_verdict=lone_verdict, runtime_s=runtime_s, rel=rel,
        out_path=out.as_posix(),
        table_head=TABLE_HEAD.format(small=SMALL_DELTA_RAD), table_rows="\n".join(lines),
        seeds_per_case=rows[0]["runs"] - 1, small=small, big=big, fine=fine, coarse=coarse, bound=bound,
        worst_g=worst_g, HORIZON_S=HORIZON_S, LATE_S=LATE_S, SMALL_DELTA_RAD=SMALL_DELTA_RAD, VARIANTS=VARIANTS,
        **cells,
    )


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=COMMAND, description=(__doc__ or "").split("\n")[0])
    p.add_argument("--seeds", type=int, default=10, help="random starts per case (plus the tight bunch)")
    p.add_argument("--out", type=Path, default=Path("docs/continuous_time"), help="folder for the figure and data")
    p.add_argument("--doc", type=Path, default=None, help="markdown report (default: <out>.md)")
    p.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), help="group sizes (default: 10 39)")
    p.add_argument("--ticks", type=float, nargs="+", default=list(TICKS_S), help="clock ticks, s, one of them 0.1 "
                   "(default: 0.1 0.01 0.001)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if args.seeds < 1 or min(args.sizes) < 2 or 0.1 not in args.ticks or min(args.ticks) <= 0:
        p.error("need --seeds >= 1, --sizes >= 2 and --ticks > 0 including the benchmark's 0.1")
    t0 = time.perf_counter()
    rows = run_study(args.seeds, sorted(set(args.sizes)), sorted(set(args.ticks), reverse=True),
                     progress=not args.quiet)
    runtime = time.perf_counter() - t0
    out: Path = args.out
    doc: Path = args.doc if args.doc is not None else out.with_suffix(".md")
    command = f"{COMMAND} --seeds {args.seeds} --out {out.as_posix()}"
    if sorted(set(args.sizes)) != list(SIZES) or sorted(set(args.ticks), reverse=True) != list(TICKS_S):
        command += " --sizes " + " ".join(map(str, args.sizes)) + " --ticks " + " ".join(f"{t:g}" for t in args.ticks)
    meta = {"command": command, "seeds": args.seeds,
            "horizon_s": HORIZON_S, "late_window_s": LATE_S, "small_delta_rad": SMALL_DELTA_RAD,
            "variants": VARIANTS, "runtime_s": runtime}
    atomic_write_text(out / "summary.json", json.dumps({**meta, "cases": rows}, indent=1) + "\n")
    plot(rows, out / "continuous_time.png")
    atomic_write_text(doc, markdown(rows, command=command, runtime_s=runtime, out=out, doc=doc))
    print(f"{len(rows)} cases in {runtime:.0f} s. Wrote {doc} and {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
