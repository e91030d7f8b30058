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
        m = np.asarray(observation).shape[0]
        return (np.ones(m, dtype=np.int64) if self.discrete else np.zeros(m, dtype=np.float32)), state


class RandomPolicy:
    """Uniform random actions for every robot on every call, from its own seeded generator."""

    def __init__(self, config: EnvConfig, seed: int | None = 0) -> None:
        self.discrete = config.action_type == "discrete"
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        m = np.asarray(observation).shape[0]
        if self.discrete:
            return self.rng.integers(0, 3, m), state
        return self.rng.uniform(-1.0, 1.0, m).astype(np.float32), state
