"""Shared-policy PPO on RLlib's new API stack, sampling with N env runners on Ray (one machine or a cluster).

    python -m swarm_env.train.rllib [--env-runners N] [--iterations K] [--address ADDR] [--out DIR]

Needs the ``rllib`` extra (``pip install -c constraints.txt -e ".[rllib]"``). Reads top to bottom: the arguments,
the env (``swarm_env.make`` with the fixed roster, wrapped in RLlib's ``ParallelPettingZooEnv``), the algorithm
config (one RLModule ``"shared"`` that every robot maps to, the only one in ``policies_to_train``), the loop, the
checkpoint. ``--address`` connects to a running Ray cluster (``ray.init(address=...)``, e.g. ``auto`` on a cluster
node or ``ray://head:10001``); without it Ray starts on this machine. RLlib needs every agent in every step until
the episode ends (an agent that reappears after its termination is an error), hence the fixed roster: robots that
crash or have not joined yet stay in the dicts, inactive, with zero observations and reward 0.

A run writes ``{out}/rllib__{seed}__{unix time}/``: ``summary.json`` (arguments, env config, provenance, per
iteration the agent-steps sampled, the episodes so far, the mean, least and largest return of the episodes that
ended in it, and the wall-clock seconds) and ``checkpoint/`` (``Algorithm.save``). The env flags (``--body``,
``--crash-rate-hz``, ``--stuck-rate-hz``, ``--join-rate-hz``, ``--sensor-noise-rad``, ``--message-loss-prob``, ...)
are ``EnvConfig`` fields, checked before Ray starts.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ENV_NAME = "swarm_env_fixed_roster"
POLICY_ID = "shared"


@dataclass
class Args:
    env_runners: int = 2
    """Ray env-runner actors that sample in parallel (0: sample in the driver)"""
    envs_per_runner: int = 1
    """environments each env runner steps"""
    iterations: int = 5
    """training iterations (one sample + one PPO update each)"""
    train_batch: int = 2000
    """env steps per iteration (RLlib's train_batch_size_per_learner; each env step is one tick of every robot)"""
    minibatch: int = 500
    """SGD minibatch size"""
    epochs: int = 4
    """passes over each batch"""
    lr: float = 3e-4
    """Adam step size"""
    gamma: float = 0.98
    """discount per 0.1 s tick"""
    net_arch: str = "64,64"
    """hidden layer sizes of the policy and of the value MLP, comma-separated (as swarm_env.train.ppo's)"""
    seed: int = 0
    """seed of the env runners' envs and of the RLModule's initialisation"""
    n_robots: int = 8
    """robots at the start"""
    n_spare: int = 2
    """spare slots for robots that join"""
    episode_s: float = 20.0
    """episode length, simulated seconds"""
    crash_rate_hz: float = 0.05
    """Poisson rate of crash failures per env, 1/s"""
    join_rate_hz: float = 0.05
    """Poisson rate of robots joining per env, 1/s"""
    stuck_rate_hz: float = 0.0
    """Poisson rate of robots getting stuck per env, 1/s"""
    body: str = "circle"
    """body preset: circle, triangle, square, rectangle, ngon, random"""
    sensor_noise_rad: float = 0.0
    """standard deviation of the Gaussian noise on every measured gap, radians"""
    message_loss_prob: float = 0.0
    """probability that a neighbour's message is lost, in [0, 1)"""
    address: str | None = None
    """Ray cluster to connect to (ray.init(address=...)); None starts a local Ray"""
    out: str = "runs"
    """folder that receives the run folder"""
    quiet: bool = False
    """print nothing per iteration"""

    def env_config(self) -> dict[str, Any]:
        """The ``EnvConfig`` fields of the env flags, and at least half the robots kept live."""
        return {**{name: getattr(self, name) for name in ENV_FLAGS}, "min_live_robots": max(2, self.n_robots // 2)}


ENV_FLAGS = ("n_robots", "n_spare", "episode_s", "crash_rate_hz", "join_rate_hz", "stuck_rate_hz", "body",
             "sensor_noise_rad", "message_loss_prob")
"""The fields of ``Args`` that are ``EnvConfig`` fields of the same name."""


def make_rllib_env(env_config: dict[str, Any]):
    """RLlib's env creator: the fixed-roster parallel env in ``ParallelPettingZooEnv``. Each env runner (and each
    env of a runner) gets its own seed from ``seed`` + RLlib's worker and vector indices."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import swarm_env

    cfg = dict(env_config)
    seed = cfg.pop("seed", None)
    if seed is not None and hasattr(env_config, "worker_index"):
        seed = seed + 1000 * env_config.worker_index + env_config.vector_index
    return ParallelPettingZooEnv(swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, seed=seed, **cfg))


def build_config(args: Args):
    """The PPOConfig of ``args``: one shared RLModule for every robot, N env runners."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_rllib_env)
    try:
        hidden = [int(x) for x in args.net_arch.split(",")]
    except ValueError:
        raise ValueError(f"--net-arch takes comma-separated layer sizes like 64,64, got {args.net_arch!r}") from None
    model = {"fcnet_hiddens": hidden, "vf_share_layers": False}
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={**args.env_config(), "seed": args.seed})
        .multi_agent(
            policies={POLICY_ID},
            policy_mapping_fn=lambda agent_id, episode, **kwargs: POLICY_ID,
            policies_to_train=[POLICY_ID],
        )
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY_ID: RLModuleSpec(model_config=model)}))
        .env_runners(
            num_env_runners=args.env_runners,
            num_envs_per_env_runner=args.envs_per_runner,
            num_cpus_per_env_runner=1,
            sample_timeout_s=600.0,
        )
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=args.train_batch,
            minibatch_size=args.minibatch,
            num_epochs=args.epochs,
            lr=args.lr,
            gamma=args.gamma,
        )
        .debugging(seed=args.seed)
    )


def agent_steps_sampled(result: dict[str, Any]) -> int:
    """Agent-steps (one robot slot for one tick) sampled so far, from an ``Algorithm.train()`` result."""
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_AGENT_STEPS_SAMPLED_LIFETIME

    steps = result[ENV_RUNNER_RESULTS][NUM_AGENT_STEPS_SAMPLED_LIFETIME]
    return int(sum(steps.values()) if isinstance(steps, dict) else steps)


def train(args: Args) -> dict[str, Any]:
    """Train; returns the summary that ``summary.json`` holds."""
    import ray
    from ray.rllib.utils.metrics import (
        ENV_RUNNER_RESULTS,
        EPISODE_RETURN_MAX,
        EPISODE_RETURN_MEAN,
        EPISODE_RETURN_MIN,
        NUM_EPISODES_LIFETIME,
    )

    from swarm_env.io import atomic_write_json
    from swarm_env.provenance import provenance

    if args.env_runners < 0 or args.iterations < 1:
        raise ValueError("--env-runners must be >= 0 and --iterations >= 1")
    from swarm_env.config import EnvConfig

    EnvConfig.from_kwargs(args.env_config())  # a bad body, rate, noise or loss fails here, before Ray starts
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=args.address, include_dashboard=False, log_to_driver=False)
    run_dir = Path(args.out) / f"rllib__{args.seed}__{int(time.time())}"
    algo = build_config(args).build_algo()
    runners = algo.env_runner_group.num_healthy_remote_workers()
    iters = []
    try:
        t0 = time.perf_counter()
        for i in range(args.iterations):
            result = algo.train()
            iters.append({
                "iteration": i + 1,
                "agent_steps": agent_steps_sampled(result),
                "episodes": int(result[ENV_RUNNER_RESULTS].get(NUM_EPISODES_LIFETIME, 0)),
                # episode returns (the sum over every robot of the episode's rewards) of the episodes that ended in
                # this iteration; None before the first one ends
                "episode_return_mean": _finite(result[ENV_RUNNER_RESULTS].get(EPISODE_RETURN_MEAN)),
                "episode_return_min": _finite(result[ENV_RUNNER_RESULTS].get(EPISODE_RETURN_MIN)),
                "episode_return_max": _finite(result[ENV_RUNNER_RESULTS].get(EPISODE_RETURN_MAX)),
                "wall_s": time.perf_counter() - t0,
            })
            if not args.quiet:
                it = iters[-1]
                ret = it["episode_return_mean"]
                print(f"iteration {it['iteration']}: {it['agent_steps']} agent-steps, "
                      f"{it['agent_steps'] / it['wall_s']:.0f} agent-steps/s, mean episode return "
                      f"{'-' if ret is None else f'{ret:.2f}'}", flush=True)
        algo.save(str((run_dir / "checkpoint").resolve()))
    finally:
        algo.stop()
        if started_here:
            ray.shutdown()
    summary = {
        "args": dataclasses.asdict(args),
        "env_config": args.env_config(),
        "iterations": iters,
        "env_runners_healthy": runners,
        "checkpoint": str(run_dir / "checkpoint"),
        "provenance": provenance(seeds=[args.seed]),
    }
    atomic_write_json(run_dir / "summary.json", summary)
    summary["run_dir"] = str(run_dir)
    return summary


def _finite(x: Any) -> float | None:
    """A metric as a JSON number, or None when RLlib has none yet (missing or NaN)."""
    import math

    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def parse_args(argv: list[str] | None = None) -> Args:
    from swarm_env.train.flags import add_field_flags

    p = argparse.ArgumentParser(prog="python -m swarm_env.train.rllib", description=__doc__.split("\n")[0])
    add_field_flags(p, Args, none_default_text=False)
    return Args(**vars(p.parse_args(argv)))


def main(argv: list[str] | None = None) -> int:
    summary = train(parse_args(argv))
    last = summary["iterations"][-1]
    print(f"{last['agent_steps']} agent-steps in {last['wall_s']:.1f} s; run in {summary['run_dir']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
