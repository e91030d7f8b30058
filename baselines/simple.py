"""The floor of the leaderboard: a policy that never moves and one that acts at random."""

from __future__ import annotations

from typing import Any

import numba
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
        obs = np.ascontiguousarray(observation, dtype=np.float32)
        u = _row_hash(obs.reshape(-1, obs.shape[-1]).view(np.uint32), np.uint64(self.seed))
        if self.discrete:
            return np.minimum((u * 3).astype(np.int64), 2), state
        return (2.0 * u - 1.0).astype(np.float32), state


@numba.njit(cache=True)
def _row_hash(bits, seed):
    """A uniform number in [0, 1) per row: splitmix64 over the row's float32 bit patterns and the seed."""
    out = np.empty(bits.shape[0])
    for i in range(bits.shape[0]):
        h = seed * numba.uint64(0x9E3779B97F4A7C15) + numba.uint64(1)
        for j in range(bits.shape[1]):
            h ^= numba.uint64(bits[i, j])
            h *= numba.uint64(0xBF58476D1CE4E5B9)
            h ^= h >> numba.uint64(29)
        h ^= h >> numba.uint64(31)
        h *= numba.uint64(0x94D049BB133111EB)
        h ^= h >> numba.uint64(32)
        out[i] = (h >> numba.uint64(11)) * (1.0 / 9007199254740992.0)
    return out
