"""What a privileged policy sees of the simulator: a read-only snapshot of the batched state, taken every tick.

A policy never gets the core. A *local* policy gets the observation only (``core.observe()``, a fresh array). A
*privileged* policy declares itself with a class attribute ``privileged = True``; if it also has a method
``observe_state(state)``, the rollout calls it with a ``StateSnapshot`` before every call of ``predict`` (a
centralised controller such as the oracle plans on it). A policy whose factory asks for the whole-ring observation
(``env_overrides = {"privileged_obs": True}``, Algorithm 1) is privileged too: it sees more than a robot could.
The leaderboard marks privileged policies and ranks them apart from local ones.

Why a write cannot reach the core:

- every array of a snapshot is a copy made for that tick, with its writeable flag off (a write raises; a policy
  that turns the flag back on writes to its own copy, which the next tick replaces);
- ``config``, ``body`` and ``travel`` are the rollout's own deep copies, made once per rollout (the core owns
  another copy of its config: see ``Core``);
- the snapshot is a frozen dataclass that holds no reference to the core, its backend or its episode statistics.

What this cannot stop: Python gives a policy the whole interpreter (``gc``, stack frames, importing and patching
modules). Such a policy can still find the core; the record of an episode that reaches the goal faster than its
lower bound is flagged (``swarm_env.records``) and the leaderboard refuses to rank it, which is what catches a
teleport made that way.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from swarm_env.bounds import Bounds
    from swarm_env.config import EnvConfig
    from swarm_env.core import Core
    from swarm_env.geometry import ConvexBody
    from swarm_env.lower_bound import Clock

__all__ = ["StateSnapshot", "StateSource", "is_privileged", "wants_state"]


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    out = np.array(a, copy=True)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class StateSnapshot:
    """The state of a batch of B environments with N robot slots at the start of a tick (before the policy acts).

    Attributes
    ----------
    config : EnvConfig
        The episode's config (a copy).
    body : ConvexBody
        The body's path (a copy); ``travel`` its exact travel-time map and ``bounds`` the lower bound's
        ``swarm_env.bounds.Bounds`` (copies).
    tau_radps, min_sep_rad : float
        The commanded angular speed limit (rad/s) and the least separation of two neighbours (radians).
    tick : (B,) int64
        Ticks since reset; ``time_s`` the same in seconds.
    angle_rad : (B, N) float64
        Every slot's angle on the path, radians.
    live, present : (B, N) bool
        Live robots (present and not stuck or crashed) and present ones (live or stuck).
    cmd_radps, speed_radps : (B, N) float64
        The command each robot holds and its current angular speed, rad/s.
    countdown_ticks, period_ticks : (B, N) int64
        Ticks until each robot's next planning tick, and its planning period; ``plans`` the robots that take a new
        command on this tick.
    n_events : (B,) int64
        Fault events that took effect since reset (a new one means the task changed: re-plan).
    first : bool
        True on the first snapshot of a rollout (a new batch of episodes begins).
    speed_factor : (B, N) float64
        Each robot's share of the speed limits (``speed_factor_range``; 1 at the nominal speed).
    honest : (B, N) bool
        False for the adversaries (``adversary_share``), which the goal and the safe state leave out.
    """

    config: EnvConfig
    body: ConvexBody
    travel: object
    bounds: Bounds
    tau_radps: float
    min_sep_rad: float
    tick: NDArray[np.int64]
    angle_rad: NDArray[np.float64]
    live: NDArray[np.bool_]
    present: NDArray[np.bool_]
    cmd_radps: NDArray[np.float64]
    speed_radps: NDArray[np.float64]
    countdown_ticks: NDArray[np.int64]
    period_ticks: NDArray[np.int64]
    n_events: NDArray[np.int64]
    first: bool
    speed_factor: NDArray[np.float64] | None = None
    honest: NDArray[np.bool_] | None = None

    @property
    def B(self) -> int:  # noqa: N802  (the core's name)
        return int(self.angle_rad.shape[0])

    @property
    def N(self) -> int:  # noqa: N802
        return int(self.angle_rad.shape[1])

    @property
    def time_s(self) -> NDArray[np.float64]:
        """(B,) simulated seconds since reset."""
        return self.tick * self.config.tick_s

    @property
    def plans(self) -> NDArray[np.bool_]:
        """(B, N) live robots that take a new command on this tick."""
        return self.live & (self.countdown_ticks == 0)

    def clock_of(self, start_ticks: NDArray[np.int64], *, from_rest: bool = True) -> Clock:
        """The planning clock of robots that first plan in ``start_ticks`` ticks: ``Bounds.clock_of`` of this
        snapshot's copy of the core's bounds (one definition of the clock, so the oracle plans against the bound it
        is scored by)."""
        return self.bounds.clock_of(start_ticks, from_rest=from_rest)


class StateSource:
    """Takes the snapshots of one rollout: deep copies of the core's config, body and travel-time map once, fresh
    read-only copies of its arrays every tick. Holds no reference to the core between calls."""

    def __init__(self, core: Core) -> None:
        self._config, self._body, self._bounds = copy.deepcopy((core.config, core.body, core.monitor.bounds))
        self._first = True

    def snapshot(self, core: Core) -> StateSnapshot:
        first, self._first = self._first, False
        return StateSnapshot(
            config=self._config, body=self._body, travel=self._bounds.travel, bounds=self._bounds,
            tau_radps=float(core.tau_radps), min_sep_rad=float(core.min_sep_rad), tick=_frozen(core.tick),
            angle_rad=_frozen(core.angle_rad), live=_frozen(core.live), present=_frozen(core.present),
            cmd_radps=_frozen(core.cmd_radps), speed_radps=_frozen(core.speed_radps),
            countdown_ticks=_frozen(core.countdown_ticks), period_ticks=_frozen(core.period_ticks),
            n_events=_frozen(np.fromiter((len(e) for e in core.episode.events), np.int64, core.B)), first=first,
            speed_factor=_frozen(core.speed_factor), honest=_frozen(core.honest),
        )


def is_privileged(policy: Any) -> bool:
    """Whether a policy (or its factory) declares itself privileged (``privileged = True``)."""
    return getattr(policy, "privileged", False) is True


def wants_state(policy: Any) -> bool:
    """Whether the rollout hands ``policy`` a snapshot every tick: it declares itself privileged and has
    ``observe_state``. A policy with ``observe_state`` that does not declare itself privileged is refused, and so is
    one with ``bind`` (policies used to get the core through it; none does now)."""
    if hasattr(policy, "bind"):
        raise ValueError(
            f"{type(policy).__name__} has bind(): a policy never gets the simulator's core. A local policy acts on "
            "its observation only; a centralised controller declares privileged = True and implements "
            "observe_state(state) to get a read-only StateSnapshot every tick (swarm_env.snapshot)"
        )
    has = callable(getattr(policy, "observe_state", None))
    if has and not is_privileged(policy):
        raise ValueError(
            f"{type(policy).__name__} has observe_state() but does not declare privileged = True: only a privileged "
            "policy gets the state (and the leaderboard ranks it apart from local policies); set the class "
            "attribute privileged = True, or drop observe_state() to act on the observation"
        )
    return has
