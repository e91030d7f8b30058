"""What one policy costs on the v3 test board, projected from timed runs of the train split (which may be run).

    python benchmarks/bench_v3_cost.py [--policy faultaware] [--episodes 8 32] [--workers 2]

Per v3 track it times ``evaluate_scenario(policy, "<track>-train-v3", episodes=E, workers=W)`` (the resilience
track's oracle references included, as on a board) at two episode counts, fits seconds = a + b x E (a: the fixed
cost of a run, b: the cost of one more episode per variant), and projects the test split's wall time at its own
episodes per variant, the per-episode cost scaled by the test split's robot-ticks per episode over the train
split's. It prints each track's measured seconds, the fit and the projection, and the total per policy and for 20
policies. The test split itself is never run.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def per_episode_robot_ticks(track: str, split: str) -> int:
    """Robot-ticks of one episode of every variant of ``track``'s ``split`` (a drawn count at its nominal value)."""
    from swarm_env.evaluation.scenarios import track_scenarios

    return sum(cfg.n_slots * cfg.max_ticks for sc in track_scenarios(3, split, track) for _, cfg in sc.configs())


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    p.add_argument("--policy", default="faultaware", help="a registered policy (default faultaware)")
    p.add_argument("--episodes", nargs=2, type=int, default=(8, 32), help="the two train episode counts to time")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv)
    lo, hi = sorted(args.episodes)
    if lo < 1 or lo == hi:
        p.error("--episodes: two different positive counts")
    from swarm_env.evaluation.scenarios import VERSIONS, track_scenarios
    from swarm_env.evaluation.suites import evaluate_scenario

    warnings.simplefilter("ignore")
    total = 0.0
    print(f"{args.policy}, {args.workers} workers: train split timed at {lo} and {hi} episodes per variant")
    print("| track | train s at lo | train s at hi | fixed s | s per episode | test episodes | test/train "
          "robot-ticks | projected test s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for track in VERSIONS["v3"].tracks:
        secs = []
        for e in (lo, hi):
            t0 = time.perf_counter()
            evaluate_scenario(args.policy, f"{track}-train-v3", episodes=e, workers=args.workers)
            secs.append(time.perf_counter() - t0)
        b = max(0.0, (secs[1] - secs[0]) / (hi - lo))
        a = max(0.0, secs[0] - b * lo)
        (test,) = track_scenarios(3, "test", track)
        ratio = per_episode_robot_ticks(track, "test") / per_episode_robot_ticks(track, "train")
        proj = a + b * ratio * test.episodes
        total += proj
        print(f"| {track} | {secs[0]:.1f} | {secs[1]:.1f} | {a:.1f} | {b:.2f} | {test.episodes} | {ratio:.2f} | "
              f"{proj:.0f} |", flush=True)
    print(f"\nprojected test board: {total / 60:.1f} min per policy, {20 * total / 60:.0f} min for 20 policies "
          "(at this machine's load)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
