"""The cost of the process boundary: a submitted policy in its own process against the same policy in-process.

    python benchmarks/bench_isolation.py            # 5 alternating rounds
    python benchmarks/bench_isolation.py --quick    # 3 short rounds
    python benchmarks/bench_isolation.py --json out.json

A *submitted copy* is a ``package.module:Attr`` class in a temporary package that builds the built-in policy (a
subclass of ``LearnedPolicy`` for ``ppo``, of ``MidpointPolicy`` for ``midpoint``): the harness runs it in a worker
process (``swarm_env.evaluation.isolation``), trading each tick's batch of observations for its actions through
shared memory, one exchange per tick for every environment of the batch. Both sides run the same episodes through
``swarm_env.evaluation.harness.run_episodes`` (the records are compared: they must be equal), the worker already
started (its start, once per policy and evaluating process, is timed apart). Each round runs both sides one after
the other, in an order that reverses every round; the ratio is the median over rounds of (submitted time) /
(in-process time). The machine is shared and noisy: absolute times are printed only for orientation.

Workloads, at the batch sizes the boards use (the episodes of one variant in one batch):

- ``ppo`` on precision-test-v2's two variants, 12 episodes each (B = 12, N = 15 and N = 60): the target is <= 1.25x;
- ``midpoint`` on the small batch, and on a large batch (B = 64, N = 60): a cheap rule, where the exchange's fixed
  cost per tick is what the ratio shows.

The exchange costs two process wake-ups per tick. On an idle core that is tens of microseconds; on a shared machine
it is the scheduler's latency, so the script prints the load average beside the ratios.
"""

from __future__ import annotations

import os

os.environ.update({v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")})

import argparse
import json
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

warnings.simplefilter("ignore")

COPIES = '''
from swarm_env.agents.learned import LearnedPolicy
from swarm_env.baselines.paper import MidpointPolicy


class Ppo(LearnedPolicy):
    """The shipped ppo, as a submitted policy."""


class Midpoint(MidpointPolicy):
    """midpoint, as a submitted policy."""
'''

TARGET_PPO = 1.25


def workloads(quick: bool) -> list[tuple[str, str, str, int, float | None]]:
    """(label, built-in name, submitted copy, episodes, episode_s) of each workload."""
    secs = 10.0 if quick else 30.0
    return [
        ("ppo, B=12 x N=15", "ppo", "benchcopies:Ppo", 12, secs),
        ("ppo, B=12 x N=60", "ppo", "benchcopies:Ppo", 12, secs),
        ("midpoint, B=12 x N=15", "midpoint", "benchcopies:Midpoint", 12, secs),
        ("midpoint, B=64 x N=60", "midpoint", "benchcopies:Midpoint", 64, secs),
    ]


def config_of(label: str, episode_s: float | None):
    from swarm_env.evaluation.scenarios import get_scenario

    cfg = dict(get_scenario("precision-test-v2").configs())["n60" if "N=60" in label else "n15"]
    return cfg if episode_s is None else cfg.replace(episode_s=episode_s)


def timed(policy: str, cfg, seeds: list[int]) -> tuple[float, list]:
    from swarm_env.evaluation.harness import run_episodes

    t = time.perf_counter()
    recs = run_episodes(policy, cfg, seeds)
    return time.perf_counter() - t, recs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=None, help="alternating rounds (default 5; 3 with --quick)")
    ap.add_argument("--quick", action="store_true", help="3 rounds of 10 s episodes (a smoke run)")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file (atomically)")
    args = ap.parse_args(argv)
    rounds = args.rounds or (3 if args.quick else 5)
    folder = Path(tempfile.mkdtemp(prefix="bench_isolation_"))
    (folder / "benchcopies.py").write_text(COPIES)
    sys.path.insert(0, str(folder))
    from swarm_env.evaluation import isolation

    out: dict[str, dict] = {}
    for label, builtin, copy, episodes, secs in workloads(args.quick):
        cfg = config_of(label, secs)
        seeds = list(range(episodes))
        t0 = time.perf_counter()
        isolation.declared(copy)  # start the worker: once per policy and evaluating process
        start_s = time.perf_counter() - t0
        timed(builtin, cfg, seeds[:1])  # warm up (numba, torch, the checkpoint)
        timed(copy, cfg, seeds[:1])
        ratios, times = [], []
        for r in range(rounds):
            order = [(builtin, "in"), (copy, "out")]
            got = {}
            for name, side in order if r % 2 == 0 else order[::-1]:
                got[side] = timed(name, cfg, seeds)
            strip = [[{k: v for k, v in x.items() if k != "policy"} for x in got[s][1]] for s in ("in", "out")]
            if strip[0] != strip[1]:
                raise SystemExit(f"{label}: the submitted copy's records differ from the built-in's")
            ratios.append(got["out"][0] / got["in"][0])
            times.append((got["in"][0], got["out"][0]))
        ticks = cfg.max_ticks
        med = statistics.median(ratios)
        out[label] = {"ratio_median": med, "ratios": ratios, "times_s": times, "ticks": ticks,
                      "worker_start_s": start_s, "exchange_overhead_us_per_tick": 1e6 * statistics.median(
                          [(b - a) / ticks for a, b in times])}
        verdict = ""
        if builtin == "ppo":
            verdict = f"  target <= {TARGET_PPO}x: {'PASS' if med <= TARGET_PPO else 'FAIL'}"
        inside, extra = statistics.median(t for t, _ in times), out[label]["exchange_overhead_us_per_tick"]
        print(f"{label:24s} submitted / in-process {med:.3f}x (range {min(ratios):.3f}-{max(ratios):.3f}; in-process "
              f"{inside:.2f} s for {ticks} ticks, {extra:.0f} us of exchange per tick; worker start {start_s:.1f} s)"
              f"{verdict}", flush=True)
    load = os.getloadavg()
    print(f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} CPUs", flush=True)
    isolation.shutdown_workers()
    if args.json:
        from swarm_env.io import atomic_write_text

        atomic_write_text(args.json, json.dumps({"rounds": rounds, "quick": args.quick, "load_average": load,
                                                   "results": out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
