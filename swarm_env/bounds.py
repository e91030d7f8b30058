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

    def clock_of(self, start_ticks: NDArray[np.int64], *, from_rest: bool = True) -> Clock:
        """The planning clock of robots that first plan in ``start_ticks`` ticks (the acceleration ramp applies
        from rest only: a moving robot's speed is not known to the bound, which then leaves the ramp out)."""
        cfg = self.config
        accel = cfg.max_accel_radps2 if from_rest else None
        start = np.asarray(start_ticks, dtype=np.int64)
        if self.body.is_circle:
            # The ramp climbs towards the commanded limit tau; the geometric limit is lower still (constant here).
            top = getattr(self.travel, "v_radps", self.tau_radps)
            return Clock(cfg.tick_s, start, accel, top if accel is not None else None)
        if cfg.path_motion == "integrated":
            # The motion follows the path's limit within the tick: the travel-time map bounds it exactly, and the
            # ramp's reach bounds it apart (a robot's speed never exceeds what it asked for).
            return Clock(cfg.tick_s, start, accel, self.tau_radps if accel is not None else None)
        # path_motion "euler": the kernel applies the cap at the start-of-tick angle, rolled out by the bound.
        body, omega = self.body, cfg.max_speed_mps
        return Clock(cfg.tick_s, start, accel, self.tau_radps, lambda phi: body.speed_limit_radps(phi, omega))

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
        angles_rad = np.asarray(angles_rad)
        if angles_rad.ndim != 1 or angles_rad.dtype.kind not in "iuf" or not np.all(np.isfinite(angles_rad)):
            raise ValueError(f"angles_rad must be a 1-D array of finite angles in radians, got {angles_rad!r:.200}")
        if angles_rad.size == 0:
            return math.nan
        clock = None if start_ticks is None else self.clock_of(start_ticks, from_rest=from_rest)
        return lower_bound_s(
            angles_rad, delta_rad=self.config.delta_rad, travel=self.travel, min_sep_rad=self.min_sep_rad, clock=clock,
            obstacles_rad=obstacles,
        )
