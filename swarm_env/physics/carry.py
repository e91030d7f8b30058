"""Carrying the body: the transport state of a pymunk backend's environments, lifting the body, the grips and the
robots' vertical loads. ``PymunkBackend.start_transport`` lifts; the backend's drive kernel then steers every
gripping robot (``swarm_env.physics.kernels``), and ``Carry.update_loads`` follows each tick."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env import checks
from swarm_env.physics import kernels as K


class Carry:
    """The transport of B environments of N slots (the arrays are ``PymunkBackend``'s attributes of the same names).

    transporting : (B,) bool, environments whose body is lifted. gripping : (B, N) bool, robots holding it.
    body_pose : (B, 3) float64, (x, y, angle) of the body's gc and rotation, metres, radians. load_n : (B, N) float64,
    each gripping robot's vertical load this tick, newtons (NaN elsewhere or when tipped). tipped : (B,) bool, this
    tick the gc was outside the grippers' convex hull. rec : (B,) int64, the carried body's record in the backend's
    state; target_m (B, 2), speed_mps (B,), weight_n (B,): where it goes, how fast, its weight.
    """

    def __init__(self, batch_size: int, n_slots: int, gc: NDArray[np.float64]) -> None:
        B, N = batch_size, n_slots
        self.transporting = np.zeros(B, dtype=bool)
        self.gripping = np.zeros((B, N), dtype=bool)
        self.body_pose = np.zeros((B, 3))
        self.body_pose[:, :2] = gc
        self.load_n = np.full((B, N), np.nan)
        self.tipped = np.zeros(B, dtype=bool)
        self.rec = np.zeros(B, dtype=np.int64)
        self.target_m = np.zeros((B, 2))
        self.speed_mps = np.zeros(B)
        self.weight_n = np.zeros(B)

    def drop(self, b: int, gc: NDArray[np.float64]) -> None:
        """Env b's body rests at ``gc``, unturned, and nobody grips it (a new episode)."""
        self.transporting[b] = False
        self.gripping[b] = False
        self.load_n[b] = np.nan
        self.tipped[b] = False
        self.body_pose[b] = (gc[0], gc[1], 0.0)

    def start(
        self,
        backend: Any,
        ids: NDArray[np.int64],
        *,
        target_m: Any = (0.0, 0.0),
        body_mass_kg: float = 10.0,
        gravity_mps2: float = 9.81,
        speed_mps: float | None = None,
        gain_per_s: float = 0.5,
        turn_gain_per_s: float = 1.0,
    ) -> None:
        """Lift the body in envs ``ids`` of ``backend`` and start carrying it to ``target_m`` (x, y) metres.

        The static body becomes a dynamic one of mass ``body_mass_kg`` (uniform: its moment from its shape), each
        live robot grips it with a ``PivotJoint`` at its centre (robots and body become one rigid assembly that
        does not collide with itself), and stuck robots are left on the floor (taken out of the space: the lifted
        body passes over them). From then on the drive controller moves every gripping robot with the velocity its
        grip point needs for the body to head for the target at ``min(speed_mps, gain_per_s * distance)`` (default
        speed: omega / 2, leaving wheel speed for steering) while turning back to its original orientation
        (``turn_gain_per_s``); the robots' shadow angles are measured in the body's frame, so the structure metrics
        keep their meaning. A crash releases that robot's grip. Each tick ``load_n`` holds every gripping robot's
        vertical load (``swarm_env.physics.loads``: least-norm, non-negative, static equilibrium of the weight
        ``body_mass_kg * gravity_mps2``) and ``tipped`` says where there is none (gc outside the grippers' hull).
        """
        core = backend.core
        tgt = np.asarray(target_m, dtype=np.float64).reshape(-1)
        if tgt.shape != (2,) or not np.all(np.isfinite(tgt)):
            raise ValueError(f"target_m must be two finite numbers (x, y) in metres, got {target_m!r}")
        body_mass_kg = checks.positive(body_mass_kg, "body_mass_kg", unit="kg")
        gravity_mps2 = checks.positive(gravity_mps2, "gravity_mps2", unit="m/s^2")
        gain_per_s = checks.positive(gain_per_s, "gain_per_s", unit="1/s")
        turn_gain_per_s = checks.finite(turn_gain_per_s, "turn_gain_per_s", lo=0.0, unit="1/s")
        speed = (0.5 * core.config.max_speed_mps if speed_mps is None
                 else checks.positive(speed_mps, "speed_mps", unit="m/s"))
        if ids.size and (ids.min() < 0 or ids.max() >= core.B):
            raise ValueError(f"env_ids must lie in [0, {core.B}), got {ids.tolist()}")
        if self.transporting[ids].any():
            raise ValueError(f"envs {ids[self.transporting[ids]].tolist()} are already transporting; reset them first")
        backend._par[K.P_TRGAIN] = float(gain_per_s)
        backend._par[K.P_TRROT] = float(turn_gain_per_s)
        backend._sync_all()
        gc = backend._gc
        for b in ids:
            b = int(b)
            w = backend._worlds[b]
            assert w is not None
            mass = float(body_mass_kg)
            w.lift(backend._body_shape, core.body, mass, gc)
            self.transporting[b] = True
            self.target_m[b] = tgt
            self.speed_mps[b] = speed
            self.weight_n[b] = mass * float(gravity_mps2)
            self.body_pose[b] = (gc[0], gc[1], 0.0)
            for i in np.flatnonzero(backend._mode[b] == K.MODE_LIVE):
                self.grip(w, b, int(i))
            backend._sync(b)  # stuck robots: MODE_STUCK -> MODE_LEFT
            backend._refresh(b)
            self.update_loads(backend._state, backend._off, backend.position_m, b)

    def grip(self, world: Any, b: int, i: int) -> None:
        """Robot i of env b grips the lifted body (``world``: the env's pymunk objects)."""
        world.grip_robot(i)
        self.gripping[b, i] = True

    def update_loads(self, state: NDArray[np.float64], off: NDArray[np.int64], position_m: NDArray[np.float64],
                     b: int | None = None) -> None:
        """Each gripping robot's vertical load in env b (every carrying env when None, after a tick: the body's pose
        read from its record in ``state`` first), and whether the body tipped."""
        from swarm_env.physics.loads import vertical_loads

        envs = np.flatnonzero(self.transporting) if b is None else [b]
        ox, oy, oa = off[1], off[2], off[0]
        for e in envs:
            if b is None:
                rec = state[e, self.rec[e]]
                self.body_pose[e] = (rec[ox], rec[oy], rec[oa])
            grip = np.flatnonzero(self.gripping[e])
            self.load_n[e] = np.nan
            f = vertical_loads(position_m[e, grip], self.body_pose[e, :2], float(self.weight_n[e]))
            self.tipped[e] = f is None
            if f is not None:
                self.load_n[e, grip] = f
