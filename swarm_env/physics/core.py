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

from swarm_env import dynamics
from swarm_env.config import MIN_PHYSICS_RADIUS_M
from swarm_env.physics import kernels as K
from swarm_env.physics.carry import Carry
from swarm_env.physics.params import PhysicsError, PhysicsParams, as_params
from swarm_env.ring import TWO_PI, sector_index
from swarm_env.state import State

try:
    import pymunk
    import pymunk.batch as pmb
except ImportError as err:  # pragma: no cover - depends on the install
    raise ImportError(
        'the pymunk backend needs pymunk: pip install "swarm_env[physics]" (or pip install "pymunk>=7")'
    ) from err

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


def _kernel_params(cfg: Any, p: PhysicsParams, gc: NDArray[np.float64], k_e: float) -> NDArray[np.float64]:
    """The drive kernel's parameter vector (``kernels.P_*``) of a config and its physics parameters."""
    par = np.zeros(K.N_PAR)
    par[[K.P_GCX, K.P_GCY]] = gc
    par[K.P_CIRCLE] = 1.0 if cfg.body_geometry.is_circle else 0.0
    par[K.P_OMEGA] = cfg.max_speed_mps
    par[K.P_RADIUS] = cfg.robot_radius_m
    par[K.P_KTHETA] = p.heading_gain_per_s
    par[K.P_KE] = k_e
    par[K.P_TILT] = p.max_tilt_rad
    par[K.P_VEPS] = 0.05 * cfg.max_speed_mps
    par[K.P_TRGAIN] = 0.5
    par[K.P_TRROT] = 1.0
    return par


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

    def add_robot(self, i: int, live: bool, pose: tuple[float, float, float], p: PhysicsParams, radius_m: float,
                  moment: float) -> None:
        """Put robot i down at ``pose`` (x, y, heading): a dynamic disc with its drive and sideways grip when
        ``live`` (put down braked), a kinematic one (an obstacle) when stuck."""
        x, y, heading = pose
        body = pymunk.Body(p.robot_mass_kg, moment) if live else pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position = (x, y)
        body.angle = heading
        shape = pymunk.Circle(body, radius_m)
        shape.friction = p.robot_friction
        shape.elasticity = 0.0
        self.space.add(body, shape)
        self.robot[i], self.shape[i] = body, shape
        if not live:
            return
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = (x, y)
        control.angle = heading
        drive = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
        drive.max_bias = 0.0  # a velocity motor: no position correction
        drive.max_force = p.lateral_force_n  # put down braked (at rest); see PymunkBackend._set_brakes
        drive.collide_bodies = False
        side = pymunk.GrooveJoint(control, body, (-1.0, 0.0), (1.0, 0.0), (0.0, 0.0))
        side.max_bias = 0.0  # the wheels' sideways grip: no sideways velocity, up to lateral_force_n
        side.max_force = p.lateral_force_n
        side.collide_bodies = False
        self.space.add(control, drive, side)
        self.control[i], self.drive[i], self.side[i] = control, drive, side

    def remove_robot(self, i: int) -> None:
        """Take robot i's bodies, shapes and joints out of the space."""
        objs = [o for o in (self.grip[i], self.side[i], self.drive[i], self.control[i], self.shape[i], self.robot[i])
                if o is not None]
        if objs:
            self.space.remove(*objs)
        self.grip[i] = self.side[i] = self.drive[i] = self.control[i] = self.shape[i] = self.robot[i] = None

    def body_ids(self) -> dict[int, tuple[int, int]]:
        """pymunk body id -> (record kind, slot) of every body the kernels drive or read (``kernels.KIND_*``)."""
        ids: dict[int, tuple[int, int]] = {}
        for i in range(len(self.robot)):
            if self.robot[i] is not None:
                ids[self.robot[i].id] = (K.KIND_ROBOT, i)
            if self.control[i] is not None:
                ids[self.control[i].id] = (K.KIND_CONTROL, i)
        if self.carried is not None:
            ids[self.carried.id] = (K.KIND_CARRIED, -1)
        return ids

    def grip_robot(self, i: int) -> None:
        """Robot i grips the lifted body: a pivot at its centre, no collisions within the assembly."""
        assert self.carried is not None
        robot = self.robot[i]
        self.shape[i].filter = pymunk.ShapeFilter(group=GRIP_GROUP)
        joint = pymunk.PivotJoint(robot, self.carried, tuple(robot.position))
        joint.collide_bodies = False
        self.space.add(joint)
        self.grip[i] = joint

    def lift(self, body_shape: Any, geo: Any, mass_kg: float, gc: NDArray[np.float64]) -> None:
        """The static body becomes a dynamic one of ``mass_kg`` (its moment from its shape) at ``gc``, unturned;
        ``body_shape(body, offset)`` makes its shape."""
        self.space.remove(self.body_shape)
        if geo.is_circle:
            moment = pymunk.moment_for_circle(mass_kg, 0.0, geo.rad_m)
        else:
            moment = pymunk.moment_for_poly(mass_kg, [tuple(v) for v in (geo.vertices - geo.gc)])
        carried = pymunk.Body(mass_kg, moment)
        carried.position = (float(gc[0]), float(gc[1]))
        carried.angle = 0.0
        shape = body_shape(carried, offset=np.zeros(2))
        shape.filter = pymunk.ShapeFilter(group=GRIP_GROUP)
        self.space.add(carried, shape)
        self.carried, self.body_shape = carried, shape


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
    body_pose, gripping, transporting, load_n, tipped : the transport's arrays (``carry``, a
    ``swarm_env.physics.carry.Carry``: the body's pose, who grips it, which envs carry it, the loads, tipping).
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
        self.carry = Carry(B, N, self.core.body.gc)
        c = self.carry  # the transport's arrays, shared: public on the backend as documented
        self.body_pose, self.gripping, self.transporting, self.load_n, self.tipped = (
            c.body_pose, c.gripping, c.transporting, c.load_n, c.tipped)
        self._order_ok = np.ones(B, dtype=bool)
        self._braking = np.zeros((B, N), dtype=bool)  # drive joints currently holding with the brake force
        self._state = np.zeros((B, R, stride))
        self._out = np.zeros((B, R, stride))
        self._pose = np.zeros((B, N, 3))
        self._n_rec = np.zeros(B, dtype=np.int64)
        self._rec = np.zeros((B, R, 2), dtype=np.int64)  # each record's (kind, slot)
        self._fresh = np.zeros(B, dtype=bool)  # _state holds the space's current records (nothing changed since)
        self._stale = np.zeros(B, dtype=bool)
        self._worlds: list[_World | None] = [None] * B
        self._gc = np.asarray(self.core.body.gc, dtype=np.float64)
        seg, seg_h = _edge_segments(self.core.body)
        geo = self.core.body
        self._seg = seg
        self._path = np.ascontiguousarray(
            np.vstack([geo.path_vertex_angle, geo.path_normal_angle, geo.path_h_m, seg_h])
        )
        self._par = _kernel_params(cfg, p, self._gc, self._k_e)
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
        self.carry.drop(b, self._gc)
        self.core.order_violations[b] = 0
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
        live = mode == K.MODE_LIVE
        w.add_robot(i, live, pose, self.params, self.core.config.robot_radius_m, self._moment)
        if live:
            self._braking[b, i] = True
            if self.transporting[b]:
                self.carry.grip(w, b, i)
        self.position_m[b, i] = pose[:2]
        self.heading_rad[b, i] = pose[2]

    def _remove_robot(self, b: int, i: int) -> None:
        w = self._worlds[b]
        assert w is not None
        w.remove_robot(i)
        self.gripping[b, i] = False
        self._braking[b, i] = False

    def _refresh(self, b: int) -> None:
        """Re-read the order in which env b's space iterates its bodies (it changes when bodies come and go)."""
        w = self._worlds[b]
        assert w is not None
        ids = w.body_ids()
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
                self.carry.rec[b] = r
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
                self._seg, self.transporting, self.carry.rec, self.carry.target_m, self.carry.speed_mps, self._pose,
                self._out,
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
            self._state, self._n_rec, self._rec, self._off, self._mode, self._gc, self.transporting, self.carry.rec,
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
            self.carry.update_loads(self._state, self._off, self.position_m)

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
    def start_transport(self, env_ids: ArrayLike | None = None, **kwargs: Any) -> None:
        """Lift the body in envs ``env_ids`` and start carrying it: ``swarm_env.physics.carry.Carry.start`` (its
        keywords ``target_m``, ``body_mass_kg``, ``gravity_mps2``, ``speed_mps``, ``gain_per_s``,
        ``turn_gain_per_s``, and what carrying does)."""
        self.carry.start(self, self.core.env_ids(env_ids), **kwargs)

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
        return _sync_problems(self, self.core.env_index(b))


def _sync_problems(backend: PymunkBackend, b: int) -> list[str]:
    """``PymunkBackend.check_sync`` of env b (a checked index)."""
    w = backend._worlds[b]
    if w is None:
        return ["no space"]
    problems = []
    in_space = set(w.space.bodies)
    want = backend._want()[b]
    for i in range(backend.core.N):
        body = w.robot[i]
        m = int(want[i])
        if m == K.MODE_LIVE:
            if body is None or body not in in_space or body.body_type != pymunk.Body.DYNAMIC:
                problems.append(f"robot {i} is live but has no dynamic body in the space")
            elif w.control[i] is None or w.drive[i] not in w.space.constraints:
                problems.append(f"robot {i} is live but has no drive")
            elif backend.transporting[b] and w.grip[i] not in w.space.constraints:
                problems.append(f"robot {i} is live during transport but does not grip")
        elif m == K.MODE_STUCK:
            if body is None or body not in in_space or body.body_type != pymunk.Body.KINEMATIC:
                problems.append(f"robot {i} is stuck but has no kinematic body in the space")
            elif body.velocity.length != 0.0 or w.drive[i] is not None:
                problems.append(f"robot {i} is stuck but can move")
        elif body is not None or w.shape[i] in w.space.shapes:
            problems.append(f"robot {i} is absent (crashed, left or not joined) but is in the space")
        if m in (K.MODE_LIVE, K.MODE_STUCK) and body is not None and not backend.transporting[b]:
            a = math.atan2(body.position.y - backend._gc[1], body.position.x - backend._gc[0]) % TWO_PI
            if abs((a - backend.core.angle_rad[b, i] + math.pi) % TWO_PI - math.pi) > 1e-9:
                problems.append(f"robot {i}: angle {backend.core.angle_rad[b, i]:.6f} but its body is at {a:.6f}")
    return problems
