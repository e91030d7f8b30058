"""Task metrics of a policy on the batched core, over a fixed set of seeds.

A small stand-in for the evaluation harness of ``swarm_env.evaluation`` (issue 5): it drives ``swarm_env.core.Core``
directly, one batch of ``len(seeds)`` environments, with any object that has SB3's ``predict`` (scripted and learned
policies alike), and reads the episode statistics the core keeps (``core.episode``).

Metrics of one scenario (every episode runs its full ``episode_s``; the core never ends an episode at the goal):

- ``success_rate``: fraction of episodes that reached the goal state G(delta) at least once;
- ``goal_at_end_rate``: fraction of episodes in G(delta) at their last tick;
- ``time_to_goal_median_s``: median over episodes of the first entry into G, seconds (an episode that never gets
  there counts as ``inf``, so the median is ``inf`` when half of them fail);
- ``time_to_goal_mean_s``: mean of the same, an episode that never gets there counting as the episode length (less
  coarse than the median, which moves in whole ticks: used to pick the best checkpoint);
- ``safe_rate``: ticks in the safe state S(theta) over all ticks, averaged over episodes;
- ``episodes``: how many episodes were run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarm_env.config import EnvConfig, as_config
from swarm_env.core import Core


def evaluate(
    policy: Any, config: EnvConfig | Mapping[str, Any], seeds: Sequence[int], deterministic: bool = True
) -> dict[str, float]:
    """Run ``policy`` on one batch of ``len(seeds)`` episodes of ``config`` and return the task metrics.

    Parameters
    ----------
    policy : object with ``predict(obs (M, obs_dim)) -> (actions (M,) or (M, 1), state)``
    config : EnvConfig or mapping
    seeds : sequence of int
        Episode b starts from ``Core.reset(seed=seeds)``, so a seed gives the same start for every policy.
    """
    cfg = as_config(config)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("evaluate() needs at least one seed")
    core = Core(cfg, batch_size=len(seeds))
    core.reset(seed=seeds)
    B, N = core.B, core.N
    for _ in range(cfg.max_ticks):
        obs = core.observe().reshape(B * N, -1)
        actions, _ = policy.predict(obs, deterministic=deterministic)
        core.step(np.asarray(actions).reshape(B, N))
    ep = core.episode
    ticks = np.maximum(core.tick, 1)
    ttg = np.where(np.isnan(ep.time_to_goal_s), np.inf, ep.time_to_goal_s)
    return {
        "success_rate": float(np.mean(np.isfinite(ttg))),
        "goal_at_end_rate": float(np.mean(core.metrics.goal)),
        "time_to_goal_median_s": float(np.median(ttg)),
        "time_to_goal_mean_s": float(np.mean(np.minimum(ttg, cfg.episode_s))),
        "safe_rate": float(np.mean(ep.ticks_safe / ticks)),
        "episodes": float(len(seeds)),
    }


def format_metrics(m: Mapping[str, float]) -> str:
    """One line: success, median time to goal, safe rate."""
    t = m["time_to_goal_median_s"]
    ts = "inf" if math.isinf(t) else f"{t:.1f} s"
    return (
        f"success {m['success_rate']:.3f}  goal@end {m['goal_at_end_rate']:.3f}  "
        f"median time to goal {ts}  safe rate {m['safe_rate']:.4f}"
    )
