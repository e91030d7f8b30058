"""The least time to the goal for one config: the travel-time map, the planning clock and the bound's solver.

``Bounds(config)`` is what the monitor, the records and the oracle ask for a lower bound (``swarm_env.lower_bound``
holds the solver; this module ties it to a config's body, speed limits and clock). The core builds one; a
privileged policy's snapshot carries a copy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import EnvConfig
from swarm_env.lower_bound import Clock, ConstantSpeed, lower_bound_s
from swarm_env.ring import TWO_PI


class Bounds:
    """Lower bounds on the time to G(delta) for robots of ``config``.

    Attributes
    ----------
    travel : ``ConstantSpeed`` on the circle, ``ConvexBody.travel_time`` on a polygon: the exact time to travel
        between two angles at the speed limits (the path's geometric limit and tau).
    """

    def __init__(self, config: EnvConfig) -> None:
        self.config = config
        self.body = config.body_geometry
        self.tau_radps = config.tau_radps
        self.min_sep_rad = config.min_separation_rad
        if self.body.is_circle:
            self.travel: Any = ConstantSpeed(min(self.tau_radps, config.max_speed_mps / float(self.body.path_h_m[0])))
        else:
            self.travel = self.body.travel_time(config.max_speed_mps, self.tau_radps)

    def clock_of(
        self, start_ticks: NDArray[np.int64], *, from_rest: bool = True, hold_ticks: NDArray[np.int64] | None = None,
        speed_factor: NDArray[np.float64] | None = None,
    ) -> Clock:
        """The planning clock of robots that first plan in ``start_ticks`` ticks (the acceleration ramp applies
        from rest only: a moving robot's speed is not known to the bound, which then leaves the ramp out);
        ``hold_ticks``: how long each robot holds a nonzero command (the formation event's bound reads it);
        ``speed_factor``: each robot's share of the speed limits (``speed_factor_range``; None: all nominal)."""
        cfg = self.config
        accel = cfg.max_accel_radps2 if from_rest else None
        start = np.asarray(start_ticks, dtype=np.int64)
        hold = None if hold_ticks is None else np.asarray(hold_ticks, dtype=np.int64)
        factor = None if speed_factor is None or np.all(np.asarray(speed_factor) == 1.0) else speed_factor
        if self.body.is_circle:
            # The ramp climbs towards the commanded limit tau; the geometric limit is lower still (constant here).
            top = getattr(self.travel, "v_radps", self.tau_radps)
            # Braking is charged only where the order rule alone can stop a robot at once: not beside adversaries,
            # which the goal leaves out (lower_bound's "The formation event").
            steady = cfg.adversary_share[1] <= 0.0
            return Clock(cfg.tick_s, start, accel, top if accel is not None else None, hold_ticks=hold,
                         steady_cap=steady, speed_factor=factor)
        if cfg.path_motion == "integrated":
            # The motion follows the path's limit within the tick: the travel-time map bounds it exactly, and the
            # ramp's reach bounds it apart (a robot's speed never exceeds what it asked for).
            return Clock(cfg.tick_s, start, accel, self.tau_radps if accel is not None else None, hold_ticks=hold,
                         speed_factor=factor)
        # path_motion "euler": the kernel applies the cap at the start-of-tick angle, rolled out by the bound.
        body, omega = self.body, cfg.max_speed_mps
        return Clock(cfg.tick_s, start, accel, self.tau_radps, lambda phi: body.speed_limit_radps(phi, omega),
                     hold_ticks=hold, speed_factor=factor)

    def hold_ticks_of(self, period_ticks: NDArray[np.int64], longest_period_ticks: NDArray[np.int64]) -> NDArray:
        """How long each robot holds a nonzero command, ticks: its own period, or the longest period of all
        (``moving_wait``), as the core's planning does."""
        return np.asarray(period_ticks if self.config.moving_wait == "own_period" else longest_period_ticks,
                          dtype=np.int64)

    def formed_bound_of(
        self, angles_rad: NDArray[np.float64], start_ticks: NDArray[np.int64], hold_ticks: NDArray[np.int64],
        speed_factor: NDArray[np.float64] | None = None,
    ) -> float:
        """The least time at which robots at rest at ``angles_rad`` (radians), first planning in ``start_ticks``
        ticks and holding a nonzero command for ``hold_ticks``, can all be at rest in G(delta) (seconds; the
        formation event's bound, ``swarm_env.lower_bound``); ``speed_factor``: each robot's share of the speed
        limits."""
        angles_rad = _angles(angles_rad)
        if angles_rad.size == 0:
            return math.nan
        return lower_bound_s(
            angles_rad, delta_rad=self.config.delta_rad, travel=self.travel, min_sep_rad=self.min_sep_rad,
            clock=self.clock_of(start_ticks, hold_ticks=hold_ticks, speed_factor=speed_factor), at_rest=True,
        )

    def safe_bound_of(
        self, angles_rad: NDArray[np.float64], start_ticks: NDArray[np.int64], obstacles: NDArray[np.float64],
        speed_factor: NDArray[np.float64] | None = None,
    ) -> float:
        """The least time in which live robots at ``angles_rad`` can be in S(theta) (seconds): the clock-aware
        goal bound with the goal's largest gap set to theta, from a state in which robots with ``start_ticks`` > 0
        wait that many ticks and the others may move at once at full speed (no ramp); stuck robots at
        ``obstacles`` cannot be passed. 0 if already safe, inf if S(theta) cannot be reached (fewer than two live
        robots, theta below the even gap 2*pi/n, or stuck robots in the way)."""
        angles_rad = _angles(angles_rad)
        n = angles_rad.size
        theta = self.config.theta_rad
        if n < 2 or theta < TWO_PI / n - 1e-12:
            return math.inf
        return lower_bound_s(
            angles_rad, delta_rad=max(theta - TWO_PI / n, 0.0), travel=self.travel, min_sep_rad=self.min_sep_rad,
            clock=self.clock_of(start_ticks, from_rest=False, speed_factor=speed_factor), obstacles_rad=obstacles,
        )

    def lower_bound_of(
        self,
        angles_rad: NDArray[np.float64],
        start_ticks: NDArray[np.int64] | None = None,
        *,
        from_rest: bool = True,
        obstacles: NDArray[np.float64] | None = None,
    ) -> float:
        """The least time to the goal state from live robots at ``angles_rad`` (seconds): clock-aware when
        ``start_ticks`` (ticks until each robot's next planning tick) is given, clock-free otherwise; stuck robots
        at ``obstacles`` (radians) cannot be passed (inf if they wall off the goal)."""
        angles_rad = _angles(angles_rad)
        if angles_rad.size == 0:
            return math.nan
        clock = None if start_ticks is None else self.clock_of(start_ticks, from_rest=from_rest)
        return lower_bound_s(
            angles_rad, delta_rad=self.config.delta_rad, travel=self.travel, min_sep_rad=self.min_sep_rad, clock=clock,
            obstacles_rad=obstacles,
        )




def _angles(angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """``angles_rad`` as a validated 1-D array of finite radians (ValueError otherwise)."""
    a = np.asarray(angles_rad)
    if a.ndim != 1 or a.dtype.kind not in "iuf" or not np.all(np.isfinite(a)):
        raise ValueError(f"angles_rad must be a 1-D array of finite angles in radians, got {a!r:.200}")
    return a
