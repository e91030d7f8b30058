"""The cost of the process boundary: a submitted policy in its own process against the same policy in-process.

    python benchmarks/bench_isolation.py            # 5 alternating rounds
    python benchmarks/bench_isolation.py --quick    # 3 short rounds
    python benchmarks/bench_isolation.py --json out.json

A *submitted copy* is a ``package.module:Attr`` class in a temporary package that builds the built-in policy (a
subclass of ``LearnedPolicy`` for ``ppo``, of ``MidpointPolicy`` for ``midpoint``): the harness runs it in a worker
process (``swarm_env.evaluation.isolation``), trading each tick's batch of observations for its actions through
shared memory, one exchange per tick for every environment of the batch (a byte each way on a socket wakes the other
side; the batch's shape travels in the block's header). Both sides run the same episodes through
``swarm_env.evaluation.harness.run_episodes`` (the records are compared: they must be equal), the worker already
started (its start, once per policy and evaluating process, is timed apart). Each round runs both sides one after
the other, in an order that reverses every round; the ratios are medians over rounds of submitted / in-process:
*wall*, the elapsed time, and *CPU*, the CPU seconds of the evaluating process plus those of the worker
(``/proc/PID/stat``). The machine is shared and noisy: absolute times are printed only for orientation.

Workloads, at the batch sizes the boards use (the episodes of one variant in one batch):

- ``ppo`` on precision-test-v2's two variants, 12 episodes each (B = 12, N = 15 and N = 60): the target is <= 1.25x;
- ``midpoint`` on the small batch, and on a large batch (B = 64, N = 60): a cheap rule, where the exchange's fixed
  cost per tick is what the ratio shows.

The exchange costs two process wake-ups per tick. On an idle core that is tens of microseconds of CPU; on a loaded
machine the wall time adds the scheduler's latency at each wake-up (the worker and the evaluating process each wait
for a CPU again), which the CPU ratio does not count: the script prints the load average beside the ratios.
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


class Zeros:
    """Returns zeros: what the exchange alone costs."""

    def __init__(self, config):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        import numpy as np

        return np.zeros(len(observation), dtype=np.float32), state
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


def cpu_s(pid: int | None = None) -> float:
    """CPU seconds (user + system) used so far by this process (every thread), or by process ``pid``."""
    if pid is None:
        import resource

        use = resource.getrusage(resource.RUSAGE_SELF)
        return use.ru_utime + use.ru_stime
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def timed(policy: str, cfg, seeds: list[int]) -> tuple[float, float, list]:
    """(wall seconds, CPU seconds of this process and of the policy's worker, records) of one batch."""
    from swarm_env.evaluation import isolation
    from swarm_env.evaluation.harness import run_episodes

    worker = isolation._WORKERS.get(policy)
    pid = worker.proc.pid if worker is not None else None
    c0, w0 = cpu_s(), (cpu_s(pid) if pid else 0.0)
    t = time.perf_counter()
    recs = run_episodes(policy, cfg, seeds)
    wall = time.perf_counter() - t
    cpu = cpu_s() - c0 + ((cpu_s(pid) - w0) if pid else 0.0)
    return wall, cpu, recs


def exchange_alone(isolation, calls: int) -> dict[str, float]:
    """Per call of a policy that returns zeros on a (180, obs_dim) batch: wall time, and the CPU time of the
    evaluating process and of the worker, microseconds."""
    import numpy as np

    cfg = config_of("B=12 x N=15", None)
    pol = isolation.isolated_policy("benchcopies:Zeros", cfg)
    pid = pol.worker.proc.pid
    obs = np.zeros((12 * cfg.n_slots, 16), dtype=np.float32)
    for _ in range(50):
        pol.predict(obs)
    c0, w0, t = cpu_s(), cpu_s(pid), time.perf_counter()
    for _ in range(calls):
        pol.predict(obs)
    res = {"wall_us": 1e6 * (time.perf_counter() - t) / calls, "evaluator_cpu_us": 1e6 * (cpu_s() - c0) / calls,
           "worker_cpu_us": 1e6 * (cpu_s(pid) - w0) / calls}
    print(f"{'exchange alone':24s} {res['wall_us']:.0f} us of wall time a call, {res['evaluator_cpu_us']:.0f} us of "
          f"the evaluating process's CPU, {res['worker_cpu_us']:.0f} us of the worker's ({calls} calls)", flush=True)
    return res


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
        ratios, cpu_ratios, times = [], [], []
        for r in range(rounds):
            order = [(builtin, "in"), (copy, "out")]
            got = {}
            for name, side in order if r % 2 == 0 else order[::-1]:
                got[side] = timed(name, cfg, seeds)
            strip = [[{k: v for k, v in x.items() if k != "policy"} for x in got[s][2]] for s in ("in", "out")]
            if strip[0] != strip[1]:
                raise SystemExit(f"{label}: the submitted copy's records differ from the built-in's")
            ratios.append(got["out"][0] / got["in"][0])
            cpu_ratios.append(got["out"][1] / got["in"][1])
            times.append((got["in"][0], got["out"][0]))
        ticks = cfg.max_ticks
        med, cpu_med = statistics.median(ratios), statistics.median(cpu_ratios)
        out[label] = {"ratio_median": med, "ratios": ratios, "cpu_ratio_median": cpu_med, "cpu_ratios": cpu_ratios,
                      "times_s": times, "ticks": ticks, "worker_start_s": start_s,
                      "exchange_overhead_us_per_tick": 1e6 * statistics.median([(b - a) / ticks for a, b in times])}
        verdict = ""
        if builtin == "ppo":
            verdict = (f"  target <= {TARGET_PPO}x: wall {'PASS' if med <= TARGET_PPO else 'FAIL'}, CPU "
                       f"{'PASS' if cpu_med <= TARGET_PPO else 'FAIL'}")
        inside, extra = statistics.median(t for t, _ in times), out[label]["exchange_overhead_us_per_tick"]
        print(f"{label:24s} submitted / in-process: wall {med:.3f}x (range {min(ratios):.3f}-{max(ratios):.3f}), "
              f"CPU {cpu_med:.3f}x (range {min(cpu_ratios):.3f}-{max(cpu_ratios):.3f}); in-process {inside:.2f} s "
              f"for {ticks} ticks, {extra:.0f} us more per tick; worker start {start_s:.1f} s{verdict}", flush=True)
    load = os.getloadavg()
    print(f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} CPUs", flush=True)
    out["exchange alone"] = exchange_alone(isolation, 500 if args.quick else 2000)
    isolation.shutdown_workers()
    if args.json:
        from swarm_env.io import atomic_write_text

        atomic_write_text(args.json, json.dumps({"rounds": rounds, "quick": args.quick, "load_average": load,
                                                   "results": out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
