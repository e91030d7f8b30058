"""The batched core: B environments x N robot slots, one step for every view of the task.

The PettingZoo env is a batch of one, the training adapter a batch of many, the evaluator drives the core
directly. A core is a small engine: a ``State`` (the arrays, ``swarm_env.state``) with a ``Backend`` that moves it,
a ``Monitor`` that measures it and holds its lower bounds (``swarm_env.metrics``, ``swarm_env.bounds``) and a
``Task`` (``swarm_env.task``) that says what the robots observe and earn, when they are in the goal and what bounds
their scores; fault events and the levers do their work in ``swarm_env.faults``; the dynamics every backend shares
are ``swarm_env.dynamics``. Arrays are batch-first, (B, N) or (B, N, F); each environment has
its own ``np.random.Generator``, so a run does not depend on which other environments share its batch.

One tick (``Core.step``), for every environment at once:

1. Planning. A robot whose countdown is 0 takes its new command (the action, scaled to rad/s); it plans again
   after its period (``period_ticks``, per robot in [kappa_min, kappa_max]; kappa_max for every robot with
   ``moving_wait="longest_period"``, the paper's Wait(Delta_t)), or after one tick if it chose to stop and
   ``replan_when_stopped`` (Algorithm 2's ``Wait(lambda)``). Other robots keep their last command.
2. Actuation. The actual angular speed follows the command, at most ``max_accel_radps2 * tick_s`` per tick
   (instantly by default), and is clipped to the body's geometric limit omega * h / d**2 at the robot's angle.
3. Motion and order. A robot moves at min(|speed|, the limit where it is) all tick long, the limit followed along
   its edge and across a vertex it reaches (``dynamics.path_advance``, exact; ``path_motion="integrated"``), or by
   speed * tick_s with the start-of-tick limit (``path_motion="euler"``, suites v0 and v1). It moves towards a
   neighbour by at most half the free space between them (all of it if the neighbour is stuck), the free space
   being the gap minus the least separation: neighbours never collide or pass, whatever both do, and no
   sequential resolution is needed.
4. The tick counter advances; speed messages reach the neighbours (or get lost); scheduled fault events of this
   tick are applied (``swarm_env.faults``); per-tick metrics and the episode's statistics are updated
   (``swarm_env.metrics``).

Steps 1-2 are ``dynamics.plan`` whatever the backend; step 3 is the motion of the backend (a ``Backend``'s
``move`` hook): ``KinematicBackend`` does it as described (``dynamics.move``), the pymunk backend
(``swarm_env.physics``) with real contacts. Both keep the same bookkeeping (``dynamics.account_motion``).

Robot states: a *live* robot is controlled, moves and supports the body. A *stuck* robot is present (an obstacle
its neighbours see and cannot pass) but neither moves nor supports. An absent slot (crashed, or spare and not yet
joined) is neither. Safe/goal metrics count live robots only; observations show every present neighbour.

The levers (``EnvConfig``'s lever fields, off by default) act in the same tick: before planning, each robot's
command is clipped to its own top speed (``speed_factor_range``) and a ``split`` adversary's command is replaced
(``swarm_env.faults.split_commands``); the kernels scale each robot's path limit alike; after the messages a
``lie_speed`` adversary's message is its lie; the observation kernel applies the sensing range, the bias and the
relayed lies. With adversaries the monitor and the rewards see the honest robots only (the task's goal hook,
``swarm_env.task.HonestView``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env import dynamics, faults
from swarm_env.config import BACKENDS, MAX_OBS_FLOATS, EnvConfig, as_config
from swarm_env.metrics import Monitor
from swarm_env.records import episode_records
from swarm_env.ring import TWO_PI
from swarm_env.state import RESET_OPTIONS, State, reset_options
from swarm_env.task import Task

__all__ = ["MAX_BATCH", "MAX_BATCH_SLOTS", "RESET_OPTIONS", "Backend", "Core", "KinematicBackend", "make_core"]

MAX_BATCH = 1 << 24
"""Most environments of one core."""
MAX_BATCH_SLOTS = 1 << 26
"""Most agent slots (environments x slots) of one core: its state arrays stay under a few GiB."""


@runtime_checkable
class Backend(Protocol):
    """How the robots of a ``Core`` move: the hooks the core calls (one object per core, given to it at
    construction; ``attach`` hands it the core).

    - ``move(command_radps)``: planning, actuation and motion of one tick, (B, N) commands in rad/s. Afterwards
      ``angle_rad`` holds where every live robot is and ``speed_radps`` its speed this tick, and the distance,
      reversal and direction bookkeeping is done (``dynamics.account_motion``, shared by every backend).
    - ``reset(env_ids)``: after ``Core.reset`` placed the robots of those envs (pose hook: put the bodies there).
    - ``sync(b)``: after fault events changed env b's arrays (robots appeared, vanished or were moved).
    - pose hooks for views (``core.backend.robot_positions_m(b)``, what the renderer draws; b a checked env
      index): ``robot_positions_m(b)`` (N, 2) metres, ``robot_headings_rad(b)`` (N,) or None where
      robots have no heading, ``body_pose_m(b)`` (x, y, angle) of the body's gc, ``grip_mask(b)`` (N,) robots
      holding the body.
    """

    name: str

    def attach(self, core: Core) -> None: ...

    def move(self, command_radps: NDArray[np.float64]) -> None: ...

    def reset(self, env_ids: NDArray[np.int64]) -> None: ...

    def sync(self, b: int) -> None: ...

    def robot_positions_m(self, b: int) -> NDArray[np.float64]: ...

    def robot_headings_rad(self, b: int) -> NDArray[np.float64] | None: ...

    def body_pose_m(self, b: int) -> tuple[float, float, float]: ...

    def grip_mask(self, b: int) -> NDArray[np.bool_]: ...


class KinematicBackend:
    """Robots that move exactly as planned on their path, within the speed limits and the order rule
    (``dynamics.plan``, then ``dynamics.move``); they have no heading, the body never moves and nobody grips it."""

    name = "kinematic"

    def attach(self, state: State) -> None:
        self.core = state

    def move(self, command_radps: NDArray[np.float64]) -> None:
        dynamics.plan(self.core, command_radps)
        dynamics.move(self.core)

    def reset(self, env_ids: NDArray[np.int64]) -> None:
        pass

    def sync(self, b: int) -> None:
        pass

    def robot_positions_m(self, b: int) -> NDArray[np.float64]:
        return self.core.body.robot_position_m(self.core.angle_rad[b])

    def robot_headings_rad(self, b: int) -> None:
        return None

    def body_pose_m(self, b: int) -> tuple[float, float, float]:
        gc = self.core.body.gc
        return float(gc[0]), float(gc[1]), 0.0

    def grip_mask(self, b: int) -> NDArray[np.bool_]:
        return np.zeros(self.core.N, dtype=bool)


class Core(State):
    """B environments of one config: an engine with their state, its backend, its monitor and its task.

    Parameters
    ----------
    config : EnvConfig or mapping, optional
        The config; keyword arguments override its fields.
    batch_size : int
        B, the number of environments stepped together.
    backend_impl : Backend, optional
        How the robots move (``make_core`` passes the one ``config.backend`` names); None: the kinematic backend,
        for a config whose ``backend`` is ``"kinematic"``.
    task : callable, optional
        What the robots are asked to do: a ``swarm_env.task.Task`` class (or any callable of the core's config that
        returns a ``Task``); None: ``Task``, the structure-forming task.

    The state arrays (``angle_rad``, ``live``, ``present``, ..., ``tick``, ``order_violations``) are the ``State``'s
    (``swarm_env.state``); the core adds ``backend``, ``task``, ``monitor`` (with its ``bounds``), the per-tick
    ``metrics`` and the ``episode`` statistics (the monitor's), ``faults`` (the pending events) and ``levers``.
    """

    def __init__(
        self,
        config: EnvConfig | Mapping[str, Any] | None = None,
        batch_size: int = 1,
        *,
        backend_impl: Backend | None = None,
        task: Callable[[EnvConfig], Task] | None = None,
        **overrides: Any,
    ):
        if not (isinstance(batch_size, (int, np.integer)) and not isinstance(batch_size, (bool, np.bool_))
                and 1 <= batch_size <= MAX_BATCH):
            raise ValueError(f"batch_size must be an integer in 1..{MAX_BATCH}, got {batch_size!r}")
        # The core's own copy: a policy built from the same config object (and its cached body) cannot reach it.
        cfg = self.config = copy.deepcopy(as_config(config, **overrides))
        the_task = (Task if task is None else task)(cfg)
        if not isinstance(the_task, Task):
            raise ValueError(f"task must be a swarm_env.task.Task class (or make one), got {type(the_task).__name__}")
        floats = int(batch_size) * the_task.layout.floats
        if int(batch_size) * cfg.n_slots > MAX_BATCH_SLOTS or floats > MAX_OBS_FLOATS:
            raise ValueError(
                f"a batch of {int(batch_size)} environments x {cfg.n_slots} slots is too large "
                f"({int(batch_size) * cfg.n_slots} slots, {floats * 4 / 2**20:,.0f} MiB of observations); the limits "
                f"are {MAX_BATCH_SLOTS} slots and {MAX_OBS_FLOATS * 4 / 2**20:.0f} MiB: use a smaller batch_size"
            )
        if cfg.draw:
            raise ValueError(
                f"this config draws {', '.join(e[0] for e in cfg.draw)} per episode (draw): build the core of one "
                "episode from config.resolve(seed), as the evaluation harness does for each episode's seed"
            )
        if backend_impl is None:
            if cfg.backend != "kinematic":
                raise ValueError(
                    f"this config's backend is {cfg.backend!r}: build its core with swarm_env.core.make_core(config)"
                )
            backend_impl = KinematicBackend()
        if not isinstance(backend_impl, Backend):
            raise ValueError(f"backend_impl must implement swarm_env.core.Backend, got {type(backend_impl).__name__}")
        State.__init__(self, cfg, batch_size)
        self.rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(self.B)]
        self._all = np.ones(self.B, dtype=bool)
        self.faults = faults.FaultSchedule(cfg, self.B, self.N)
        self.levers = faults.Levers(self)
        self.task = the_task
        self.layout = the_task.layout
        the_task.bind(self)
        self.monitor = Monitor(self.B, the_task.bounds(), measure=the_task.measure)
        self.metrics = self.monitor.tick
        self.episode = self.monitor.episode
        self.backend: Backend = backend_impl
        backend_impl.attach(self)

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        seed: int | Sequence[int | None] | None = None,
        options: Mapping[str, Any] | None = None,
        env_ids: ArrayLike | None = None,
    ) -> None:
        """Start new episodes in the environments ``env_ids`` (all by default).

        Parameters
        ----------
        seed : int or sequence of int, optional
            One int seeds every reset env through ``np.random.SeedSequence(seed).spawn``; a sequence gives each
            reset env its own seed; None keeps each env's generator running (a fresh start for a new Core).
        options : mapping, optional
            ``angles`` (n_robots,) radians around gc, any order (robot i starts at angles[i]); ``phases``
            (n_robots,) ticks until each robot first plans, in [0, period); ``periods`` (n_robots,) planning
            periods in ticks, >= 1. Each pins that part of the initial state exactly; the rest is drawn from the
            env's generator. A (n_robots,) value applies to every reset env; a (len(env_ids), n_robots) array
            gives each reset env its own row.
        env_ids : array_like of int, optional
        """
        ids = self.env_ids(env_ids)
        opts = reset_options(self, options, len(ids))
        self._seed(seed, ids)
        for k, b in enumerate(ids):
            rng = self.rngs[b]
            self._place(b, rng, {key: v[k if len(v) > 1 else 0] for key, v in opts.items()})
            self.key[b] = rng.integers(0, 2**63, dtype=np.uint64)
            self.levers.draw(self, b)
            self.faults.reset(b, rng)
        for arr in (self.cmd_radps, self.speed_radps, self.msg_speed_radps, self.distance_rad):
            arr[ids] = 0.0
        self.levers.reset(self, ids)
        self.reversals[ids] = 0
        self.last_dir[ids] = 0
        self.tick[ids] = 0
        self.order_violations[ids] = 0
        mask = np.zeros(self.B, dtype=bool)
        mask[ids] = True
        self.relink(mask)
        self.monitor.reset(self.task.view, mask)
        self.backend.reset(ids)

    def _seed(self, seed: Any, ids: NDArray[np.int64]) -> None:
        """Reseed the generators of the envs ``ids`` (``reset``'s ``seed``)."""
        if seed is None:
            return
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer, Sequence, np.ndarray)):
            raise ValueError(f"seed must be an integer >= 0, a sequence of them (one per env) or None, got {seed!r}")
        if isinstance(seed, (int, np.integer)):
            children = np.random.SeedSequence(int(seed)).spawn(len(ids)) if len(ids) > 1 else [int(seed)]
            for b, s in zip(ids, children):
                self.rngs[b] = np.random.default_rng(s)
            return
        seeds = list(seed)
        if len(seeds) != len(ids):
            raise ValueError(f"got {len(seeds)} seeds for {len(ids)} environments; give one per env")
        for b, s in zip(ids, seeds):
            if s is not None:
                self.rngs[b] = np.random.default_rng(int(s))

    def _place(self, b: int, rng: np.random.Generator, row: Mapping[str, NDArray]) -> None:
        """Env b's robots at their start: angles, periods and phases from ``row`` (the reset options) or drawn."""
        cfg = self.config
        n = cfg.n_robots
        kmin, kmax = cfg.period_range_ticks
        if "angles" in row:
            ang = row["angles"]
        else:
            # Uniform over configurations with every gap >= min_sep: spread n uniform points over the
            # circle shortened by n * min_sep, then add the separations back.
            u = np.sort(rng.uniform(0.0, TWO_PI - n * self.min_sep_rad, n))
            ang = np.mod(u + self.min_sep_rad * np.arange(n) + rng.uniform(0.0, TWO_PI), TWO_PI)
        if "periods" in row:
            per = row["periods"]
        else:
            per = rng.integers(kmin, kmax + 1, n) if kmax > kmin else np.full(n, kmin)
        if "phases" in row:
            ph = row["phases"]
        elif cfg.synchronous:
            ph = np.zeros(n, dtype=np.int64)
        else:
            ph = rng.integers(0, per)
        self.angle_rad[b] = 0.0
        self.angle_rad[b, :n] = ang
        self.present[b] = False
        self.present[b, :n] = True
        self.live[b] = self.present[b]
        self.crashed[b] = False
        self.joined[b] = False
        self.period_ticks[b] = kmin
        self.period_ticks[b, :n] = per
        self.longest_period_ticks[b] = max(kmax, int(np.max(per)))  # Delta_t: the largest period of all the robots
        self.countdown_ticks[b] = 0
        self.countdown_ticks[b, :n] = ph

    def relink(self, env_mask: NDArray[np.bool_] | None = None) -> None:
        """Rebuild the ring links after robots appeared, vanished or were moved out of order.

        ``env_mask`` : (B,) bool, the envs to relink (all by default)."""
        if env_mask is None:
            mask = self._all
        else:
            mask = np.asarray(env_mask)
            if mask.shape != (self.B,) or mask.dtype != np.bool_:
                raise ValueError(f"env_mask must be a bool array of shape ({self.B},), got {mask.dtype} {mask.shape}")
        dynamics.relink(self, mask)

    def _relink_one(self, b: int) -> None:
        """Relink env b alone: O(N), whatever the batch (fault events call this)."""
        s = slice(b, b + 1)
        dynamics.relink_kernel(
            self.angle_rad[s], self.present[s], self.live[s], self._all[:1], self.nxt[s], self.prv[s], self.lnxt[s]
        )
        if self.has_adversaries:
            mask = np.zeros(self.B, dtype=bool)
            mask[b] = True
            dynamics.honest_links(self, mask)

    # ------------------------------------------------------------------ step
    def commands_from_actions(self, actions: ArrayLike) -> NDArray[np.float64]:
        """Angular speed commands (B, N) rad/s from actions in the config's action space.

        Continuous actions in [-1, 1] scale to [-tau, tau] (finite values outside are clipped); discrete actions
        {0, 1, 2} mean -tau, 0, +tau. NaN or inf raises ValueError, as does a wrong shape.
        """
        a = np.asarray(actions)
        if a.dtype.kind not in "iuf":
            raise ValueError(f"actions must be an array of numbers, got dtype {a.dtype}")
        if a.shape != (self.B, self.N):
            if a.size == self.B * self.N and a.ndim in (1, 3):
                a = a.reshape(self.B, self.N)
            else:
                raise ValueError(f"actions must have shape (B, N) = ({self.B}, {self.N}), got {a.shape}")
        if self.config.action_type == "continuous":
            a = a.astype(np.float64, copy=False)
            if not np.all(np.isfinite(a)):
                raise ValueError("actions contain NaN or inf; a policy must output finite numbers in [-1, 1]")
            return np.clip(a, -1.0, 1.0) * self.tau_radps
        if not np.issubdtype(a.dtype, np.integer):
            af = a.astype(np.float64)
            if not np.all(np.isfinite(af)) or not np.all(af == np.round(af)):
                raise ValueError("discrete actions must be integers 0 (-tau), 1 (stop) or 2 (+tau)")
            a = af.astype(np.int64)
        if a.size and (a.min() < 0 or a.max() > 2):
            raise ValueError("discrete actions must be 0 (-tau), 1 (stop) or 2 (+tau)")
        return (a.astype(np.float64) - 1.0) * self.tau_radps

    def step(self, actions: ArrayLike) -> None:
        """Advance every environment one tick with actions (B, N) in the config's action space.

        Actions of robots that do not plan this tick, and of absent or stuck robots, are ignored.
        """
        self._step(self.commands_from_actions(actions))

    def step_commands(self, command_radps: ArrayLike) -> None:
        """Advance one tick with angular speed commands (B, N) in rad/s; finite values beyond [-tau, tau] are
        clipped, NaN or inf raises ValueError (nothing changes), as does a wrong shape."""
        c = np.asarray(command_radps)
        if c.shape != (self.B, self.N) or c.dtype.kind not in "iuf":
            raise ValueError(
                f"command_radps must be a numeric array of shape (B, N) = ({self.B}, {self.N}), got {c.dtype} {c.shape}"
            )
        c = c.astype(np.float64)
        if not np.all(np.isfinite(c)):
            b, i = np.argwhere(~np.isfinite(c))[0]
            raise ValueError(
                f"env {b}, robot {i}: command {c[b, i]!r} rad/s is not finite; the step was refused before anything "
                "changed (give finite angular speeds)"
            )
        self._step(np.clip(c, -self.tau_radps, self.tau_radps, out=c))

    def _step(self, command_radps: NDArray[np.float64]) -> None:
        """One tick with validated commands (B, N) rad/s within [-tau, tau]: the levers' commands, the backend's
        motion, the messages, the fault events due, the monitor."""
        command_radps = self.levers.commands(self, command_radps)
        self.backend.move(np.ascontiguousarray(command_radps, dtype=np.float64))
        self.tick += 1
        self.levers.messages(self)
        hit = self.faults.next_tick <= self.tick
        if hit.any():
            for b in np.flatnonzero(hit):
                self._apply_events(int(b))
        self.monitor.update(self.task.view)

    # ------------------------------------------------------------------ faults
    def schedule_events(self, b: int, events: Sequence[Sequence[Any]]) -> None:
        """Add fault events ``(time_s, kind, target[, angle_rad])`` to env b's schedule, times in seconds since its
        reset (an event already due is applied after the next step). Validated like ``EnvConfig.fault_events``; the
        next reset of env b draws a fresh schedule from the config again."""
        self.faults.add(self.env_index(b), events)

    def _apply_events(self, b: int) -> None:
        """Apply every scheduled event of env b due by now (``FaultSchedule.apply_due``): after each, relink the
        env and record what happened; then put the backend's bodies where the arrays say."""

        def applied(kind: str, robots: list[int]) -> None:
            self._relink_one(b)
            self.monitor.record_event(self.task.view, b, kind, robots)

        self.faults.apply_due(self, b, self.rngs[b], applied)
        self.backend.sync(b)

    def records(self, seeds: Sequence[int], transport: Sequence[Any] | None = None) -> list[Any]:
        """The ``swarm_env.records.EpisodeRecord`` of every env, once its episode has ended (``seeds``: each env's
        reset seed; ``transport``: each env's ``TransportFields``, None without a transport phase)."""
        return episode_records(self, self.monitor, seeds, transport)

    # ------------------------------------------------------------------ views
    @property
    def truncated(self) -> NDArray[np.bool_]:
        """(B,) True where the episode has reached its time limit."""
        return self.tick >= self.config.max_ticks

    @property
    def plans(self) -> NDArray[np.bool_]:
        """(B, N) True for live robots that take a new command on the next step."""
        return self.live & (self.countdown_ticks == 0)

    def observe(self, gap_noise_rad: NDArray[np.float64] | None = None) -> NDArray[np.float32]:
        """A fresh (B, N, obs_dim) float32 array of observations: the task's (``Task.observe``; the layout is
        ``core.layout``, the task's). ``gap_noise_rad`` (B, N, 2k + 2) replaces the config's sensor noise."""
        return self.task.observe(self, gap_noise_rad)

    def rewards(self) -> NDArray[np.float32]:
        """A fresh (B, N) float32 array of each robot's reward for the last tick: the task's (``Task.rewards``)."""
        return self.task.rewards(self, self.metrics)

    def state(self) -> NDArray[np.float32]:
        """(B, 4N) float32 global state for centralised critics (``Task.global_state``)."""
        return self.task.global_state(self)


def make_core(
    config: EnvConfig | Mapping[str, Any] | None = None,
    batch_size: int = 1,
    *,
    physics: Any = None,
    task: Callable[[EnvConfig], Task] | None = None,
    **overrides: Any,
) -> Core:
    """The core for ``config.backend`` (validated by ``EnvConfig``: one of ``BACKENDS``), the one way every view
    builds its core: a ``Core`` with the kinematic backend, or one with ``swarm_env.physics.core.PymunkBackend``
    (imported only then; its own attributes and calls are on ``core.backend``).

    ``physics``: ``swarm_env.physics.PhysicsParams`` (or a dict of its fields) for the pymunk backend; it is an
    error to give it for the kinematic one. ``task``: a ``swarm_env.task.Task`` class (``Core``'s ``task``)."""
    cfg = as_config(config, **overrides)
    assert cfg.backend in BACKENDS, cfg.backend
    if cfg.backend == "pymunk":
        from swarm_env.physics.core import PymunkBackend

        return Core(cfg, batch_size, backend_impl=PymunkBackend(physics), task=task)
    if physics is not None:
        raise ValueError("physics=... only applies to backend='pymunk'; this config's backend is 'kinematic'")
    return Core(cfg, batch_size, task=task)
