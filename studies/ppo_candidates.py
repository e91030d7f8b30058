"""The train-split scores of training runs, one row per evaluation: the candidates table of docs/training.md.

    python -m studies.ppo_candidates runs/<run> [runs/<run> ...]        # Markdown table on stdout
    python -m studies.ppo_candidates runs/<run> --best                   # only each run's best evaluation
    python -m studies.ppo_candidates --variants runs/v2-train/leaderboard.json   # mean score per variant and rule

Every evaluation of a run (its ``eval.jsonl``, written by ``python -m swarm_env.train.ppo``) with the IQM score of
each scored track (the track's train-split scenario on its own seeds) and their sum, which is what the run's
``best`` checkpoint maximises. The rule-switching candidates' configs are in ``studies/ppo_candidates/``; the one
chosen is ``agents/checkpoints/ppo_switching.toml``. ``--variants`` reads a board's ``leaderboard.json``
(``swarm-env leaderboard --suite v2-train``) and prints each policy's mean score on each variant: how the
distillation teachers were chosen.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

TRACKS = ("precision", "scale", "resilience", "realism", "bodies", "sparse", "hidden", "adversarial", "bias",
          "heterogeneous")
"""The v2 and v3 tracks; a table shows the ones its runs evaluated."""


def rows_of(run: Path) -> list[dict]:
    """The scored evaluations of a run folder (ValueError if it has none)."""
    path = run / "eval.jsonl"
    if not path.is_file():
        raise ValueError(f"{run} has no eval.jsonl: give a run folder of python -m swarm_env.train.ppo")
    args = json.loads((run / "args.json").read_text()) if (run / "args.json").is_file() else {}
    out = []
    for line in path.read_text().splitlines():
        e = json.loads(line)
        scores = {t: e[t]["score_iqm"] for t in TRACKS if isinstance(e.get(t), dict) and "score_iqm" in e[t]}
        if scores:
            out.append({"run": args.get("exp_name", run.name), "steps": e["steps"], **scores,
                        "sum": sum(scores.values())})
    if not out:
        raise ValueError(f"{run}: no evaluation with train-split scores in eval.jsonl")
    return out


def table(rows: Sequence[dict]) -> str:
    tracks = [t for t in TRACKS if any(t in r for r in rows)]
    head = "| run | agent-steps | " + " | ".join(tracks) + " | sum |\n|---|---:|" + "---:|" * (len(tracks) + 1)
    body = ["| " + " | ".join([r["run"], f"{r['steps']:,d}", *[f"{r[t]:.3f}" if t in r else "-" for t in tracks],
                               f"{r['sum']:.3f}"]) + " |" for r in rows]
    return "\n".join([head, *body]) + "\n"


def variant_table(board: Path, policies: Sequence[str]) -> str:
    """Mean score per (scenario, variant) and policy of a board's records, under the board suite's scoring."""
    from swarm_env.evaluation.suites import get_suite

    data = json.loads(board.read_text())
    scoring = get_suite(data["suite"]).scoring.prepare(data["records"])
    kinds = {sc["id"]: sc["track"] for sc in data["scenarios"]}
    cells: dict[tuple[str, str], dict[str, list[float]]] = {}
    for r in data["records"]:
        if r["policy"] in policies:
            kind = {"resilience": "resilience", "transport": "transport"}.get(kinds[r["scenario"]], "formation")
            cells.setdefault((r["scenario"], r["variant"]), {}).setdefault(r["policy"], []).append(
                scoring.score(r, kind))
    head = "| variant | " + " | ".join(policies) + " | best |\n|---|" + "---:|" * (len(policies) + 1)
    body = []
    for (sid, variant), per in sorted(cells.items()):
        means = {p: sum(v) / len(v) for p, v in per.items()}
        body.append(f"| {sid} {variant} | " + " | ".join(f"{means[p]:.3f}" if p in means else "-" for p in policies)
                    + f" | {max(means, key=means.get)} |")
    return "\n".join([head, *body]) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.ppo_candidates", description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="*", type=Path, help="run folders ({out}/{run_name}/ of swarm_env.train.ppo)")
    p.add_argument("--best", action="store_true", help="only the evaluation with the highest sum of each run")
    p.add_argument("--variants", type=Path, help="a board's leaderboard.json: mean score per variant and policy")
    p.add_argument("--policies", default="tuned_realism,tuned_precision,tuned_scale,faultaware,midpoint",
                   help="with --variants: the policies to show, comma-separated")
    a = p.parse_args(argv)
    if a.variants is not None:
        sys.stdout.write(variant_table(a.variants, [x for x in a.policies.split(",") if x]))
        return 0
    if not a.runs:
        p.error("give run folders, or --variants BOARD_JSON")
    rows = []
    try:
        for run in a.runs:
            r = rows_of(run)
            # the last evaluation with the highest sum: what the run's `best` checkpoint holds (a tie replaces it)
            rows += [max(r, key=lambda x: (x["sum"], x["steps"]))] if a.best else r
    except ValueError as err:
        print(f"python -m studies.ppo_candidates: error: {err}", file=sys.stderr)
        return 2
    sys.stdout.write(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
