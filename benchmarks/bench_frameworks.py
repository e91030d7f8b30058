"""What the framework wrappers cost per step, next to the raw PettingZoo env, with full and lean infos.

    python benchmarks/bench_frameworks.py              # 5 alternating rounds
    python benchmarks/bench_frameworks.py --quick      # smoke run: 3 short rounds
    .venv-benchmarl/bin/python benchmarks/bench_frameworks.py   # adds BenchMARL's env (its own venv)

Every workload steps the same fixed-roster env (8 robots and 2 spare slots, a crash and a join early on) with
zero actions; the wrappers are driven by ``rollout(steps, break_when_any_done=False)`` with TorchRL's random
policy replaced by a fixed action. Rows, each a ratio of seconds per step to the raw env's with full infos,
measured within each round (median over rounds, with the range):

- ``raw, lean infos``: ``swarm_env.make(..., fixed_roster=True, infos="lean")`` stepped with a dict of actions;
- ``TorchRL PettingZooWrapper, full infos``: TorchRL's wrapper over the env with every metric as an info;
- ``TorchRL torchrl_env (lean infos, mask)``: ``swarm_env.integrations.torchrl.torchrl_env``;
- ``BenchMARL task env (lean infos)``: the env ``SwarmTask.STRUCTURE_FORMING`` builds, when benchmarl is installed.
"""

from __future__ import annotations

import os

os.environ.update({v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")})

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

CONFIG = {"n_robots": 8, "n_spare": 2, "fault_events": ((0.5, "crash", 1), (1.0, "join", 8)), "max_cycles": 100_000}


def raw_stepper(infos: str) -> Callable[[int], None]:
    import swarm_env

    env = swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, infos=infos, seed=0, **CONFIG)
    env.reset(seed=0)
    acts = {a: np.zeros(1, np.float32) for a in env.possible_agents}

    def run(steps: int) -> None:
        for _ in range(steps):
            env.step(acts)

    return run


def torchrl_stepper(env) -> Callable[[int], None]:
    import torch

    zero = env.full_action_spec.zero()

    def policy(td):
        return td.update(zero)

    env.set_seed(0)
    torch.set_num_threads(1)

    def run(steps: int) -> None:
        env.rollout(steps, policy=policy, break_when_any_done=False)

    return run


def workloads() -> dict[str, Callable[[int], None]]:
    import swarm_env

    out = {"raw, full infos": raw_stepper("full"), "raw, lean infos": raw_stepper("lean")}
    try:
        from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    except ImportError:
        return out
    from swarm_env.integrations.torchrl import torchrl_env

    full = PettingZooWrapper(env=swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, seed=0, **CONFIG),
                             return_state=True)
    out["TorchRL PettingZooWrapper, full infos"] = torchrl_stepper(full)
    out["TorchRL torchrl_env (lean infos, mask)"] = torchrl_stepper(torchrl_env(seed=0, **CONFIG))
    try:
        from swarm_env.integrations.benchmarl import SwarmTask
    except ImportError:
        return out
    task = SwarmTask.STRUCTURE_FORMING.get_task(dict(CONFIG))
    out["BenchMARL task env (lean infos)"] = torchrl_stepper(task.get_env_fun(1, True, 0, "cpu")())
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=None, help="alternating rounds (default 5; 3 with --quick)")
    p.add_argument("--chunk-s", type=float, default=None, help="seconds per workload and round (default 0.5)")
    p.add_argument("--quick", action="store_true", help="smoke run: 3 rounds of 0.1 s")
    args = p.parse_args(argv)
    rounds = args.rounds or (3 if args.quick else 5)
    chunk_s = args.chunk_s or (0.1 if args.quick else 0.5)
    loads = workloads()
    steps = {}
    for name, run in loads.items():  # warm up (numba, first resets) and size each chunk
        run(20)
        t = time.perf_counter()
        run(50)
        steps[name] = max(20, round(chunk_s * 50 / (time.perf_counter() - t)))
    per_step: dict[str, list[float]] = {name: [] for name in loads}
    names = list(loads)
    for r in range(rounds):
        for name in names if r % 2 == 0 else names[::-1]:
            t = time.perf_counter()
            loads[name](steps[name])
            per_step[name].append((time.perf_counter() - t) / steps[name])
    base = per_step["raw, full infos"]
    print(f"{'workload':40s} {'us/step':>9s} {'x raw (median)':>15s} {'range':>14s}")
    for name in names:
        ratios = [a / b for a, b in zip(per_step[name], base)]
        us = statistics.median(per_step[name]) * 1e6
        print(f"{name:40s} {us:9.0f} {statistics.median(ratios):15.2f} {min(ratios):6.2f} - {max(ratios):5.2f}")
    print(f"({rounds} rounds; 8 robots + 2 spare slots, fixed roster; load average {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
