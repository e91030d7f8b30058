"""The ranked board of raw figures (v0): every policy on a suite, ranked, written as Markdown, JSON and plots.

``swarm-env leaderboard --suite quick`` writes ``LEADERBOARD.md``, ``leaderboard.json`` and three PNG plots into
``--out``; with ``--readme PATH`` (only then) it also embeds the ranked table in that file between the markers
``<!-- leaderboard:start -->`` and ``<!-- leaderboard:end -->``, under a title that names the suite. Nothing in
these files is typed by hand. ``leaderboard.json`` carries its provenance (``swarm_env.provenance``): package
version, git commit, Python and numpy versions, and for every scenario its id, version, each variant's full config
and the seeds.

Columns of the ranked table (over the suite's episodes; definitions of the underlying numbers in
``swarm_env.evaluation.stats`` and ``swarm_env.records``):

- success: fraction of episodes of the suite that reached G(delta);
- median time to goal (s), over episodes that reached it;
- time / bound: median of time_to_goal / lower_bound (1 = the physical limit);
- safe rate under failures: mean fraction of ticks in S(theta) in the scenarios with failures;
- median recovery (s): time from a failure to the next entry into G, in the scenarios with failures;
- final excess (rad): median of the final max gap minus 2*pi/n.

Rank: success rate (higher first), then median time to goal (lower first); a policy that never reached the goal
ranks below all that did.
"""

from __future__ import annotations

import math
import platform
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.evaluation.board import BoardRun, suite_provenance
from swarm_env.evaluation.harness import trace_episode
from swarm_env.evaluation.scenarios import get_scenario
from swarm_env.evaluation.stats import summarize
from swarm_env.io import atomic_savefig, atomic_write_json, atomic_write_text

START, END = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"


def rank_rows(records: list[dict[str, Any]], failure_scenarios: set[str]) -> list[dict[str, Any]]:
    """One aggregated row per policy, ranked (see the module docstring)."""
    by_policy: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        by_policy[r["policy"]].append(r)
    rows = []
    for policy, recs in by_policy.items():
        reached = [r for r in recs if r["reached_goal"]]
        fail = [r for r in recs if r["scenario"] in failure_scenarios]
        ratios = [r["time_to_goal_over_lower_bound"] for r in reached if r["time_to_goal_over_lower_bound"]]
        recov = [t for r in fail for t in r["recovery_times_s"] if t is not None]
        rows.append(
            {
                "policy": policy,
                "episodes": len(recs),
                "success_rate": len(reached) / len(recs),
                "time_to_goal_median_s": float(np.median([r["time_to_goal_s"] for r in reached])) if reached else None,
                "time_over_bound_median": float(np.median(ratios)) if ratios else None,
                "safe_rate_failures": float(np.mean([r["safe_rate"] for r in fail])) if fail else None,
                "recovery_median_s": float(np.median(recov)) if recov else None,
                "final_excess_median_rad": float(np.median([r["final_max_gap_excess_rad"] for r in recs])),
            }
        )
    rows.sort(key=lambda r: (-r["success_rate"], r["time_to_goal_median_s"] or math.inf, r["policy"]))
    for k, r in enumerate(rows, 1):
        r["rank"] = k
    return rows


def _fmt(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def table_markdown(rows: list[dict[str, Any]]) -> str:
    head = (
        "| rank | policy | success | median time to goal (s) | time / bound | safe rate under failures "
        "| median recovery (s) | final excess (rad) |\n|---:|---|---:|---:|---:|---:|---:|---:|\n"
    )
    body = "".join(
        f"| {r['rank']} | {r['policy']} | {r['success_rate']:.0%} | {_fmt(r['time_to_goal_median_s'], '.1f')} "
        f"| {_fmt(r['time_over_bound_median'], '.2f')} | {_fmt(r['safe_rate_failures'], '.1%')} "
        f"| {_fmt(r['recovery_median_s'], '.1f')} | {_fmt(r['final_excess_median_rad'], '.3f')} |\n"
        for r in rows
    )
    return head + body


def table_text(rows: list[dict[str, Any]]) -> str:
    cols = ["rank", "policy", "success", "t_goal_s", "t/bound", "safe_fail", "recov_s", "excess_rad"]
    lines = [
        [str(r["rank"]), r["policy"], f"{r['success_rate']:.0%}", _fmt(r["time_to_goal_median_s"], ".1f"),
         _fmt(r["time_over_bound_median"], ".2f"), _fmt(r["safe_rate_failures"], ".1%"),
         _fmt(r["recovery_median_s"], ".1f"), _fmt(r["final_excess_median_rad"], ".3f")]
        for r in rows
    ]
    widths = [max(len(c), *(len(x[i]) for x in lines)) for i, c in enumerate(cols)]
    fmt = "  ".join(f"{{:>{w}}}" if i != 1 else f"{{:<{w}}}" for i, w in enumerate(widths))
    return "\n".join([fmt.format(*cols)] + [fmt.format(*x) for x in lines])


def per_scenario_markdown(summaries: list[dict[str, Any]]) -> str:
    head = (
        "| scenario | policy | episodes | success | median time (s) | IQR (s) | IQM (s) [95% CI] | time / bound "
        "| safe rate | recovered |\n|---|---|---:|---:|---:|---|---|---:|---:|---:|\n"
    )
    rows = []
    for s in sorted(summaries, key=lambda s: (s["scenario"], -s["success_rate"], s["policy"])):
        q = s["time_to_goal_iqr_s"]
        iqr = "-" if q is None else f"{q[0]:.1f}-{q[1]:.1f}"
        lo, hi = s["time_to_goal_iqm_ci95_s"]
        ci = f"{s['time_to_goal_iqm_s']:.1f} [{_fmt(lo, '.1f')}, {_fmt(hi, '.1f')}]"
        rows.append(
            f"| {s['scenario']} | {s['policy']} | {s['episodes']} | {s['success_rate']:.0%} "
            f"| {_fmt(s['time_to_goal_median_s'], '.1f')} | {iqr} | {ci} | {_fmt(s['time_over_bound_median'], '.2f')} "
            f"| {s['safe_rate_mean']:.1%} | {_fmt(s['recovered_rate'], '.0%')} |\n"
        )
    return head + "".join(rows)


THETA_COLOUR = "tab:red"
"""The theta (safe bound) line's colour, which no policy gets (``colours.THETA_COLOUR``, the same red)."""


def policy_colours(policies: list[str]) -> dict[str, Any]:
    """One colour per policy, the same in every plot, never the theta line's (``swarm_env.evaluation.colours``)."""
    from swarm_env.evaluation.colours import policy_colours as colours

    return colours(policies)


def safe_rate_ylim(rates: list[float]) -> tuple[float, float]:
    """A y-range for safe-rate bars that shows their differences: from a little below the lowest bar to just above
    1 (rates near 1 would otherwise look equal on a 0-1 axis)."""
    finite = [r for r in rates if np.isfinite(r)]
    lo = min(finite) if finite else 0.0
    span = max(1.0 - lo, 0.01)
    return max(0.0, lo - 0.25 * span), 1.0 + 0.12 * span


def plot_all(
    records: list[dict[str, Any]], out: Path, trace_policies: list[str], failure_scenario: str | None,
    policy_kwargs: dict[str, Any] | None = None,
) -> None:
    """Time-to-goal CDF of every policy; max gap vs time with failure markers; labelled safe-rate bars
    (``policy_kwargs``: policy name -> its factory's keyword arguments, for the traced episodes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    policies = list(dict.fromkeys(r["policy"] for r in records))
    colours = policy_colours(policies)
    horizon = max((r["episode_s"] for r in records), default=1.0)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for p in policies:
        recs = [r for r in records if r["policy"] == p]
        t = np.sort([r["time_to_goal_s"] for r in recs if r["reached_goal"]])
        # every policy gets a curve to the episode end, a flat one at 0 if it never reached the goal
        x = np.concatenate([[0], t, [horizon]])
        y = np.concatenate([np.arange(len(t) + 1), [len(t)]]) / len(recs)
        label = p if len(t) else f"{p} (never reached)"
        ax.step(x, y, where="post", label=label, color=colours[p], lw=1.6, ls="-" if len(t) else "--")
    ax.set(xlabel="time to goal G(delta) (s)", ylabel="fraction of episodes", title="Time to goal, all suite episodes",
           xlim=(0, horizon), ylim=(-0.02, 1.02))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    atomic_savefig(fig, out / "time_to_goal_cdf.png", dpi=110, bbox_inches="tight")
    plt.close(fig)

    if failure_scenario is not None:
        sc = get_scenario(failure_scenario)
        _, cfg = sc.configs()[0]
        fig, ax = plt.subplots(figsize=(7, 4.5))
        events: list[float] = []
        for p in trace_policies:
            tr = trace_episode(p, cfg, sc.seed, (policy_kwargs or {}).get(p))
            ax.plot(tr["time_s"], tr["max_gap_rad"], label=p, lw=1.2, color=colours.get(p))
            events = [e["time_s"] for e in tr["events"] if e["kind"] in ("crash", "stuck", "corrupt")]
        for k, t in enumerate(events):
            ax.axvline(t, color="0.4", ls=":", lw=1, label="failure" if k == 0 else None)
        ax.axhline(cfg.theta_rad, color=THETA_COLOUR, ls="--", lw=1.4, label="theta (safe bound)")
        ax.set(xlabel="time (s)", ylabel="max gap (rad)", title=f"Max gap, one {sc.id} episode (seed {sc.seed})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        atomic_savefig(fig, out / "max_gap_trace.png", dpi=110, bbox_inches="tight")
        plt.close(fig)

    fail_id = get_scenario(failure_scenario).id if failure_scenario else None
    fail = [r for r in records if r["failures"] or r["scenario"] == fail_id]
    if fail:
        fig, ax = plt.subplots(figsize=(7, 4))
        rates = [float(np.mean([r["safe_rate"] for r in fail if r["policy"] == p] or [np.nan])) for p in policies]
        bars = ax.bar(policies, rates, color=[colours[p] for p in policies])
        ax.bar_label(bars, labels=[f"{r:.1%}" if np.isfinite(r) else "-" for r in rates], padding=2, fontsize=8)
        lo, hi = safe_rate_ylim(rates)
        ax.yaxis.set_major_formatter(matplotlib.ticker.PercentFormatter(1.0))
        ax.set(ylabel="mean safe-state rate", ylim=(lo, hi),
               title=f"Safe-state rate in scenarios with failures (axis from {lo:.0%})")
        ax.grid(axis="y", alpha=0.3)
        plt.setp(ax.get_xticklabels(), rotation=20)
        atomic_savefig(fig, out / "safe_rate.png", dpi=110, bbox_inches="tight")
        plt.close(fig)


class RankBoard:
    """The v0 board: one ranked table over the suite's episodes, a table per scenario, three plots."""

    def write(self, run: BoardRun, folder: Path) -> dict[str, Any]:
        entries, records, names = run.entries, run.records, run.names
        failure_ids = {sc.id for sc, _ in entries if "failures" in sc.tags}
        from swarm_env.evaluation.track_board import refused_policies

        refused = refused_policies(records)  # a record faster than its lower bound: not ranked
        rows = rank_rows([r for r in records if r["policy"] not in refused], failure_ids)
        summaries = summarize(records)
        trace = [p for p in ("alg2", "midpoint", "oracle", "ppo") if p in names]
        scen_lines = "\n".join(f"- `{sc.id}` ({eps} episodes per variant): {sc.description}" for sc, eps in entries)
        skipped_lines = "".join(f"\n- `{p}` was skipped: {why}" for p, why in run.skipped.items())
        skipped_lines += "".join(f"\n- `{p}` is **refused, not ranked**: {why}" for p, why in refused.items())
        md = (
            f"# Leaderboard ({run.suite.name} suite)\n\nGenerated by `{run.command}`; regenerate it with the same "
            f"command. Python {platform.python_version()}, {len(records)} episodes.\n\n{table_markdown(rows)}\n"
            f"Columns and ranking: `swarm_env/evaluation/rank_board.py`; per-episode record schema: "
            f"`swarm_env/records.py`.\n\n## Scenarios\n\n{scen_lines}{skipped_lines}\n\n"
            f"## Per scenario\n\n{per_scenario_markdown(summaries)}\n"
            f"## Plots\n\n![time to goal CDF](time_to_goal_cdf.png)\n\n![max gap trace](max_gap_trace.png)\n\n"
            f"![safe rate](safe_rate.png)\n"
        )
        result = {
            "suite": run.suite.name,
            "command": run.command,
            "scenarios": [{"id": sc.id, "episodes_per_variant": eps} for sc, eps in entries],
            "rows": rows,
            "summary": summaries,
            "skipped": run.skipped,
            "refused": refused,
            "records": records,
            "provenance": suite_provenance(run.prov or {}, entries, records, names, run.policy_kwargs),
        }
        plot_all(records, folder, trace, next(iter(sorted(failure_ids)), None), dict(run.policy_kwargs))
        atomic_write_text(folder / "LEADERBOARD.md", md)
        atomic_write_json(folder / "leaderboard.json", result)
        return result

    def readme_block(self, result: dict[str, Any], out: Path) -> str:
        rel = Path(out)
        return (
            f"{result['suite'].capitalize()}-suite leaderboard, generated by `{result['command']}` (details: "
            f"[{rel}/LEADERBOARD.md]({rel}/LEADERBOARD.md)):\n\n{table_markdown(result['rows'])}"
        )

    def text(self, result: dict[str, Any]) -> str:
        return table_text(result["rows"])
