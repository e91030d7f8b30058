"""The pymunk backend: two-wheeled robots with real contacts, simulated by pymunk.

``PymunkBackend`` implements ``swarm_env.core.Backend`` (the motion, sync and pose hooks the core calls);
``make_core`` with ``backend="pymunk"`` builds a ``Core`` with it, and the backend's own attributes and calls are on
``core.backend``. Same state arrays and the same step contract as the kinematic backend; only the motion of a tick
differs. Each tick, the ``move`` hook lets the shared dynamics plan and actuate (``dynamics.plan``: ``speed_radps``
then holds each live robot's target angular speed, within tau and the geometric limit), then moves the robots with
pymunk and writes back what happened: ``angle_rad`` is each robot's real position's angle around gc (the paper's
shadow robot), and speed, distance, reversals and direction are kept by the bookkeeping every backend shares
(``swarm_env.dynamics.account_motion``). Messages, faults, metrics, observations and rewards are the core's, so
every policy runs unmodified.

One pymunk ``Space`` per environment of the batch, rebuilt on reset, holds:

- the convex body: a static ``Poly`` (or ``Circle``), frictionless, until it is lifted (``start_transport``);
- per live robot: a dynamic disc (radius ``robot_radius_m``, mass ``PhysicsParams.robot_mass_kg``) and a kinematic
  *control body* joined to it by a ``PivotJoint`` (``max_bias = 0``, ``max_force = drive_force_n``: the wheels'
  traction) and a ``GrooveJoint`` along the robot's heading (``max_bias = 0``, ``max_force = lateral_force_n``: the
  wheels' sideways grip). The controller (``swarm_env.physics.kernels.drive_kernel``) turns the target angular
  speed into wheel speeds of a differential-drive robot, bounded by omega, puts the control body on the robot with
  its heading, moving at the resulting linear velocity along it, and sets the robot's turning rate. The joints
  then drag the robot at that velocity with at most the traction force, and hold it from sliding sideways up to the
  grip force, so contacts (with the body and with other robots, all handled by pymunk) win over the drive: robots
  cannot pass each other or the body;
- per stuck robot: a kinematic disc with zero velocity (an obstacle that does not move), no drive;
- crashed and not-yet-joined robots: nothing.

The spaces follow the core's arrays: at the start of every ``move`` and after every fault event (``sync``) the backend
compares each slot's state (absent / live / stuck) and angle with what its space holds, and adds, removes, freezes
or moves bodies to match (a corrupt event teleports a robot: it is put down at its new angle with zero velocity).

The per-step traffic with pymunk goes through ``pymunk.batch`` (one call per space to read every body, one to set
every velocity), so a tick costs a handful of calls per environment whatever the number of robots.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env import checks, dynamics
from swarm_env.config import MIN_PHYSICS_RADIUS_M
from swarm_env.physics import kernels as K
from swarm_env.physics.params import PhysicsError, PhysicsParams, as_params
from swarm_env.ring import sector_index
from swarm_env.state import State

try:
    import pymunk
    import pymunk.batch as pmb
except ImportError as err:  # pragma: no cover - depends on the install
    raise ImportError(
        'the pymunk backend needs pymunk: pip install "swarm_env[physics]" (or pip install "pymunk>=7")'
    ) from err

TWO_PI = 2.0 * math.pi
GET_FIELDS = pmb.BodyFields.ANGLE | pmb.BodyFields.POSITION | pmb.BodyFields.VELOCITY | pmb.BodyFields.ANGULAR_VELOCITY
SET_FIELDS = GET_FIELDS  # set what is read: pose and velocity (pass-through for every body not driven)
ID_FIELDS = pmb.BodyFields.BODY_ID
GRIP_GROUP = 1  # shapes of the lifted body and of the robots gripping it: one rigid assembly, no self-collisions


@functools.cache
def record_layout() -> tuple[NDArray[np.int64], int]:
    """Offsets of (angle, x, y, vx, vy, angular velocity) in a ``pymunk.batch`` record of ``GET_FIELDS``, and the
    record length. Probed once on a throwaway body with known values rather than assumed: ``pymunk.batch`` is
    "highly experimental" upstream and its layout helpers are newer than its get/set functions."""
    space = pymunk.Space()
    body = pymunk.Body(1.0, 1.0)
    values = (0.125, 1.25, 2.5, 3.75, 5.0, 6.25)
    body.angle = values[0]
    body.position = values[1:3]
    body.velocity = values[3:5]
    body.angular_velocity = values[5]
    space.add(body)
    buf = pmb.Buffer()
    pmb.get_space_bodies(space, GET_FIELDS, buf)
    rec = np.frombuffer(buf.float_buf(), dtype=np.float64)
    stride = len(values)
    rows = rec.reshape(-1, stride) if rec.size % stride == 0 else np.zeros((0, stride))
    ours = [row for row in rows if np.isin(values, row).all()]
    if len(ours) != 1:
        raise ImportError(f"unexpected pymunk.batch record layout ({rec.tolist()}); the pymunk backend needs pymunk 7")
    offsets = np.array([int(np.flatnonzero(ours[0] == v)[0]) for v in values], dtype=np.int64)
    return offsets, stride


def _edge_segments(geo: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The body's edges in the order of its path sectors: (E, 4) world (ax, ay, bx, by) and (E,) the distance of each
    edge's line from the world origin along the sector's outward normal. A circle gets dummies (unused)."""
    E = len(geo.path_normal_angle)
    if geo.is_circle:
        return np.zeros((E, 4)), np.zeros(E)
    v = geo.vertices
    e = np.roll(v, -1, axis=0) - v
    normal = np.arctan2(-e[:, 0], e[:, 1])  # outward normal (dy, -dx) of the counter-clockwise edge k: v[k] -> v[k+1]
    seg = np.zeros((E, 4))
    h = np.zeros(E)
    for k, a in enumerate(geo.path_normal_angle):
        j = int(np.argmin(np.abs(np.mod(normal - a + math.pi, TWO_PI) - math.pi)))
        seg[k] = (v[j, 0], v[j, 1], v[(j + 1) % len(v), 0], v[(j + 1) % len(v), 1])
        h[k] = math.cos(a) * v[j, 0] + math.sin(a) * v[j, 1]
    return seg, h


class _World:
    """The pymunk objects of one environment (picklable: pymunk pickles spaces, bodies, shapes and joints)."""

    def __init__(self, n_slots: int) -> None:
        self.space: Any = None
        self.robot: list[Any] = [None] * n_slots
        self.shape: list[Any] = [None] * n_slots
        self.control: list[Any] = [None] * n_slots
        self.drive: list[Any] = [None] * n_slots
        self.side: list[Any] = [None] * n_slots
        self.grip: list[Any] = [None] * n_slots
        self.body_shape: Any = None  # the convex body's shape (static, or on ``carried``)
        self.carried: Any = None  # the convex body's dynamic Body once lifted


class PymunkBackend:
    """The pymunk backend (``swarm_env.core.Backend``): two-wheeled robots with real contacts (module docstring).

    Parameters
    ----------
    params : PhysicsParams or dict, optional
        How the physics is simulated (substeps, masses, drive, gains, solver).

    Attributes (on ``core.backend`` of a core built with ``backend="pymunk"``)
    -------------------------------------------------------------------------
    position_m : (B, N, 2) float64, each robot's real centre in metres (last known one for crashed robots).
    heading_rad : (B, N) float64, each robot's heading (its body's angle; forward = wheels' positive direction).
    body_pose : (B, 3) float64, (x, y, angle) of the convex body's centre of gravity and rotation, metres, radians.
    gripping : (B, N) bool, robots holding the lifted body (transport).
    transporting : (B,) bool, environments whose body is lifted.
    load_n : (B, N) float64, each gripping robot's vertical load this tick, newtons (NaN elsewhere or when tipped).
    tipped : (B,) bool, this tick the body's gc was outside the grippers' convex hull (no static equilibrium).
    The backend counts, in the core's ``order_violations`` (B,), the ticks on which the robots' cyclic order around
    gc changed (0 inside the envelope of docs/physics.md; reported in infos and records).
    """

    name = "pymunk"

    def __init__(self, params: PhysicsParams | Mapping[str, Any] | None = None) -> None:
        self.params = as_params(dict(params) if isinstance(params, Mapping) else params)

    def attach(self, state: State) -> None:
        self.core = state
        cfg = self.core.config
        if not cfg.robot_radius_m >= MIN_PHYSICS_RADIUS_M:
            raise ValueError(
                f"the pymunk backend simulates robots as discs: set robot_radius_m >= {MIN_PHYSICS_RADIUS_M:g} m "
                "(default 0.05 m), or use backend='kinematic' for point robots"
            )
        p = self.params
        r = cfg.robot_radius_m
        self._k_e = p.path_gain_per_m if p.path_gain_per_m is not None else 1.0 / r
        self._slop = p.collision_slop_m if p.collision_slop_m is not None else r / 50.0
        self._moment = pymunk.moment_for_circle(p.robot_mass_kg, 0.0, r)
        B, N = self.core.B, self.core.N
        R = 2 * N + 2
        self._off, stride = record_layout()
        self._mode = np.zeros((B, N), dtype=np.int64)
        self._held = np.zeros((B, N))
        self.position_m = np.zeros((B, N, 2))
        self.heading_rad = np.zeros((B, N))
        self.body_pose = np.zeros((B, 3))
        self.body_pose[:, :2] = self.core.body.gc
        self.gripping = np.zeros((B, N), dtype=bool)
        self.transporting = np.zeros(B, dtype=bool)
        self.load_n = np.full((B, N), np.nan)
        self.tipped = np.zeros(B, dtype=bool)
        self._order_ok = np.ones(B, dtype=bool)
        self._braking = np.zeros((B, N), dtype=bool)  # drive joints currently holding with the brake force
        self._state = np.zeros((B, R, stride))
        self._out = np.zeros((B, R, stride))
        self._pose = np.zeros((B, N, 3))
        self._n_rec = np.zeros(B, dtype=np.int64)
        self._rec = np.zeros((B, R, 2), dtype=np.int64)  # each record's (kind, slot)
        self._fresh = np.zeros(B, dtype=bool)  # _state holds the space's current records (nothing changed since)
        self._stale = np.zeros(B, dtype=bool)
        self._tr_rec = np.zeros(B, dtype=np.int64)
        self._tr_target = np.zeros((B, 2))
        self._tr_speed = np.zeros(B)
        self._tr_weight_n = np.zeros(B)
        self._worlds: list[_World | None] = [None] * B
        self._gc = np.asarray(self.core.body.gc, dtype=np.float64)
        seg, seg_h = _edge_segments(self.core.body)
        geo = self.core.body
        self._seg = seg
        self._path = np.ascontiguousarray(
            np.vstack([geo.path_vertex_angle, geo.path_normal_angle, geo.path_h_m, seg_h])
        )
        self._par = np.zeros(K.N_PAR)
        self._par[[K.P_GCX, K.P_GCY]] = self._gc
        self._par[K.P_CIRCLE] = 1.0 if geo.is_circle else 0.0
        self._par[K.P_OMEGA] = cfg.max_speed_mps
        self._par[K.P_RADIUS] = r
        self._par[K.P_KTHETA] = p.heading_gain_per_s
        self._par[K.P_KE] = self._k_e
        self._par[K.P_TILT] = p.max_tilt_rad
        self._par[K.P_VEPS] = 0.05 * cfg.max_speed_mps
        self._par[K.P_TRGAIN] = 0.5
        self._par[K.P_TRROT] = 1.0
        self._make_buffers()

    # ------------------------------------------------------------------ pickling
    def _make_buffers(self) -> None:
        self._get_bufs = [pmb.Buffer() for _ in self._worlds]
        self._set_bufs = [pmb.Buffer() for _ in self._worlds]

    def __getstate__(self) -> dict[str, Any]:
        # pymunk pickles spaces (with their bodies, shapes, joints and cached contacts); the batch buffers are cffi
        # memory and are rebuilt, and so are the body-id maps (a copied body gets a new id).
        state = self.__dict__.copy()
        del state["_get_bufs"], state["_set_bufs"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._make_buffers()
        for b, w in enumerate(self._worlds):
            if w is not None:
                self._refresh(b)

    # ------------------------------------------------------------------ reset
    def reset(self, env_ids: NDArray[np.int64]) -> None:
        """Pose hook after ``Core.reset``: the reset environments get new spaces with every robot on the path at its
        angle, heading along the path (counter-clockwise), at rest."""
        for b in env_ids:
            self._build(int(b))

    def _build(self, b: int) -> None:
        p = self.params
        w = _World(self.core.N)
        space = pymunk.Space()
        space.iterations = p.solver_iterations
        space.collision_slop = self._slop
        w.space = space
        w.body_shape = self._body_shape(space.static_body, offset=self._gc)
        space.add(w.body_shape)
        self._worlds[b] = w
        self._mode[b] = K.MODE_ABSENT
        self.transporting[b] = False
        self.gripping[b] = False
        self.load_n[b] = np.nan
        self.tipped[b] = False
        self.core.order_violations[b] = 0
        self.body_pose[b] = (self._gc[0], self._gc[1], 0.0)
        self._sync(b)

    def _body_shape(self, body: Any, offset: NDArray[np.float64]) -> Any:
        """The convex body's shape on ``body``, its gc at ``offset`` in that body's frame."""
        geo = self.core.body
        if geo.is_circle:
            shape = pymunk.Circle(body, geo.rad_m, offset=(float(offset[0]), float(offset[1])))
        else:
            verts = geo.vertices - geo.gc + offset
            shape = pymunk.Poly(body, [tuple(map(float, v)) for v in verts])
        shape.friction = self.params.body_friction
        shape.elasticity = 0.0
        return shape

    # ------------------------------------------------------------------ sync with the arrays
    def _want(self) -> NDArray[np.int64]:
        """(B, N) the mode each slot's robot should have in its space (``kernels.mode_of``)."""
        out = np.empty(self._mode.shape, dtype=np.int64)
        K.want_kernel(self.core.live, self.core.present, self.transporting, out)
        return out

    def _sync_all(self) -> None:
        c = self.core
        K.sync_needed(c.live, c.present, self.transporting, self._mode, c.angle_rad, self._held, self._stale)
        if self._stale.any():
            for b in np.flatnonzero(self._stale):
                if self._worlds[b] is None:
                    self._build(int(b))
                else:
                    self._sync(int(b))
        if None in self._worlds:
            for b, w in enumerate(self._worlds):
                if w is None:
                    self._build(b)

    def _sync(self, b: int) -> None:
        """Make env b's space hold what the arrays say: add, remove, freeze or move robots."""
        want = self._want()[b]
        changed = False
        for i in range(self.core.N):
            have = int(self._mode[b, i])
            target = int(want[i])
            moved = target in (K.MODE_LIVE, K.MODE_STUCK) and self.core.angle_rad[b, i] != self._held[b, i]
            if target == have and not moved:
                continue
            changed = True
            keep_pose = have in (K.MODE_LIVE, K.MODE_STUCK) and not moved
            pose = self._pose_of(b, i) if keep_pose else self._path_pose(b, float(self.core.angle_rad[b, i]))
            self._remove_robot(b, i)
            if target in (K.MODE_LIVE, K.MODE_STUCK):
                self._add_robot(b, i, target, pose)
            self._mode[b, i] = target
            self._held[b, i] = self.core.angle_rad[b, i]
        if changed:
            self._refresh(b)

    def _path_pose(self, b: int, angle: float) -> tuple[float, float, float]:
        """World (x, y, heading) of a robot put down at shadow angle ``angle``, heading along the path (CCW)."""
        geo = self.core.body
        xy = geo.robot_position_m(angle)
        if geo.is_circle:
            heading = angle + 0.5 * math.pi
        else:
            k = int(sector_index(angle, geo.path_vertex_angle))
            heading = float(geo.path_normal_angle[k]) + 0.5 * math.pi
        if self.transporting[b]:
            x0, y0, beta = self.body_pose[b]
            c, s = math.cos(beta), math.sin(beta)
            dx, dy = xy[0] - self._gc[0], xy[1] - self._gc[1]
            xy = np.array([x0 + c * dx - s * dy, y0 + s * dx + c * dy])
            heading += beta
        pose = (float(xy[0]), float(xy[1]), float(heading))
        if not all(math.isfinite(v) for v in pose):
            raise PhysicsError(f"env {b}: robot pose {pose} at angle {angle!r} is not finite")
        return pose

    def _pose_of(self, b: int, i: int) -> tuple[float, float, float]:
        body = self._worlds[b].robot[i]  # type: ignore[union-attr]
        return float(body.position.x), float(body.position.y), float(body.angle)

    def _add_robot(self, b: int, i: int, mode: int, pose: tuple[float, float, float]) -> None:
        w = self._worlds[b]
        assert w is not None
        p = self.params
        r = self.core.config.robot_radius_m
        x, y, heading = pose
        if mode == K.MODE_LIVE:
            body = pymunk.Body(p.robot_mass_kg, self._moment)
        else:
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position = (x, y)
        body.angle = heading
        shape = pymunk.Circle(body, r)
        shape.friction = p.robot_friction
        shape.elasticity = 0.0
        w.space.add(body, shape)
        w.robot[i], w.shape[i] = body, shape
        if mode == K.MODE_LIVE:
            control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            control.position = (x, y)
            control.angle = heading
            drive = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
            drive.max_bias = 0.0  # a velocity motor: no position correction
            drive.max_force = p.lateral_force_n  # put down braked (at rest); see _set_brakes
            drive.collide_bodies = False
            side = pymunk.GrooveJoint(control, body, (-1.0, 0.0), (1.0, 0.0), (0.0, 0.0))
            side.max_bias = 0.0  # the wheels' sideways grip: no sideways velocity, up to lateral_force_n
            side.max_force = p.lateral_force_n
            side.collide_bodies = False
            w.space.add(control, drive, side)
            w.control[i], w.drive[i], w.side[i] = control, drive, side
            self._braking[b, i] = True
            if self.transporting[b]:
                self._grip(b, i)
        self.position_m[b, i] = (x, y)
        self.heading_rad[b, i] = heading

    def _remove_robot(self, b: int, i: int) -> None:
        w = self._worlds[b]
        assert w is not None
        objs = [o for o in (w.grip[i], w.side[i], w.drive[i], w.control[i], w.shape[i], w.robot[i]) if o is not None]
        if objs:
            w.space.remove(*objs)
        w.grip[i] = w.side[i] = w.drive[i] = w.control[i] = w.shape[i] = w.robot[i] = None
        self.gripping[b, i] = False
        self._braking[b, i] = False

    def _refresh(self, b: int) -> None:
        """Re-read the order in which env b's space iterates its bodies (it changes when bodies come and go)."""
        w = self._worlds[b]
        assert w is not None
        ids: dict[int, tuple[int, int]] = {}
        for i in range(len(w.robot)):
            if w.robot[i] is not None:
                ids[w.robot[i].id] = (K.KIND_ROBOT, i)
            if w.control[i] is not None:
                ids[w.control[i].id] = (K.KIND_CONTROL, i)
        if w.carried is not None:
            ids[w.carried.id] = (K.KIND_CARRIED, -1)
        buf = self._get_bufs[b]
        buf.clear()
        pmb.get_space_bodies(w.space, ID_FIELDS, buf)
        order = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        n = len(order)
        assert n <= self._rec.shape[1], "more bodies in a space than slots for them"
        self._n_rec[b] = n
        self._rec[b, :, 0] = K.KIND_OTHER
        self._rec[b, :, 1] = -1
        for r, body_id in enumerate(order.tolist()):
            kind, slot = ids.get(body_id, (K.KIND_OTHER, -1))
            self._rec[b, r] = (kind, slot)
            if kind == K.KIND_CARRIED:
                self._tr_rec[b] = r
        self._set_bufs[b].set_float_buf(self._out[b, :n].reshape(-1))
        self._fresh[b] = False

    def sync(self, b: int) -> None:
        """Sync hook after fault events changed env b's arrays: its space follows them."""
        if self._worlds[b] is not None:
            self._sync(b)

    # ------------------------------------------------------------------ the tick
    def move(self, command_radps: NDArray[np.float64]) -> None:
        """Motion hook: planning and actuation (``dynamics.plan``), then the motion of one tick by pymunk
        (module docstring)."""
        used = self.core.live & (self.core.countdown_ticks == 0)  # the commands the kernel takes this tick
        if not np.all(np.isfinite(command_radps[used])):
            b, i = np.argwhere(used & ~np.isfinite(command_radps))[0]
            raise PhysicsError(
                f"env {b}, robot {i}: command {command_radps[b, i]!r} rad/s is not finite; the step was refused before "
                "anything changed (Core.step and Core.step_commands refuse these before a backend sees them)"
            )
        self._sync_all()
        dynamics.plan(self.core, command_radps)
        target = self.core.speed_radps
        if not np.all(np.isfinite(target)):
            b, i = np.argwhere(~np.isfinite(target))[0]
            raise PhysicsError(
                f"env {b}, robot {i}: target angular speed {target[b, i]!r} rad/s is not finite; nothing was set in "
                "the pymunk space (Core.step and Core.step_commands refuse these before a backend sees them)"
            )
        self._set_brakes(target)
        cfg = self.core.config
        p = self.params
        dt = cfg.tick_s / p.substeps
        spaces = [w.space for w in self._worlds]  # type: ignore[union-attr]
        for k in range(p.substeps):
            self._read(spaces, skip_fresh=k == 0)
            bad = K.drive_kernel(
                self._state, self._n_rec, self._rec, self._off, self._mode, target, self._par, self._path,
                self._seg, self.transporting, self._tr_rec, self._tr_target, self._tr_speed, self._pose, self._out,
            )
            if bad:
                raise PhysicsError(
                    f"the drive controller produced {bad} non-finite values (is a space's state not finite?); "
                    "nothing was set in the pymunk spaces"
                )
            for b, space in enumerate(spaces):
                pmb.set_space_bodies(space, SET_FIELDS, self._set_bufs[b])
                space.step(dt)
        self._read(spaces)
        self._fresh[:] = True
        c = self.core
        bad = K.writeback_kernel(
            self._state, self._n_rec, self._rec, self._off, self._mode, self._gc, self.transporting, self._tr_rec,
            c.angle_rad, c.speed_radps, c.distance_rad, c.reversals, c.last_dir, c.present, c.nxt, cfg.tick_s,
            c.tau_radps, p.still_rad, self.position_m, self.heading_rad, self._held, self._order_ok,
        )
        if bad:
            raise PhysicsError(f"{bad} robot position(s) read back from pymunk are not finite")
        if not self._order_ok.all():
            broken = ~self._order_ok
            self.core.order_violations += broken
            dynamics.relink(self.core, broken)
        if self.transporting.any():
            self._update_loads()

    def _set_brakes(self, target: NDArray[np.float64]) -> None:
        """A live robot told to stop brakes: its drive holds with the wheels' full grip (``lateral_force_n``) instead
        of the motor's traction (``drive_force_n``), so a neighbour driving into it stalls instead of shoving it (and
        two equal motors do not leave a pair coasting on the momentum of their impact: there is no floor friction).
        Only robots that switch are touched. During transport no robot brakes (the controller drives them all)."""
        brake = (target == 0.0) & (self._mode == K.MODE_LIVE) & ~self.transporting[:, None]
        changed = brake != self._braking
        if changed.any():
            p = self.params
            for b, i in zip(*np.nonzero(changed)):
                drive = self._worlds[b].drive[i]  # type: ignore[union-attr]
                if drive is not None:
                    drive.max_force = p.lateral_force_n if brake[b, i] else p.drive_force_n
                    self._braking[b, i] = brake[b, i]

    def _read(self, spaces: list[Any], skip_fresh: bool = False) -> None:
        """Copy every body's record of every space into ``_state`` (B, R, F); with ``skip_fresh``, not where the
        last tick's final read is still current."""
        for b, space in enumerate(spaces):
            if skip_fresh and self._fresh[b]:
                continue
            buf = self._get_bufs[b]
            buf.clear()
            pmb.get_space_bodies(space, GET_FIELDS, buf)
            n = self._n_rec[b]
            self._state[b, :n] = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(n, self._state.shape[2])

    # ------------------------------------------------------------------ transport
    def start_transport(
        self,
        env_ids: ArrayLike | None = None,
        *,
        target_m: ArrayLike = (0.0, 0.0),
        body_mass_kg: float = 10.0,
        gravity_mps2: float = 9.81,
        speed_mps: float | None = None,
        gain_per_s: float = 0.5,
        turn_gain_per_s: float = 1.0,
    ) -> None:
        """Lift the body in envs ``env_ids`` and start carrying it to ``target_m`` (x, y) metres.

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
        ids = self.core.env_ids(env_ids)
        tgt = np.asarray(target_m, dtype=np.float64).reshape(-1)
        if tgt.shape != (2,) or not np.all(np.isfinite(tgt)):
            raise ValueError(f"target_m must be two finite numbers (x, y) in metres, got {target_m!r}")
        body_mass_kg = checks.positive(body_mass_kg, "body_mass_kg", unit="kg")
        gravity_mps2 = checks.positive(gravity_mps2, "gravity_mps2", unit="m/s^2")
        gain_per_s = checks.positive(gain_per_s, "gain_per_s", unit="1/s")
        turn_gain_per_s = checks.finite(turn_gain_per_s, "turn_gain_per_s", lo=0.0, unit="1/s")
        speed = (0.5 * self.core.config.max_speed_mps if speed_mps is None
                 else checks.positive(speed_mps, "speed_mps", unit="m/s"))
        if ids.size and (ids.min() < 0 or ids.max() >= self.core.B):
            raise ValueError(f"env_ids must lie in [0, {self.core.B}), got {ids.tolist()}")
        if self.transporting[ids].any():
            raise ValueError(f"envs {ids[self.transporting[ids]].tolist()} are already transporting; reset them first")
        self._par[K.P_TRGAIN] = float(gain_per_s)
        self._par[K.P_TRROT] = float(turn_gain_per_s)
        self._sync_all()
        for b in ids:
            b = int(b)
            w = self._worlds[b]
            assert w is not None
            w.space.remove(w.body_shape)
            geo = self.core.body
            mass = float(body_mass_kg)
            if geo.is_circle:
                moment = pymunk.moment_for_circle(mass, 0.0, geo.rad_m)
            else:
                moment = pymunk.moment_for_poly(mass, [tuple(v) for v in (geo.vertices - geo.gc)])
            carried = pymunk.Body(mass, moment)
            carried.position = (float(self._gc[0]), float(self._gc[1]))
            carried.angle = 0.0
            shape = self._body_shape(carried, offset=np.zeros(2))
            shape.filter = pymunk.ShapeFilter(group=GRIP_GROUP)
            w.space.add(carried, shape)
            w.carried, w.body_shape = carried, shape
            self.transporting[b] = True
            self._tr_target[b] = tgt
            self._tr_speed[b] = speed
            self._tr_weight_n[b] = mass * float(gravity_mps2)
            self.body_pose[b] = (self._gc[0], self._gc[1], 0.0)
            for i in np.flatnonzero(self._mode[b] == K.MODE_LIVE):
                self._grip(b, int(i))
            self._sync(b)  # stuck robots: MODE_STUCK -> MODE_LEFT
            self._refresh(b)
            self._update_loads(b)

    def _grip(self, b: int, i: int) -> None:
        w = self._worlds[b]
        assert w is not None and w.carried is not None
        robot = w.robot[i]
        w.shape[i].filter = pymunk.ShapeFilter(group=GRIP_GROUP)
        joint = pymunk.PivotJoint(robot, w.carried, tuple(robot.position))
        joint.collide_bodies = False
        w.space.add(joint)
        w.grip[i] = joint
        self.gripping[b, i] = True

    def _update_loads(self, b: int | None = None) -> None:
        from swarm_env.physics.loads import vertical_loads

        envs = np.flatnonzero(self.transporting) if b is None else [b]
        ox, oy, oa = self._off[1], self._off[2], self._off[0]
        for e in envs:
            w = self._worlds[e]
            assert w is not None and w.carried is not None
            if b is None:
                rec = self._state[e, self._tr_rec[e]]
                self.body_pose[e] = (rec[ox], rec[oy], rec[oa])
            grip = np.flatnonzero(self.gripping[e])
            self.load_n[e] = np.nan
            f = vertical_loads(self.position_m[e, grip], self.body_pose[e, :2], float(self._tr_weight_n[e]))
            self.tipped[e] = f is None
            if f is not None:
                self.load_n[e, grip] = f

    # ------------------------------------------------------------------ checks and views
    def robot_positions_m(self, b: int) -> NDArray[np.float64]:
        """(N, 2) real robot centres of env b, metres (last known place for crashed ones). Render hook."""
        b = self.core.env_index(b)
        return self.position_m[b].copy()

    def robot_headings_rad(self, b: int) -> NDArray[np.float64]:
        """(N,) each robot's heading in env b (the direction its wheels drive forwards), radians. Render hook."""
        b = self.core.env_index(b)
        return self.heading_rad[b].copy()

    def body_pose_m(self, b: int) -> tuple[float, float, float]:
        """(x, y, angle): where env b's body's gc is (metres) and how far it has turned (radians). Render hook."""
        b = self.core.env_index(b)
        x, y, a = self.body_pose[b]
        return float(x), float(y), float(a)

    def grip_mask(self, b: int) -> NDArray[np.bool_]:
        """(N,) robots of env b that hold the lifted body. Render hook."""
        b = self.core.env_index(b)
        return self.gripping[b].copy()

    def check_sync(self, b: int) -> list[str]:
        """What is wrong between env b's arrays and its space (empty when they agree): for tests and debugging."""
        b = self.core.env_index(b)
        w = self._worlds[b]
        if w is None:
            return ["no space"]
        problems = []
        in_space = set(w.space.bodies)
        want = self._want()[b]
        for i in range(self.core.N):
            body = w.robot[i]
            m = int(want[i])
            if m == K.MODE_LIVE:
                if body is None or body not in in_space or body.body_type != pymunk.Body.DYNAMIC:
                    problems.append(f"robot {i} is live but has no dynamic body in the space")
                elif w.control[i] is None or w.drive[i] not in w.space.constraints:
                    problems.append(f"robot {i} is live but has no drive")
                elif self.transporting[b] and w.grip[i] not in w.space.constraints:
                    problems.append(f"robot {i} is live during transport but does not grip")
            elif m == K.MODE_STUCK:
                if body is None or body not in in_space or body.body_type != pymunk.Body.KINEMATIC:
                    problems.append(f"robot {i} is stuck but has no kinematic body in the space")
                elif body.velocity.length != 0.0 or w.drive[i] is not None:
                    problems.append(f"robot {i} is stuck but can move")
            elif body is not None or w.shape[i] in w.space.shapes:
                problems.append(f"robot {i} is absent (crashed, left or not joined) but is in the space")
            if m in (K.MODE_LIVE, K.MODE_STUCK) and body is not None and not self.transporting[b]:
                a = math.atan2(body.position.y - self._gc[1], body.position.x - self._gc[0]) % TWO_PI
                if abs((a - self.core.angle_rad[b, i] + math.pi) % TWO_PI - math.pi) > 1e-9:
                    problems.append(f"robot {i}: angle {self.core.angle_rad[b, i]:.6f} but its body is at {a:.6f}")
        return problems
