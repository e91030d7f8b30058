"""Episodes per task for a benchmark version's test split, and the look at the v2 formation score: the tables in
docs/benchmark.md.

    swarm-env leaderboard --suite v2-train --workers 2 --out runs/v2-train
    python -m studies.power_table --board runs/v2-train/leaderboard.json [--sims 200]
    swarm-env leaderboard --suite v3-train --workers 2 --out runs/v3-train
    python -m studies.power_table --version 3 --board runs/v3-train/leaderboard.json
    python -m studies.v3_search --deadbands 0.03 0.06 0.1 --json runs/v3-search.json
    python -m studies.power_table --search runs/v3-search.json    # reference: the search's strongest rule

1. Power: per track of the version (2 by default), under its scoring, the strongest scripted local policy of the
   train board (by IQM; the policy a tuned or learned one must beat) among those with room for the gain (IQM x
   1.05 <= 1), and the power with which a policy 5 % better on every episode would be told apart from it
   (``swarm_env.evaluation.power``), for the test split's number of tasks and each candidate number of episodes
   per task; the smallest count with power >= 0.8.
2. The formation score (version 2 only): per formation track and policy of the train board, the IQM of the v1
   score (bound over the first entry into G) and of the v2 score (bound over the time from which G was held to the
   end), and the share of episodes that reached G but were not in it at the end.

Only the train split is read.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.evaluation.power import episodes_for_power
from swarm_env.evaluation.scenarios import get_scenario, get_version, track_scenarios
from swarm_env.evaluation.scores import V1_SCORING, V2_SCORING, iqm_with_ci
from swarm_env.policies import scripted_local_policies

CANDIDATES = (4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128)


def per_task_scores(records: list[dict[str, Any]], scoring: Any) -> dict[str, dict[str, dict[tuple, list[float]]]]:
    """{track: {policy: {(scenario, variant): [score per episode]}}} under ``scoring``."""
    scorer = scoring.prepare(records)
    out: dict[str, dict[str, dict[tuple, list[float]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for r in sorted(records, key=lambda r: (r["policy"], r["scenario"], r["variant"], r["episode"])):
        sc = get_scenario(r["scenario"])
        out[sc.track or sc.name][r["policy"]][(r["scenario"], r["variant"])].append(scorer.score(r, sc.score_kind))
    return out


def power_rows(records: list[dict[str, Any]], sims: int, gain: float = 0.05, version: int = 2) -> list[dict[str, Any]]:
    """Part 1 of the module docstring, one row per track of benchmark ``version``."""
    local = set(scripted_local_policies())
    rows = []
    for track, by_policy in per_task_scores(records, get_version(version).scoring).items():
        iqms = {p: iqm_with_ci(list(t.values()))[0] for p, t in by_policy.items() if p in local}
        room = {p: v for p, v in iqms.items() if v * (1 + gain) <= 1.0} or iqms  # room for the gain below 1
        ref = max(room, key=lambda p: (room[p], p))
        n_test = sum(len(s.variants) for s in track_scenarios(version, "test", track))
        chosen, powers = episodes_for_power(list(by_policy[ref].values()), CANDIDATES, gain=gain, n_tasks=n_test,
                                            sims=sims)
        rows.append({"track": track, "reference": ref, "iqm": iqms[ref], "test_tasks": n_test, "powers": powers,
                     "episodes": chosen})
    return rows


def power_rows_from_search(search: dict[str, Any], sims: int, gain: float = 0.05) -> list[dict[str, Any]]:
    """Part 1 of the module docstring from a track search's rows (``python -m studies.v3_search --json``): the
    reference of a track is the strongest rule the search ran (its deadband variants among them) with room for the
    gain, its per-task scores the search's."""
    version = int(search["version"])
    rows = []
    for row in search["rows"]:
        rules = row["rules"]
        if not rules:
            continue
        room = {p: r["iqm"] for p, r in rules.items() if r["iqm"] * (1 + gain) <= 1.0} or \
            {p: r["iqm"] for p, r in rules.items()}
        ref = max(room, key=lambda p: (room[p], p))
        n_test = sum(len(s.variants) for s in track_scenarios(version, "test", row["track"]))
        chosen, powers = episodes_for_power(list(rules[ref]["tasks"].values()), CANDIDATES, gain=gain,
                                            n_tasks=n_test, sims=sims)
        rows.append({"track": row["track"], "reference": ref, "iqm": rules[ref]["iqm"], "test_tasks": n_test,
                     "powers": powers, "episodes": chosen})
    return rows


def formation_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Part 2 of the module docstring, one row per formation track and policy."""
    v1, v2 = per_task_scores(records, V1_SCORING), per_task_scores(records, V2_SCORING)
    rows = []
    for track in v2:
        kinds = {get_scenario(r["scenario"]).score_kind for r in records
                 if get_scenario(r["scenario"]).track == track}
        if kinds != {"formation"}:
            continue
        for policy in sorted(v2[track]):
            recs = [r for r in records if r["policy"] == policy and get_scenario(r["scenario"]).track == track]
            reached = [r for r in recs if r["reached_goal"]]
            left = sum(r["settle_time_s"] is None for r in reached) / len(reached) if reached else None
            rows.append({"track": track, "policy": policy, "v1_iqm": iqm_with_ci(list(v1[track][policy].values()))[0],
                         "v2_iqm": iqm_with_ci(list(v2[track][policy].values()))[0], "left": left})
    return rows


def robot_ticks(version: int, split: str, episodes: dict[str, int] | None = None) -> int:
    """Robot-ticks one policy simulates on ``version``'s ``split`` (episodes x robot slots x ticks, summed over every
    variant; a drawn robot count at its nominal value), with ``episodes`` per variant by track where given."""
    total = 0
    for sc in track_scenarios(version, split):
        eps = (episodes or {}).get(sc.track or "", sc.episodes)
        total += sum(eps * cfg.n_slots * cfg.max_ticks for _, cfg in sc.configs())
    return total


def cost_line(rows: list[dict[str, Any]], version: int, floor: int = 8) -> str:
    """What one policy costs on the test split with the episodes the power study gives (at least ``floor``), in
    robot-ticks and as a multiple of the train split's."""
    chosen = {r["track"]: max(floor, r["episodes"] or CANDIDATES[-1]) for r in rows}
    test, train = robot_ticks(version, "test", chosen), robot_ticks(version, "train")
    return (f"One policy on the v{version} test split with these episodes (at least {floor}: "
            f"{', '.join(f'{t} {n}' for t, n in chosen.items())}): {test:.3g} robot-ticks, {test / train:.2f} x the "
            f"train split's ({train:.3g}).")


def markdown(power: list[dict[str, Any]], formation: list[dict[str, Any]] | None, gain: float, sims: int) -> str:
    """The power table, and the formation table unless ``formation`` is None."""
    head = "| track | reference (train IQM) | test tasks | " + " | ".join(f"{n} ep." for n in CANDIDATES) + \
        " | episodes for power >= 0.8 |"
    lines = [f"Power to tell apart a {gain:.0%} better policy ({sims} simulated boards per cell):", "", head,
             "|---|---|---:|" + "---:|" * len(CANDIDATES) + "---:|"]
    for r in power:
        cells = " | ".join("-" if n not in r["powers"] else f"{r['powers'][n]:.2f}" for n in CANDIDATES)
        lines.append(f"| {r['track']} | {r['reference']} ({r['iqm']:.3f}) | {r['test_tasks']} | {cells} | "
                     f"{r['episodes'] if r['episodes'] is not None else f'> {CANDIDATES[-1]}'} |")
    if formation is None:
        return "\n".join(lines) + "\n"
    lines += ["", "Formation score, train split:", "",
              "| track | policy | IQM, first entry into G (v1) | IQM, G held to the end (v2) | reached G, not in it "
              "at the end |", "|---|---|---:|---:|---:|"]
    for r in formation:
        left = "-" if r["left"] is None else f"{r['left']:.0%}"
        lines.append(f"| {r['track']} | {r['policy']} | {r['v1_iqm']:.3f} | {r['v2_iqm']:.3f} | {left} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.power_table", description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--board", help="leaderboard.json of `swarm-env leaderboard --suite vN-train` (N: --version)")
    src.add_argument("--search", help="the JSON of `python -m studies.v3_search --json` (version 3): the reference is "
                                      "the strongest rule the search ran, its deadband variants among them")
    p.add_argument("--version", type=int, default=2, choices=(2, 3),
                   help="the benchmark version whose test split's episodes are studied (default 2)")
    p.add_argument("--sims", type=int, default=200, help="simulated boards per table cell")
    p.add_argument("--gain", type=float, default=0.05, help="the gain to detect (0.05: 5 %%)")
    args = p.parse_args(argv)
    np.seterr(all="ignore")
    if args.search:
        search = json.loads(Path(args.search).read_text())
        if search.get("split") != "train" or "rows" not in search:
            raise SystemExit(f"{args.search} is not the JSON of a train-split track search (studies.v3_search)")
        rows = power_rows_from_search(search, args.sims, args.gain)
        print(markdown(rows, None, args.gain, args.sims))
        print(cost_line(rows, int(search["version"])))
        return 0
    data = json.loads(Path(args.board).read_text())
    suite = f"v{args.version}-train"
    if data.get("suite") != suite:
        raise SystemExit(f"{args.board} is a board of suite {data.get('suite')!r}; give the {suite} board")
    records = data["records"]
    np.seterr(all="ignore")
    formation = formation_rows(records) if args.version == 2 else None
    rows = power_rows(records, args.sims, args.gain, args.version)
    print(markdown(rows, formation, args.gain, args.sims))
    if args.version != 2:
        print(cost_line(rows, args.version))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
