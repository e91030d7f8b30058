"""The evaluation harness against stepping the PettingZoo API, and policy calls against core steps.

    python benchmarks/bench_eval.py            # 5 alternating rounds
    python benchmarks/bench_eval.py --quick    # 3 short rounds
    python benchmarks/bench_eval.py --json out.json

Measured side by side in one run, alternating, on one core; the result is the median ratio over rounds (the
machine is shared and noisy: absolute times are printed only for orientation).

1. Harness vs PettingZoo (issue: >= 20x). alg2 at n = 20 over 60 s of simulated time (600 ticks): the harness runs
   the episodes as one batch on the core (``swarm_env.evaluation.harness.run_episodes``); the PettingZoo loop steps
   each episode through ``parallel_env`` one by one, with the same policy predicting on the stacked observations of
   the live agents. The target is stated for 1000 episodes: the harness runs 1000 per round; stepping 1000 through
   PettingZoo would take minutes per round, so that side runs a few whole episodes per round and is compared in
   episodes per second (both are linear in the number of episodes: one episode's cost does not depend on others).
2. Policy call vs core step (issue: the call costs less than one step). Each scripted policy's ``predict`` on a
   (65536, obs_dim) batch (B = 4096 envs x N = 16 robots) against ``Core.step`` of the same batch.
"""

from __future__ import annotations

import os

os.environ.update({v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")})

import argparse
import statistics
import time
import warnings

import numpy as np

warnings.simplefilter("ignore")  # Algorithm 2's threshold warning is a finding, not news here


def harness_rate(episodes: int) -> float:
    from swarm_env.config import EnvConfig
    from swarm_env.evaluation.harness import run_episodes

    cfg = EnvConfig(n_robots=20, episode_s=60.0)
    t = time.perf_counter()
    run_episodes("alg2", cfg, list(range(episodes)))
    return episodes / (time.perf_counter() - t)


def pettingzoo_rate(episodes: int) -> float:
    import swarm_env

    cfg = swarm_env.EnvConfig(n_robots=20, episode_s=60.0)
    policy = swarm_env.make_policy("alg2", cfg)
    env = swarm_env.parallel_env(cfg)
    t = time.perf_counter()
    for e in range(episodes):
        obs, _ = env.reset(seed=e)
        while env.agents:
            names = list(env.agents)
            act, _ = policy.predict(np.stack([obs[a] for a in names]))
            obs, *_ = env.step({a: act[i : i + 1] for i, a in enumerate(names)})
    return episodes / (time.perf_counter() - t)


def policy_vs_step() -> dict[str, float]:
    import swarm_env
    from swarm_env.core import Core

    out = {}
    base = swarm_env.EnvConfig(n_robots=16)
    for name in ("alg2", "midpoint", "alg1", "random", "hold"):
        from swarm_env.evaluation.harness import policy_config

        cfg = policy_config(name, base)
        core = Core(cfg, batch_size=4096)
        core.reset(seed=0)
        policy = swarm_env.make_policy(name, cfg)
        obs = core.observe().reshape(-1, core.layout.dim)
        act, _ = policy.predict(obs)
        a = np.asarray(act).reshape(core.B, core.N)
        ratios = []
        for _ in range(7):
            t0 = time.perf_counter()
            policy.predict(obs)
            t1 = time.perf_counter()
            core.step(a)
            t2 = time.perf_counter()
            ratios.append((t1 - t0) / (t2 - t1))
        out[name] = statistics.median(ratios)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="3 short rounds")
    p.add_argument("--json", help="write the results to this file (atomically)")
    args = p.parse_args()
    rounds = 3 if args.quick else 5
    h_eps = 200 if args.quick else 1000
    pz_eps = 1 if args.quick else 3
    harness_rate(8)  # compile and warm up
    pettingzoo_rate(1)
    hr, pr, ratio = [], [], []
    for r in range(rounds):  # alternate which side goes first
        if r % 2 == 0:
            h, z = harness_rate(h_eps), pettingzoo_rate(pz_eps)
        else:
            z, h = pettingzoo_rate(pz_eps), harness_rate(h_eps)
        hr.append(h)
        pr.append(z)
        ratio.append(h / z)
    med = statistics.median(ratio)
    print(f"harness vs PettingZoo, alg2 n=20, 60 s episodes ({h_eps} per round vs {pz_eps}, {rounds} rounds)")
    print(f"  harness     {statistics.median(hr):10.1f} episodes/s (median)")
    print(f"  PettingZoo  {statistics.median(pr):10.2f} episodes/s (median)")
    print(f"  ratio       {med:10.1f}x  (range {min(ratio):.1f}-{max(ratio):.1f}; target >= 20x: "
          f"{'PASS' if med >= 20 else 'FAIL'})")
    pv = policy_vs_step()
    print("policy predict on (65536, obs_dim) / Core.step of the same batch (median of 7; target < 1)")
    for name, v in pv.items():
        print(f"  {name:<9} {v:6.2f}  {'PASS' if v < 1 else 'FAIL'}")
    if args.json:
        from swarm_env.io import atomic_write_json

        atomic_write_json(args.json, {"harness_vs_pettingzoo": {"ratio_median": med, "ratios": ratio},
                                      "policy_over_step": pv})


if __name__ == "__main__":
    main()
