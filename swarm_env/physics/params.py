"""Parameters of the pymunk backend (robots, drive, solver) and its error type.

Everything here is about *how* the physics is simulated; the task itself (body, speeds, timing, faults) stays in
``swarm_env.EnvConfig``, so a policy sees the same task in both backends.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from swarm_env import checks


class PhysicsError(FloatingPointError, ValueError):
    """A non-finite number was about to enter a pymunk space, or came out of one.

    pymunk turns a NaN velocity or force into NaN positions silently, and a NaN position poisons every contact it
    touches; the backend validates what it sets and reads and raises this instead. It is a ``ValueError`` too, as
    the kinematic core's error for NaN actions is.
    """


@dataclasses.dataclass(frozen=True)
class PhysicsParams:
    """How the pymunk backend simulates the robots. Units are in the names; defaults in each field's doc.

    Validated on construction: a bad value raises ``ValueError`` saying what to change.
    """

    substeps: int = 4
    """pymunk steps per 0.1 s tick (the drive controller runs at every one): 4 gives 25 ms steps, in which a robot
    at 0.2 m/s moves 5 mm, a tenth of its radius, so contacts stay shallow."""
    robot_mass_kg: float = 1.0
    """Mass of one robot, kg (a uniform disc of radius ``robot_radius_m``)."""
    drive_force_n: float = 10.0
    """Traction: the largest force a robot's wheels exert on the floor, newtons. The drive is a velocity motor with
    this force limit (pymunk's kinematic "control body" + PivotJoint pattern), so a robot reaches its wheel speeds
    within one step when free (10 N on 1 kg: 0.25 m/s per 25 ms) but cannot shove a live neighbour, which resists
    with the same force."""
    lateral_force_n: float = 40.0
    """Sideways grip: the largest force across its heading a robot's wheels hold before they slip, newtons. It must
    exceed the traction times tan(alpha / 2) at a corner of exterior angle alpha, or two robots pushing head-on at
    the corner squeeze each other outwards and one rides over the other (90 degrees: 1 x traction; a triangle's 120
    degrees: 1.7 x); 4 x covers corners up to 152 degrees."""
    heading_gain_per_s: float = 10.0
    """k_theta: proportional gain of the heading loop, rad/s per rad of heading error."""
    path_gain_per_m: float | None = None
    """k_e: the travel direction turns by atan(k_e * e) toward the path when the robot is e metres off it. None
    means 1 / robot_radius_m; it must exceed 1 / (2 * robot_radius_m) for two robots pressed together to stay on the
    path instead of riding over each other (the contact normal tilts by about e / (2 r))."""
    max_tilt_rad: float = 0.3
    """The largest angle by which the path correction turns the heading away from the path tangent, radians. Kept
    small so that the wheels' sideways grip, not their rolling direction, faces a push off the path."""
    robot_friction: float = 0.0
    """Friction coefficient of a robot's shape (robot-robot friction is the product of the two). 0: round,
    frictionless bumpers. With friction, a pushing neighbour's contact torques a robot off its heading (mu * N * r
    outweighs the heading loop), its wheels then roll it sideways and, in a crowd, over its neighbour."""
    body_friction: float = 0.0
    """Friction coefficient of the body's shape: robots slide along the body they touch (their wheels are on the
    floor; the body's edge only guides them)."""
    solver_iterations: int = 10
    """pymunk's ``Space.iterations``."""
    collision_slop_m: float | None = None
    """pymunk's ``Space.collision_slop``: overlap allowed without correction, metres. None means
    robot_radius_m / 50 (1 mm by default). pymunk's own default (0.1) is for pixel units, far too large here."""
    still_rad: float = 1e-9
    """A robot whose shadow angle changed by less than this in a tick has not moved, for the direction and reversal
    bookkeeping (``reversals``): contact solver noise of 1e-12 rad is not a reversal."""

    def __post_init__(self) -> None:
        def plain(name: str, checked: float) -> None:
            # a numpy scalar or Fraction is stored as a plain number: the params go to JSON and pymunk as they are
            if not checks.is_plain(getattr(self, name)):
                object.__setattr__(self, name, checked)

        for name in ("substeps", "solver_iterations"):
            plain(name, checks.integer(getattr(self, name), f"PhysicsParams.{name}", lo=1))
        for name in ("robot_mass_kg", "drive_force_n", "lateral_force_n", "heading_gain_per_s", "max_tilt_rad"):
            plain(name, checks.positive(getattr(self, name), f"PhysicsParams.{name}"))
        for name in ("path_gain_per_m", "collision_slop_m"):
            if getattr(self, name) is not None:
                plain(name, checks.positive(getattr(self, name), f"PhysicsParams.{name}"))
        for name in ("robot_friction", "body_friction", "still_rad"):
            plain(name, checks.finite(getattr(self, name), f"PhysicsParams.{name}", lo=0.0))

    def replace(self, **changes: Any) -> PhysicsParams:
        """A copy with some fields changed (validated like a new one)."""
        return dataclasses.replace(self, **changes)


def as_params(params: PhysicsParams | dict[str, Any] | None) -> PhysicsParams:
    """Accept PhysicsParams, a dict of its fields, or None (the defaults)."""
    if params is None:
        return PhysicsParams()
    if isinstance(params, PhysicsParams):
        return params
    if isinstance(params, dict):
        names = {f.name for f in dataclasses.fields(PhysicsParams)}
        unknown = sorted(set(params) - names)
        if unknown:
            raise ValueError(f"unknown PhysicsParams field(s) {unknown}; known: {', '.join(sorted(names))}")
        return PhysicsParams(**params)
    raise ValueError(f"params must be a PhysicsParams, a dict of its fields or None, got {type(params).__name__}")
