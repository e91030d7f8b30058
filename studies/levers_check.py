"""Does each lever bite? Existing rules on a base task with and without each lever of the v3 tracks.

    python -m studies.levers_check                      # 8 episodes per row, 40 s each
    python -m studies.levers_check --episodes 16 --episode-s 60

Every row runs the same episode seeds on the paper's circle (12 robots, k_hops = 2 unless the lever sets it) with
the lever off ("base") and on, through the evaluation harness (``run_episodes``: a drawn config gets one core per
episode). It prints, per rule, the share of episodes that reached G(delta), the mean share of ticks in G and the
median time to G over its lower bound (over the episodes that reached G; each episode's own bound, so drawn
episodes compare). A rule whose factory refuses the config (a tuned
window wider than k_hops + 1) shows "refuses". A sanity check that the levers act, not a benchmark: the tracks,
their splits and their ceilings are chosen elsewhere.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import warnings
from collections.abc import Sequence
from typing import Any

BASE: dict[str, Any] = {"n_robots": 12, "body": "circle", "body_radius_m": 2.0, "max_speed_mps": 0.2, "tick_s": 0.1,
                        "period_ticks": 5, "delta_rad": 0.1}
IDEAL_RAD = 2 * math.pi / 12
LEVERS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    # name: (the base's changes, the lever's fields)
    "sparse sensing": ({"k_hops": 1, "message_loss_prob": 0.3},
                       {"sensing_range_rad": 0.8 * IDEAL_RAD, "sensing_windows_s": ((0.0, 20.0),)}),
    "hidden draws": ({}, {"draw": {"n_robots": (8, 24), "period_ticks": (3, 8), "max_speed_mps": (0.1, 0.3),
                                   "delta_rad": (0.05, 0.2)}}),
    "adversaries": ({}, {"adversary_share": (0.1, 0.25)}),
    "sensor bias": ({}, {"sensor_bias_rad": 0.05}),
    "heterogeneity": ({"period_max_ticks": 5}, {"speed_factor_range": (0.3, 1.0), "period_max_ticks": 12}),
}
POLICIES = ("midpoint", "heavyball", "tuned_precision")


def _row(policy: str, fields: dict[str, Any], seeds: Sequence[int]) -> str:
    from swarm_env.config import EnvConfig
    from swarm_env.evaluation.harness import run_episodes

    try:
        recs = run_episodes(policy, EnvConfig.from_kwargs(fields), list(seeds))
    except ValueError as err:
        if "window" in str(err):
            return "refuses"
        raise
    reached = [r for r in recs if r["reached_goal"]]
    ratios = [r["time_to_goal_over_lower_bound"] for r in reached if r["time_to_goal_over_lower_bound"] is not None]
    ratio = statistics.median(ratios) if ratios else math.nan
    goal = statistics.mean(r["goal_rate"] for r in recs)
    return f"{len(reached) / len(recs):.2f} / {goal:.2f} / {ratio:.2f}"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.levers_check", description=(__doc__ or "").split("\n")[0])
    p.add_argument("--episodes", type=int, default=8, help="episodes per row and setting")
    p.add_argument("--episode-s", type=float, default=40.0, help="episode length, seconds")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    from swarm_env.evaluation.scenarios import episode_seed

    seeds = [episode_seed(args.seed, k) for k in range(args.episodes)]
    warnings.simplefilter("ignore")
    print(f"{args.episodes} episodes of {args.episode_s:g} s per cell: reached G / mean share of ticks in G / "
          "median time to G / lower bound")
    print("| lever | rule | base | lever on |")
    print("|---|---|---|---|")
    for name, (base, lever) in LEVERS.items():
        off = {**BASE, "episode_s": args.episode_s, **base}
        for policy in POLICIES:
            print(f"| {name} | {policy} | {_row(policy, off, seeds)} | {_row(policy, {**off, **lever}, seeds)} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
