"""The ``swarm-env`` command (also ``python -m swarm_env``).

Sub-commands: ``demo`` runs one short episode through the PettingZoo API and prints its metrics;
``policies`` lists the registered policies. Bad arguments exit with code 2 and a one-line reason.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

import swarm_env
from swarm_env.config import EnvConfig


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _demo(args: argparse.Namespace) -> int:
    cfg = EnvConfig(n_robots=args.n_robots, body=args.body, episode_s=args.episode_seconds)
    policy = swarm_env.make_policy(args.policy, cfg)
    env = swarm_env.parallel_env(cfg, seed=args.seed)
    obs, infos = env.reset(seed=args.seed)
    print(
        f"swarm_env demo: {args.policy} on {cfg.n_robots} robots around a {env.core.body.name} "
        f"(rad {env.core.body.rad_m:g} m, tau {cfg.tau_radps:.3g} rad/s, theta {cfg.theta_rad:.3g} rad, "
        f"delta {cfg.delta_rad:.3g} rad), seed {args.seed}"
    )
    print(f"{'time_s':>7} {'max_gap_rad':>11} {'min_gap_rad':>11} {'gap_var':>8} {'safe':>5} {'goal':>5} {'return':>8}")
    every = max(1, round(args.print_every / cfg.tick_s))
    total, step, first_goal = 0.0, 0, None
    while env.agents:
        names = list(env.agents)
        act, _ = policy.predict(np.stack([obs[a] for a in names]))
        obs, rewards, _, _, infos = env.step({a: act[i] for i, a in enumerate(names)})
        total += sum(rewards.values()) / max(len(rewards), 1)
        step += 1
        info = next(iter(infos.values()))
        if first_goal is None and info["goal"]:
            first_goal = info["time_s"]
        if step % every == 0 or not env.agents:
            print(
                f"{info['time_s']:7.1f} {info['max_gap_rad']:11.4f} {info['min_gap_rad']:11.4f} "
                f"{info['gap_var']:8.4f} {info['safe']!s:>5} {info['goal']!s:>5} {total:8.2f}"
            )
    ideal = 2 * np.pi / cfg.n_robots
    reached = "never" if first_goal is None else f"at {first_goal:.1f} s"
    print(f"goal state G(delta) reached {reached}; ideal gap 2*pi/n = {ideal:.4f} rad")
    return 0


def _policies(args: argparse.Namespace) -> int:
    for spec in swarm_env.registered_policies():
        print(f"{spec.name:<10} {spec.summary}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="swarm-env", description="The swarm_env benchmark: structure forming around a convex body.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    d = sub.add_parser("demo", help="run one short episode through the PettingZoo API and print its metrics")
    d.add_argument("--policy", default="random", help="a registered policy name (see `swarm-env policies`)")
    d.add_argument("--n-robots", type=int, default=10, help="number of robots")
    d.add_argument("--body", default="circle", help="body preset: circle, triangle, square, rectangle, ngon, random")
    d.add_argument("--episode-seconds", type=float, default=30.0, help="episode length, seconds of simulated time")
    d.add_argument("--seed", type=int, default=0, help="seed of the episode")
    d.add_argument("--print-every", type=float, default=5.0, help="print a row every this many simulated seconds")
    d.set_defaults(func=_demo)
    q = sub.add_parser("policies", help="list the registered policies")
    q.set_defaults(func=_policies)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:
        print(f"swarm-env: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
