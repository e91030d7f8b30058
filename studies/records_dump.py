"""Dump the episode records of a set of policies on one variant of a set of scenarios, to compare two checkouts.

    python -m studies.records_dump out.json                       # the default cases
    python -m studies.records_dump out.json --policies midpoint,oracle --seeds 0 1 2
    python -m studies.records_dump --compare a.json b.json         # prints the cases that differ; exit 1 if any
    python -m studies.records_dump trace.json --trace --scenarios sparse-train-v3,bias-test-v3

``--trace`` dumps, instead of records, a digest of every tick's observations, rewards and global state of every
variant of the scenarios, stepped with seeded random actions (no policy): the check that a refactor changes what a
robot observes and earns, tick by tick, on configs no policy of the default cases reaches.

A refactor that must leave the simulation unchanged is checked by running the dump on both checkouts and
comparing the files: the records are compared exactly (every field, floats included). Each case is the first
variant of a scenario, its episode cut to ``--episode-s`` seconds, run with ``run_episodes`` through the
scenario's own plan (transport on the pymunk backend included). Variants with more than ``--max-slots`` slots are
skipped (alg1's whole-ring view grows as slots squared).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from swarm_env.io import atomic_write_text

SCENARIOS = ("churn-v0", "failures-v0", "polygons-v0", "realism-v0", "transport-v0", "precision-train-v1",
             "scale-train-v1", "bodies-train-v2", "resilience-train-v2", "realism-train-v2",
             "transport-train-square8-v2")
POLICIES = ("midpoint", "alg1", "alg2", "oracle", "random", "faultaware", "filtered", "ppo", "ppo_switching")


def dump(scenarios: Sequence[str], policies: Sequence[str], seeds: Sequence[int], episode_s: float,
         max_slots: int) -> dict[str, object]:
    """``"scenario|variant|policy"`` -> its records (or ``"error: ..."`` where the run raised)."""
    from swarm_env.evaluation.harness import episode_plan, run_episodes
    from swarm_env.evaluation.scenarios import get_scenario

    out: dict[str, object] = {}
    for sid in scenarios:
        sc = get_scenario(sid)
        label, cfg = next(iter(sc.configs()))
        if cfg.n_slots > max_slots:
            continue
        cfg = cfg.replace(episode_s=min(cfg.episode_s, episode_s))
        for pol in policies:
            try:
                out[f"{sid}|{label}|{pol}"] = run_episodes(pol, cfg, list(seeds), plan=episode_plan(sc.transport))
            except Exception as err:  # noqa: BLE001  (a case that raises on one side and not the other is a difference)
                out[f"{sid}|{label}|{pol}"] = f"error: {type(err).__name__}: {err}"[:300]
    return out


def trace(scenarios: Sequence[str], seeds: Sequence[int], ticks: int) -> dict[str, object]:
    """``"scenario|variant|seed"`` -> the SHA-256 of its observations, rewards and global states over ``ticks``
    ticks of seeded random actions, from the core of the seed's episode (``config.resolve(seed)``)."""
    import hashlib

    import numpy as np

    if ticks < 1:
        raise ValueError(f"ticks must be >= 1, got {ticks}")

    from swarm_env.core import make_core
    from swarm_env.evaluation.scenarios import get_scenario

    out: dict[str, object] = {}
    for sid in scenarios:
        for label, cfg in get_scenario(sid).configs():
            for seed in seeds:
                core = make_core(cfg.resolve(seed), 2)
                core.reset(seed=seed)
                rng = np.random.default_rng(seed)
                h = hashlib.sha256()
                for _ in range(ticks):
                    for arr in (core.observe(), core.rewards(), core.state()):
                        h.update(np.ascontiguousarray(arr).tobytes())
                    core.step(rng.uniform(-1.0, 1.0, (core.B, core.N)))
                h.update(np.ascontiguousarray(core.angle_rad).tobytes())
                out[f"{sid}|{label}|{seed}"] = h.hexdigest()
    return out


def compare(a: dict[str, object], b: dict[str, object]) -> list[str]:
    """The cases whose records differ, or that only one side has."""
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.records_dump", description=(__doc__ or "").split("\n")[0])
    p.add_argument("out", nargs="?", type=Path, help="JSON file to write")
    p.add_argument("--compare", nargs=2, type=Path, metavar=("A", "B"), help="compare two dumps instead")
    p.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated scenario ids")
    p.add_argument("--policies", default=",".join(POLICIES), help="comma-separated policy names")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--episode-s", type=float, default=12.0, help="longest episode, seconds")
    p.add_argument("--trace", action="store_true", help="dump per-tick observations, rewards and states instead")
    p.add_argument("--ticks", type=int, default=300, help="with --trace: ticks per case")
    p.add_argument("--max-slots", type=int, default=40, help="skip variants with more robot slots")
    args = p.parse_args(argv)
    if args.compare:
        a, b = (json.loads(f.read_text()) for f in args.compare)
        diff = compare(a, b)
        n = sum(len(v) for v in a.values() if isinstance(v, list))
        what = f"{n} records" if n else "tick-by-tick digests"
        print(f"{len(a)} cases, {what} in {args.compare[0]}; {len(diff)} differ" + (": " if diff else ""))
        for k in diff:
            print(f"  {k}")
        return 1 if diff else 0
    if args.out is None:
        p.error("give an output file, or --compare A B")
    warnings.simplefilter("ignore")  # Algorithm 2's documented ThresholdWarning, once per case
    if args.trace:
        data = trace(args.scenarios.split(","), args.seeds, args.ticks)
        atomic_write_text(args.out, json.dumps(data, sort_keys=True) + "\n")
        print(f"{len(data)} cases -> {args.out}")
        return 0
    data = dump(args.scenarios.split(","), args.policies.split(","), args.seeds, args.episode_s, args.max_slots)
    atomic_write_text(args.out, json.dumps(data, sort_keys=True, default=str) + "\n")
    print(f"{len(data)} cases -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
