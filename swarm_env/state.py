"""The batched state: the (B, N) arrays of B environments of one config, and nothing that moves them.

``State`` is what every part of the simulation reads and writes: the dynamics (``swarm_env.dynamics``), the
backends (they receive the state and move it), the monitor (``swarm_env.metrics``), the records and the
policies' read-only snapshots. ``swarm_env.core.Core`` is a ``State`` with its backend, its monitor and the step.

Attributes (all (B, N) unless noted; N = ``config.n_slots``)
-------------------------------------------------------------
angle_rad : float64, in [0, 2*pi), counter-clockwise around gc.
live, present : bool. A present robot is on the ring (live or stuck); a live one supports the body and moves.
crashed : bool, robots that left the structure (their angle is where they left). joined : bool, robots that
arrived during the episode (in a spare slot).
cmd_radps, speed_radps : float64, the commanded and the actual angular speed (+ = counter-clockwise).
msg_speed_radps : float64, the speed each robot last reported to its neighbours (what they observe).
want_radps : float64, the speed planned this tick before the path's limit (what the integrated motion caps along
the path); path_edge : int64, the path edge each robot plans on (polygons). integrated_motion : bool, the motion
follows the path's limit within a tick (``path_motion="integrated"`` on a polygon).
period_ticks, countdown_ticks : int64, planning period and ticks until the next planning.
longest_period_ticks : int64, the longest planning period of the env's robots, in every slot (the paper's Delta_t:
what a moving robot holds its command for with ``moving_wait="longest_period"``).
distance_rad : float64, angle travelled since reset. reversals : int64, direction changes since reset.
last_dir : int64, the sign of each robot's last nonzero move (0 before it first moved): how reversals are counted.
nxt, prv : int64, the next / previous present robot around the ring (-1: none); lnxt : the next live one.
tick : (B,) int64, ticks since reset. key : (B,) uint64, the episode's key of the counter-based hash (sensor noise,
message loss, the levers' draws), drawn at reset from the env's generator.

The levers' per-episode draws (``swarm_env.faults.draw_levers``; neutral values without the levers):
honest : bool, False for the adversaries (every slot is honest without ``adversary_share``). adversary_kind : (B,)
int64, the index in ``ADVERSARY_BEHAVIOURS`` of the episode's adversary behaviour (-1: no adversary).
lie_speed_radps : float64, what a ``lie_speed`` adversary broadcasts. gap_factor : float64, the factor a
``lie_gaps`` adversary multiplies the gaps it relays by (1 for everyone else). bias_rad : float64, each robot's
gap-measurement bias (``sensor_bias_rad``). speed_factor : float64, each robot's share of ``max_speed_mps``
(``speed_factor_range``). hnxt : int64, the next honest live robot (what the metrics link).
order_violations : (B,) int64, ticks since reset on which the robots' cyclic order changed by motion: 0 on the
kinematic backend by construction; a physics backend counts what its contacts let through.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.config import EnvConfig
from swarm_env.ring import TWO_PI

RESET_OPTIONS = ("angles", "phases", "periods")
"""The keys of a reset's ``options`` (``Core.reset``)."""


class State:
    """The (B, N) arrays of ``batch_size`` environments of ``config`` (module docstring), zero until a reset.

    ``config`` is kept as given (``Core`` hands it its own copy); ``body`` is its geometry.
    """

    def __init__(self, config: EnvConfig, batch_size: int) -> None:
        self.config = config
        self.body = config.body_geometry
        self.B = int(batch_size)
        self.N = config.n_slots
        self.tau_radps = config.tau_radps
        self.min_sep_rad = config.min_separation_rad
        shape = (self.B, self.N)
        self.angle_rad = np.zeros(shape)
        self.live = np.zeros(shape, dtype=bool)
        self.present = np.zeros(shape, dtype=bool)
        self.crashed = np.zeros(shape, dtype=bool)
        self.joined = np.zeros(shape, dtype=bool)
        self.cmd_radps = np.zeros(shape)
        self.speed_radps = np.zeros(shape)
        self.want_radps = np.zeros(shape)
        self.path_edge = np.zeros(shape, dtype=np.int64)
        # The path's limit changes within a tick only on a polygon: on the circle both motions are speed * tick_s.
        self.integrated_motion = config.path_motion == "integrated" and not self.body.is_circle
        self.msg_speed_radps = np.zeros(shape)
        self.period_ticks = np.full(shape, config.period_ticks, dtype=np.int64)
        self.longest_period_ticks = np.full(shape, config.period_range_ticks[1], dtype=np.int64)
        self.countdown_ticks = np.zeros(shape, dtype=np.int64)
        self.distance_rad = np.zeros(shape)
        self.reversals = np.zeros(shape, dtype=np.int64)
        self.last_dir = np.zeros(shape, dtype=np.int64)
        self.nxt = np.full(shape, -1, dtype=np.int64)
        self.prv = np.full(shape, -1, dtype=np.int64)
        self.lnxt = np.full(shape, -1, dtype=np.int64)
        self.tick = np.zeros(self.B, dtype=np.int64)
        self.key = np.zeros(self.B, dtype=np.uint64)
        self.order_violations = np.zeros(self.B, dtype=np.int64)
        self.honest = np.ones(shape, dtype=bool)
        self.adversary_kind = np.full(self.B, -1, dtype=np.int64)
        self.lie_speed_radps = np.zeros(shape)
        self.gap_factor = np.ones(shape)
        self.bias_rad = np.zeros(shape)
        self.speed_factor = np.ones(shape)
        self.hnxt = np.full(shape, -1, dtype=np.int64)
        self.has_adversaries = config.adversary_share[1] > 0.0
        """Some episode of this config may have adversaries (then the metrics follow ``hnxt``)."""

    @property
    def time_s(self) -> NDArray[np.float64]:
        """(B,) simulated seconds since reset."""
        return self.tick * self.config.tick_s

    def env_ids(self, env_ids: ArrayLike | None) -> NDArray[np.int64]:
        """``env_ids`` (None: all) as a checked 1-D int64 array (ValueError outside [0, B))."""
        if env_ids is None:
            return np.arange(self.B)
        ids = np.asarray(env_ids).reshape(-1)
        if ids.size and not np.issubdtype(ids.dtype, np.integer):
            raise ValueError(f"env_ids must be integers in [0, {self.B}), got {np.asarray(env_ids).tolist()!r:.200}")
        ids = ids.astype(np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.B):
            raise ValueError(f"env_ids must lie in [0, {self.B}), got {ids.tolist()!r:.200}")
        return ids

    def drawn_values(self, b: int) -> dict[str, Any]:
        """What env b's episode drew (what its record's ``drawn`` holds): the config's ``drawn`` fields, and for
        each lever that is on its per-episode values (``sensor_bias_rad`` and ``speed_factor`` per slot, the
        ``adversaries`` count, their ``adversary_behaviour`` and ``adversary_slots``). Empty without levers."""
        cfg = self.config
        out: dict[str, Any] = dict(cfg.drawn)
        if cfg.sensor_bias_rad > 0:
            out["sensor_bias_rad"] = [float(x) for x in self.bias_rad[b]]
        if cfg.speed_factor_range[0] < 1:
            out["speed_factor"] = [float(x) for x in self.speed_factor[b]]
        if self.has_adversaries:
            from swarm_env.config import ADVERSARY_BEHAVIOURS

            slots = np.flatnonzero(~self.honest[b])
            kind = int(self.adversary_kind[b])
            out["adversaries"] = len(slots)
            out["adversary_behaviour"] = ADVERSARY_BEHAVIOURS[kind] if kind >= 0 else None
            out["adversary_slots"] = [int(i) for i in slots]
        return out

    def env_index(self, b: Any) -> int:
        """``b`` as a checked env index in [0, B) (ValueError otherwise)."""
        if isinstance(b, (bool, np.bool_)) or not (isinstance(b, (int, np.integer)) and 0 <= b < self.B):
            raise ValueError(f"env index must be an integer in [0, {self.B}), got {b!r}")
        return int(b)


def reset_options(state: State, options: Any, n_envs: int) -> dict[str, np.ndarray]:
    """A reset's ``options`` (``Core.reset``) checked against ``state``: each as an (m, n_robots) array, m = 1
    (shared) or ``n_envs`` (one row per reset env); ValueError saying what is wrong."""
    from collections.abc import Mapping

    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict with keys among {RESET_OPTIONS}, got {type(options).__name__}")
    unknown = set(options) - set(RESET_OPTIONS)
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; known: {', '.join(RESET_OPTIONS)}")
    n = state.config.n_robots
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
        if n > 1 and gaps.min() < state.min_sep_rad - 1e-12:
            raise ValueError(
                f"options['angles']: two robots are {gaps.min():.4g} rad apart, closer than the least separation "
                f"{state.min_sep_rad:.4g} rad (robot radius {state.config.robot_radius_m} m); spread them out or "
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
        hi = per if per is not None else np.full((1, n), state.config.period_range_ticks[1])
        if out["phases"].min() < 0 or np.any(out["phases"] >= hi):
            raise ValueError("options['phases'] must lie in [0, period) ticks for each robot")
    return out
