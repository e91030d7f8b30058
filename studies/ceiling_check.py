"""The proved ceilings, met: the oracle's v3 scores on every formation variant, and its resilience ratio.

    python -m studies.ceiling_check                                  # the v2 tracks, train and test splits
    python -m studies.ceiling_check --tracks precision,realism --split train --episodes 4
    python -m studies.ceiling_check --version 3 --split train        # the v3 tracks

Formation tracks (v2: precision, scale, realism, bodies; v3: all but resilience): the oracle's rest mode
(``OraclePolicy(config, rest=True)``: at rest in G(delta) on the formation bound's targets) on each variant's own
seeds, scored by ``V3_SCORING`` (the formation bound over the time from which the state stayed formed); per variant
the IQM, the lowest episode score, the episodes not formed at the end, the episodes above 1 (a record that beats the
proved bound: there must be none) and the median number of ticks from the bound to the oracle's formed time.
Resilience: the rest oracle (the policy the v3 boards name for the ceiling; ``--resilience-oracle plain``: the plain
oracle, v2's normaliser; ``safe``: the rest oracle aiming at S(theta) alone, ``OraclePolicy(aim="safe")``), which
re-solves its targets after every event, with its ``safe_rate`` over the episode's ``safe_rate_ceiling``, which no
record may exceed. ``--json`` writes every row.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.io import atomic_write_text

TRACKS = {2: ("precision", "scale", "realism", "bodies", "resilience"),
          3: ("sparse", "hidden", "adversarial", "bias", "heterogeneous", "resilience")}
"""Per suite version, the tracks it checks (every track scored by formation or resilience)."""
ORACLES = {"rest": {"rest": True}, "plain": {}, "safe": {"rest": True, "aim": "safe"}}
"""The oracles ``--resilience-oracle`` names, as ``OraclePolicy`` keyword arguments."""


def check(tracks: Sequence[str], splits: Sequence[str], episodes: int | None, version: int = 2,
          resilience_oracle: str = "rest") -> list[dict]:
    """One row per variant: track, split, variant, episodes, IQM, lowest score, not formed, above the ceiling.
    ``resilience_oracle``: ``rest``, ``plain`` or ``safe``, the oracle run on the resilience tracks."""
    if resilience_oracle not in ORACLES:
        raise ValueError(f"resilience_oracle must be one of {', '.join(ORACLES)}, got {resilience_oracle!r}")
    from swarm_env.baselines.oracle import OraclePolicy
    from swarm_env.evaluation.harness import plan_tasks, run_episodes
    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.evaluation.scores import V3_SCORING, iqm_with_ci

    rows = []
    for track in tracks:
        for split in splits:
            sc = get_scenario(f"{track}-{split}-v{version}")
            kind = sc.score_kind
            scores: dict[str, list[float]] = {}
            failed: dict[str, int] = {}
            late: dict[str, list[int]] = {}  # formation: ticks from the bound to the oracle's formed time
            for task in plan_tasks("oracle", sc, episodes=episodes):
                if kind == "formation":
                    policy = OraclePolicy(task.config, rest=True)
                else:
                    policy = OraclePolicy(task.config, **ORACLES[resilience_oracle])
                for r in run_episodes(policy, task.config, list(task.seeds)):
                    scores.setdefault(task.variant, []).append(V3_SCORING.score(r, kind))
                    failed[task.variant] = failed.get(task.variant, 0) + V3_SCORING.failed(r, kind)
                    if kind == "formation" and r["formed_at_s"] is not None:
                        late.setdefault(task.variant, []).append(
                            round((r["formed_at_s"] - r["formed_bound_s"]) / task.config.tick_s))
            for variant, s in scores.items():
                rows.append({"track": track, "split": split, "variant": variant, "episodes": len(s),
                             "iqm": iqm_with_ci([s])[0], "min": float(np.min(s)), "failed": failed[variant],
                             "above_1": int(np.sum(np.asarray(s) > 1.0 + 1e-9)),
                             "ticks_late": float(np.median(late[variant])) if late.get(variant) else None})
    return rows


def table(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    out = ["| track | split | variant | episodes | oracle IQM | lowest episode | not formed / failed | above 1 "
           "| median ticks after the bound |", "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        late = "" if r["ticks_late"] is None else f"{r['ticks_late']:g}"
        out.append(f"| {r['track']} | {r['split']} | {r['variant']} | {r['episodes']} | {r['iqm']:.3f} | "
                   f"{r['min']:.3f} | {r['failed']} | {r['above_1']} | {late} |")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.ceiling_check", description=(__doc__ or "").split("\n")[0])
    p.add_argument("--version", type=int, choices=sorted(TRACKS), default=2, help="the suite version's tracks")
    p.add_argument("--tracks", default=None, help="comma-separated (default: every track of the version)")
    p.add_argument("--split", choices=("train", "test", "both"), default="both")
    p.add_argument("--episodes", type=int, default=None, help="episodes per variant (default: the split's own)")
    p.add_argument("--resilience-oracle", choices=tuple(ORACLES), default="rest",
                   help="the oracle run on the resilience tracks (default: rest, the v3 boards' ceiling policy; "
                        "safe: the rest oracle aiming at S(theta) alone)")
    p.add_argument("--json", type=Path, default=None, help="also write the rows to this JSON file")
    args = p.parse_args(argv)
    known = TRACKS[args.version]
    tracks = list(known) if args.tracks is None else [t for t in args.tracks.split(",") if t]
    unknown = [t for t in tracks if t not in known]
    if unknown:
        p.error(f"unknown track {unknown[0]!r} of version {args.version}; choose among {', '.join(known)}")
    if args.episodes is not None and args.episodes < 1:
        p.error("--episodes must be >= 1")
    splits = ("train", "test") if args.split == "both" else (args.split,)
    rows = check(tracks, splits, args.episodes, args.version, args.resilience_oracle)
    print(table(rows))
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
