"""The board of a suite of tracks (v1 and its successors): every policy on every track, ranked by normalised score.

``swarm-env leaderboard --suite v1`` runs the test split of every track (``v1-quick``: the same with fewer
episodes; ``v1-train``: the train split, the only one to look at while choosing parameters) and writes
``LEADERBOARD.md``, ``leaderboard.json`` and ``performance_profiles.png`` into ``--out``. The suites are registered
in ``swarm_env.evaluation.suites``; each names the scoring this board uses (``swarm_env.evaluation.scores``);
tracks and splits are in ``swarm_env.evaluation.scenarios`` and ``docs/benchmark.md``.

Per track, a table of the local policies ranked by IQM score (ties: lower failure rate first) with the track's
main figures, then the privileged policies (``harness.is_privileged_policy``: the full state, as the oracle, or the
whole ring, as Algorithm 1) ranked among themselves, never with local ones; and a headroom line: the strongest
registered scripted local policy (by IQM, named in the line), the oracle and the bound (a score of 1 by
definition). A track *has headroom* when that scripted policy has IQM <= 0.6 or fails >= 30 % of its episodes while
the oracle has IQM >= 0.95. Then the overall tables, one per score kind, over every task of that kind in the suite
(a fixed set), each task weighing the same; the probability of improvement of every pair of policies of a table
with its CI, and the verdict (``scores.compare_pairs``: Holm-corrected over the table's pairs; "too few episodes"
below 5 episodes a task).

A policy with any record faster than its lower bound (``swarm_env.records.below_lower_bound``: physically
impossible) is refused: it is not ranked in any table, and the board says why.
"""

from __future__ import annotations

import platform
from collections import Counter, defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.evaluation.board import PRIVILEGED_MAX_SLOTS, BoardRun, Scoring, suite_provenance
from swarm_env.evaluation.harness import is_privileged_policy
from swarm_env.evaluation.scores import (
    ALPHA,
    LEARNED_POLICY,
    MIN_EPISODES_PER_TASK,
    compare_pairs,
    equal_weight_iqm_with_ci,
    iqm_with_ci,
    median_with_ci,
    performance_profile,
)
from swarm_env.io import atomic_savefig, atomic_write_json, atomic_write_text
from swarm_env.records import below_lower_bound


def scripted_local() -> set[str]:
    """The policies a track's headroom is measured against: every registered scripted rule on the local observation
    (``PolicySpec.scripted_local``; the privileged Algorithm 1, the oracle and learned policies are not)."""
    from swarm_env.policies import scripted_local_policies

    return set(scripted_local_policies())


HEADROOM_SCRIPTED_IQM, HEADROOM_SCRIPTED_FAIL, HEADROOM_ORACLE_IQM = 0.6, 0.3, 0.95
OVERALL_NOTE = ("One table per score kind (formation, resilience and transport scores measure different things, so "
                "they are not pooled), over every task of the suite's tracks of that kind, each task weighing the "
                "same whatever its episode count (the equal-weight IQM of `docs/benchmark.md`). A policy that did "
                "not run every task of a table is listed as missing, not ranked on fewer tasks.")
PRIVILEGED_TITLE = ("Privileged policies (the full state or the whole ring: more than a robot sees), ranked among "
                    "themselves, not with the local policies above")


def _figures(recs: list[dict[str, Any]], kind: str) -> dict[str, Any]:
    """The track's main figures for one policy (beside its score)."""
    med = lambda xs: float(np.median(xs)) if len(xs) else None  # noqa: E731
    if kind == "formation":
        reached = [r for r in recs if r["reached_goal"]]
        ratios = [r["time_to_goal_over_lower_bound"] for r in reached if r["time_to_goal_over_lower_bound"]]
        return {"goal_rate": len(reached) / len(recs), "time_over_bound_median": med(ratios),
                "time_to_goal_median_s": med([r["time_to_goal_s"] for r in reached])}
    if kind == "resilience":
        recov = [t for r in recs for t in r["recovery_times_s"]]
        per_task: dict[tuple[str, str], list[float]] = defaultdict(list)
        for r in recs:
            per_task[(r["scenario"], r["variant"])] += [t for t in r["recovery_times_s"] if t is not None]
        recov_ci = list(median_with_ci(list(per_task.values()))[1:]) if any(per_task.values()) else None
        return {"safe_rate_mean": float(np.mean([r["safe_rate"] for r in recs])),
                "time_unsafe_median_s": med([(1 - r["safe_rate"]) * r["episode_s"] for r in recs]),
                "recovery_median_s": med([t for t in recov if t is not None]),
                "recovery_median_ci95_s": recov_ci,
                "recovered_rate": (sum(t is not None for t in recov) / len(recov)) if recov else None}
    shares = [r["max_load_share"] for r in recs if r["max_load_share"] is not None]
    return {"transport_success_rate": float(np.mean([bool(r["transport_success"]) for r in recs])),
            "max_load_share_median": med(shares)}


def _table(
    recs: list[dict[str, Any]], kinds: dict[str, str], tasks: list[tuple[str, str]], scoring: Scoring,
    equal_weights: bool = False,
) -> list[dict[str, Any]]:
    """One row per policy over ``tasks`` ((scenario, variant) pairs), ranked by IQM score; ``equal_weights``: every
    task weighs the same in the IQM and the failure rate, whatever its episode count (the overall tables)."""
    by: dict[str, dict[tuple[str, str], list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for r in recs:
        by[r["policy"]][(r["scenario"], r["variant"])].append(r)
    rows = []
    for policy, per_task in by.items():
        if not all(t in per_task for t in tasks):
            continue  # not run on every task of this table (see PRIVILEGED_MAX_SLOTS)
        scores = [[scoring.score(r, kinds[t[0]]) for r in sorted(per_task[t], key=lambda r: r["episode"])]
                  for t in tasks]
        flat = [r for t in tasks for r in per_task[t]]
        point, lo, hi = (equal_weight_iqm_with_ci if equal_weights else iqm_with_ci)(scores)
        kind_set = {kinds[t[0]] for t in tasks}
        failed = [[scoring.failed(r, kinds[t[0]]) for r in per_task[t]] for t in tasks]
        fail_rate = np.mean([np.mean(f) for f in failed]) if equal_weights else np.mean(np.concatenate(failed))
        row = {"policy": policy, "episodes": len(flat), "iqm": point, "iqm_ci95": [lo, hi],
               "fail_rate": float(fail_rate), "scores": scores}
        if len(kind_set) == 1:
            row.update(_figures(flat, kind_set.pop()))
        rows.append(row)
    rows.sort(key=lambda r: (-r["iqm"], r["fail_rate"], r["policy"]))
    for k, r in enumerate(rows, 1):
        r["rank"] = k
    return rows


def refused_policies(records: list[dict[str, Any]]) -> dict[str, str]:
    """The policies a board refuses to rank, each with the reason: a record faster than its lower bound (the
    stored flag or the record's own times, ``swarm_env.records.below_lower_bound``)."""
    bad: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        if r.get("below_lower_bound") or below_lower_bound(r):
            bad[r["policy"]].append(r)
    total = Counter(r["policy"] for r in records)
    return {p: (f"{len(rs)} of its {total[p]} episodes reached G faster than their lower bound allows (e.g. "
                f"{rs[0]['scenario']} {rs[0]['variant']} episode {rs[0]['episode']}: {rs[0]['time_to_goal_s']:.2f} s "
                f"< {rs[0]['lower_bound_s']:.2f} s), which is physically impossible")
            for p, rs in sorted(bad.items())}


Rows = list[dict[str, Any]]


def _ranked(recs: list[dict[str, Any]], kinds: dict[str, str], tasks: list[tuple[str, str]], scoring: Scoring,
            privileged: dict[str, bool], equal_weights: bool = False) -> tuple[Rows, Rows]:
    """(local rows, privileged rows) over ``tasks``, each group ranked on its own."""
    rows = _table(recs, kinds, tasks, scoring, equal_weights)
    groups = ([r for r in rows if not privileged.get(r["policy"], False)],
              [r for r in rows if privileged.get(r["policy"], False)])
    for flag, group in zip((False, True), groups):
        for k, r in enumerate(group, 1):
            r["rank"], r["privileged"] = k, flag
    return groups


def _pairs(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every pair of a table's ranked rows (X ranked above Y) compared: P(X > Y) with its CI, the p-value, its Holm
    correction over the table's tested pairs and the verdict (``scores.compare_pairs``)."""
    return compare_pairs([(r["policy"], r["scores"]) for r in rows])


def _overall(track_tasks: dict[str, list[tuple[str, str]]], kinds: dict[str, str], records: list[dict[str, Any]],
             scoring: Scoring, privileged: dict[str, bool], names: list[str]) -> dict[str, dict[str, Any]]:
    """One table per score kind over every task of the suite's tracks of that kind (a fixed set: it does not depend
    on which policies ran), every task weighing the same; a policy without records on some of them is listed under
    ``missing`` with those tasks instead of being ranked."""
    by_kind: dict[str, dict[str, Any]] = {}
    for track, tlist in track_tasks.items():
        v = by_kind.setdefault(kinds[tlist[0][0]], {"tracks": [], "tasks": []})
        v["tracks"].append(track)
        v["tasks"] += tlist
    out = {}
    for kind, v in by_kind.items():
        tasks = v["tasks"]
        recs = [r for r in records if (r["scenario"], r["variant"]) in set(tasks)]
        rows, prows = _ranked(recs, kinds, tasks, scoring, privileged, equal_weights=True)
        ranked = {r["policy"] for r in rows + prows}
        have: dict[str, set[tuple[str, str]]] = defaultdict(set)
        for r in recs:
            have[r["policy"]].add((r["scenario"], r["variant"]))
        missing = {p: [f"{s}/{lab}" for s, lab in tasks if (s, lab) not in have[p]] for p in names if p not in ranked}
        out[kind] = {"tracks": v["tracks"], "tasks": [list(t) for t in tasks], "rows": rows, "pairs": _pairs(rows),
                     "privileged_rows": prows, "privileged_pairs": _pairs(prows), "missing": missing}
    return out


def headroom_target(scoring: Scoring | None) -> dict[str, Any]:
    """A scoring's headroom target: the oracle policy that stands for the ceiling, the strongest rule's IQM at or
    below which (or failure rate at or above which; None: not used) a track has headroom, and the oracle's least
    IQM. A scoring states it as ``headroom_target``; the default is v1's."""
    default = {"oracle": "oracle", "scripted_iqm": HEADROOM_SCRIPTED_IQM, "scripted_fail": HEADROOM_SCRIPTED_FAIL,
               "oracle_iqm": HEADROOM_ORACLE_IQM}
    return {**default, **dict(getattr(scoring, "headroom_target", {}))}


def _headroom(rows: list[dict[str, Any]], privileged_rows: list[dict[str, Any]] | None = None,
              scoring: Scoring | None = None) -> dict[str, Any]:
    """The headroom line: the strongest scripted local policy among ``rows``, the scoring's oracle among either
    group, against the scoring's target (``headroom_target``)."""
    privileged_rows = privileged_rows or []
    target = headroom_target(scoring)
    local = scripted_local()
    scripted = [r for r in rows if r["policy"] in local]  # the local group's rows only
    best = scripted[0] if scripted else None  # rows are ranked
    oracle = next((r for r in privileged_rows + rows if r["policy"] == target["oracle"]), None)
    fails = target["scripted_fail"] is not None and best is not None and best["fail_rate"] >= target["scripted_fail"]
    ok = (best is not None and oracle is not None and (best["iqm"] <= target["scripted_iqm"] or fails)
          and oracle["iqm"] >= target["oracle_iqm"])
    return {"best_scripted": best and best["policy"], "best_scripted_iqm": best and best["iqm"],
            "best_scripted_fail_rate": best and best["fail_rate"], "oracle_iqm": oracle and oracle["iqm"],
            "oracle": target["oracle"], "target": target, "bound_score": 1.0, "has_headroom": bool(ok)}


def target_text(target: Mapping[str, Any]) -> str:
    """The headroom target in words: ``scripted IQM <= 0.6 or fails >= 30 %, oracle IQM >= 0.95``."""
    fail = "" if target["scripted_fail"] is None else f" or fails >= {target['scripted_fail']:.0%}"
    return f"scripted IQM <= {target['scripted_iqm']}{fail}, {target['oracle']} IQM >= {target['oracle_iqm']}"


def _fmt(x: Any, spec: str) -> str:
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_fmt(v, spec) for v in x) + "]"
    return "-" if x is None else format(x, spec)


FIGURE_COLUMNS = {
    "formation": [("goal_rate", "reached G", ".0%"), ("time_over_bound_median", "median time / bound", ".2f"),
                  ("time_to_goal_median_s", "median time to G (s)", ".1f")],
    "resilience": [("safe_rate_mean", "safe rate", ".1%"), ("time_unsafe_median_s", "median time unsafe (s)", ".1f"),
                   ("recovery_median_s", "median recovery (s)", ".1f"),
                   ("recovery_median_ci95_s", "its 95% CI (s)", ".1f"), ("recovered_rate", "recovered", ".0%")],
    "transport": [("transport_success_rate", "carried", ".0%"), ("max_load_share_median", "median max load share",
                                                                 ".2f")],
}


def _md_table(rows: list[dict[str, Any]], kind: str | None) -> str:
    cols = FIGURE_COLUMNS.get(kind or "", [])
    head = "| rank | policy | IQM score [95% CI] | failed |" + "".join(f" {c[1]} |" for c in cols)
    sep = "|---:|---|---|---:|" + "---:|" * len(cols)
    body = [
        f"| {r['rank'] or '-'} | {r['policy']} | {r['iqm']:.3f} [{r['iqm_ci95'][0]:.3f}, {r['iqm_ci95'][1]:.3f}] "
        f"| {r['fail_rate']:.0%} |" + "".join(f" {_fmt(r.get(k), f)} |" for k, _, f in cols)
        for r in rows
    ]
    return "\n".join([head, sep, *body]) + "\n"


def _ties_md(pairs: list[dict[str, Any]], group: str = "") -> str:
    if not pairs:
        return ""
    ties = [p for p in pairs if p["verdict"] == "not distinct"]
    few = [p for p in pairs if p["verdict"] == "too few episodes"]
    n = pairs[0]["family"]
    compared = f"the {n} pairs of this table compared" if n > 1 else "the one pair of this table compared"
    out = []
    if ties:
        out.append(f"{group}Cannot be told apart (Holm-corrected p >= {ALPHA} over {compared}): " + "; ".join(
                       f"{p['x']} vs {p['y']} (P = {p['p']:.2f} [{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}], "
                       f"p = {p['p_holm']:.3g})" for p in ties) + ".\n")
    elif n:
        out.append(f"{group}Every pair compared is told apart (Holm-corrected p < {ALPHA} over {compared}).\n")
    if few:
        which = ("every pair" if len(few) == len(pairs) else "; ".join(f"{p['x']} vs {p['y']}" for p in few))
        out.append(f"{group}Too few episodes to compare (fewer than {MIN_EPISODES_PER_TASK} of a policy on some "
                   f"task): {which}.\n")
    return "".join(out)


def _headroom_md(h: dict[str, Any]) -> str:
    if h["best_scripted"] is None or h["oracle_iqm"] is None:
        return "Headroom: needs a scripted policy and the oracle on the board.\n"
    verdict = "has headroom" if h["has_headroom"] else "has **no headroom** by the target"
    target = h.get("target") or headroom_target(None)
    return (f"Headroom: strongest scripted local policy {h['best_scripted']} IQM {h['best_scripted_iqm']:.3f} "
            f"(fails {h['best_scripted_fail_rate']:.0%}); {target['oracle']} IQM {h['oracle_iqm']:.3f}; bound 1. "
            f"The track {verdict} ({target_text(target)}).\n")


def _pairs_md(pairs: list[dict[str, Any]]) -> str:
    lines = ["| X | Y | P(X > Y) [95% CI] | p (Holm) | told apart |", "|---|---|---|---:|---|"]
    said = {"distinct": "yes", "not distinct": "no"}
    lines += [f"| {p['x']} | {p['y']} | {p['p']:.2f} [{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}] "
              f"| {_fmt(p['p_holm'], '.3g')} | {said.get(p['verdict'], p['verdict'])} |" for p in pairs]
    return "\n".join(lines) + "\n"


def plot_profiles(sections: dict[str, list[dict[str, Any]]], path: Path, order: list[str] | None = None) -> None:
    """Performance profiles (fraction of episodes with score > tau) per track and overall, with 95 % bands; each
    policy in its colour of ``order`` (the board's policies as run: ``swarm_env.evaluation.colours``), the legend
    beside the panels."""
    import matplotlib

    from swarm_env.evaluation.colours import policy_styles

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(sections)
    cols = 4 if len(names) > 4 else len(names)
    rows_n = -(-len(names) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.2 * cols, 3.4 * rows_n), squeeze=False, sharey=True)
    taus = np.linspace(0.0, 1.0, 101)
    policies = [*(order or []), *sorted({r["policy"] for rows in sections.values() for r in rows})]
    styles = policy_styles(policies)
    labels: dict[str, Any] = {}
    for ax, name in zip(axes.flat, names):
        for r in sections[name]:
            prof, lo, hi = performance_profile(r["scores"], taus)
            colour, style = styles[r["policy"]]
            label = r["policy"] + (" (privileged)" if r.get("privileged") else "")
            labels[label] = ax.plot(taus, prof, label=label, color=colour, lw=1.5,
                                    ls="--" if r.get("privileged") else style)[0]
            ax.fill_between(taus, lo, hi, color=colour, alpha=0.15, lw=0)
        ax.set(title=name, xlabel="normalised score tau", xlim=(0, 1), ylim=(0, 1.02))
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("fraction of episodes > tau")
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle("Performance profiles (95% stratified-bootstrap bands)")
    fig.tight_layout()
    # every policy of every panel, beside the panels (not over the curves)
    fig.legend(list(labels.values()), list(labels), loc="upper left", bbox_to_anchor=(1.0, 0.95), fontsize=9,
               frameon=False, ncol=1 if len(labels) <= 24 else 2)
    atomic_savefig(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


class TrackBoard:
    """A board of tracks: per track the local and the privileged policies ranked by IQM score with the headroom,
    then the overall tables (one per score kind) and the performance profiles (the module docstring)."""

    def write(self, run: BoardRun, folder: Path) -> dict[str, Any]:
        suite, entries, names, records, not_run = run.suite, run.entries, run.names, run.records, run.not_run
        assert suite.scoring is not None, suite.name
        scoring = suite.scoring.prepare(records)
        privileged = {p: is_privileged_policy(p) for p in names}
        refused = refused_policies(records)
        ranked = [r for r in records if r["policy"] not in refused]  # a refused policy is in no table
        kinds = {sc.id: sc.score_kind for sc, _ in entries}
        track_tasks: dict[str, list[tuple[str, str]]] = defaultdict(list)
        for sc, _ in entries:
            for label, _cfg in sc.configs():
                track_tasks[sc.track or sc.name].append((sc.id, label))
        tracks: dict[str, Any] = {}
        for track, tlist in track_tasks.items():
            kind = kinds[tlist[0][0]]
            recs = [r for r in ranked if (r["scenario"], r["variant"]) in set(tlist)]
            rows, prows = _ranked(recs, kinds, tlist, scoring, privileged)
            # A policy not run on some variant is not ranked; it is shown on the variants that every policy ran.
            ran = [t for t in tlist if not any((p, *t) in not_run for p in names)]
            shown = {x["policy"] for x in rows + prows}
            partial = _table([r for r in recs if r["policy"] not in shown], kinds, ran, scoring) if ran else []
            for r in partial:
                r["rank"], r["privileged"] = None, privileged.get(r["policy"], False)
            headroom = _headroom(rows, prows, scoring)
            if track in suite.no_ceiling:  # measured and shown, but not counted
                headroom = {**headroom, "has_headroom": False, "not_counted": suite.no_ceiling[track]}
            tracks[track] = {"kind": kind, "tasks": [list(t) for t in tlist], "rows": rows, "pairs": _pairs(rows),
                             "privileged_rows": prows, "privileged_pairs": _pairs(prows),
                             "partial_rows": partial, "partial_tasks": [list(t) for t in ran],
                             "headroom": headroom,
                             "refused": sorted({r["policy"] for r in records if r["policy"] in refused
                                                and (r["scenario"], r["variant"]) in set(tlist)}),
                             "not_run": sorted({f"{p} on {v}" for p, s, v in not_run if (s, v) in set(tlist)})}
        overall = _overall(track_tasks, kinds, ranked, scoring, privileged, [p for p in names if p not in refused])

        out = Path(folder)
        plot_profiles({**{t: v["rows"] + v["privileged_rows"] for t, v in tracks.items()},
                       **{f"overall {k}": v["rows"] + v["privileged_rows"] for k, v in overall.items()
                          if len(v["tracks"]) > 1}}, out / "performance_profiles.png", order=list(names))
        command, split = run.command, suite.split
        parts = [
            f"# Leaderboard (suite {suite.name}, {split} split)\n\nGenerated by `{command}`; regenerate it with the "
            f"same command. Python {platform.python_version()}, {len(records)} episodes. Scores in [0, 1] (1: "
            f"{getattr(suite.scoring, 'ceiling', 'the clock-aware bound')}); IQM with 95 % stratified-bootstrap "
            "CIs; definitions in `docs/benchmark.md` and `swarm_env/evaluation/scores.py`. Local policies act on their "
            "own robot's observation; privileged "
            "policies (the full state, or the whole ring) are ranked apart from them, in their own tables. Two "
            f"policies are told apart when the p-value of P(X > Y) = 1/2 (a stratified permutation test, valid at "
            f"any number of episodes), Holm-corrected over the pairs of its table, is below {ALPHA}: the chance "
            f"that a table tells apart any pair of equally good policies is at most {ALPHA * 100:g} % (family-wise). A "
            f"pair with fewer than {MIN_EPISODES_PER_TASK} episodes of a policy on some task is not compared (too "
            "few episodes). Each pair's bootstrap and test are seeded by the two policies' names.\n"
        ]
        if refused:
            parts.append("\n**Refused, not ranked in any table:** " + "; ".join(
                f"`{p}`: {why}" for p, why in refused.items()) + ".\n")
        if split == "train":
            parts.append("\nThis is the **train** split: the one to look at while tuning. Rankings use the test "
                         f"split (`--suite {suite.ranks_on}`).\n")
        for track, v in tracks.items():
            scen = sorted({t[0] for t in v["tasks"]})
            parts.append(f"\n## {track}\n\n{suite.tracks.get(track, '')}. Scenarios: "
                         f"{', '.join(f'`{s}`' for s in scen)}.\n\n")
            parts.append(_md_table(v["rows"], v["kind"]))
            if v["privileged_rows"]:
                parts.append(f"\n{PRIVILEGED_TITLE}:\n\n" + _md_table(v["privileged_rows"], v["kind"]))
            parts.append("\n" + _headroom_md(v["headroom"]) + "\n" + _ties_md(v["pairs"])
                         + _ties_md(v["privileged_pairs"], "Privileged: "))
            if v["refused"]:
                parts.append(f"\nRefused (not ranked): {', '.join(f'`{p}`' for p in v['refused'])}: a record "
                             "faster than its lower bound.\n")
            if "not_counted" in v["headroom"]:
                parts.append(f"\nThis track is left out of the headroom count: {v['headroom']['not_counted']}\n")
            if v["not_run"]:
                parts.append(f"\nNot run: {', '.join(v['not_run'])} (a layout the policy refuses, e.g. one hop for a "
                             f"two-hop policy, or a privileged observation above {PRIVILEGED_MAX_SLOTS} slots), so "
                             "not ranked here.")
                if v["partial_rows"]:
                    labels = ", ".join(t[1] for t in v["partial_tasks"])
                    parts.append(f" On the variants every policy ran ({labels}):\n\n"
                                 + _md_table(v["partial_rows"], v["kind"]))
                parts.append("\n")
        n_head = sum(v["headroom"]["has_headroom"] for v in tracks.values())
        counted = [t for t in tracks if "not_counted" not in tracks[t]["headroom"]]
        left_out = "" if len(counted) == len(tracks) else \
            f" ({', '.join(t for t in tracks if t not in counted)} left out: no measured ceiling)"
        parts.append(f"\n## Overall\n\nTracks with headroom: {n_head} of {len(counted)}{left_out}. {OVERALL_NOTE}\n")
        single = [f"{kind} ({v['tracks'][0]})" for kind, v in overall.items() if len(v["tracks"]) == 1]
        if single:
            parts.append(f"\nOne track of its kind, so its track table is its overall table: {', '.join(single)}.\n")
        for kind, v in overall.items():
            if len(v["tracks"]) == 1:
                continue
            parts.append(f"\n### {kind}: {', '.join(v['tracks'])} ({len(v['tasks'])} tasks)\n\n"
                         + _md_table(v["rows"], None))
            if v["privileged_rows"]:
                parts.append(f"\n{PRIVILEGED_TITLE}:\n\n" + _md_table(v["privileged_rows"], None))
            if v["missing"]:
                parts.append("\nNot ranked here, missing tasks: " + "; ".join(
                    f"`{p}` ({len(m)} of {len(v['tasks'])}: {', '.join(m)})" for p, m in v["missing"].items()) + ".\n")
            parts.append("\n" + _ties_md(v["pairs"]) + _ties_md(v["privileged_pairs"], "Privileged: "))
        parts.append("\n### Probability of improvement, every pair\n\n")
        for kind, v in overall.items():
            if len(v["tracks"]) > 1 and (v["pairs"] or v["privileged_pairs"]):
                parts.append(f"{kind}:\n\n{_pairs_md(v['pairs'] + v['privileged_pairs'])}\n")
        parts.append("## Performance profiles\n\n![performance profiles](performance_profiles.png)\n")
        if run.skipped:
            parts.append("\n" + "".join(f"- `{p}` was skipped: {why}\n" for p, why in run.skipped.items()))
        atomic_write_text(out / "LEADERBOARD.md", "".join(parts))
        strip = lambda rows: [{k: v for k, v in r.items() if k != "scores"} for r in rows]  # noqa: E731
        result = {
            "suite": suite.name, "command": command, "split": split,
            "learned": getattr(scoring, "learned", LEARNED_POLICY),
            "scenarios": [{"id": sc.id, "track": sc.track, "episodes_per_variant": eps} for sc, eps in entries],
            "tracks": {t: {**v, "rows": strip(v["rows"]), "privileged_rows": strip(v["privileged_rows"]),
                           "partial_rows": strip(v["partial_rows"])} for t, v in tracks.items()},
            "overall": {k: {**v, "rows": strip(v["rows"]), "privileged_rows": strip(v["privileged_rows"])}
                        for k, v in overall.items()},
            "privileged": privileged, "refused": refused, "tracks_with_headroom": n_head, "skipped": run.skipped,
            "records": records,
        }
        if left_out:
            result["tracks_counted"] = len(counted)
        if run.prov is not None:
            result["provenance"] = suite_provenance(run.prov, entries, records, names, run.policy_kwargs)
        atomic_write_json(out / "leaderboard.json", result)
        return result

    def readme_block(self, result: dict[str, Any], out: Path) -> str:
        return readme_block(result, out)

    def text(self, result: dict[str, Any]) -> str:
        return board_text(result)


def learned_against_strongest(v: dict[str, Any], learned: str = LEARNED_POLICY) -> str:
    """``learned``'s IQM and failures on a track, and P(learned > the strongest scripted local policy) with its 95 %
    CI, from the track's board entry ``v``; "-" when the learned policy is not on the board."""
    row = next((r for r in v["rows"] if r["policy"] == learned), None)
    if row is None:
        return "-"
    text = f"{row['iqm']:.2f}, {row['fail_rate']:.0%}"
    best = v["headroom"]["best_scripted"]
    for pair in v["pairs"]:
        if {pair["x"], pair["y"]} == {learned, best}:
            p, (lo, hi) = pair["p"], pair["ci95"]
            if pair["x"] != learned:  # P(y > x) = 1 - P(x > y)
                p, lo, hi = 1 - p, 1 - hi, 1 - lo
            text += f"; P(> {best}) {p:.2f} [{lo:.2f}, {hi:.2f}]"
    return text


def readme_block(result: dict[str, Any], out: str | Path) -> str:
    """The README's block of a suite of tracks: the overall table and each track's headroom line (with the learned
    policy's row against the strongest scripted local rule, when it ran), linking to the full board."""
    rel = Path(out)
    name = result.get("learned", LEARNED_POLICY)  # the suite's learned policy (its scoring names it)
    learned = any(r["policy"] == name for v in result["tracks"].values() for r in v["rows"])
    oracle = next((v["headroom"].get("oracle", "oracle") for v in result["tracks"].values()
                   if isinstance(v.get("headroom"), dict)), "oracle")  # the policy that stands for the ceiling
    lines = [f"Benchmark {result['suite']} ({result['split']} split), generated by `{result['command']}` (details: "
             f"[{rel}/LEADERBOARD.md]({rel}/LEADERBOARD.md)); tracks with headroom: "
             f"{result['tracks_with_headroom']} of {result.get('tracks_counted', len(result['tracks']))}.\n",
             f"| track | strongest scripted local (IQM, failed) | {oracle} IQM | best local policy |"
             + (f" learned `{name}` (IQM, failed; P(better) [95 % CI]) |" if learned else ""),
             "|---|---|---:|---|" + ("---|" if learned else "")]
    for track, v in result["tracks"].items():
        h, rows = v["headroom"], v["rows"]
        best = f"{h['best_scripted']} ({h['best_scripted_iqm']:.2f}, {h['best_scripted_fail_rate']:.0%})" \
            if h["best_scripted"] else "-"
        lines.append(f"| {track} | {best} | {_fmt(h['oracle_iqm'], '.2f')} | {rows[0]['policy'] if rows else '-'} |"
                     + (f" {learned_against_strongest(v, name)} |" if learned else ""))
    return "\n".join(lines) + "\n"


def board_text(result: dict[str, Any]) -> str:
    """The v1 board as plain text for the terminal: per track, rank / policy / IQM [CI] / failed, the headroom."""
    def row_lines(v: dict[str, Any]) -> list[str]:
        out = []
        for r in v["rows"] + v.get("privileged_rows", []):
            lo, hi = r["iqm_ci95"]
            mark = "  (privileged)" if r.get("privileged") else ""
            out.append(f"  {r['rank']:>2} {r['policy']:<10} IQM {r['iqm']:.3f} [{lo:.3f}, {hi:.3f}]  "
                       f"failed {r['fail_rate']:.0%}{mark}")
        return out

    lines = [f"REFUSED {p}: {why}" for p, why in result.get("refused", {}).items()]
    for track, v in result["tracks"].items():
        lines.append(f"{track}:")
        lines += row_lines(v)
        h = v["headroom"]
        if h["best_scripted"] is not None and h["oracle_iqm"] is not None:
            lines.append(f"  headroom: {h['best_scripted']} {h['best_scripted_iqm']:.3f} (fails "
                         f"{h['best_scripted_fail_rate']:.0%}), oracle {h['oracle_iqm']:.3f}, bound 1 -> "
                         f"{'yes' if h['has_headroom'] else 'NO'}")
        pairs = v["pairs"] + v.get("privileged_pairs", [])
        for verdict, said in (("not distinct", "cannot be told apart"), ("too few episodes", "too few episodes")):
            named = [f"{p['x']}~{p['y']}" for p in pairs if p.get("verdict") == verdict]
            if named:
                lines.append(f"  {said}: {'every pair' if len(named) == len(pairs) else ', '.join(named)}")
    for kind, v in result["overall"].items():
        if len(v["tracks"]) == 1:
            continue  # its track's table
        lines.append(f"overall {kind} (every task weighs the same):")
        lines += row_lines(v)
        lines += [f"  missing {p}: {len(m)} of {len(v['tasks'])} tasks" for p, m in v.get("missing", {}).items()]
    lines.append(f"tracks with headroom: {result['tracks_with_headroom']} of "
                 f"{result.get('tracks_counted', len(result['tracks']))}")
    return "\n".join(lines)
