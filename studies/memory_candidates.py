"""Train-split scores of the memory policy and its teachers: the tables of docs/training.md's memory section.

    python -m studies.memory_candidates --teachers [--episodes 16]        # teachers per variant (mean score)
    python -m studies.memory_candidates --policies ppo_memory,tuned_realism,tuned_precision,faultaware
    python -m studies.memory_candidates --policies runs/<run>/best.zip,tuned_precision --k1

``--teachers`` scores, on every variant of the five v2 train splits, the oracle as registered (``oracle_hold``:
plans once, replans after fault events), the oracle replanning on every tick, and the DAgger teacher
(``swarm_env.train.dagger.TeacherOracle``: planning with half the tolerance, replanning once the sent commands leave
its plan; ``teacher_slack1`` plans for the full tolerance), beside the strongest rules. ``--policies`` prints the
IQM per track (each track's train-split scenario on its own seeds: ``swarm_env.train.evaluate.evaluate_scenario``,
which refuses a test split) of registered names or checkpoint paths. ``--k1`` runs every variant with
``k_hops = 1`` (a rule that needs two hops is reported as refused). Only train splits are run.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from typing import Any

TRACKS = ("precision", "scale", "resilience", "realism", "bodies")
RULES = ("tuned_realism", "tuned_precision", "tuned_scale", "faultaware")


def _factory(name: str) -> Any:
    """A registered name as is, or a factory for a checkpoint path or a teacher of ``swarm_env.train.dagger``."""
    if name.endswith(".zip"):
        from swarm_env.agents.learned import LearnedPolicy

        return lambda cfg: LearnedPolicy(cfg, checkpoint=name)
    if name == "oracle_replan_every_tick":
        from swarm_env.baselines.oracle import OraclePolicy

        class EveryTick(OraclePolicy):
            privileged = True

            def predict(self, observation, state=None, episode_start=None, deterministic=True):
                if getattr(self, "planned_tick", None) is not None:
                    self.planned_tick[:] = -1  # every environment replans from this tick's state
                return super().predict(observation, state, episode_start, deterministic)

        return lambda cfg: EveryTick(cfg, hold=True)
    if name == "teacher":
        from swarm_env.train.dagger import TeacherOracle

        return lambda cfg: TeacherOracle(cfg)
    if name == "teacher_slack1":
        from swarm_env.train.dagger import TeacherOracle

        return lambda cfg: TeacherOracle(cfg, slack=1.0)
    return name


def score(name: str, track: str, episodes: int | None, overrides: dict[str, Any]) -> dict[str, float] | str:
    from swarm_env.train.evaluate import evaluate_scenario

    try:
        return evaluate_scenario(_factory(name), f"{track}-train-v2", episodes, **overrides)
    except ValueError as err:
        return f"refused ({str(err).splitlines()[0][:80]})"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.memory_candidates", description=__doc__.split("\n\n")[0])
    p.add_argument("--teachers", action="store_true", help="score the oracle teachers per variant")
    p.add_argument("--policies", default="", help="comma-separated registered names or checkpoint .zip paths")
    p.add_argument("--episodes", type=int, default=None, help="episodes per variant (default: the scenario's)")
    p.add_argument("--tracks", default=",".join(TRACKS), help="comma-separated tracks (default: all five)")
    p.add_argument("--k1", action="store_true", help="run every variant with k_hops = 1")
    a = p.parse_args(argv)
    tracks = [t for t in a.tracks.split(",") if t]
    overrides = {"k_hops": 1} if a.k1 else {}
    if a.teachers:
        names = ["oracle_hold", "oracle_replan_every_tick", "teacher", "teacher_slack1", *RULES]
        print("| variant | " + " | ".join(names) + " |")
        print("|---|" + "---:|" * len(names))
        for track in tracks:
            res = {n: score(n, track, a.episodes or 16, overrides) for n in names}
            variants = next(r for r in res.values() if isinstance(r, dict))
            for v in [k.split("/", 1)[1] for k in variants if k.startswith("score/")]:
                cells = [f"{r['score/' + v]:.3f}" if isinstance(r, dict) else "refused" for r in res.values()]
                print(f"| {track} {v} | " + " | ".join(cells) + " |", flush=True)
    names = [n for n in a.policies.split(",") if n]
    if names:
        print("| policy | " + " | ".join(tracks) + " | sum | seconds |")
        print("|---|" + "---:|" * (len(tracks) + 2))
        for n in names:
            t = time.perf_counter()
            res = {tr: score(n, tr, a.episodes, overrides) for tr in tracks}
            cells = [f"{r['score_iqm']:.3f}" if isinstance(r, dict) else "refused" for r in res.values()]
            total = sum(r["score_iqm"] for r in res.values() if isinstance(r, dict))
            print(f"| {n} | " + " | ".join(cells) + f" | {total:.3f} | {time.perf_counter() - t:.0f} |", flush=True)
    if not a.teachers and not names:
        p.error("give --teachers and/or --policies")
    return 0


if __name__ == "__main__":
    sys.exit(main())
