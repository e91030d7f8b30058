"""Check a learned policy against the v0 targets on fixed seeds, beside Algorithm 2 and the midpoint rule.

    python -m swarm_env.train.targets [--policy ppo_switching | --checkpoint agents/checkpoints/ppo_default.zip]
                                      [--seeds 100] [--json FILE]

Every scenario runs the Table 1 defaults (``EnvConfig()``: 60 s episodes, delta 0.2 rad) with seeds 0 .. seeds-1,
in one batch of the core per policy (``swarm_env.train.evaluate``); three of them are the suite's own scenarios,
referred to by id. Targets:

- ``n10``, ``n20`` (``paper-n10-v0``, ``paper-n20-v0``: random starts): success rate >= alg2's and >= midpoint's;
  median time to goal over all episodes <= midpoint's;
- ``crash12`` (``failures-v0``: theta = 2*pi/3, n = 12, crash_rate_hz 0.05, min_live_robots 6): safe rate >= alg2's;
- ``n39``, ``n100`` (robot_radius_m 0.02 so that 100 fit; the policy never saw n > 20): success >= midpoint's.

Prints one row per (scenario, policy) and PASS/FAIL per target; exit status 1 if one fails.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Sequence

import swarm_env
from swarm_env.io import atomic_write_json
from swarm_env.policies import policy_spec
from swarm_env.train.evaluate import eval_configs, evaluate, format_metrics

SCENARIOS: list[dict] = [
    {"name": "n10", "scenario": "paper-n10-v0"},
    {"name": "n20", "scenario": "paper-n20-v0"},
    {"name": "crash12", "scenario": "failures-v0"},
    {"name": "n39", "n_robots": 39, "robot_radius_m": 0.02},
    {"name": "n100", "n_robots": 100, "robot_radius_m": 0.02},
]
"""Evaluation entries (``swarm_env.train.evaluate.eval_configs``)."""

# (scenario, metric, other policy, "ge" = ours >= theirs, "le" = ours <= theirs)
TARGETS = [
    ("n10", "success_rate", "alg2", "ge"),
    ("n10", "success_rate", "midpoint", "ge"),
    ("n10", "time_to_goal_median_all_s", "midpoint", "le"),
    ("n20", "success_rate", "alg2", "ge"),
    ("n20", "success_rate", "midpoint", "ge"),
    ("n20", "time_to_goal_median_all_s", "midpoint", "le"),
    ("crash12", "safe_rate", "alg2", "ge"),
    ("n39", "success_rate", "midpoint", "ge"),
    ("n100", "success_rate", "midpoint", "ge"),
]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_env.train.targets", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default="ppo",
                   help="the registered learned policy to check (default: the shipped ppo; e.g. ppo_switching)")
    p.add_argument("--checkpoint", default=None, help="checkpoint zip to load instead of the policy's own")
    p.add_argument("--seeds", type=int, default=100, help="episodes per scenario: seeds 0 .. seeds-1")
    p.add_argument("--json", default=None, help="also write every metric to this JSON file")
    args = p.parse_args(argv)
    ours_name = args.policy
    if ours_name in ("alg2", "midpoint") or policy_spec(ours_name) is None:
        p.error(f"--policy {ours_name!r}: name a registered policy other than alg2 and midpoint (`swarm-env "
                "policies`), e.g. ppo_switching")
    seeds = list(range(args.seeds))
    width = max(9, len(ours_name))
    results: dict[str, dict[str, dict[str, float]]] = {}
    for name, cfg in eval_configs(SCENARIOS).items():
        results[name] = {}
        for pol_name in (ours_name, "alg2", "midpoint"):
            kwargs = {"checkpoint": args.checkpoint} if pol_name == ours_name and args.checkpoint else {}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # Alg2's ThresholdWarning at Table 1 values (docs/paper.md, slip 4)
                policy = swarm_env.make_policy(pol_name, cfg, **kwargs)
            t = time.perf_counter()
            m = evaluate(policy, cfg, seeds)
            results[name][pol_name] = m
            print(f"{name:<8} {pol_name:<{width}} {format_metrics(m)}   ({time.perf_counter() - t:.1f} s)", flush=True)
    ok = True
    print()
    for scen, metric, other, how in TARGETS:
        ours, theirs = results[scen][ours_name][metric], results[scen][other][metric]
        passed = ours >= theirs if how == "ge" else ours <= theirs
        ok &= passed
        sign = ">=" if how == "ge" else "<="
        verdict = "PASS" if passed else "FAIL"
        print(f"{verdict}  {scen:<8} {metric:<26} {ours_name} {ours:.4g} {sign} {other} {theirs:.4g}")
    if args.json:
        atomic_write_json(args.json, {"seeds": args.seeds, "results": results}, indent=2)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
