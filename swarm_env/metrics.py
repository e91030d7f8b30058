"""Per-tick metrics of the supporting structure, for a whole batch.

Gaps here are measured between *live* robots (those that support the body), in radians around gc:

- ``max_gap_rad`` / ``min_gap_rad``: the largest / smallest gap; a lone robot's gap is the full turn 2*pi and with
  no live robot the max gap is 2*pi and the min gap 0.
- ``gap_var``: the paper's Lemma 2 variance, sum over gaps of (gap - 2*pi/n)**2, rad^2.
- ``gap_var_rel``: the same relative to the ideal gap, mean((gap / (2*pi/n) - 1)**2), dimensionless.
- ``safe``: the safe state S(theta) of Definition 1, max gap <= theta (so never with fewer than 2 robots).
- ``goal``: the goal state G(delta) of Definition 2, max gap <= 2*pi/n + delta, with n the live robots (n >= 1).
- ``n_alive``: the number of live robots.
- ``fault_margin``: the largest k such that removing ANY k live robots leaves a safe state, -1 when unsafe. The
  worst k robots to lose are k consecutive ones (their k + 1 gaps merge), so it is the largest k for which every
  run of k + 1 consecutive gaps sums to <= theta (the paper's Fig. 3 made a number: docs/paper.md, definition 4); found
  with a sliding window in O(n).

The safe and goal tests are ``swarm_env.goal``'s (a gap of exactly a bound counts as within it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from swarm_env.goal import EPS_RAD, in_goal, in_safe, safe_bound_rad
from swarm_env.ring import TWO_PI, ring_gap

if TYPE_CHECKING:
    from swarm_env.state import State

__all__ = ["EPS_RAD", "EpisodeStats", "Monitor", "TickMetrics", "gap_stats_kernel"]


@numba.njit(cache=True, error_model="numpy")
def gap_stats_kernel(
    angle, live, lnxt, env_mask, theta, delta, max_gap, min_gap, gap_var, gap_var_rel, n_alive, margin, safe, goal
):
    """Gap statistics and fault margin of every env in ``env_mask`` (one walk around the live ring, then a sliding
    window: the margin is min over starts of the most consecutive gaps that fit in theta, minus 1).
    Written as one function: numba calls that pass array views cost more than the work here."""
    B, N = angle.shape
    ring = np.empty(2 * N)
    for b in range(B):
        if not env_mask[b]:
            continue
        n = 0
        i0 = -1
        for i in range(N):
            if live[b, i]:
                n += 1
                if i0 < 0:
                    i0 = i
        n_alive[b] = n
        if n == 0:
            max_gap[b] = TWO_PI
            min_gap[b] = 0.0
            gap_var[b] = 0.0
            gap_var_rel[b] = 0.0
            margin[b] = -1
            safe[b] = False
            goal[b] = False
            continue
        ideal = TWO_PI / n
        mx = 0.0
        mn = TWO_PI
        sq = 0.0
        i = i0
        for m in range(n):
            j = lnxt[b, i]
            g = ring_gap(angle, b, i, j)
            ring[m] = g
            ring[m + n] = g
            if g > mx:
                mx = g
            if g < mn:
                mn = g
            sq += (g - ideal) * (g - ideal)
            i = j
        max_gap[b] = mx
        min_gap[b] = mn
        gap_var[b] = sq
        gap_var_rel[b] = sq / (ideal * ideal * n)
        safe[b] = in_safe(mx, n, theta)
        goal[b] = in_goal(mx, n, delta)
        if not safe[b]:
            margin[b] = -1
            continue
        # Keep `best` = the smallest fit so far and slide a window of that many gaps; shrink it where it does
        # not fit. Each start costs O(1) amortised and the loop is nearly branch-free.
        total = 0.0
        best = 0
        while best < n and total + ring[best] <= safe_bound_rad(theta):
            total += ring[best]
            best += 1
        for start in range(1, n):
            total += ring[start - 1 + best] - ring[start - 1]
            while total > safe_bound_rad(theta):
                best -= 1
                total -= ring[start + best]
        margin[b] = best - 1


@dataclass
class TickMetrics:
    """(B,) arrays of the current tick's metrics (definitions in the module docstring)."""

    max_gap_rad: np.ndarray
    min_gap_rad: np.ndarray
    gap_var: np.ndarray
    gap_var_rel: np.ndarray
    n_alive: np.ndarray
    safe: np.ndarray
    goal: np.ndarray
    fault_margin: np.ndarray

    @classmethod
    def empty(cls, batch_size: int) -> TickMetrics:
        z = np.zeros(batch_size)
        return cls(
            max_gap_rad=z.copy(),
            min_gap_rad=z.copy(),
            gap_var=z.copy(),
            gap_var_rel=z.copy(),
            n_alive=np.zeros(batch_size, dtype=np.int64),
            safe=np.zeros(batch_size, dtype=bool),
            goal=np.zeros(batch_size, dtype=bool),
            fault_margin=np.full(batch_size, -1, dtype=np.int64),
        )

    def update(self, core: State, env_mask: np.ndarray) -> None:
        """Recompute the metrics of the environments in ``env_mask`` from the state."""
        cfg = core.config
        gap_stats_kernel(
            core.angle_rad, core.live, core.lnxt, env_mask, cfg.theta_rad, cfg.delta_rad, self.max_gap_rad,
            self.min_gap_rad, self.gap_var, self.gap_var_rel, self.n_alive, self.fault_margin, self.safe, self.goal,
        )



@numba.njit(cache=True)
def episode_kernel(
    safe, goal, margin, t, tick, ticks_safe, ticks_goal, time_to_goal, goal_since, min_margin, recovering, history
):
    """Advance the episode statistics by one tick; True if some env in recovery has just reached the goal."""
    any_done = False
    last = history.shape[1] - 1
    for b in range(safe.shape[0]):
        history[b, min(tick[b], last)] = safe[b]
        ticks_safe[b] += safe[b]
        ticks_goal[b] += goal[b]
        if goal[b]:
            if math.isnan(time_to_goal[b]):
                time_to_goal[b] = t[b]
            if math.isnan(goal_since[b]):
                goal_since[b] = t[b]
            if recovering[b]:
                any_done = True
        else:
            goal_since[b] = math.nan
        if margin[b] < min_margin[b]:
            min_margin[b] = margin[b]
    return any_done


@numba.njit(cache=True)
def formed_kernel(goal, live, cmd, speed, t, formed_since):
    """Advance the formation event by one tick: ``formed_since`` is when the present stay in G(delta) with every
    live robot at rest (command 0, speed 0) began, NaN while the state is not formed."""
    B, N = live.shape
    for b in range(B):
        ok = goal[b]
        if ok:
            for i in range(N):
                if live[b, i] and (cmd[b, i] != 0.0 or speed[b, i] != 0.0):
                    ok = False
                    break
        if ok:
            if math.isnan(formed_since[b]):
                formed_since[b] = t[b]
        else:
            formed_since[b] = math.nan


@dataclass
class EpisodeStats:
    """(B,) statistics of the current episodes, updated every tick.

    - ``ticks_safe`` / ``ticks_goal``: ticks (after each step) spent in S(theta) / G(delta); divided by the ticks
      since reset they are the episode's ``safe_rate`` and ``goal_rate``.
    - ``time_to_goal_s``: first entry into G (0 if it starts there), NaN before.
    - ``goal_since_s``: when the current stay in G began, NaN while outside G. At the end of an episode it is the
      ``settle_time_s``: the last entry into G after which the state stayed in G.
    - ``min_fault_margin``: the smallest fault margin seen.
    - ``safe_history``: (B, max_ticks + 1) whether the state was in S(theta) after each tick (column 0: at reset).
    - ``lower_bound_s``: least time any controller needs from the start to G, counting each robot's first planning
      tick and the acceleration limit (``Monitor.lower_bound_s``, lazy); ``lower_bound_clock_free_s``: the same
      without the clock (every robot may move at once at full speed), a looser figure kept for comparison.
    - ``events[b]``: one dict per fault event that took effect: ``time_s``, ``kind``, ``robots``, ``lower_bound_s``
      (from the state right after the event, clock-aware: a stopped robot waits for its next planning tick),
      ``recovery_time_s`` (from the event to the next entry into G, or 0 if the state stayed in G; None until
      then) and ``safe_during_recovery`` (no unsafe tick in between).
      Read them with ``event_records``, which computes each event's lower bound on first read.
    - ``formed_since_s``: when the current stay in the formation event began (G(delta) with every live robot at
      rest: command 0 and speed 0), NaN while not formed; at the end of an episode, the ``formed_at_s`` record.
    - ``formed_bound_s``: the least time from the start at which every robot can be at rest in G(delta)
      (``Monitor.formed_bound_s``, lazy; ``swarm_env.lower_bound``, the formation event).
    - ``start_hold_ticks``: (B, N) how long each robot holds a nonzero command (the formation bound reads it).
    """

    ticks_safe: np.ndarray
    ticks_goal: np.ndarray
    time_to_goal_s: np.ndarray
    goal_since_s: np.ndarray
    min_fault_margin: np.ndarray
    lower_bound_s: np.ndarray
    lower_bound_clock_free_s: np.ndarray
    start_angles_rad: np.ndarray
    start_live: np.ndarray
    start_ticks: np.ndarray
    safe_history: np.ndarray
    recovering: np.ndarray
    events: list[list[dict]]
    formed_since_s: np.ndarray | None = None
    formed_bound_s: np.ndarray | None = None
    start_hold_ticks: np.ndarray | None = None
    start_speed_factor: np.ndarray | None = None
    bounds: Any = None
    """What computes the events' lower bounds (the ``Monitor``'s)."""

    @classmethod
    def empty(cls, batch_size: int) -> EpisodeStats:
        nan = np.full(batch_size, np.nan)
        return cls(
            ticks_safe=np.zeros(batch_size, dtype=np.int64),
            ticks_goal=np.zeros(batch_size, dtype=np.int64),
            time_to_goal_s=nan.copy(),
            goal_since_s=nan.copy(),
            min_fault_margin=np.zeros(batch_size, dtype=np.int64),
            lower_bound_s=nan.copy(),
            lower_bound_clock_free_s=nan.copy(),
            start_angles_rad=np.zeros((batch_size, 0)),
            start_live=np.zeros((batch_size, 0), dtype=bool),
            start_ticks=np.zeros((batch_size, 0), dtype=np.int64),
            safe_history=np.zeros((batch_size, 0), dtype=bool),
            recovering=np.zeros(batch_size, dtype=bool),
            events=[[] for _ in range(batch_size)],
            formed_since_s=nan.copy(),
            formed_bound_s=nan.copy(),
            start_hold_ticks=np.zeros((batch_size, 0), dtype=np.int64),
            start_speed_factor=np.ones((batch_size, 0)),
        )

    def safe_rate_after(self, b: int, tick: int, ticks: int) -> float | None:
        """Fraction of ticks ``tick .. ticks`` (inclusive) at which env b was in S(theta); None if none are left."""
        h = self.safe_history[b, max(tick, 0) : ticks + 1]
        return float(h.mean()) if h.size else None

    def reset(self, core: State, m: TickMetrics, env_mask: np.ndarray) -> None:
        if self.start_angles_rad.shape != core.angle_rad.shape:
            self.start_angles_rad = np.zeros_like(core.angle_rad)
            self.start_live = np.zeros_like(core.live)
            self.start_ticks = np.zeros_like(core.countdown_ticks)
        if self.safe_history.shape[1] != core.config.max_ticks + 1:
            self.safe_history = np.zeros((core.B, core.config.max_ticks + 1), dtype=bool)
        self.ticks_safe[env_mask] = 0
        self.ticks_goal[env_mask] = 0
        self.time_to_goal_s[env_mask] = np.where(m.goal[env_mask], 0.0, np.nan)
        self.goal_since_s[env_mask] = self.time_to_goal_s[env_mask]
        self.min_fault_margin[env_mask] = m.fault_margin[env_mask]
        self.lower_bound_s[env_mask] = np.nan
        self.lower_bound_clock_free_s[env_mask] = np.nan
        self.start_angles_rad[env_mask] = core.angle_rad[env_mask]
        self.start_live[env_mask] = core.live[env_mask]
        self.start_ticks[env_mask] = core.countdown_ticks[env_mask]
        if self.start_hold_ticks.shape != core.angle_rad.shape:
            self.start_hold_ticks = np.zeros(core.angle_rad.shape, dtype=np.int64)
            self.start_speed_factor = np.ones(core.angle_rad.shape)
        self.start_speed_factor[env_mask] = core.speed_factor[env_mask]
        self.start_hold_ticks[env_mask] = self.bounds.hold_ticks_of(core.period_ticks, core.longest_period_ticks)[
            env_mask]
        # Every robot is at rest at a reset: the start is formed when it is in G.
        self.formed_since_s[env_mask] = np.where(m.goal[env_mask], 0.0, np.nan)
        self.formed_bound_s[env_mask] = np.nan
        self.safe_history[env_mask] = False
        self.safe_history[env_mask, 0] = m.safe[env_mask]
        self.recovering[env_mask] = False
        for b in np.flatnonzero(env_mask):
            self.events[b] = []

    def update(self, core: State, m: TickMetrics) -> None:
        t = core.time_s
        any_done = episode_kernel(
            m.safe, m.goal, m.fault_margin, t, core.tick, self.ticks_safe, self.ticks_goal, self.time_to_goal_s,
            self.goal_since_s, self.min_fault_margin, self.recovering, self.safe_history,
        )
        formed_kernel(m.goal, core.live, core.cmd_radps, core.speed_radps, t, self.formed_since_s)
        if any_done:
            for b in np.flatnonzero(self.recovering & m.goal):
                unsafe_now = int(core.tick[b] - self.ticks_safe[b])
                for ev in self.events[b]:
                    if ev["recovery_time_s"] is None:
                        ev["recovery_time_s"] = float(t[b] - ev["time_s"])
                        ev["safe_during_recovery"] = unsafe_now == ev.pop("_unsafe_ticks_at")
                self.recovering[b] = False

    def record_event(self, core: State, b: int, kind: str, robots: list[int]) -> None:
        """Called by the core right after an event took effect in env b (before this tick's update)."""
        self.events[b].append(
            {
                "time_s": float(core.tick[b] * core.config.tick_s),  # one env: O(1), not O(B)
                "kind": kind,
                "robots": [int(i) for i in robots],
                "lower_bound_s": None,  # computed on first read (see event_records)
                "_angles": core.angle_rad[b][core.live[b]].copy(),
                "_obstacles": core.angle_rad[b][core.present[b] & ~core.live[b]].copy(),  # stuck robots
                # A robot that is moving can go on moving at once; a stopped one waits for its planning tick.
                "_start_ticks": np.where(
                    core.cmd_radps[b] == 0.0, core.countdown_ticks[b], 0
                )[core.live[b]].copy(),
                "recovery_time_s": None,
                "safe_during_recovery": None,
                "_unsafe_ticks_at": int(core.tick[b] - 1 - self.ticks_safe[b]),
                "_tick": int(core.tick[b]),
                "_speed_factor": core.speed_factor[b][core.live[b]].copy(),
                # The safe ceiling's clock: only a robot at rest (command and speed 0) waits for its planning tick;
                # one that still coasts under the acceleration limit moves at once.
                "_rest_start_ticks": np.where(
                    (core.cmd_radps[b] == 0.0) & (core.speed_radps[b] == 0.0), core.countdown_ticks[b], 0
                )[core.live[b]].copy(),
            }
        )
        self.recovering[b] = True

    def event_records(self, core: State, b: int) -> list[dict]:
        """The events of env b as plain dicts, with each one's lower bound filled in (computed once)."""
        out = []
        for ev in self.events[b]:
            if ev["lower_bound_s"] is None:
                lb = self.bounds.lower_bound_of(
                    ev["_angles"], ev["_start_ticks"], from_rest=False, obstacles=ev["_obstacles"]
                )
                ev["lower_bound_s"] = None if math.isinf(lb) else lb  # inf: stuck robots wall off the goal
            out.append({k: v for k, v in ev.items() if not k.startswith("_")})
        return out


    def safe_rate_ceiling(self, b: int, ticks: int) -> float:
        """An upper bound on the fraction of ticks 1..``ticks`` that any controller could keep env b in S(theta),
        given its episode's events (the start, then every crash, stuck robot, join and corruption that took
        effect). From the state at each of them (the last of its tick), no tick before the clock-aware bound on
        re-entering S(theta) can be safe unless that state was, up to the next event, which may change the state
        at once (a join can close a gap). The ceiling counts every other tick as safe."""
        if ticks < 1:
            return 1.0
        dt = self.bounds.config.tick_s
        live = self.start_live[b]
        segments: dict[int, tuple] = {0: (self.start_angles_rad[b][live], self.start_ticks[b][live], None,
                                          bool(self.safe_history[b, 0]), self.start_speed_factor[b][live])}
        for ev in self.events[b]:
            segments[ev["_tick"]] = (ev["_angles"], ev["_rest_start_ticks"], ev["_obstacles"], None,
                                     ev["_speed_factor"])
        starts = sorted(segments)
        forced = 0
        for k, t0 in enumerate(starts):
            t1 = starts[k + 1] if k + 1 < len(starts) else ticks + 1
            angles, start, obstacles, safe, factor = segments[t0]
            if safe:
                continue
            lb = self.bounds.safe_bound_of(angles, start, obstacles, factor)
            end = t1 if math.isinf(lb) else min(t0 + round(lb / dt), t1)
            forced += max(0, min(end, ticks + 1) - max(t0, 1))
        return (ticks - forced) / ticks


class Monitor:
    """What is measured of B environments: the per-tick metrics (``tick``), the episode statistics (``episode``),
    the fault events and the lower-bound cache. It reads the state and never writes it.

    ``bounds`` computes lower bounds (``lower_bound_of(angles_rad, start_ticks, from_rest=, obstacles=)``, seconds):
    the core hands it its task's ``swarm_env.bounds.Bounds`` (``Task.bounds``), and the monitor holds them.
    ``measure(state, metrics, env_mask)`` fills the per-tick metrics (the task's goal hook, ``Task.measure``;
    ``TickMetrics.update`` by default).
    """

    def __init__(self, batch_size: int, bounds: Any, measure: Any = None) -> None:
        self.bounds = bounds
        self.measure = measure if measure is not None else (lambda state, m, mask: m.update(state, mask))
        self.tick = TickMetrics.empty(batch_size)
        self.episode = EpisodeStats.empty(batch_size)
        self.episode.bounds = bounds
        self._all = np.ones(batch_size, dtype=bool)

    def reset(self, state: State, env_mask: np.ndarray) -> None:
        """The environments in ``env_mask`` were reset: their metrics and a fresh episode."""
        self.measure(state, self.tick, env_mask)
        self.episode.reset(state, self.tick, env_mask)

    def update(self, state: State) -> None:
        """After a tick: every environment's metrics and episode statistics."""
        self.measure(state, self.tick, self._all)
        self.episode.update(state, self.tick)

    def record_event(self, state: State, b: int, kind: str, robots: list[int]) -> None:
        self.episode.record_event(state, b, kind, robots)

    def lower_bound_s(self, state: State, env_ids: Sequence[int] | None = None) -> np.ndarray:
        """(B,) the clock-aware least time from each episode's start to the goal (computed once per episode, for
        the envs in ``env_ids``, all by default; the others may still be NaN)."""
        ep = self.episode
        for b in state.env_ids(env_ids):
            if math.isnan(ep.lower_bound_s[b]):
                live = ep.start_live[b]
                ep.lower_bound_s[b] = self.bounds.lower_bound_of(ep.start_angles_rad[b][live], ep.start_ticks[b][live])
        return ep.lower_bound_s

    def formed_bound_s(self, state: State, env_ids: Sequence[int] | None = None) -> np.ndarray:
        """(B,) the least time from each episode's start at which every robot can be at rest in G(delta) (the
        formation event's bound; computed once per episode, for the envs in ``env_ids``, all by default)."""
        ep = self.episode
        for b in state.env_ids(env_ids):
            if math.isnan(ep.formed_bound_s[b]):
                live = ep.start_live[b]
                ep.formed_bound_s[b] = self.bounds.formed_bound_of(
                    ep.start_angles_rad[b][live], ep.start_ticks[b][live], ep.start_hold_ticks[b][live],
                    ep.start_speed_factor[b][live])
        return ep.formed_bound_s

    def lower_bound_clock_free_s(self, state: State, env_ids: Sequence[int] | None = None) -> np.ndarray:
        """(B,) the clock-free bound of each episode's start (every robot may move at t = 0 at full speed)."""
        ep = self.episode
        for b in state.env_ids(env_ids):
            if math.isnan(ep.lower_bound_clock_free_s[b]):
                ep.lower_bound_clock_free_s[b] = self.bounds.lower_bound_of(ep.start_angles_rad[b][ep.start_live[b]])
        return ep.lower_bound_clock_free_s
