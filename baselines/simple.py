"""The floor of the leaderboard: a policy that never moves and one that acts at random."""

from __future__ import annotations

from typing import Any

import numpy as np

from swarm_env.config import EnvConfig


class HoldPolicy:
    """Never moves: action 0 (continuous) or 1 (discrete stop) for every robot."""

    def __init__(self, config: EnvConfig) -> None:
        self.discrete = config.action_type == "discrete"

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        m = np.asarray(observation).reshape(-1, np.shape(observation)[-1]).shape[0]
        return (np.ones(m, dtype=np.int64) if self.discrete else np.zeros(m, dtype=np.float32)), state


class RandomPolicy:
    """Uniform random actions: a pseudo-random function of each robot's observation and the seed.

    Drawing from one generator for a whole batch would make an episode's actions depend on which other episodes
    share its batch (and on how many workers split the work). Hashing each observation row instead gives every
    robot its own stream, and the same results for a given seed however the episodes are batched.
    """

    def __init__(self, config: EnvConfig, seed: int = 0) -> None:
        self.discrete = config.action_type == "discrete"
        self.seed = int(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        obs = np.ascontiguousarray(np.asarray(observation, dtype=np.float32).reshape(-1, np.shape(observation)[-1]))
        words = obs.view(np.uint32).astype(np.uint64)
        h = np.full(len(obs), np.uint64(self.seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(1), dtype=np.uint64)
        with np.errstate(over="ignore"):
            for col in words.T:  # FNV-style mixing of every feature, then a splitmix64 finaliser
                h = (h ^ col) * np.uint64(0x100000001B3)
            h ^= h >> np.uint64(30)
            h *= np.uint64(0xBF58476D1CE4E5B9)
            h ^= h >> np.uint64(27)
            h *= np.uint64(0x94D049BB133111EB)
            h ^= h >> np.uint64(31)
        u = (h >> np.uint64(11)).astype(np.float64) / 2.0**53
        if self.discrete:
            return np.minimum((u * 3).astype(np.int64), 2), state
        return (2.0 * u - 1.0).astype(np.float32), state
