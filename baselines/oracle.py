"""The oracle: a centralised controller with full information, the physical-limit row of the leaderboard.

At the start of an episode, and again after every fault event, it solves for the goal configuration that
minimises the largest travel time with the cyclic order kept (``swarm_env.lower_bound.goal_targets``: the same
solver as the episode's ``lower_bound_s``) and drives every robot straight to its target at full speed. On the
circle, robots moving straight to these targets keep their order and separation, so the oracle reaches G in
``lower_bound_s`` up to the planning delays it cannot avoid: a robot only starts at its first planning tick (its
phase: the plan accounts for it, giving late robots shorter trips) and can only change speed at planning ticks, so
every robot drives at the constant speed that has all of them arrive together at the planned time. With
synchronous planning every tick it reaches the goal within one tick of the bound (tested). On polygons it uses
the exact travel-time map of the path, so its targets are optimal for the bound, which is then a lower bound.

It needs the full state, not the robots' local observations: the harness calls ``bind(core)`` before the
episode (any policy with a ``bind`` method gets the core), and ``predict`` reads the core's state.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarm_env.config import EnvConfig
from swarm_env.lower_bound import goal_targets

TWO_PI = 2.0 * math.pi


class OraclePolicy:
    """Drive every robot to its minimax-time goal target (see the module docstring). Call ``bind(core)`` first."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config
        self.core: Any = None

    def bind(self, core: Any) -> None:
        """Give the oracle the batched core it controls (its full information)."""
        self.core = core
        shape = core.angle_rad.shape
        self.target = np.zeros(shape)  # unwrapped target angles
        self.position = np.zeros(shape)  # unwrapped current angles, consistent with target
        self.last_angle = core.angle_rad.copy()
        self.planned_events = np.full(core.B, -1)
        self.planned_tick = np.full(core.B, -1)
        self.arrival_s = np.zeros(core.B)  # when the plan has every robot at its target, seconds

    def _plan(self, b: int) -> None:
        core = self.core
        live = np.flatnonzero(core.live[b])
        self.position[b] = core.angle_rad[b]
        self.target[b] = core.angle_rad[b]
        self.arrival_s[b] = core.time_s[b]
        if len(live) > 1:
            # A robot can only start at its next planning tick: plan with those delays.
            t, q = goal_targets(
                core.angle_rad[b, live], delta_rad=core.config.delta_rad, travel=core.travel,
                min_sep_rad=core.min_sep_rad, delay_s=core.countdown_ticks[b, live] * core.config.tick_s,
            )
            self.target[b, live] = q
            # Arrive on a tick: the goal is checked at ticks, and the targets sit on its boundary.
            dt = core.config.tick_s
            self.arrival_s[b] = math.ceil((core.time_s[b] + t) / dt - 1e-9) * dt
        self.planned_events[b] = len(core.episode.events[b])
        self.planned_tick[b] = core.tick[b]

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        core = self.core
        if core is None:
            raise ValueError("the oracle needs the full state: call policy.bind(core) before predict()")
        # Follow the robots' motion in unwrapped angles.
        step = np.mod(core.angle_rad - self.last_angle + math.pi, TWO_PI) - math.pi
        self.position += step
        self.last_angle = core.angle_rad.copy()
        n_events = np.array([len(e) for e in core.episode.events])
        # Plan at a new episode (the tick went back, or never planned) and after every fault event.
        stale = (n_events != self.planned_events) | (core.tick < self.planned_tick) | (self.planned_tick < 0)
        for b in np.flatnonzero(stale):
            self._plan(int(b))
        remaining = np.where(core.live, self.target - self.position, 0.0)
        tau = core.tau_radps
        dt = core.config.tick_s
        # Every robot moves at the constant speed that brings it to its target exactly at the planned arrival
        # time (the critical robot at full speed), so they all arrive together, mid-period or not; past that
        # time, leftover corrections are spread over one planning period.
        left_s = (self.arrival_s - core.time_s)[:, None]
        left_s = np.where(left_s > 0.5 * dt, left_s, core.period_ticks * dt)
        speed = np.clip(remaining / left_s, -tau, tau)
        frac = (speed / tau).reshape(-1)
        if self.config.action_type == "discrete":
            return np.where(np.abs(frac) < 0.5, 1, np.where(frac > 0, 2, 0)).astype(np.int64), state
        return frac.astype(np.float32), state
