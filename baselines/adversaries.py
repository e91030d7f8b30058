"""Policies that game a score, for the tests that show the v2 scores see through them.

- ``TouchAndLeave``: the oracle until the first tick the state is in G(delta), then every robot driven apart at
  full speed (neighbours in opposite directions). The v1 formation score (first entry into G) rewarded it.
- ``FormThenFreeze``: the oracle until the first tick in G(delta), then every robot stops for good, whatever
  fails or joins. The v1 resilience score could not tell it apart from Algorithm 2.

Both are privileged (they read the state snapshot) and continuous-action only.
"""

from __future__ import annotations

import abc
import math
from typing import Any

import numpy as np

from swarm_env.baselines.oracle import OraclePolicy
from swarm_env.config import EnvConfig
from swarm_env.goal import in_goal


def _in_goal(angle_rad: np.ndarray, live: np.ndarray, delta_rad: float) -> bool:
    """G(delta) for one env's live robots, by the goal test every view uses (``swarm_env.goal``)."""
    a = np.sort(np.mod(angle_rad[live], 2 * math.pi))
    if len(a) == 0:
        return False
    max_gap = float(np.diff(np.concatenate([a, [a[0] + 2 * math.pi]])).max())
    return bool(in_goal(max_gap, len(a), delta_rad))


class _AfterGoal(abc.ABC):
    privileged = True

    def __init__(self, config: EnvConfig) -> None:
        if config.action_type != "continuous":
            raise ValueError("these adversaries act with continuous actions; use action_type='continuous'")
        self.config = config
        self.oracle = OraclePolicy(config)
        self.snapshot: Any = None

    def observe_state(self, state: Any) -> None:
        if state.first:
            self.done = np.zeros(state.B, dtype=bool)
        self.snapshot = state
        self.oracle.observe_state(state)

    @abc.abstractmethod
    def after(self, n: int) -> np.ndarray:
        """The actions (n,) of every robot once the state has been in G."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        snap = self.snapshot
        act, _ = self.oracle.predict(observation, state, episode_start, deterministic)
        act = np.asarray(act, dtype=np.float32).reshape(snap.B, snap.N)
        for b in range(snap.B):
            if not self.done[b] and _in_goal(snap.angle_rad[b], snap.live[b], snap.config.delta_rad):
                self.done[b] = True
            if self.done[b]:
                act[b] = self.after(snap.N)
        return act.reshape(-1), state


class TouchAndLeave(_AfterGoal):
    """The oracle until the first tick in G, then neighbours driven apart at full speed."""

    def after(self, n: int) -> np.ndarray:
        return np.where(np.arange(n) % 2 == 0, 1.0, -1.0).astype(np.float32)


class FormThenFreeze(_AfterGoal):
    """The oracle until the first tick in G, then never a move again."""

    def after(self, n: int) -> np.ndarray:
        return np.zeros(n, dtype=np.float32)
