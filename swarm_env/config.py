"""One frozen configuration for the task: the body, the robots, timing, the goal, observations and rewards.

Defaults are the paper's scenario (Table 1 of the paper, docs/paper.md): a circle of radius 2 m, robots at
0.2 m/s (tau = omega / rad = 0.1 rad/s), a 0.1 s clock tick and a planning period of 5 ticks.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from functools import cached_property
from typing import Any, Literal

import numpy as np

from swarm_env import checks
from swarm_env.faults import ADVERSARY_BEHAVIOURS, MAX_EVENTS, FaultEvent, parse_events
from swarm_env.geometry import MAX_LENGTH_M, MIN_LENGTH_M, PRESETS, ConvexBody
from swarm_env.layout import ObsLayout
from swarm_env.ring import TWO_PI

ActionType = Literal["continuous", "discrete"]

# Upper bounds of the config (docs/guarantees.md): beyond them arrays, tick counters or float32 observations and
# rewards would overflow, or one episode would take longer than anyone waits. Out-of-range values raise ValueError.
MAX_SLOTS = 1 << 20
"""Most agent slots (n_robots + n_spare) of one environment."""
MAX_K_HOPS = 256
"""Most neighbours a robot observes on each side."""
MAX_TICKS = 10**9
"""Most ticks of an episode (episode_s / tick_s) and longest planning period."""
MIN_TICK_S, MAX_TICK_S = 1e-6, 1e6
"""Range of the clock tick, seconds."""
MAX_EPISODE_S = 1e9
"""Longest episode, seconds of simulated time."""
MIN_SPEED_MPS, MAX_SPEED_MPS = 1e-6, 1e6
"""Range of the robots' largest speed, m/s (below it tau = omega / rad underflows to 0)."""
MAX_RATE_HZ = 1000.0
"""Largest Poisson rate of each fault kind, events per second (the expected events of an episode are bounded by
``swarm_env.faults.MAX_EVENTS`` as well)."""
MIN_PHYSICS_RADIUS_M = 1e-3
"""Smallest robot radius of the pymunk backend, metres (its discs need a positive moment of inertia)."""
MAX_REWARD_WEIGHT = 1e6
"""Largest magnitude of a reward weight (rewards are float32)."""
MAX_OBS_FLOATS = 1 << 27
"""Most observation floats of one environment, slots x obs_dim (512 MiB of float32). obs_dim is 6 k_hops + 4, plus
2 x slots with ``privileged_obs``: the privileged view grows as slots squared, so it caps the robots near 8000."""


BACKENDS = ("kinematic", "pymunk")
MOVING_WAITS = ("own_period", "longest_period")
"""Values of ``EnvConfig.moving_wait``."""
"""The values of ``EnvConfig.backend`` (``swarm_env.core.make_core`` builds the core of each)."""
PATH_MOTIONS = ("integrated", "euler")
"""The values of ``EnvConfig.path_motion`` (docs/physics.md, "Motion at vertices")."""
DRAWABLE: dict[str, type] = {
    "n_robots": int, "period_ticks": int, "period_max_ticks": int, "max_speed_mps": float, "delta_rad": float,
}
"""The fields ``EnvConfig.draw`` may draw per episode, and their types (in the order they are drawn)."""
DRAW_STREAM = 0x6472_6177
"""Tag of the random streams ``EnvConfig.resolve`` draws from (``SeedSequence([seed, DRAW_STREAM, field])``): apart
from the stream that resets the episode, so a drawn episode starts as the undrawn one with the same seed would."""
LEVER_DEFAULTS: dict[str, Any] = {
    "sensing_range_rad": None, "sensing_windows_s": (), "draw": (), "drawn": (), "sensor_bias_rad": 0.0,
    "adversary_share": (0.0, 0.0), "adversary_behaviours": ADVERSARY_BEHAVIOURS, "adversary_lie": 1.0,
    "speed_factor_range": (1.0, 1.0),
}
"""The fields of the levers (docs/benchmark.md, "Levers for v3 tracks") and their defaults, which turn them off.
``EnvConfig.to_dict`` leaves out a lever field that holds its default, so the dict of a config without levers is
what it was before they existed."""
HIDDEN_FIELDS = (
    "draw", "drawn", "sensor_bias_rad", "adversary_share", "adversary_behaviours", "adversary_lie",
    "speed_factor_range",
)
"""The fields a policy may not read: ``EnvConfig.public`` hides them (reading one raises ``HiddenFieldError``)."""


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything that defines one structure-forming task. Units are in each field's name or doc.

    Validated on construction: a bad value raises ``ValueError`` saying what to change.
    """

    n_robots: int = 10
    """Robots present at the start (live, controlled agents)."""
    n_spare: int = 0
    """Extra agent slots kept free for robots that join during an episode (declared in ``possible_agents``)."""

    body: str | tuple[tuple[float, float], ...] = "circle"
    """A preset (circle, triangle, square, rectangle, ngon, random) or the polygon's vertices in metres."""
    body_radius_m: float = 2.0
    """Radius rad of the enclosing circle of a preset body, metres (Table 1: 2 m). Vertex bodies give their own."""
    body_aspect: float = 2.0
    """Width / height of the ``rectangle`` preset."""
    body_sides: int = 6
    """Number of corners of the ``ngon`` preset."""
    body_seed: int = 0
    """Seed of the ``random`` convex polygon preset."""

    robot_radius_m: float = 0.05
    """Robot radius, metres: the standoff of a robot's centre from the surface and half the least centre distance."""
    max_speed_mps: float = 0.2
    """omega: a robot's largest linear speed, m/s (Table 1)."""
    max_accel_radps2: float | None = None
    """Bound on the change of angular speed, rad/s^2 (actuator lag); None means speed changes instantly."""

    tick_s: float = 0.1
    """lambda: one clock tick, seconds (Table 1). The kernel advances one tick per step."""
    period_ticks: int = 5
    """kappa_min: the shortest planning period, in ticks (Table 1: 5 ticks = 0.5 s)."""
    period_max_ticks: int | None = None
    """kappa_max: the longest planning period, ticks; periods are drawn per robot in [kappa_min, kappa_max].
    None means every robot has period ``period_ticks``."""
    synchronous: bool = False
    """All robots plan on the same ticks (phase 0) instead of at random phases (paper Alg. 2 assumption 2)."""
    replan_when_stopped: bool = True
    """A robot commanded to stop plans again on the next tick (Alg. 2: "else Wait(lambda)"); a moving robot waits
    as ``moving_wait`` says (Wait(Delta_t)). False means a stopped robot waits its full period too."""
    moving_wait: str = "own_period"
    """How long a robot that chose to move holds its command before it plans again (Algorithm 2's Wait(Delta_t)):
    ``own_period``, its own planning period (in [kappa_min, kappa_max] ticks); ``longest_period``, the largest
    period of the environment's robots, for every robot (kappa_max, or more if reset pins longer periods): the
    paper's Delta_t. The two agree when every robot has the same period."""

    backend: str = "kinematic"
    """``kinematic``: the batched numpy/numba kernel; ``pymunk``: two-wheeled robots with real contacts
    (``swarm_env.physics``, the ``physics`` extra). Observations, actions, faults and metrics are the same."""
    path_motion: str = "integrated"
    """How a tick's motion follows the path's speed limit omega * h / d**2, which changes along the path and jumps
    at its vertices. ``integrated``: the robot moves at min(|speed|, limit where it is) throughout the tick, the
    limit integrated in closed form along each edge and across vertices. ``euler``: the step angle += speed *
    tick_s with the speed capped at the start-of-tick angle, which lets a robot that starts a tick just before a
    vertex cross it at the old edge's limit (the motion of scenario suites v0 and v1, which pin it). The two are
    the same on the circle."""

    theta_rad: float = math.pi
    """theta of the safe state S(theta): every window of this angle holds a live robot; in (0, pi]."""
    delta_rad: float = 0.2
    """delta of the goal state G(delta): every gap <= 2*pi/n + delta, radians, >= 0."""
    episode_s: float = 60.0
    """Episode length in seconds of simulated time; the episode is truncated after round(episode_s / tick_s)
    ticks."""

    k_hops: int = 2
    """How many neighbours on each side a robot observes (local view)."""
    action_type: ActionType = "continuous"
    """``continuous``: Box(-1, 1) scaled to [-tau, tau] rad/s; ``discrete``: {0: -tau, 1: 0, 2: +tau}."""
    privileged_obs: bool = False
    """Append the whole ring (every gap and speed, starting at the robot) to each observation: the idealised global
    information of the paper's Algorithm 1. Its size grows with the number of slots."""

    fault_events: tuple = ()
    """Scheduled events ``(time_s, kind, target)``: kind crash/stuck/join/corrupt; target a robot slot (-1: a random
    one) or, for corrupt, how many robots to kick; a join may add its angle in radians. See ``swarm_env.faults``."""
    crash_rate_hz: float = 0.0
    """Poisson rate of crash failures, events per second per environment."""
    stuck_rate_hz: float = 0.0
    """Poisson rate of robots getting stuck, events per second."""
    join_rate_hz: float = 0.0
    """Poisson rate of robots joining (into spare slots, ``n_spare``), events per second."""
    corrupt_rate_hz: float = 0.0
    """Poisson rate of transient corruptions (one robot kicked to an arbitrary angle), events per second."""
    min_live_robots: int = 1
    """Crash and stuck events never leave fewer live robots than this."""
    sensor_noise_rad: float = 0.0
    """Standard deviation of Gaussian noise on every measured gap, radians."""
    message_loss_prob: float = 0.0
    """Probability per tick that a robot's speed message to its neighbours is lost (they see a stale speed)."""

    sensing_range_rad: float | None = None
    """Sparse sensing: a robot perceives a neighbour (its position, hence the gaps out to it, its speed and whether
    it is live) only while the arc from the robot to that neighbour, radians around gc, is at most this. None:
    unlimited. Setting it adds the ``seen`` flags to the observation (``swarm_env.task``): a gap out of range reads
    as the range itself with its flag 0, a speed or live flag out of range as 0 with the flag 0."""
    sensing_windows_s: tuple[tuple[float, float], ...] = ()
    """When ``sensing_range_rad`` applies: windows ``(start_s, end_s)`` of simulated time, seconds since reset,
    start included and end excluded; outside them every neighbour of the view is seen. () means the whole
    episode."""
    draw: tuple[tuple[str, float, float], ...] = ()
    """Hidden per-episode parameters: ``(field, low, high)`` entries (a ``{field: (low, high)}`` mapping is
    accepted), each field drawn per episode uniformly in [low, high] (integers inclusive) from the episode's seed by
    ``resolve``; fields among ``DRAWABLE``. The config's own value of a drawn field is its nominal value, what a
    policy's public view shows. A core refuses a config with ``draw``: the harness builds each episode's core from
    ``resolve(seed)``."""
    drawn: tuple[tuple[str, float], ...] = ()
    """``(field, value)`` of the values ``resolve`` drew for one episode (set by it, copied into the episode's
    record): a config with ``drawn`` is one episode's, and has no public view."""
    sensor_bias_rad: float = 0.0
    """Sensor bias: the largest constant bias of a robot's gap measurements, radians. Each robot gets a bias b drawn
    per episode uniformly in [-sensor_bias_rad, sensor_bias_rad]; every gap ahead of it that it measures or relays
    reads b too large and every gap behind it b too small (it senses its own position b off)."""
    adversary_share: tuple[float, float] = (0.0, 0.0)
    """Adversarial neighbours: the share of the ``n_robots`` that are adversaries, drawn per episode uniformly in
    [low, high] (the count rounded, at most n_robots - 1), the robots drawn at random among the slots. Adversaries
    are present and look live to every observation, but the goal, the safe state, the rewards and the metrics are
    the honest robots' (docs/benchmark.md)."""
    adversary_behaviours: tuple[str, ...] = ADVERSARY_BEHAVIOURS
    """The behaviours one is drawn from per episode, uniformly, for every adversary of the episode
    (``ADVERSARY_BEHAVIOURS``)."""
    adversary_lie: float = 1.0
    """How large a lie is, in (0, 1]: a ``lie_speed`` adversary broadcasts +/- adversary_lie * tau (the sign drawn
    per adversary and episode) whatever it does; a ``lie_gaps`` one relays each gap multiplied by
    (1 + adversary_lie) or divided by it (drawn likewise)."""
    speed_factor_range: tuple[float, float] = (1.0, 1.0)
    """Heterogeneous robots: each robot's largest speed is ``max_speed_mps`` times a factor drawn per robot and
    episode uniformly in [low, high], 0 < low <= high <= 1 (neighbours are not told; the commanded limit and the
    path's limit scale alike). Planning periods differ per robot with ``period_max_ticks``."""

    reward_var: float = 1.0
    """Weight of the team term: minus the relative gap variance mean((gap / (2*pi/n) - 1)**2) (Lemma 2's sum)."""
    reward_unsafe: float = 1.0
    """Penalty per tick while the state is not safe (max gap > theta)."""
    reward_goal: float = 1.0
    """Bonus per tick while the state is in the goal G(delta)."""
    reward_local: float = 0.1
    """Weight of the local term: minus ((gap_ahead - gap_behind) / (2*pi/n))**2 for each robot."""

    def __post_init__(self) -> None:
        _validate(self)

    def _check_draw_ends(self) -> None:
        """Every field at the low ends and at the high ends of its range gives a valid config."""
        for end, k in (("low", 1), ("high", 2)):
            values = {e[0]: e[k] for e in self.draw}
            try:
                self._with_draws(values)
            except ValueError as err:
                raise ValueError(f"draw: with every drawn field at the {end} end of its range, {err}") from None

    def _with_draws(self, values: Mapping[str, Any]) -> EnvConfig:
        values = dict(values)
        kmin = values.get("period_ticks", self.period_ticks)
        kmax = values.get("period_max_ticks", self.period_max_ticks)
        if kmax is not None and kmax < kmin:  # a drawn shortest period above the longest one: the longest follows
            values["period_max_ticks"] = kmin
        return self.replace(**values, draw=(), drawn=tuple(values.items()))

    # ------------------------------------------------------------------ levers
    def resolve(self, seed: int) -> EnvConfig:
        """The config of the episode seeded ``seed``: every ``draw`` field drawn in its range (field f from the
        stream ``SeedSequence([seed, DRAW_STREAM, index of f in DRAWABLE])``, so one field's draw does not depend
        on which others are drawn), ``draw`` cleared and ``drawn`` holding the values. A drawn ``period_ticks``
        above the longest period raises ``period_max_ticks`` to it. Without ``draw``: the config itself."""
        if not self.draw:
            return self
        if not checks.is_int(seed) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0 (the episode's seed), got {checks.shown(seed)}")
        order = list(DRAWABLE)
        values: dict[str, Any] = {}
        for name, lo, hi in self.draw:
            rng = np.random.default_rng(np.random.SeedSequence([int(seed), DRAW_STREAM, order.index(name)]))
            values[name] = int(rng.integers(lo, hi + 1)) if DRAWABLE[name] is int else float(rng.uniform(lo, hi))
        return self._with_draws(values)

    def public(self) -> PublicConfig:
        """The public part of this config: what a policy's factory gets (``swarm_env.policies.make_policy``).

        The ``HIDDEN_FIELDS`` (the draws, the bias, the adversaries, the robots' speed factors) are hidden: reading
        one raises ``HiddenFieldError`` (an ``AttributeError``, so ``getattr(config, name, None)`` gives None), and
        the view does not hold their values. A drawn field shows its nominal value. ValueError for one episode's
        config (``drawn``): its fields hold the drawn values."""
        if self.drawn:
            raise ValueError(
                "this is one episode's config (drawn holds the values its fields were drawn to): build the policy "
                "from the scenario's config, whose public view shows each drawn field's nominal value"
            )
        return PublicConfig._of(self)

    @property
    def lever_fields(self) -> dict[str, Any]:
        """The lever fields that differ from their defaults (``LEVER_DEFAULTS``): empty for a config without
        levers."""
        return {k: getattr(self, k) for k, v in LEVER_DEFAULTS.items() if getattr(self, k) != v}

    # ------------------------------------------------------------------ derived
    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any]) -> EnvConfig:
        """Build a config from keyword arguments, rejecting unknown keys with a suggestion."""
        names = {f.name for f in dataclasses.fields(cls)}
        for key in kwargs:
            if key not in names:
                close = difflib.get_close_matches(key, names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; known keys: {', '.join(sorted(names))}"
                raise ValueError(f"unknown config key {key!r}{hint}")
        return cls(**kwargs)

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some fields changed (validated like a new config)."""
        cfg = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        cfg.update(changes)
        return EnvConfig.from_kwargs(cfg)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (vertex bodies, events and the lever tuples become lists). A lever field at its default
        is left out (``LEVER_DEFAULTS``)."""
        return self._plain(f.name for f in dataclasses.fields(self))

    def _plain(self, names: Any) -> dict[str, Any]:
        d: dict[str, Any] = {}
        for name in names:
            v = getattr(self, name)
            if name in LEVER_DEFAULTS and v == LEVER_DEFAULTS[name]:
                continue
            if name == "body" and not isinstance(v, str):
                v = [list(p) for p in v]
            elif name in ("fault_events", "sensing_windows_s", "draw", "drawn"):
                v = [list(e) for e in v]
            elif isinstance(v, tuple):
                v = list(v)
            d[name] = v
        return d

    @property
    def fault_rates_hz(self) -> dict[str, float]:
        """Poisson rate per event kind, events per second."""
        return {
            "crash": self.crash_rate_hz,
            "stuck": self.stuck_rate_hz,
            "join": self.join_rate_hz,
            "corrupt": self.corrupt_rate_hz,
        }

    @property
    def n_slots(self) -> int:
        """Agent slots: robots present at the start plus spare slots for joiners."""
        return self.n_robots + self.n_spare

    @cached_property
    def body_geometry(self) -> ConvexBody:
        """The ConvexBody, with the robots' standoff."""
        if isinstance(self.body, str):
            return ConvexBody.preset(
                self.body,
                radius_m=self.body_radius_m,
                aspect=self.body_aspect,
                sides=self.body_sides,
                seed=self.body_seed,
                standoff_m=self.robot_radius_m,
            )
        return ConvexBody(self.body, standoff_m=self.robot_radius_m)

    @property
    def tau_radps(self) -> float:
        """tau = omega / rad: the largest commanded angular speed, rad/s (Table 1: 0.1 rad/s)."""
        return self.max_speed_mps / self.body_geometry.rad_m

    @property
    def min_separation_rad(self) -> float:
        """Least angle kept between two neighbouring robots so they never overlap or pass, radians."""
        return self.body_geometry.min_separation_rad(self.robot_radius_m)

    @property
    def max_ticks(self) -> int:
        """Ticks per episode before truncation."""
        return max(1, round(self.episode_s / self.tick_s))

    @property
    def period_range_ticks(self) -> tuple[int, int]:
        """(kappa_min, kappa_max) in ticks."""
        return self.period_ticks, self.period_max_ticks if self.period_max_ticks is not None else self.period_ticks


def _validate(cfg: EnvConfig) -> None:
    """``EnvConfig.__post_init__``: check every field (ValueError saying what to do) and normalise the values
    (numpy scalars, fractions and sequences become plain numbers and tuples, so that ``to_dict`` is plain JSON)."""
    def need(ok: bool, msg: str) -> None:
        if not ok:
            raise ValueError(msg)

    # numpy scalars (from a parameter sweep, say) are plain numbers here; records stay plain JSON.
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if isinstance(v, (np.generic, np.ndarray)) and np.ndim(v) == 0 and f.name not in ("body", "fault_events"):
            object.__setattr__(cfg, f.name, v.item())

    def number(name: str, lo: float, hi: float, *, lo_open: bool = False, msg: str = "") -> None:
        v = getattr(cfg, name)
        try:
            checks.finite(v, name, lo=lo, hi=hi, lo_open=lo_open)
        except ValueError as e:
            raise ValueError(msg or str(e)) from None
        if not checks.is_plain(v):  # a Fraction: a plain float, so that to_dict() stays plain JSON
            object.__setattr__(cfg, name, float(v))

    def integer(name: str, lo: int, hi: int, msg: str = "") -> None:
        try:
            checks.integer(getattr(cfg, name), name, lo=lo, hi=hi)
        except ValueError as e:
            raise ValueError(msg or str(e)) from None

    integer("n_robots", 1, MAX_SLOTS)
    integer("n_spare", 0, MAX_SLOTS)
    need(cfg.n_slots <= MAX_SLOTS, f"n_robots + n_spare must be <= {MAX_SLOTS}, got {cfg.n_slots}")
    need(
        cfg.backend in BACKENDS,
        f"unknown backend {cfg.backend!r}: choose 'kinematic' (the batched kernel) or 'pymunk' (physics extra)",
    )
    need(
        cfg.path_motion in PATH_MOTIONS,
        f"unknown path_motion {cfg.path_motion!r}: choose 'integrated' (the limit followed within the tick) "
        "or 'euler' (the limit of the start-of-tick angle, as in suites v0 and v1)",
    )
    if isinstance(cfg.body, str):
        need(
            cfg.body in PRESETS,
            f"unknown body {cfg.body!r}: choose one of {', '.join(PRESETS)}, or give vertices",
        )
    else:
        try:
            import itertools

            raw = list(itertools.islice(iter(cfg.body), 10_001))  # type: ignore[arg-type]
            if len(raw) > 10_000:
                raise ValueError("more than 10 000 vertices")
            body = tuple((float(x), float(y)) for x, y in raw)
            if any(isinstance(c, (str, bytes, bool, np.bool_)) for v in raw for c in v):
                raise TypeError("vertex coordinates must be numbers")
        except (TypeError, ValueError, OverflowError):
            raise ValueError("body must be a preset name or a sequence of (x, y) vertices in metres") from None
        object.__setattr__(cfg, "body", body)
    number("body_radius_m", MIN_LENGTH_M, MAX_LENGTH_M)
    number("body_aspect", 1e-3, 1e3)
    integer("body_sides", 3, 10_000)
    integer("body_seed", 0, 2**63 - 1, f"body_seed must be an integer >= 0, got {cfg.body_seed!r}")
    number("robot_radius_m", 0.0, MAX_LENGTH_M)
    number("max_speed_mps", MIN_SPEED_MPS, MAX_SPEED_MPS)
    if cfg.max_accel_radps2 is not None:
        number(
            "max_accel_radps2", 0.0, 1e12, lo_open=True,
            msg=f"max_accel_radps2 must be a finite number > 0 or None (instantaneous), "
            f"got {cfg.max_accel_radps2!r}",
        )
    number("tick_s", MIN_TICK_S, MAX_TICK_S)
    number("episode_s", 0.0, MAX_EPISODE_S, lo_open=True)
    need(
        cfg.episode_s / cfg.tick_s <= MAX_TICKS,
        f"an episode of {cfg.episode_s:g} s at ticks of {cfg.tick_s:g} s has more than {MAX_TICKS:g} ticks; "
        "shorten episode_s or lengthen tick_s",
    )
    integer("period_ticks", 1, MAX_TICKS)
    if cfg.period_max_ticks is not None:
        integer(
            "period_max_ticks", cfg.period_ticks, MAX_TICKS,
            f"period_max_ticks must be an integer >= period_ticks ({cfg.period_ticks}) and <= {MAX_TICKS}, "
            f"or None, got {cfg.period_max_ticks!r}",
        )
    need(
        cfg.moving_wait in MOVING_WAITS,
        f"moving_wait must be 'own_period' (each robot holds a move for its own period) or 'longest_period' "
        f"(for kappa_max ticks, the paper's Delta_t), got {cfg.moving_wait!r}",
    )
    for name in ("synchronous", "replan_when_stopped", "privileged_obs"):
        v = getattr(cfg, name)
        need(isinstance(v, bool), f"{name} must be True or False, got {v!r}")
    need(
        cfg.backend != "pymunk" or cfg.robot_radius_m >= MIN_PHYSICS_RADIUS_M,
        f"the pymunk backend simulates robots as discs: set robot_radius_m >= {MIN_PHYSICS_RADIUS_M:g} m "
        f"(default 0.05 m), or use backend='kinematic' for point robots; got {cfg.robot_radius_m!r}",
    )
    number(
        "theta_rad", 0.0, math.pi + 1e-12, lo_open=True,
        msg=f"theta_rad must lie in (0, pi] (pi means gc inside the robots' hull), got {cfg.theta_rad!r}",
    )
    number("delta_rad", 0.0, TWO_PI)
    integer("k_hops", 1, MAX_K_HOPS)
    need(
        cfg.action_type in ("continuous", "discrete"),
        f"action_type must be 'continuous' or 'discrete', got {cfg.action_type!r}",
    )

    obs = ObsLayout.of(cfg, 1.0).floats
    need(
        obs <= MAX_OBS_FLOATS,
        f"one environment's observations would take {obs * 4 / 2**20:,.0f} MiB ({cfg.n_slots} slots x "
        f"{obs // cfg.n_slots} float32 features), more than {MAX_OBS_FLOATS * 4 / 2**20:.0f} MiB; lower "
        "n_robots + n_spare or k_hops" + (", or turn privileged_obs off (it grows as slots squared)"
                                          if cfg.privileged_obs else ""),
    )
    for name in ("crash_rate_hz", "stuck_rate_hz", "join_rate_hz", "corrupt_rate_hz"):
        number(name, 0.0, MAX_RATE_HZ)
    need(
        cfg.join_rate_hz == 0.0 or cfg.n_spare > 0,
        f"join_rate_hz = {cfg.join_rate_hz!r} but n_spare = 0: robots join into spare slots, so no robot would "
        "ever join; give n_spare >= 1 (e.g. n_spare = n_robots // 2) or join_rate_hz = 0",
    )
    expected = sum(cfg.fault_rates_hz.values()) * cfg.episode_s
    need(
        expected <= MAX_EVENTS,
        f"the fault rates give {expected:.3g} events per episode on average, more than {MAX_EVENTS}; "
        "lower the *_rate_hz fields or episode_s",
    )
    object.__setattr__(cfg, "fault_events", _event_tuples(parse_events(cfg.fault_events, cfg.n_slots)))
    number("sensor_noise_rad", 0.0, TWO_PI)
    loss_msg = f"message_loss_prob must lie in [0, 1), got {checks.shown(cfg.message_loss_prob)}"
    number("message_loss_prob", 0.0, 1.0, msg=loss_msg)
    need(cfg.message_loss_prob < 1, loss_msg)
    integer("min_live_robots", 0, MAX_SLOTS)
    for name in ("reward_var", "reward_unsafe", "reward_goal", "reward_local"):
        number(name, -MAX_REWARD_WEIGHT, MAX_REWARD_WEIGHT)
    _validate_levers(cfg, need, number)
    try:
        min_sep = cfg.min_separation_rad
    except (ValueError, OverflowError, ZeroDivisionError) as err:
        raise ValueError(f"body: {err}") from None
    need(
        cfg.n_slots * min_sep < 2 * math.pi,
        f"{cfg.n_slots} robots of radius {cfg.robot_radius_m} m do not fit around this body "
        f"(each needs {min_sep:.4g} rad); reduce robot_radius_m or n_robots",
    )
    check_env_memory(cfg)

    if cfg.draw:
        cfg._check_draw_ends()


def _validate_levers(cfg: EnvConfig, need: Any, number: Any) -> None:
    """Validate and normalise the lever fields (``LEVER_DEFAULTS``)."""
    if cfg.sensing_range_rad is not None:
        number(
            "sensing_range_rad", 0.0, TWO_PI, lo_open=True,
            msg=f"sensing_range_rad must be an arc in (0, 2*pi] radians (the ideal gap is 2*pi/n), or None for "
            f"unlimited sensing; got {checks.shown(cfg.sensing_range_rad)}",
        )
    windows = _pairs(cfg.sensing_windows_s, "sensing_windows_s", "(start_s, end_s) windows in seconds")
    for k, (a, b) in enumerate(windows):
        need(0.0 <= a < b, f"sensing_windows_s[{k}] = ({a:g}, {b:g}): give 0 <= start_s < end_s seconds")
    need(not windows or cfg.sensing_range_rad is not None,
         "sensing_windows_s says when the sensing range applies: set sensing_range_rad too, or drop the windows")
    object.__setattr__(cfg, "sensing_windows_s", windows)
    object.__setattr__(cfg, "draw", _draw_entries(cfg.draw))
    object.__setattr__(cfg, "drawn", _drawn_entries(cfg.drawn))
    need(not (cfg.draw and cfg.drawn),
         "a config has either draw (ranges, a scenario's config) or drawn (one episode's values), not both")
    for name, value in cfg.drawn:
        need(getattr(cfg, name) == value,
             f"drawn says {name} = {value!r} but the field holds {getattr(cfg, name)!r}: drawn records what "
             "resolve(seed) put in the fields; build episode configs with resolve")
    names = [name for name, _, _ in cfg.draw]
    need(not (cfg.privileged_obs and "n_robots" in names),
         "the whole-ring observation's size follows the robot count: draw n_robots only with "
         "privileged_obs=False")
    number("sensor_bias_rad", 0.0, math.pi,
           msg="sensor_bias_rad must be a bias in [0, pi] radians (0: none), got "
           f"{checks.shown(cfg.sensor_bias_rad)}")
    share = _pairs((cfg.adversary_share,), "adversary_share", "a (low, high) share")[0]
    need(0.0 <= share[0] <= share[1] < 1.0,
         f"adversary_share must be (low, high) with 0 <= low <= high < 1 (the share of the robots that are "
         f"adversaries, drawn per episode), got {checks.shown(cfg.adversary_share)}")
    object.__setattr__(cfg, "adversary_share", share)
    beh = cfg.adversary_behaviours
    beh = (beh,) if isinstance(beh, str) else beh
    try:
        beh = tuple(beh)
    except TypeError:
        beh = ()
    need(len(beh) > 0 and all(isinstance(b, str) and b in ADVERSARY_BEHAVIOURS for b in beh)
         and len(set(beh)) == len(beh),
         f"adversary_behaviours must be distinct names among {', '.join(ADVERSARY_BEHAVIOURS)}, got "
         f"{checks.shown(cfg.adversary_behaviours)}")
    object.__setattr__(cfg, "adversary_behaviours", beh)
    number("adversary_lie", 0.0, 1.0, lo_open=True,
           msg=f"adversary_lie must lie in (0, 1] (a lie of that fraction of tau, or a gap scaled by 1 + it), "
           f"got {checks.shown(cfg.adversary_lie)}")
    speed = _pairs((cfg.speed_factor_range,), "speed_factor_range", "a (low, high) pair of speed factors")[0]
    need(0.0 < speed[0] <= speed[1] <= 1.0,
         f"speed_factor_range must be (low, high) with 0 < low <= high <= 1 (each robot's share of "
         f"max_speed_mps, so that max_speed_mps stays the bound), got {checks.shown(cfg.speed_factor_range)}")
    object.__setattr__(cfg, "speed_factor_range", speed)


MAX_ENV_BYTES = 256 << 20
"""Most memory one environment of a config may need (its estimate, ``env_memory_bytes``): a config above it is
refused when it is made, before anything is allocated."""
SLOT_STATE_BYTES = 200
"""Bytes of state per robot slot of one environment (positions, commands, clocks, faults, metrics): measured at
reset, about 170 bytes a slot at a million slots."""


def env_memory_bytes(config: EnvConfig) -> dict[str, int]:
    """The memory one environment of ``config`` needs, by part, in bytes: ``history`` (one byte per tick of the
    episode: whether the state was safe, ``max_ticks + 1``), ``observations`` (the float32 observations of every
    slot, twice: the current and the next tick's), ``state`` (``SLOT_STATE_BYTES`` a slot) and ``total``."""
    history = config.max_ticks + 1
    observations = 2 * 4 * ObsLayout.of(config, 1.0).floats
    state = SLOT_STATE_BYTES * config.n_slots
    return {"history": history, "observations": observations, "state": state,
            "total": history + observations + state}


def check_env_memory(config: EnvConfig) -> None:
    """ValueError, with the estimate, when one environment of ``config`` would need more than ``MAX_ENV_BYTES``
    (``env_memory_bytes``): checked from the fields alone, before any array exists."""
    need = env_memory_bytes(config)
    if need["total"] <= MAX_ENV_BYTES:
        return
    mib = {k: v / 2**20 for k, v in need.items()}
    worst = max(("history", "observations", "state"), key=lambda k: need[k])
    fix = {"history": "shorten episode_s or lengthen tick_s (the episode has one history byte per tick)",
           "observations": "lower n_robots + n_spare or k_hops" + (", or turn privileged_obs off"
                                                                  if config.privileged_obs else ""),
           "state": "lower n_robots + n_spare"}[worst]
    raise ValueError(
        f"one environment would need about {mib['total']:,.0f} MiB ({config.max_ticks:,} ticks of history "
        f"{mib['history']:,.0f} MiB, observations {mib['observations']:,.0f} MiB, state of {config.n_slots:,} slots "
        f"{mib['state']:,.0f} MiB), more than {MAX_ENV_BYTES / 2**20:.0f} MiB; {fix}"
    )


def as_config(config: EnvConfig | Mapping[str, Any] | None = None, **overrides: Any) -> EnvConfig:
    """Accept a config, a mapping of fields, or keyword arguments; overrides win."""
    if config is None:
        return EnvConfig.from_kwargs(overrides)
    if isinstance(config, EnvConfig):
        return config.replace(**overrides) if overrides else config
    return EnvConfig.from_kwargs({**dict(config), **overrides})


def _event_tuples(events: tuple[FaultEvent, ...]) -> tuple[tuple, ...]:
    return tuple((e.time_s, e.kind, e.target) + (() if e.angle_rad is None else (e.angle_rad,)) for e in events)


def _pairs(value: Any, name: str, what: str) -> tuple[tuple[float, float], ...]:
    """``value`` as a tuple of (float, float) pairs (a lone number x as the pair (x, x)); ValueError naming
    ``name`` otherwise."""
    try:
        out = []
        for pair in value:
            a, b = (pair, pair) if checks.is_real(pair) else pair
            fa, fb = checks.finite_or_none(a), checks.finite_or_none(b)
            if fa is None or fb is None:
                raise TypeError
            out.append((fa, fb))
        return tuple(out)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {what} of finite numbers, got {checks.shown(value)}") from None


def _draw_entries(draw: Any) -> tuple[tuple[str, Any, Any], ...]:
    """``draw`` (entries (field, low, high) or a {field: (low, high)} mapping) as a tuple in ``DRAWABLE`` order."""
    if isinstance(draw, Mapping):
        draw = [(k, *v) if isinstance(v, (tuple, list)) else (k, v) for k, v in draw.items()]
    if isinstance(draw, (str, bytes)):
        draw = [draw]
    entries: dict[str, tuple[str, Any, Any]] = {}
    for e in draw:
        if not (isinstance(e, (tuple, list)) and len(e) == 3 and isinstance(e[0], str)):
            raise ValueError(f"draw entries must be (field, low, high), got {checks.shown(e)}")
        name, lo, hi = e
        kind = DRAWABLE.get(name)
        if kind is None:
            raise ValueError(f"draw: {name!r} cannot be drawn per episode; choose among {', '.join(DRAWABLE)}")
        if name in entries:
            raise ValueError(f"draw: {name!r} appears twice; give each field one (low, high) range")
        ok = checks.is_int(lo) and checks.is_int(hi) if kind is int else (
            checks.finite_or_none(lo) is not None and checks.finite_or_none(hi) is not None)
        if not ok or not lo <= hi:
            unit = "integers" if kind is int else "finite numbers"
            raise ValueError(f"draw: {name} needs (low, high) {unit} with low <= high, got ({checks.shown(lo)}, "
                             f"{checks.shown(hi)})")
        entries[name] = (name, int(lo), int(hi)) if kind is int else (name, float(lo), float(hi))
    return tuple(entries[k] for k in DRAWABLE if k in entries)


def _drawn_entries(drawn: Any) -> tuple[tuple[str, Any], ...]:
    """``drawn`` as a tuple of (field, value) in ``DRAWABLE`` order."""
    if isinstance(drawn, Mapping):
        drawn = list(drawn.items())
    out: dict[str, Any] = {}
    for e in drawn:
        if not (isinstance(e, (tuple, list)) and len(e) == 2 and e[0] in DRAWABLE):
            raise ValueError(f"drawn entries must be (field, value) with a field among {', '.join(DRAWABLE)}, got "
                             f"{checks.shown(e)}")
        out[e[0]] = e[1]
    return tuple((k, out[k]) for k in DRAWABLE if k in out)


class HiddenFieldError(AttributeError):
    """A policy read a field that the public view of the config hides (``HIDDEN_FIELDS``)."""


class PublicConfig(EnvConfig):
    """The public view of an ``EnvConfig``: what a policy's factory gets (``EnvConfig.public``).

    An ``EnvConfig`` in every other respect (its layout, tau, periods and tick are the config's), except that each
    of ``HIDDEN_FIELDS`` raises ``HiddenFieldError`` when read and is not held either (the view stores the
    defaults there); ``to_dict``, ``replace`` and ``repr`` cover the public fields only. A drawn field holds its
    nominal value, never an episode's draw.
    """

    @classmethod
    def _of(cls, config: EnvConfig) -> PublicConfig:
        if isinstance(config, PublicConfig):
            return config
        view = object.__new__(cls)
        for f in dataclasses.fields(EnvConfig):
            value = LEVER_DEFAULTS[f.name] if f.name in HIDDEN_FIELDS else getattr(config, f.name)
            object.__setattr__(view, f.name, value)
        return view

    def __getattribute__(self, name: str) -> Any:
        if name in HIDDEN_FIELDS:
            raise HiddenFieldError(
                f"{name} is hidden from policies: a policy's factory gets the public view of the config "
                f"(EnvConfig.public()), without {', '.join(HIDDEN_FIELDS)}"
            )
        return object.__getattribute__(self, name)

    def public(self) -> PublicConfig:
        return self

    def _public_names(self) -> list[str]:
        return [f.name for f in dataclasses.fields(EnvConfig) if f.name not in HIDDEN_FIELDS]

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form of the public fields."""
        return self._plain(self._public_names())

    def replace(self, **changes: Any) -> PublicConfig:
        """The public view of this view's config with some public fields changed."""
        hidden = sorted(set(changes) & set(HIDDEN_FIELDS))
        if hidden:
            raise ValueError(f"{', '.join(hidden)} cannot be set on the public view of a config")
        cfg = {name: object.__getattribute__(self, name) for name in self._public_names()}
        return EnvConfig.from_kwargs({**cfg, **changes}).public()

    def __repr__(self) -> str:
        shown = ", ".join(f"{n}={object.__getattribute__(self, n)!r}" for n in self._public_names())
        return f"PublicConfig({shown})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PublicConfig) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(repr(self))
