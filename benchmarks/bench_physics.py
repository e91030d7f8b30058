"""Speed of the pymunk backend beside the kinematic one, n = 20 robots, measured side by side on one core.

    python benchmarks/bench_physics.py            # 7 alternating rounds, ~0.4 s per measurement and round
    python benchmarks/bench_physics.py --quick    # smoke run: 3 short rounds
    python benchmarks/bench_physics.py --json out.json --check

Rows (env-steps/s: one environment advanced one 0.1 s tick):

- ``Core.step B=1``: ``make_core(n_robots=20, backend=...)``, ``core.step(actions)`` with random actions in [-1, 1]
  from a pre-drawn pool (every robot plans at its own period and phase, robots collide often: a hard case for
  contacts);
- ``Core.step B=16``: the same with 16 environments per core (the batched view a trainer or evaluator uses);
- ``PettingZoo n=20``: ``swarm_env.parallel_env(n_robots=20, backend=...)``, a dict of actions per step, ``reset()``
  when the episode ends.

Every round runs every workload once, in an order that reverses from round to round, so the two backends are
measured seconds apart under the same load; the table shows the median rate over rounds of each backend and the
median of the per-round ratios kinematic / pymunk. The target is >= 2000 env-steps/s for the pymunk
backend at n = 20 on one core (checked on both Core.step rows).
"""

from __future__ import annotations

import os

# One core: the target is per core (set before numpy / numba load).
os.environ.update({v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")})

import argparse
import datetime
import platform
import statistics
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import timing  # noqa: E402
from benchmarks.timing import Workload  # noqa: E402

N_ROBOTS = 20
TARGET_ENV_STEPS = 2000.0
POOL = 64  # pre-drawn action sets cycled through: sampling is not timed
SEED = 0
BACKENDS = ("kinematic", "pymunk")


def core_workload(backend: str, batch: int) -> Workload:
    from swarm_env.core import make_core

    core = make_core(n_robots=N_ROBOTS, backend=backend, batch_size=batch)
    core.reset(seed=SEED)
    pool = np.random.default_rng(SEED).uniform(-1.0, 1.0, (POOL, batch, N_ROBOTS))
    state = {"k": 0}

    def run(k: int) -> int:
        j = state["k"]
        for s in range(k):
            core.step(pool[(j + s) % POOL])
        state["k"] = j + k
        return k * batch

    return Workload(f"Core.step B={batch}", "env-steps/s", run, group=backend)


def pettingzoo_workload(backend: str) -> Workload:
    import swarm_env

    env = swarm_env.parallel_env(n_robots=N_ROBOTS, backend=backend)
    env.reset(seed=SEED)
    rng = np.random.default_rng(SEED)
    pool = [{a: rng.uniform(-1.0, 1.0, 1).astype(np.float32) for a in env.possible_agents} for _ in range(POOL)]
    state = {"k": 0}

    def run(k: int) -> int:
        j = state["k"]
        for s in range(k):
            if not env.agents:
                env.reset()
            acts = pool[(j + s) % POOL]
            env.step({a: acts[a] for a in env.agents})
        state["k"] = j + k
        return k

    return Workload(f"PettingZoo n={N_ROBOTS}", "env-steps/s", run, group=backend)


def calibrate(w: Workload, chunk_s: float) -> None:
    """Warm up (numba compilation, first contacts) and pick a step count lasting about ``chunk_s``."""
    timing.calibrate(w, chunk_s, warmup=20, first=10, factor=4, long_s=0.05, most=1_000_000)


def versions() -> dict[str, str]:
    return {"python": sys.version.split()[0], "platform": platform.platform(), "machine": platform.machine(),
            **timing.package_versions(("numpy", "numba", "pymunk", "pettingzoo"), missing="missing")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=None, help="alternating rounds (default 7; 3 with --quick)")
    parser.add_argument("--chunk-s", type=float, default=None, help="seconds per measurement (default 0.4)")
    parser.add_argument("--quick", action="store_true", help="smoke run: 3 rounds of 0.05 s")
    parser.add_argument("--json", type=Path, default=None, help="also write every round's rates here")
    parser.add_argument("--check", action="store_true", help="exit status 1 if the target fails")
    args = parser.parse_args(argv)
    rounds = args.rounds or (3 if args.quick else 7)
    chunk_s = args.chunk_s or (0.05 if args.quick else 0.4)
    warnings.simplefilter("ignore")

    workloads = []
    for backend in BACKENDS:
        workloads += [core_workload(backend, 1), core_workload(backend, 16), pettingzoo_workload(backend)]
    for w in workloads:
        calibrate(w, chunk_s)
    for r in range(rounds):
        for w in workloads if r % 2 == 0 else workloads[::-1]:
            timing.measure(w)

    rows = list(dict.fromkeys(w.name for w in workloads))
    by = {(w.name, w.group): w for w in workloads}
    print(f"swarm_env physics benchmark: n = {N_ROBOTS} robots, {rounds} rounds x ~{chunk_s:g} s, one thread")
    print(f"{'row':<17} {'kinematic':>10} {'pymunk [range over rounds]':>28} {'kinematic/pymunk':>22}  target")
    print(f"{'':<17} {'env-steps/s (medians)':>39}")
    ok_all = True
    results = []
    for row in rows:
        kin, phy = by[(row, "kinematic")], by[(row, "pymunk")]
        ratios = [a / b for a, b in zip(kin.rates, phy.rates)]
        med_k, med_p, med_r = statistics.median(kin.rates), statistics.median(phy.rates), statistics.median(ratios)
        checked = row.startswith("Core.step")
        ok = med_p >= TARGET_ENV_STEPS
        if checked:
            ok_all &= ok
        verdict = ("PASS" if ok else "FAIL") + f" (>= {TARGET_ENV_STEPS:.0f})" if checked else "info"
        span = f"[{min(phy.rates):,.0f}-{max(phy.rates):,.0f}]"
        rspan = f"[{min(ratios):.1f}-{max(ratios):.1f}]"
        print(f"{row:<17} {med_k:>10,.0f} {med_p:>10,.0f} {span:>17} {med_r:>8.1f}x {rspan:>13}  {verdict}")
        results.append(
            {
                "row": row,
                "kinematic_rates": kin.rates,
                "pymunk_rates": phy.rates,
                "median_kinematic": med_k,
                "median_pymunk": med_p,
                "median_ratio": med_r,
                "target": TARGET_ENV_STEPS if checked else None,
                "pass": ok if checked else None,
            }
        )
    if args.json:
        doc = {
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "command": " ".join([Path(sys.argv[0]).name, *(argv if argv is not None else sys.argv[1:])]),
            "rounds": rounds,
            "chunk_s": chunk_s,
            "n_robots": N_ROBOTS,
            "versions": versions(),
            "results": results,
        }
        from swarm_env.io import atomic_write_json

        atomic_write_json(args.json, doc, indent=2)
        print(f"wrote {args.json}")
    return 0 if (ok_all or not args.check) else 1


if __name__ == "__main__":
    sys.exit(main())
