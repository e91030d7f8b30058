"""The batched core: B environments x N robot slots, one step for every view of the task.

The PettingZoo env is a batch of one, the training adapter a batch of many, the evaluator drives the core
directly. A core is a ``State`` (the arrays, ``swarm_env.state``) with a ``Backend`` that moves it, a ``Monitor``
that measures it (``swarm_env.metrics``) and ``Bounds`` for its lower bounds (``swarm_env.bounds``); the dynamics
every backend shares are ``swarm_env.dynamics``. Arrays are batch-first, (B, N) or (B, N, F); each environment has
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
relayed lies. With adversaries the monitor and the rewards see the honest robots only (``_HonestView``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env import dynamics
from swarm_env import faults as _faults
from swarm_env import metrics as _metrics
from swarm_env.bounds import Bounds
from swarm_env.config import ADVERSARY_BEHAVIOURS, BACKENDS, MAX_OBS_FLOATS, EnvConfig, as_config
from swarm_env.lower_bound import Clock
from swarm_env.observations import observe_kernel
from swarm_env.records import episode_records
from swarm_env.ring import ring_gap
from swarm_env.state import State
from swarm_env.task import layout_for

TWO_PI = 2.0 * math.pi
MAX_BATCH = 1 << 24
"""Most environments of one core."""
MAX_BATCH_SLOTS = 1 << 26
"""Most agent slots (environments x slots) of one core: its state arrays stay under a few GiB."""


def obs_floats_of(config: EnvConfig) -> int:
    """Observation floats of one env of ``config``: slots x obs_dim."""
    return config.n_slots * layout_for(config).dim


RESET_OPTIONS = ("angles", "phases", "periods")


@numba.njit(cache=True)
def reward_kernel(angle, live, lnxt, var_rel, safe, goal, n_alive, w_var, w_unsafe, w_goal, w_local, out):
    """Fill ``out`` (B, N) with each live robot's reward (formula in ``Core.rewards``)."""
    B, N = angle.shape
    ahead = np.zeros(N)
    behind = np.zeros(N)
    for b in range(B):
        n = max(n_alive[b], 1)
        ideal = TWO_PI / n
        team = -w_var * var_rel[b] + w_goal * goal[b] - w_unsafe * (not safe[b])
        for i in range(N):
            if live[b, i]:
                j = lnxt[b, i]
                g = ring_gap(angle, b, i, j)
                ahead[i] = g
                behind[j] = g
        for i in range(N):
            if live[b, i]:
                x = (ahead[i] - behind[i]) / ideal
                out[b, i] = team - w_local * x * x


@runtime_checkable
class Backend(Protocol):
    """How the robots of a ``Core`` move: the hooks the core calls (one object per core, given to it at
    construction; ``attach`` hands it the core).

    - ``move(command_radps)``: planning, actuation and motion of one tick, (B, N) commands in rad/s. Afterwards
      ``angle_rad`` holds where every live robot is and ``speed_radps`` its speed this tick, and the distance,
      reversal and direction bookkeeping is done (``dynamics.account_motion``, shared by every backend).
    - ``reset(env_ids)``: after ``Core.reset`` placed the robots of those envs (pose hook: put the bodies there).
    - ``sync(b)``: after fault events changed env b's arrays (robots appeared, vanished or were moved).
    - pose hooks for views: ``robot_positions_m(b)`` (N, 2) metres, ``robot_headings_rad(b)`` (N,) or None where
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
    """B environments of one config: their state, its backend, the step and the metrics.

    Parameters
    ----------
    config : EnvConfig or mapping, optional
        The task; keyword arguments override its fields.
    batch_size : int
        B, the number of environments stepped together.
    backend_impl : Backend, optional
        How the robots move (``make_core`` passes the one ``config.backend`` names); None: the kinematic backend,
        for a config whose ``backend`` is ``"kinematic"``.

    The state arrays (``angle_rad``, ``live``, ``present``, ..., ``tick``, ``order_violations``) are the ``State``'s
    (``swarm_env.state``); the core adds ``backend``, the per-tick ``metrics`` and the ``episode`` statistics.
    """

    def __init__(
        self,
        config: EnvConfig | Mapping[str, Any] | None = None,
        batch_size: int = 1,
        *,
        backend_impl: Backend | None = None,
        **overrides: Any,
    ):
        if not (isinstance(batch_size, (int, np.integer)) and not isinstance(batch_size, (bool, np.bool_))
                and 1 <= batch_size <= MAX_BATCH):
            raise ValueError(f"batch_size must be an integer in 1..{MAX_BATCH}, got {batch_size!r}")
        cfg0 = as_config(config, **overrides)
        floats = int(batch_size) * obs_floats_of(cfg0)
        if int(batch_size) * cfg0.n_slots > MAX_BATCH_SLOTS or floats > MAX_OBS_FLOATS:
            raise ValueError(
                f"a batch of {int(batch_size)} environments x {cfg0.n_slots} slots is too large "
                f"({int(batch_size) * cfg0.n_slots} slots, {floats * 4 / 2**20:,.0f} MiB of observations); the limits "
                f"are {MAX_BATCH_SLOTS} slots and {MAX_OBS_FLOATS * 4 / 2**20:.0f} MiB: use a smaller batch_size"
            )
        # The core's own copy: a policy built from the same config object (and its cached body) cannot reach it.
        self.config = copy.deepcopy(as_config(config, **overrides))
        cfg = self.config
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
        self.layout = layout_for(cfg)
        self.rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(self.B)]
        self._no_noise = np.zeros((0, 0, 0))
        self._noise = np.zeros((self.B, self.N, 2 * cfg.k_hops + 2)) if cfg.sensor_noise_rad > 0 else None
        self._keys = np.zeros(self.B, dtype=np.uint64)
        self._all = np.ones(self.B, dtype=bool)
        self._events = [_faults.EventQueue(cfg.tick_s) for _ in range(self.B)]
        self._next_event_tick = np.full(self.B, np.iinfo(np.int64).max, dtype=np.int64)
        self._explicit_events = _faults.parse_events(cfg.fault_events, self.N)
        self._has_random_events = any(r > 0 for r in cfg.fault_rates_hz.values())
        # The levers (all off by default): per-episode draws at reset, applied in observe and step.
        self._levers = bool(cfg.sensor_bias_rad > 0 or cfg.speed_factor_range[0] < 1 or self.has_adversaries)
        self._hetero = cfg.speed_factor_range[0] < 1
        self._top_radps = np.full((self.B, self.N), self.tau_radps)
        self._speed_liars = np.zeros((self.B, self.N), dtype=bool)
        self._no_lever = np.zeros((0, 0))
        self._range = np.full(self.B, cfg.sensing_range_rad) if cfg.sensing_range_rad is not None else np.zeros(0)
        self._scored: State = _HonestView(self) if self.has_adversaries else self
        # What the lower bound needs: the exact time to travel between two angles at the speed limits.
        self.bounds = Bounds(cfg)
        self.travel = self.bounds.travel
        self.monitor = _metrics.Monitor(self.B, self.bounds)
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
        opts = self._validated_options(options, len(ids))
        if seed is not None:
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer, Sequence, np.ndarray)):
                raise ValueError(
                    f"seed must be an integer >= 0, a sequence of them (one per env) or None, got {seed!r}"
                )
            if isinstance(seed, (int, np.integer)):
                children = np.random.SeedSequence(int(seed)).spawn(len(ids)) if len(ids) > 1 else [int(seed)]
                for b, s in zip(ids, children):
                    self.rngs[b] = np.random.default_rng(s)
            else:
                seeds = list(seed)
                if len(seeds) != len(ids):
                    raise ValueError(f"got {len(seeds)} seeds for {len(ids)} environments; give one per env")
                for b, s in zip(ids, seeds):
                    if s is not None:
                        self.rngs[b] = np.random.default_rng(int(s))
        cfg = self.config
        n = cfg.n_robots
        kmin, kmax = cfg.period_range_ticks
        for k, b in enumerate(ids):
            rng = self.rngs[b]
            row = {key: v[k if len(v) > 1 else 0] for key, v in opts.items()}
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
            self._keys[b] = rng.integers(0, 2**63, dtype=np.uint64)
            if self._levers:
                _faults.draw_levers(self, b, int(self._keys[b]))
            if self._explicit_events or self._has_random_events:
                events = _faults.draw_schedule(rng, self._explicit_events, cfg.fault_rates_hz, cfg.episode_s)
            else:
                events = []
            self._events[b] = _faults.EventQueue(cfg.tick_s, events)
            self._next_event_tick[b] = self._events[b].next_tick()
        for arr in (self.cmd_radps, self.speed_radps, self.msg_speed_radps, self.distance_rad):
            arr[ids] = 0.0
        if self._levers:
            self._top_radps[ids] = self.speed_factor[ids] * self.tau_radps
            liars = (self.adversary_kind[ids] == ADVERSARY_BEHAVIOURS.index("lie_speed"))[:, None] & ~self.honest[ids]
            self._speed_liars[ids] = liars
            self.msg_speed_radps[ids] = np.where(liars & self.live[ids], self.lie_speed_radps[ids], 0.0)
        self.reversals[ids] = 0
        self.last_dir[ids] = 0
        self.tick[ids] = 0
        self.order_violations[ids] = 0
        mask = np.zeros(self.B, dtype=bool)
        mask[ids] = True
        self.relink(mask)
        self.monitor.reset(self._scored, mask)
        self.backend.reset(ids)

    def _validated_options(self, options: Mapping[str, Any] | None, n_envs: int) -> dict[str, np.ndarray]:
        """Each option as an (m, n_robots) array, m = 1 (shared) or n_envs (one row per reset env)."""
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict with keys among {RESET_OPTIONS}, got {type(options).__name__}")
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; known: {', '.join(RESET_OPTIONS)}")
        n = self.config.n_robots
        out: dict[str, np.ndarray] = {}
        for key in RESET_OPTIONS:
            if key not in options or options[key] is None:
                continue
            try:
                arr = np.asarray(options[key], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"options[{key!r}] must be a list of {n} numbers") from None
            if arr.shape == (n,):
                arr = arr[None]
            if arr.ndim != 2 or arr.shape[1] != n or arr.shape[0] not in (1, n_envs):
                raise ValueError(
                    f"options[{key!r}] must have one value per robot: shape ({n},), or ({n_envs}, {n}) for one row "
                    f"per reset env; got {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"options[{key!r}] must be finite numbers")
            out[key] = arr
        if "angles" in out:
            ang = np.mod(out["angles"], TWO_PI)
            s = np.sort(ang, axis=1)
            gaps = np.diff(np.concatenate([s, s[:, :1] + TWO_PI], axis=1), axis=1)
            if n > 1 and gaps.min() < self.min_sep_rad - 1e-12:
                raise ValueError(
                    f"options['angles']: two robots are {gaps.min():.4g} rad apart, closer than the least separation "
                    f"{self.min_sep_rad:.4g} rad (robot radius {self.config.robot_radius_m} m); spread them out or "
                    "lower robot_radius_m"
                )
            out["angles"] = ang
        for key in ("periods", "phases"):
            if key in out:
                if not np.all(out[key] == np.round(out[key])):
                    raise ValueError(f"options[{key!r}] must be whole numbers of ticks")
                out[key] = out[key].astype(np.int64)
        if "periods" in out and out["periods"].min() < 1:
            raise ValueError("options['periods'] must be >= 1 tick")
        if "phases" in out:
            per = out.get("periods", None)
            hi = per if per is not None else np.full((1, n), self.config.period_range_ticks[1])
            if out["phases"].min() < 0 or np.any(out["phases"] >= hi):
                raise ValueError("options['phases'] must lie in [0, period) ticks for each robot")
        return out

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
        """One tick with validated commands (B, N) rad/s within [-tau, tau]."""
        cfg = self.config
        if self._hetero:  # each robot's own top speed
            command_radps = np.clip(command_radps, -self._top_radps, self._top_radps)
        if self.has_adversaries:
            command_radps = np.array(command_radps, dtype=np.float64)
            _faults.split_commands(self, command_radps)
        self.backend.move(np.ascontiguousarray(command_radps, dtype=np.float64))
        self.tick += 1
        if cfg.message_loss_prob > 0:
            _faults.message_kernel(self._keys, self.tick, cfg.message_loss_prob, self.speed_radps, self.msg_speed_radps)
        else:
            np.copyto(self.msg_speed_radps, self.speed_radps)
        if self.has_adversaries:
            np.copyto(self.msg_speed_radps, self.lie_speed_radps, where=self._speed_liars & self.live)
        hit = self._next_event_tick <= self.tick
        if hit.any():
            for b in np.flatnonzero(hit):
                self._apply_events(int(b))
        self.monitor.update(self._scored)

    def plan(self, command_radps: NDArray[np.float64]) -> None:
        """Planning and actuation of one tick (``swarm_env.dynamics.plan``): afterwards ``speed_radps`` holds each
        live robot's target angular speed for the tick."""
        dynamics.plan(self, command_radps)

    # ------------------------------------------------------------------ faults
    def schedule_events(self, b: int, events: Sequence[Sequence[Any]]) -> None:
        """Add fault events ``(time_s, kind, target[, angle_rad])`` to env b's schedule, times in seconds since its
        reset (an event already due is applied after the next step). Validated like ``EnvConfig.fault_events``; the
        next reset of env b draws a fresh schedule from the config again."""
        b = self.env_index(b)
        queue = self._events[b]
        new = _faults.parse_events(events, self.N)
        if len(queue) + len(new) > _faults.MAX_EVENTS:
            raise ValueError(f"env {b} would have more than {_faults.MAX_EVENTS} pending events")
        for ev in new:
            queue.push(ev)
        self._next_event_tick[b] = queue.next_tick()

    def _apply_events(self, b: int) -> None:
        """Apply every scheduled event of env b due by now, then rebuild its links and record what happened.
        Costs O(N + log n) per event (n pending), independent of the batch size."""
        rng = self.rngs[b]
        queue = self._events[b]
        tick = int(self.tick[b])
        while (ev := queue.pop_due(tick)) is not None:
            robots = self._apply_event(b, ev, rng)
            if robots:
                self._relink_one(b)
                self.monitor.record_event(self._scored, b, ev.kind, robots)
        self._next_event_tick[b] = queue.next_tick()
        self.backend.sync(b)

    def _apply_event(self, b: int, ev: _faults.FaultEvent, rng: np.random.Generator) -> list[int]:
        """Apply one event to env b; returns the robots it touched ([] if it was skipped)."""
        live = np.flatnonzero(self.live[b])
        if ev.kind in ("crash", "stuck"):
            if len(live) - 1 < self.config.min_live_robots:
                return []
            i = ev.target if ev.target >= 0 else int(rng.choice(live)) if len(live) else -1
            if i < 0 or not self.live[b, i]:
                return []
            self.live[b, i] = False
            self.present[b, i] = ev.kind == "stuck"
            self.crashed[b, i] = ev.kind == "crash"
            self.cmd_radps[b, i] = self.speed_radps[b, i] = self.msg_speed_radps[b, i] = 0.0
            return [i]
        others = self.angle_rad[b, self.present[b]]
        if ev.kind == "join":
            free = np.flatnonzero(~self.present[b] & ~self.crashed[b] & ~self.joined[b])
            free = free[free >= self.config.n_robots]  # only spare slots: a departed agent never comes back
            if ev.target >= 0:
                free = free[free == ev.target]
            if not len(free):
                return []
            i = int(free[0]) if ev.target >= 0 else int(rng.choice(free))
            if ev.angle_rad is not None:
                d = np.abs(np.mod(others - ev.angle_rad + math.pi, TWO_PI) - math.pi)
                angle = ev.angle_rad if (d.size == 0 or d.min() >= self.min_sep_rad) else None
            else:
                angle = _faults.free_angle(rng, others, self.min_sep_rad)
            if angle is None:
                return []
            kmin, kmax = self.config.period_range_ticks
            self.angle_rad[b, i] = angle
            self.present[b, i] = self.live[b, i] = self.joined[b, i] = True
            self.period_ticks[b, i] = rng.integers(kmin, kmax + 1)
            self.countdown_ticks[b, i] = 0 if self.config.synchronous else rng.integers(0, self.period_ticks[b, i])
            self.cmd_radps[b, i] = self.speed_radps[b, i] = self.msg_speed_radps[b, i] = 0.0
            self.distance_rad[b, i] = 0.0
            self.reversals[b, i] = self.last_dir[b, i] = 0
            return [i]
        # corrupt: kick `target` live robots, one at a time, to free angles
        chosen = rng.choice(live, size=min(ev.target, len(live)), replace=False) if len(live) else []
        kicked = []
        for i in chosen:
            rest = self.angle_rad[b, self.present[b] & (np.arange(self.N) != i)]
            angle = _faults.free_angle(rng, rest, self.min_sep_rad)
            if angle is not None:
                self.angle_rad[b, i] = angle
                kicked.append(int(i))
        return kicked

    def lower_bound_s(self, env_ids: Sequence[int] | None = None) -> NDArray[np.float64]:
        """(B,) the least time any controller needs from this episode's start to the goal (computed once, lazily,
        for the envs in ``env_ids``, all by default; the others may still be NaN).

        Clock-aware: no robot moves before its first planning tick, speeds ramp up under ``max_accel_radps2``, and
        the goal is only observed at tick ends (``swarm_env.lower_bound.Clock``). Exact on the circle for robots
        that may change speed at any tick; a valid lower bound on polygons for the integrated motion (for
        ``path_motion="euler"`` a controller that uses the vertices can beat it by a tick).
        """
        return self.monitor.lower_bound_s(self, env_ids)

    def lower_bound_clock_free_s(self, env_ids: Sequence[int] | None = None) -> NDArray[np.float64]:
        """(B,) the clock-free bound of this episode's start: every robot may move at t = 0 at full speed (a looser
        figure than ``lower_bound_s``, kept for comparison with results reported against it)."""
        return self.monitor.lower_bound_clock_free_s(self, env_ids)

    def clock_of(self, *args: Any, **kwargs: Any) -> Clock:
        """The planning clock of robots that first plan in ``start_ticks`` ticks: ``Bounds.clock_of`` of this core's
        ``bounds``."""
        return self.bounds.clock_of(*args, **kwargs)

    def lower_bound_of(self, *args: Any, **kwargs: Any) -> float:
        """The least time to the goal state from live robots at ``angles_rad`` (seconds): ``Bounds.lower_bound_of``
        of this core's ``bounds`` (clock-aware with ``start_ticks``; stuck robots as ``obstacles``)."""
        return self.bounds.lower_bound_of(*args, **kwargs)

    def records(self, seeds: Sequence[int], transport: Sequence[Any] | None = None) -> list[Any]:
        """The ``swarm_env.records.EpisodeRecord`` of every env, once its episode has ended (``seeds``: each env's
        reset seed; ``transport``: each env's ``TransportFields``, None without a transport phase)."""
        return episode_records(self, self.monitor, seeds, transport)

    # ------------------------------------------------------------------ views
    def robot_positions_m(self, b: int) -> NDArray[np.float64]:
        """(N, 2) robot centres of env b, metres (the backend's pose hook): on the path at their angles in the
        kinematic backend; where they really are in a physics backend. What the renderer draws."""
        return self.backend.robot_positions_m(self.env_index(b))

    def robot_headings_rad(self, b: int) -> NDArray[np.float64] | None:
        """(N,) the robots' headings in env b (radians), or None where the backend's robots have none."""
        return self.backend.robot_headings_rad(self.env_index(b))

    def body_pose_m(self, b: int) -> tuple[float, float, float]:
        """(x, y, angle) of env b's body: its gc (metres) and how far it has turned (radians)."""
        return self.backend.body_pose_m(self.env_index(b))

    def grip_mask(self, b: int) -> NDArray[np.bool_]:
        """(N,) the robots of env b that hold the body (none unless it is being carried)."""
        return self.backend.grip_mask(self.env_index(b))

    @property
    def truncated(self) -> NDArray[np.bool_]:
        """(B,) True where the episode has reached its time limit."""
        return self.tick >= self.config.max_ticks

    @property
    def plans(self) -> NDArray[np.bool_]:
        """(B, N) True for live robots that take a new command on the next step."""
        return self.live & (self.countdown_ticks == 0)

    def observe(self, gap_noise_rad: NDArray[np.float64] | None = None) -> NDArray[np.float32]:
        """A fresh (B, N, obs_dim) float32 array of observations (layout in ``swarm_env.observations``).

        Measured gaps carry the config's sensor noise (the same for a given env, tick and robot, however often
        this is called); ``gap_noise_rad`` (B, N, 2k + 2) replaces it.
        """
        out = np.empty((self.B, self.N, self.layout.dim), dtype=np.float32)
        if gap_noise_rad is not None:
            shape = (self.B, self.N, 2 * self.config.k_hops + 2)
            noise = np.asarray(gap_noise_rad)
            if noise.shape != shape or noise.dtype.kind not in "iuf":
                raise ValueError(
                    f"gap_noise_rad must be a numeric array of shape (B, N, 2k + 2) = {shape}, got {noise.dtype} "
                    f"{noise.shape}"
                )
            noise = np.ascontiguousarray(noise, dtype=np.float64)
            if not np.all(np.isfinite(noise)):
                raise ValueError("gap_noise_rad contains NaN or inf; give finite noise in radians")
        elif self._noise is not None:
            _faults.gap_noise_kernel(self._keys, self.tick, self.config.sensor_noise_rad, self._noise)
            noise = self._noise
        else:
            noise = self._no_noise
        cfg = self.config
        observe_kernel(
            self.angle_rad, self.present, self.live, self.speed_radps, self.msg_speed_radps, self.countdown_ticks,
            self.nxt, self.prv, cfg.k_hops, 1.0 / self.tau_radps, noise, cfg.privileged_obs, self.sensing_range_now(),
            self.bias_rad if cfg.sensor_bias_rad > 0 else self._no_lever,
            self.gap_factor if self.has_adversaries else self._no_lever, out,
        )
        return out

    def sensing_range_now(self) -> NDArray[np.float64]:
        """(B,) each env's sensing range this tick, radians (inf outside ``sensing_windows_s``); an empty array
        without a sensing range."""
        windows = self.config.sensing_windows_s
        if not windows or self._range.size == 0:
            return self._range
        t = self.time_s
        on = np.zeros(self.B, dtype=bool)
        for start, end in windows:
            on |= (t >= start) & (t < end)
        return np.where(on, self._range, np.inf)

    def rewards(self) -> NDArray[np.float32]:
        """A fresh (B, N) float32 array of each robot's reward for the last tick (0 for robots not live).

        reward = - reward_var * gap_var_rel - reward_unsafe * (not safe) + reward_goal * goal
                 - reward_local * ((gap_ahead - gap_behind) / (2*pi/n))**2,
        with gap_var_rel = mean((gap / (2*pi/n) - 1)**2) over live robots and gaps measured between live robots.
        """
        cfg = self.config
        m = self.metrics
        out = np.zeros((self.B, self.N), dtype=np.float32)
        scored = self._scored  # with adversaries: the honest robots' ring, and 0 for the adversaries
        reward_kernel(
            self.angle_rad, scored.live, scored.lnxt, m.gap_var_rel, m.safe, m.goal, m.n_alive, cfg.reward_var,
            cfg.reward_unsafe, cfg.reward_goal, cfg.reward_local, out,
        )
        return out

    def state(self) -> NDArray[np.float32]:
        """(B, 4N) float32 global state for centralised critics: per slot cos, sin of the angle, live, speed/tau."""
        s = np.stack(
            [
                np.where(self.present, np.cos(self.angle_rad), 0.0),
                np.where(self.present, np.sin(self.angle_rad), 0.0),
                self.live.astype(np.float64),
                self.speed_radps / self.tau_radps,
            ],
            axis=2,
        )
        return s.reshape(self.B, 4 * self.N).astype(np.float32)


class _HonestView:
    """The state as the metrics, the rewards and the lower bounds see it when the config has adversaries: only the
    honest robots are live or present, linked by ``hnxt``. An adversary counts neither for the goal G(delta) nor
    for the safe state S(theta) (n is the honest live robots, the gaps are between consecutive honest ones), gets
    reward 0, and is no obstacle of an event's lower bound (a bound that leaves it out stays a lower bound). Every
    other attribute is the core's."""

    def __init__(self, core: Core) -> None:
        self._core = core

    def __getattr__(self, name: str) -> Any:
        return getattr(self._core, name)

    @property
    def live(self) -> NDArray[np.bool_]:
        return self._core.live & self._core.honest

    @property
    def present(self) -> NDArray[np.bool_]:
        return self._core.present & self._core.honest

    @property
    def lnxt(self) -> NDArray[np.int64]:
        return self._core.hnxt


def make_core(
    config: EnvConfig | Mapping[str, Any] | None = None,
    batch_size: int = 1,
    *,
    physics: Any = None,
    **overrides: Any,
) -> Core:
    """The core for ``config.backend`` (validated by ``EnvConfig``: one of ``BACKENDS``), the one way every view
    builds its core: a ``Core`` with the kinematic backend, or one with ``swarm_env.physics.core.PymunkBackend``
    (imported only then; its own attributes and calls are on ``core.backend``).

    ``physics``: ``swarm_env.physics.PhysicsParams`` (or a dict of its fields) for the pymunk backend; it is an
    error to give it for the kinematic one."""
    cfg = as_config(config, **overrides)
    assert cfg.backend in BACKENDS, cfg.backend
    if cfg.backend == "pymunk":
        from swarm_env.physics.core import PymunkBackend

        return Core(cfg, batch_size, backend_impl=PymunkBackend(physics))
    if physics is not None:
        raise ValueError("physics=... only applies to backend='pymunk'; this config's backend is 'kinematic'")
    return Core(cfg, batch_size)
