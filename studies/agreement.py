"""Do the two backends agree? Algorithm 2's time to goal from the same initial state, kinematic vs pymunk.

    python -m studies.agreement                      # the table quoted in docs/physics.md
    python -m studies.agreement --seeds 20 --n 6 8 10 --delta 0.3 0.3 0.4

Each row: one body, group size n, goal slack delta and seed. Both backends start from the same angles (robots
bunched in an arc, ``clustered_angles``: far from the goal, so that the time to goal is long and means something),
the same periods and phases (the same seed), and run the registered ``alg2`` policy (psi = 0.2 rad) until the goal
state or ``max_s``. The summary counts the seeds where both reach the goal and gives the relative difference of
their times, and counts the seeds where only one of them does (Algorithm 2 can stop short of the goal for good:
docs/paper.md, "Properties of the algorithms"; which side of that knife edge a run lands on depends on millimetres).
"""

from __future__ import annotations

import argparse
import math
import statistics
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from swarm_env.config import EnvConfig, as_config
from swarm_env.ring import TWO_PI
from swarm_env.rollout import Phase, rollout


def clustered_angles(n: int, seed: int, sep_rad: float, width_rad: float = 1.5) -> np.ndarray:
    """n angles bunched in an arc: consecutive ones ``sep_rad`` apart plus a random share of ``width_rad`` (rad)."""
    rng = np.random.default_rng(seed)
    u = np.sort(rng.uniform(0.0, width_rad, n))
    return np.mod(u + sep_rad * np.arange(n) + rng.uniform(0.0, TWO_PI), TWO_PI)


def time_to_goal_s(
    backend: str, config: EnvConfig, angles: np.ndarray, seed: int, policy: str = "alg2", max_s: float = 60.0,
    **policy_kwargs: Any,
) -> float:
    """Seconds until the goal state G(delta) from ``angles`` with ``policy`` on ``backend`` (NaN if not by max_s)."""
    from swarm_env.core import make_core
    from swarm_env.policies import make_policy

    core = make_core(config, backend=backend)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Table 1's psi sits on the paper's bound: a documented ThresholdWarning
        pol = make_policy(policy, core.config, **policy_kwargs)
    core.reset(seed=seed, options={"angles": angles})
    reached = lambda c: not math.isnan(c.episode.time_to_goal_s[0])  # noqa: E731
    rollout(core, pol, [Phase(round(max_s / core.config.tick_s))], stop=reached)
    return float(core.episode.time_to_goal_s[0])


def compare(
    body: str, n: int, delta_rad: float, seeds: Sequence[int], max_s: float = 60.0, **config: Any
) -> list[dict[str, Any]]:
    """One row per seed: both backends' time to goal from the same clustered start (see the module docstring)."""
    cfg = as_config(n_robots=n, body=body, delta_rad=delta_rad, **config)
    sep = 1.2 * cfg.min_separation_rad
    rows = []
    for seed in seeds:
        ang = clustered_angles(n, seed, sep)
        kin = time_to_goal_s("kinematic", cfg, ang, seed, max_s=max_s, psi_rad=0.2)
        phy = time_to_goal_s("pymunk", cfg, ang, seed, max_s=max_s, psi_rad=0.2)
        rel = (phy - kin) / kin if math.isfinite(kin) and math.isfinite(phy) and kin > 0 else math.nan
        rows.append({"body": body, "n": n, "delta_rad": delta_rad, "seed": seed, "kinematic_s": kin,
                     "pymunk_s": phy, "rel_diff": rel})
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bodies", nargs="+", default=["circle", "square"])
    parser.add_argument("--n", nargs="+", type=int, default=[6, 8, 10])
    parser.add_argument("--delta", nargs="+", type=float, default=[0.3, 0.3, 0.4], help="one per --n")
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--max-s", type=float, default=60.0)
    args = parser.parse_args(argv)
    if len(args.delta) != len(args.n):
        parser.error("give one --delta per --n")
    print("Algorithm 2 (psi = 0.2 rad), time to goal in s, kinematic / pymunk, same clustered start per seed")
    print(f"{'body':<8} {'n':>3} {'delta':>6}  {'both':>4} {'median diff':>11} {'max |diff|':>10} {'one only':>8}  "
          "per seed")
    for body in args.bodies:
        for n, delta in zip(args.n, args.delta):
            rows = compare(body, n, delta, range(args.seeds), max_s=args.max_s)
            both = [r["rel_diff"] for r in rows if math.isfinite(r["rel_diff"])]
            one = sum(math.isfinite(r["kinematic_s"]) != math.isfinite(r["pymunk_s"]) for r in rows)
            med = f"{100 * statistics.median(both):+.1f} %" if both else "-"
            worst = f"{100 * max(map(abs, both)):.1f} %" if both else "-"
            cells = " ".join(f"{r['kinematic_s']:.1f}/{r['pymunk_s']:.1f}" for r in rows)
            print(f"{body:<8} {n:>3} {delta:>6.2f}  {len(both):>4} {med:>11} {worst:>10} {one:>8}  {cells}")


if __name__ == "__main__":
    main()
