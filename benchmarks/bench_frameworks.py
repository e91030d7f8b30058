"""What each framework route costs per robot-step, next to the raw batched core, and what training on it runs at.

    python benchmarks/bench_frameworks.py              # the env table: 7 alternating rounds
    python benchmarks/bench_frameworks.py --train      # and the training table (TorchRL MAPPO against SB3)
    python benchmarks/bench_frameworks.py --train-only # the training table alone
    python benchmarks/bench_frameworks.py --quick      # smoke run: 3 short rounds (with --train: 2 rounds)
    .venv-benchmarl/bin/python benchmarks/bench_frameworks.py   # adds BenchMARL's envs (its own venv)

**The env table.** Every workload steps the same config, 14 robots and 2 spare slots (16 slots; robot 1 crashes at
0.5 s, spare slot 14 joins at 1 s, no time limit within the run), with fixed actions, on one thread. Batched routes
run B = 256 environments; the per-agent routes one environment. The unit is the robot-step (one slot for one tick),
and each row is its CPU seconds per robot-step as a multiple of the raw core's, taken within each round (median over
rounds, with the range; the wall-clock ratio beside it also counts the time other processes of a shared machine
hold the core):

- ``Core.step + observe``: ``swarm_env.core.make_core(config, 256)``, ``step(actions)`` then ``observe()``;
- ``SwarmTorchEnv``: ``swarm_env.integrations.torchrl.SwarmTorchEnv(batch_size=256)``, stepped by
  ``step_and_maybe_reset`` (what TorchRL's collectors call each step);
- ``SwarmVecEnv (SB3's route)``: ``swarm_env.train.vec_env.SwarmVecEnv``, ``step(actions)``;
- ``PettingZoo env``: ``swarm_env.make(..., fixed_roster=True)`` stepped with a dict of actions (full and lean infos);
- ``TorchRL PettingZooWrapper, full infos`` and ``torchrl_env (PettingZooWrapper route)``: TorchRL's wrapper over
  the PettingZoo env, driven by ``rollout(steps, break_when_any_done=False)``;
- ``BenchMARL ...``: the envs ``SwarmTask.STRUCTURE_FORMING`` (PettingZooWrapper) and
  ``SwarmTorchTask.STRUCTURE_FORMING`` (``SwarmTorchEnv``, 256 environments) build, when benchmarl is installed.

Two checks follow the table: SwarmTorchEnv costs at most 2x the raw core, and the PettingZooWrapper route at least
20x SwarmTorchEnv, per robot-step (medians of the per-round ratios).

**The training table** (``--train``). On the train split ``precision-train-v2`` (3 variants, 70 slots per
environment-step), with the MAPPO recipe's defaults (``swarm_env.train.torchrl_mappo.Args``: 128 environments per
variant, 16 steps of each per iteration, 2 epochs, minibatches of 8192 rows), rounds alternate one iteration of
the recipe and one rollout + update of SB3's PPO (``swarm_env.train.ppo.make_model``, policy ``mlp``, the same envs
as a ``SwarmVecEnv``, 16 steps): once with SB3's own defaults (4 epochs, minibatches of 2048) and once with the
recipe's epochs and minibatch size. Every route trains on the same agent-steps per iteration. It prints
agent-steps per second of MAPPO's collection, its update, both, and SB3's whole iteration, each in wall-clock time
and per CPU-second of this process (``time.process_time``; on a shared machine the wall clock also counts the time
other processes hold the cores), the median ratios MAPPO / SB3 of the rounds, and whether MAPPO's collection plus
update reaches 100 000 agent-steps per second, by either clock.
"""

from __future__ import annotations

import os

os.environ.update({v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")})

import argparse
import statistics
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

B = 256
CONFIG = {"n_robots": 14, "n_spare": 2, "fault_events": ((0.5, "crash", 1), (1.0, "join", 14)), "max_cycles": 10**6}
"""16 slots; a crash and a join early in every environment."""
RAW = "Core.step + observe"
OURS = f"SwarmTorchEnv B={B}"
PZ_ROUTE = "torchrl_env (PettingZooWrapper route)"
SLOWDOWN_LIMIT = 2.0  # SwarmTorchEnv / raw core, per robot-step
SPEEDUP_TARGET = 20.0  # PettingZooWrapper route / SwarmTorchEnv, per robot-step

Workload = Callable[[int], int]
"""``run(steps)`` advances ``steps`` steps and returns the robot-steps done."""


def raw_core() -> Workload:
    from swarm_env.core import make_core
    from swarm_env.structure_forming import parallel_env

    cfg = parallel_env(fixed_roster=True, **CONFIG).config  # max_cycles -> episode_s, as every route reads it
    core = make_core(cfg, batch_size=B)
    core.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (core.B, core.N))

    def run(steps: int) -> int:
        for _ in range(steps):
            core.step(actions)
            core.observe()
        return steps * core.B * core.N

    return run


def swarm_torch_env(env=None) -> Workload:
    import torch

    from swarm_env.integrations.torchrl import SwarmTorchEnv

    env = SwarmTorchEnv(batch_size=B, seed=0, **CONFIG) if env is None else env
    n = env.batch_size.numel() * env.n_slots
    act = torch.as_tensor(np.random.default_rng(0).uniform(-1.0, 1.0, (n, 1)), dtype=torch.float32)
    action = act.reshape(env.full_action_spec["robot", "action"].shape)
    state = {"td": env.reset()}

    def run(steps: int) -> int:
        td = state["td"]
        for _ in range(steps):
            td.set(("robot", "action"), action)
            _, td = env.step_and_maybe_reset(td)
        state["td"] = td
        return steps * n

    return run


def sb3_vec_env() -> Workload:
    from swarm_env.structure_forming import parallel_env
    from swarm_env.train.vec_env import SwarmVecEnv

    cfg = parallel_env(fixed_roster=True, **CONFIG).config
    venv = SwarmVecEnv([cfg], [B], stagger=False)
    venv.seed(0)
    venv.reset()
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (venv.num_envs, 1)).astype(np.float32)

    def run(steps: int) -> int:
        for _ in range(steps):
            venv.step(actions)
        return steps * venv.num_envs

    return run


def pettingzoo_env(infos: str) -> Workload:
    import swarm_env

    env = swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, infos=infos, seed=0, **CONFIG)
    env.reset(seed=0)
    acts = {a: np.zeros(1, np.float32) for a in env.possible_agents}

    def run(steps: int) -> int:
        for _ in range(steps):
            env.step(acts)
        return steps * len(acts)

    return run


def torchrl_rollout(env) -> Workload:
    """A TorchRL env over one environment, driven by ``rollout`` with a fixed action."""
    import torch

    zero = env.full_action_spec.zero()

    def policy(td):
        return td.update(zero)

    env.set_seed(0)
    slots = env.full_action_spec["robot", "action"].shape[-2 if zero["robot", "action"].ndim > 1 else -1]
    torch.set_num_threads(1)

    def run(steps: int) -> int:
        env.rollout(steps, policy=policy, break_when_any_done=False)
        return steps * slots

    return run


def workloads() -> dict[str, Workload]:
    import swarm_env

    out = {RAW: raw_core()}
    try:
        from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    except ImportError:
        return out
    from swarm_env.integrations.torchrl import torchrl_env

    out[OURS] = swarm_torch_env()
    try:
        out[f"SwarmVecEnv B={B} (SB3's route)"] = sb3_vec_env()
    except ImportError:
        pass
    out["PettingZoo env, full infos"] = pettingzoo_env("full")
    out["PettingZoo env, lean infos"] = pettingzoo_env("lean")
    full = PettingZooWrapper(env=swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, seed=0, **CONFIG),
                             return_state=True)
    out["TorchRL PettingZooWrapper, full infos"] = torchrl_rollout(full)
    out[PZ_ROUTE] = torchrl_rollout(torchrl_env(seed=0, **CONFIG))
    try:
        from swarm_env.integrations.benchmarl import SwarmTask, SwarmTorchTask
    except ImportError:
        return out
    task = SwarmTask.STRUCTURE_FORMING.get_task(dict(CONFIG))
    out["BenchMARL SwarmTask env"] = torchrl_rollout(task.get_env_fun(1, True, 0, "cpu")())
    batched = SwarmTorchTask.STRUCTURE_FORMING.get_task(dict(CONFIG))
    out[f"BenchMARL SwarmTorchTask env B={B}"] = swarm_torch_env(batched.get_env_fun(B, True, 0, "cpu")())
    return out


def env_table(rounds: int, chunk_s: float) -> None:
    loads = workloads()
    steps, names = {}, list(loads)
    for name, run in loads.items():  # warm up (numba, first resets) and size each chunk
        run(10)
        t = time.perf_counter()
        run(20)
        steps[name] = max(5, round(chunk_s * 20 / (time.perf_counter() - t)))
    cpu: dict[str, list[float]] = {name: [] for name in loads}  # CPU seconds per robot-step, per round
    wall: dict[str, list[float]] = {name: [] for name in loads}
    for r in range(rounds):
        for name in names if r % 2 == 0 else names[::-1]:
            t, c = time.perf_counter(), time.process_time()
            done = loads[name](steps[name])
            cpu[name].append((time.process_time() - c) / done)
            wall[name].append((time.perf_counter() - t) / done)

    def ratios(name: str, base: str, times: dict[str, list[float]]) -> list[float]:
        return [a / b for a, b in zip(times[name], times[base])]

    print(f"{'workload (16 slots)':42s} {'CPU ns/robot-step':>18s} {'x raw core':>11s} {'range':>15s} "
          f"{'x raw, wall clock':>18s}")
    for name in names:
        rc, rw = ratios(name, RAW, cpu), ratios(name, RAW, wall)
        print(f"{name:42s} {statistics.median(cpu[name]) * 1e9:18.1f} {statistics.median(rc):11.2f} "
              f"{min(rc):7.2f} - {max(rc):6.2f} {statistics.median(rw):18.2f}")
    print(f"({rounds} rounds, one thread; medians of per-round ratios; load average {os.getloadavg()[0]:.1f})")
    if OURS in cpu:
        ours, route = ratios(OURS, RAW, cpu), ratios(PZ_ROUTE, OURS, cpu)
        m_ours, m_route = statistics.median(ours), statistics.median(route)
        print(f"{'PASS' if m_ours <= SLOWDOWN_LIMIT else 'FAIL'}  SwarmTorchEnv / raw core = {m_ours:.2f} "
              f"(<= {SLOWDOWN_LIMIT:g}; rounds {min(ours):.2f} - {max(ours):.2f})")
        print(f"{'PASS' if m_route >= SPEEDUP_TARGET else 'FAIL'}  PettingZooWrapper route / SwarmTorchEnv = "
              f"{m_route:.0f} (>= {SPEEDUP_TARGET:g}; rounds {min(route):.0f} - {max(route):.0f})")


# ------------------------------------------------------------------------------------------------ training
TRAIN_SCENARIO = "precision-train-v2"
MAPPO_TARGET = 100_000.0  # agent-steps/s of collection plus training


def train_table(rounds: int, threads: int) -> None:
    import dataclasses

    import torch

    from swarm_env.train.ppo import Args as PPOArgs
    from swarm_env.train.ppo import make_model
    from swarm_env.train.vec_env import SwarmVecEnv

    try:
        from swarm_env.train.torchrl_mappo import Args, Trainer
    except ImportError:  # a source checkout whose installed swarm_env.train is an older one: the checkout's train/
        from train.torchrl_mappo import Args, Trainer

    warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
    warnings.filterwarnings("ignore", category=FutureWarning)
    torch.set_num_threads(threads)
    args = Args(scenario=TRAIN_SCENARIO, threads=threads)
    mappo = Trainer(args)
    configs = [env.config for _, env in mappo.envs]
    venv = SwarmVecEnv(configs, [args.envs] * len(configs))
    per_iter = args.steps * venv.num_envs
    base = dataclasses.replace(PPOArgs(), policy="mlp", n_steps=args.steps, target_kl=0.0, seed=0, gamma=args.gamma,
                               threads=threads)
    sb3 = {SB3_OWN: make_model(base, venv),
           SB3_SAME: make_model(dataclasses.replace(base, n_epochs=args.epochs, batch_size=args.minibatch), venv)}

    def sb3_round(model) -> Callable[[], dict[str, float]]:
        def run() -> dict[str, float]:
            t, c = time.perf_counter(), time.process_time()
            model.learn(total_timesteps=per_iter, reset_num_timesteps=False)
            return {"total_per_s": per_iter / (time.perf_counter() - t),
                    "total_per_cpu_s": per_iter / max(time.process_time() - c, 1e-9)}
        return run

    order = [("mappo", mappo.iteration)] + [(name, sb3_round(m)) for name, m in sb3.items()]
    for _, run in order:  # warm up (numba, torch, first resets)
        run()
    rows: dict[str, list[dict[str, float]]] = {name: [] for name, _ in order}
    for r in range(rounds):
        for name, run in order if r % 2 == 0 else order[::-1]:
            rows[name].append(run())
    mappo.close()

    def med(name: str, key: str) -> float:
        return statistics.median(row[key] for row in rows[name])

    for row in rows["mappo"]:
        row["collect_per_cpu_s"] = row["agent_steps"] / max(row["collect_cpu_s"], 1e-9)
        row["update_per_cpu_s"] = row["agent_steps"] / max(row["update_cpu_s"], 1e-9)
    print(f"\ntraining on {TRAIN_SCENARIO} ({len(configs)} variants x {args.envs} envs, {venv.num_envs} slots, "
          f"{args.steps} steps: {per_iter:,} agent-steps per iteration; MAPPO {args.epochs} epochs, minibatches of "
          f"{args.minibatch}; torch threads {threads}; {rounds} rounds)")
    print(f"{'route (SB3: on SwarmVecEnv, the same envs)':54s} {'agent-steps/s':>14s} {'per CPU-s':>12s}")
    for label, name, key in (("TorchRL MAPPO: collection", "mappo", "collect"),
                             ("TorchRL MAPPO: update", "mappo", "update"),
                             ("TorchRL MAPPO: collection + update", "mappo", "total"),
                             (SB3_OWN + ": rollout + update", SB3_OWN, "total"),
                             (SB3_SAME + ": rollout + update", SB3_SAME, "total")):
        print(f"{label:54s} {med(name, key + '_per_s'):14,.0f} {med(name, key + '_per_cpu_s'):12,.0f}")
    for name in sb3:
        wall = [a["total_per_s"] / b["total_per_s"] for a, b in zip(rows["mappo"], rows[name])]
        cpu = [a["total_per_cpu_s"] / b["total_per_cpu_s"] for a, b in zip(rows["mappo"], rows[name])]
        print(f"MAPPO / {name}: {statistics.median(wall):.2f} wall clock (rounds {min(wall):.2f} - {max(wall):.2f}), "
              f"{statistics.median(cpu):.2f} per CPU-s (rounds {min(cpu):.2f} - {max(cpu):.2f})")
    print(f"(medians over rounds; load average {os.getloadavg()[0]:.1f})")
    for key, what in (("total_per_s", "wall clock"), ("total_per_cpu_s", "per CPU-second")):
        m = med("mappo", key)
        print(f"{'PASS' if m >= MAPPO_TARGET else 'FAIL'}  TorchRL MAPPO collection + update = {m:,.0f} agent-steps/s "
              f"{what} (>= {MAPPO_TARGET:,.0f})")


SB3_OWN = "SB3 PPO, its defaults"
SB3_SAME = "SB3 PPO, MAPPO's epochs and minibatch"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=None, help="alternating rounds (default 7; 3 with --quick)")
    p.add_argument("--chunk-s", type=float, default=None, help="seconds per workload and round (default 0.5)")
    p.add_argument("--quick", action="store_true", help="smoke run: 3 rounds of 0.1 s (training: 2 rounds)")
    p.add_argument("--train", action="store_true", help="also the training table (a few minutes)")
    p.add_argument("--train-rounds", type=int, default=None, help="training rounds (default 5; 2 with --quick)")
    p.add_argument("--train-only", action="store_true", help="the training table only (implies --train)")
    p.add_argument("--threads", type=int, default=1, help="torch threads of the training table (default 1)")
    args = p.parse_args(argv)
    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    rounds = args.rounds or (3 if args.quick else 7)
    if not args.train_only:
        env_table(rounds, args.chunk_s or (0.1 if args.quick else 0.5))
    if args.train or args.train_only:
        train_table(args.train_rounds or (2 if args.quick else 5), args.threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
