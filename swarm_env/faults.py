"""Failures, arrivals, corruption and noise, applied by the core to whole batches.

What the core calls each tick: ``Levers.commands`` (before the motion), ``Levers.messages`` (the speed messages,
after it) and ``FaultSchedule.apply_due`` (the events due, which ``apply_event`` applies to the state).

Kinds of discrete events (``FAULT_KINDS``):

- ``crash``: the robot stops and leaves the structure: it no longer supports the body nor counts as anyone's
  neighbour; its agent is terminated.
- ``stuck``: the robot stops for good but keeps its place: neighbours see it and cannot pass it; it gives no
  support; its agent is terminated.
- ``join``: a new robot arrives in a spare slot (``n_spare``) at a random free angle, or a given one; a new agent
  appears.
- ``corrupt``: transient corruption: the positions of ``count`` live robots are kicked to arbitrary free angles
  (the "arbitrary state" a self-stabilising system must recover from); the ring order may change.

A schedule combines an explicit list ``fault_events = ((time_s, kind, target), ...)`` (target: the robot slot for
crash/stuck/join, -1 for a random one; the number of robots for corrupt; a join may add a 4th entry, its angle in
radians) with Poisson processes of rates ``crash_rate_hz`` ... ``corrupt_rate_hz`` (events per second per env).
Crash and stuck events never bring the live robots below ``min_live_robots``; a join without a free slot or
without room is skipped; skipped events are not recorded. Bounds: event times lie in [0, ``MAX_EVENT_TIME_S``]
seconds, an explicit list holds at most ``MAX_EVENTS`` events, and the rates may give at most ``MAX_EVENTS``
expected events per episode (``EnvConfig`` checks them). Each env's schedule is a heap (``EventQueue``):
scheduling or applying an event costs O(log n) for n pending events. Event times and targets come from the env's own
generator at reset, so a schedule is identical across runs with the same seed whatever the batch.

Continuous disturbances, drawn from a counter-based hash of (env key, tick, robot, index) so they cost no
generator calls per tick and do not depend on the batch either:

- ``sensor_noise_rad``: Gaussian noise (std, radians) on every gap a robot measures;
- ``message_loss_prob``: each tick, each robot's speed message to its neighbours is lost with this probability,
  and its neighbours keep seeing the last speed that got through (stale neighbour speeds).

Per-episode draws of the levers (``draw_levers``, at reset, from streams of the env's key so that they leave the
rest of the episode as it would be without them): each robot's sensor bias (``sensor_bias_rad``) and speed factor
(``speed_factor_range``), and the episode's adversaries (``adversary_share``: how many, which slots, one behaviour
of ``adversary_behaviours`` for all of them, and each one's lie). The core applies them every tick:

- ``lie_speed``: the adversary's speed message is ``lie_speed_radps`` whatever it does (after message loss);
- ``lie_gaps``: every gap it relays reaches the others multiplied by its ``gap_factor``
  (``swarm_env.observations``);
- ``split``: its command is replaced by full speed towards its nearer neighbour (``split_commands``).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from swarm_env import checks
from swarm_env.ring import TWO_PI

ADVERSARY_BEHAVIOURS = ("lie_speed", "lie_gaps", "split")
"""What an adversary does (``EnvConfig.adversary_behaviours``): ``lie_speed``, it broadcasts a false speed;
``lie_gaps``, it relays false gaps; ``split``, it ignores the policy and drives towards its nearer neighbour at full
speed, widening the larger gap beside it. Either lying kind moves as the policy says."""

FAULT_KINDS = ("crash", "stuck", "join", "corrupt")
MAX_EVENT_TIME_S = 1e9
"""Latest time of a scheduled event, seconds since reset (about 32 years of simulated time)."""
MAX_EVENTS = 100_000
"""Most events of one explicit schedule, and most expected Poisson events of one episode."""


@dataclass(frozen=True)
class FaultEvent:
    """One scheduled event: at ``time_s`` seconds, ``kind`` hits ``target`` (see the module docstring)."""

    time_s: float
    kind: str
    target: int = -1
    angle_rad: float | None = None


def parse_events(events: Sequence[Sequence[Any]] | None, n_slots: int) -> tuple[FaultEvent, ...]:
    """Validate an explicit event list; raise ValueError saying what is wrong with which entry."""
    if events is None:
        return ()
    if isinstance(events, (str, bytes)) or not isinstance(events, Iterable):
        raise ValueError(f"fault_events must be a list of (time_s, kind, target) events, got {events!r}")
    import itertools

    events = list(itertools.islice(events, MAX_EVENTS + 1))  # an endless iterable stops here
    if len(events) > MAX_EVENTS:
        raise ValueError(f"fault_events holds {len(events)} events; at most {MAX_EVENTS} are allowed")
    out = []
    for k, e in enumerate(events):
        if isinstance(e, FaultEvent):
            e = (e.time_s, e.kind, e.target) + (() if e.angle_rad is None else (e.angle_rad,))
        if not isinstance(e, (tuple, list)) or len(e) not in (3, 4):
            raise ValueError(f"fault_events[{k}] must be (time_s, kind, target) or (time_s, 'join', slot, angle_rad)")
        t, kind, target = e[0], e[1], e[2]
        t_s = checks.finite_or_none(t)
        if t_s is None or not 0 <= t_s <= MAX_EVENT_TIME_S:
            raise ValueError(
                f"fault_events[{k}]: time_s must be a number of seconds in [0, {MAX_EVENT_TIME_S:g}], "
                f"got {checks.shown(t)}"
            )
        if not isinstance(kind, str) or kind not in FAULT_KINDS:
            raise ValueError(f"fault_events[{k}]: unknown kind {kind!r}; choose one of {', '.join(FAULT_KINDS)}")
        if not checks.is_int(target):
            raise ValueError(f"fault_events[{k}]: target must be an integer, got {checks.shown(target)}")
        if kind == "corrupt" and not 1 <= target <= max(n_slots, 1):
            raise ValueError(
                f"fault_events[{k}]: a corrupt event's target is the number of robots to kick, in 1..{n_slots}"
            )
        if kind != "corrupt" and not -1 <= target < n_slots:
            raise ValueError(
                f"fault_events[{k}]: robot slot {target} out of range; use 0..{n_slots - 1} or -1 (random)"
            )
        angle = None
        if len(e) == 4:
            if kind != "join":
                raise ValueError(f"fault_events[{k}]: only a join event takes an angle")
            a = checks.finite_or_none(e[3])
            if a is None:
                raise ValueError(f"fault_events[{k}]: the join angle must be a finite number of radians")
            angle = a % TWO_PI
        out.append(FaultEvent(t_s, str(kind), int(target), angle))
    return tuple(sorted(out, key=lambda ev: ev.time_s))


def draw_schedule(
    rng: np.random.Generator, explicit: tuple[FaultEvent, ...], rates_hz: dict[str, float], episode_s: float
) -> list[FaultEvent]:
    """The explicit events plus Poisson events of each kind over the episode, sorted by time."""
    events = list(explicit)
    for kind in FAULT_KINDS:
        rate = rates_hz.get(kind, 0.0)
        if rate > 0:
            count = rng.poisson(rate * episode_s)
            target = 1 if kind == "corrupt" else -1
            events.extend(FaultEvent(float(t), kind, target) for t in np.sort(rng.uniform(0.0, episode_s, count)))
    events.sort(key=lambda ev: ev.time_s)
    return events


class EventQueue:
    """One env's pending events, earliest first: a heap keyed by (tick due, order of scheduling).

    ``push`` and ``pop`` cost O(log n); events due on the same tick come out in time order, ties in the order they
    were scheduled (so a schedule is applied the same way however it was built)."""

    def __init__(self, tick_s: float, events: Iterable[FaultEvent] = ()) -> None:
        self.tick_s = tick_s
        self._heap: list[tuple[float, int, FaultEvent]] = [(e.time_s, k, e) for k, e in enumerate(events)]
        self._count = len(self._heap)
        heapq.heapify(self._heap)

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, event: FaultEvent) -> None:
        heapq.heappush(self._heap, (event.time_s, self._count, event))
        self._count += 1

    def tick_of(self, time_s: float) -> int:
        """The tick on which an event at ``time_s`` is applied (after that tick's motion; tick 1 at the earliest)."""
        return max(1, int(math.ceil(time_s / self.tick_s - 1e-9)))

    def next_tick(self) -> int:
        """The tick of the earliest pending event (the largest int64 when there is none)."""
        return self.tick_of(self._heap[0][0]) if self._heap else int(np.iinfo(np.int64).max)

    def pop_due(self, tick: int) -> FaultEvent | None:
        """The earliest event due by ``tick``, removed from the queue, or None."""
        if self._heap and self.tick_of(self._heap[0][0]) <= tick:
            return heapq.heappop(self._heap)[2]
        return None


def free_angle(rng: np.random.Generator, angles: np.ndarray, min_sep: float, tries: int = 64) -> float | None:
    """A uniformly random angle at least ``min_sep`` from every angle given (None if none found)."""
    for _ in range(tries):
        a = rng.uniform(0.0, TWO_PI)
        if angles.size == 0:
            return a
        d = np.abs(np.mod(angles - a + math.pi, TWO_PI) - math.pi)
        if d.min() >= min_sep:
            return a
    return None


@numba.njit(cache=True, inline="always")
def _mix(x):
    """splitmix64 finaliser: a well-mixed 64-bit integer from a 64-bit integer."""
    x = (x ^ (x >> numba.uint64(30))) * numba.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> numba.uint64(27))) * numba.uint64(0x94D049BB133111EB)
    return x ^ (x >> numba.uint64(31))


@numba.njit(cache=True)
def _uniform(key, tick, i, j):
    """A uniform number in (0, 1) from the counter (key, tick, i, j)."""
    x = _mix(
        numba.uint64(key)
        ^ _mix(
            numba.uint64(tick) * numba.uint64(0x9E3779B97F4A7C15) + numba.uint64(i) * numba.uint64(0x632BE59BD9B4E019)
        )
        ^ _mix(numba.uint64(j) + numba.uint64(0xD6E8FEB86659FD93))
    )
    return ((x >> numba.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True)
def gap_noise_kernel(keys, tick, std, out):
    """Fill ``out`` (B, N, G) with N(0, std**2) noise (radians), Box-Muller over counter-based uniforms."""
    B, N, G = out.shape
    for b in range(B):
        for i in range(N):
            for g in range(G):
                u1 = _uniform(keys[b], tick[b], i, 2 * g)
                u2 = _uniform(keys[b], tick[b], i, 2 * g + 1)
                out[b, i, g] = std * math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


@numba.njit(cache=True)
def message_kernel(keys, tick, loss_prob, speed, msg_speed):
    """Each robot's speed message gets through with probability 1 - loss_prob; lost ones leave the old value."""
    B, N = speed.shape
    for b in range(B):
        for i in range(N):
            if _uniform(keys[b], tick[b], i, 1 << 20) >= loss_prob:
                msg_speed[b, i] = speed[b, i]


LEVER_STREAMS = {"bias": 1, "speed": 2, "adversaries": 3}
"""Tags of the per-episode lever streams, ``np.random.default_rng([env key, tag])``: one lever's draws do not
depend on which other levers are on."""


def draw_levers(state: Any, b: int, key: int) -> None:
    """Draw env b's per-episode lever values into ``state`` (a ``swarm_env.state.State`` just reset) from the env's
    ``key``; levers that are off get their neutral values. Adversaries are drawn among the ``n_robots`` slots."""
    cfg = state.config
    n, N = cfg.n_robots, state.N
    state.bias_rad[b] = 0.0
    state.speed_factor[b] = 1.0
    state.honest[b] = True
    state.adversary_kind[b] = -1
    state.lie_speed_radps[b] = 0.0
    state.gap_factor[b] = 1.0
    if cfg.sensor_bias_rad > 0:
        rng = np.random.default_rng([key, LEVER_STREAMS["bias"]])
        state.bias_rad[b] = rng.uniform(-cfg.sensor_bias_rad, cfg.sensor_bias_rad, N)
    lo, hi = cfg.speed_factor_range
    if lo < 1.0:
        rng = np.random.default_rng([key, LEVER_STREAMS["speed"]])
        state.speed_factor[b] = rng.uniform(lo, hi, N)
    lo, hi = cfg.adversary_share
    if hi > 0:

        rng = np.random.default_rng([key, LEVER_STREAMS["adversaries"]])
        share = rng.uniform(lo, hi)
        behaviour = cfg.adversary_behaviours[int(rng.integers(len(cfg.adversary_behaviours)))]
        count = min(int(round(share * n)), n - 1)
        slots = rng.choice(n, size=count, replace=False)
        signs = rng.choice(np.array([-1.0, 1.0]), size=count)
        state.adversary_kind[b] = ADVERSARY_BEHAVIOURS.index(behaviour) if count else -1
        state.honest[b, slots] = False
        if behaviour == "lie_speed":
            state.lie_speed_radps[b, slots] = signs * cfg.adversary_lie * state.tau_radps
        elif behaviour == "lie_gaps":
            state.gap_factor[b, slots] = (1.0 + cfg.adversary_lie) ** signs


def split_commands(state: Any, command_radps: np.ndarray) -> None:
    """Replace, in place, the commands (B, N) rad/s of every live ``split`` adversary by full speed (tau) towards
    its nearer neighbour (none when both gaps are equal): it widens the larger gap beside it."""

    kind = ADVERSARY_BEHAVIOURS.index("split")
    mask = (state.adversary_kind == kind)[:, None] & ~state.honest & state.live
    if not mask.any():
        return
    a = state.angle_rad
    ahead = np.mod(np.take_along_axis(a, np.maximum(state.nxt, 0), axis=1) - a, TWO_PI)
    behind = np.mod(a - np.take_along_axis(a, np.maximum(state.prv, 0), axis=1), TWO_PI)
    command_radps[mask] = (-np.sign(ahead - behind) * state.tau_radps)[mask]


def apply_event(state: Any, b: int, ev: FaultEvent, rng: np.random.Generator) -> list[int]:
    """Apply one event to env b of ``state`` (a ``swarm_env.state.State``); returns the robots it touched ([] if it
    was skipped: too few live robots left, no free slot, no room)."""
    cfg = state.config
    live = np.flatnonzero(state.live[b])
    if ev.kind in ("crash", "stuck"):
        if len(live) - 1 < cfg.min_live_robots:
            return []
        i = ev.target if ev.target >= 0 else int(rng.choice(live)) if len(live) else -1
        if i < 0 or not state.live[b, i]:
            return []
        state.live[b, i] = False
        state.present[b, i] = ev.kind == "stuck"
        state.crashed[b, i] = ev.kind == "crash"
        state.cmd_radps[b, i] = state.speed_radps[b, i] = state.msg_speed_radps[b, i] = 0.0
        return [i]
    others = state.angle_rad[b, state.present[b]]
    if ev.kind == "join":
        free = np.flatnonzero(~state.present[b] & ~state.crashed[b] & ~state.joined[b])
        free = free[free >= cfg.n_robots]  # only spare slots: a departed agent never comes back
        if ev.target >= 0:
            free = free[free == ev.target]
        if not len(free):
            return []
        i = int(free[0]) if ev.target >= 0 else int(rng.choice(free))
        if ev.angle_rad is not None:
            d = np.abs(np.mod(others - ev.angle_rad + math.pi, TWO_PI) - math.pi)
            angle = ev.angle_rad if (d.size == 0 or d.min() >= state.min_sep_rad) else None
        else:
            angle = free_angle(rng, others, state.min_sep_rad)
        if angle is None:
            return []
        kmin, kmax = cfg.period_range_ticks
        state.angle_rad[b, i] = angle
        state.present[b, i] = state.live[b, i] = state.joined[b, i] = True
        state.period_ticks[b, i] = rng.integers(kmin, kmax + 1)
        state.countdown_ticks[b, i] = 0 if cfg.synchronous else rng.integers(0, state.period_ticks[b, i])
        state.cmd_radps[b, i] = state.speed_radps[b, i] = state.msg_speed_radps[b, i] = 0.0
        state.distance_rad[b, i] = 0.0
        state.reversals[b, i] = state.last_dir[b, i] = 0
        return [i]
    # corrupt: kick `target` live robots, one at a time, to free angles
    chosen = rng.choice(live, size=min(ev.target, len(live)), replace=False) if len(live) else []
    kicked = []
    for i in chosen:
        rest = state.angle_rad[b, state.present[b] & (np.arange(state.N) != i)]
        angle = free_angle(rng, rest, state.min_sep_rad)
        if angle is not None:
            state.angle_rad[b, i] = angle
            kicked.append(int(i))
    return kicked


class FaultSchedule:
    """The pending fault events of B environments of ``config``: each env's ``EventQueue``, drawn at its reset
    (the explicit ``fault_events`` and the Poisson rates) and applied after the tick it falls due."""

    def __init__(self, config: Any, batch_size: int, n_slots: int) -> None:
        self.config = config
        self.N = n_slots
        self.queues = [EventQueue(config.tick_s) for _ in range(batch_size)]
        self.next_tick = np.full(batch_size, np.iinfo(np.int64).max, dtype=np.int64)
        """(B,) the tick of each env's earliest pending event (the largest int64 when there is none)."""
        self.explicit = parse_events(config.fault_events, n_slots)
        self.random = any(r > 0 for r in config.fault_rates_hz.values())

    def reset(self, b: int, rng: np.random.Generator) -> None:
        """Draw env b's schedule for a new episode from its generator."""
        cfg = self.config
        if self.explicit or self.random:
            events = draw_schedule(rng, self.explicit, cfg.fault_rates_hz, cfg.episode_s)
        else:
            events = []
        self.queues[b] = EventQueue(cfg.tick_s, events)
        self.next_tick[b] = self.queues[b].next_tick()

    def add(self, b: int, events: Sequence[Sequence[Any]]) -> None:
        """Add events ``(time_s, kind, target[, angle_rad])`` to env b's schedule (validated like
        ``EnvConfig.fault_events``; ValueError past ``MAX_EVENTS`` pending)."""
        queue = self.queues[b]
        new = parse_events(events, self.N)
        if len(queue) + len(new) > MAX_EVENTS:
            raise ValueError(f"env {b} would have more than {MAX_EVENTS} pending events")
        for ev in new:
            queue.push(ev)
        self.next_tick[b] = queue.next_tick()

    def apply_due(self, state: Any, b: int, rng: np.random.Generator, applied: Any) -> None:
        """Apply every event of env b due by its tick (``apply_event``), calling ``applied(kind, robots)`` after
        each that took effect. O(N + log n) per event (n pending), independent of the batch."""
        queue = self.queues[b]
        tick = int(state.tick[b])
        while (ev := queue.pop_due(tick)) is not None:
            robots = apply_event(state, b, ev, rng)
            if robots:
                applied(ev.kind, robots)
        self.next_tick[b] = queue.next_tick()


class Levers:
    """The levers of one core's state (``EnvConfig``'s lever fields; all off by default): drawn per episode at
    reset (``draw_levers``), applied to the commands before the motion and to the speed messages after it."""

    def __init__(self, state: Any) -> None:
        cfg = state.config
        self.on = bool(cfg.sensor_bias_rad > 0 or cfg.speed_factor_range[0] < 1 or state.has_adversaries)
        self.hetero = cfg.speed_factor_range[0] < 1
        self.top_radps = np.full((state.B, state.N), state.tau_radps)
        self.speed_liars = np.zeros((state.B, state.N), dtype=bool)

    def draw(self, state: Any, b: int) -> None:
        """Draw env b's per-episode lever values from its key (``draw_levers``)."""
        if self.on:
            draw_levers(state, b, int(state.key[b]))

    def reset(self, state: Any, ids: np.ndarray) -> None:
        """After the envs ``ids`` were reset and drawn: each robot's top speed, the liars' first messages."""
        if not self.on:
            return
        self.top_radps[ids] = state.speed_factor[ids] * state.tau_radps
        kind = ADVERSARY_BEHAVIOURS.index("lie_speed")
        liars = (state.adversary_kind[ids] == kind)[:, None] & ~state.honest[ids]
        self.speed_liars[ids] = liars
        state.msg_speed_radps[ids] = np.where(liars & state.live[ids], state.lie_speed_radps[ids], 0.0)

    def commands(self, state: Any, command_radps: np.ndarray) -> np.ndarray:
        """The commands (B, N) rad/s the robots really take: each robot's own top speed, the ``split``
        adversaries' commands replaced (a copy when anything changes)."""
        if self.hetero:
            command_radps = np.clip(command_radps, -self.top_radps, self.top_radps)
        if state.has_adversaries:
            command_radps = np.array(command_radps, dtype=np.float64)
            split_commands(state, command_radps)
        return command_radps

    def messages(self, state: Any) -> None:
        """This tick's speed messages: each robot's speed, lost with ``message_loss_prob`` (the old value stays),
        and a ``lie_speed`` adversary's lie instead of its own."""
        loss = state.config.message_loss_prob
        if loss > 0:
            message_kernel(state.key, state.tick, loss, state.speed_radps, state.msg_speed_radps)
        else:
            np.copyto(state.msg_speed_radps, state.speed_radps)
        if state.has_adversaries:
            np.copyto(state.msg_speed_radps, state.lie_speed_radps, where=self.speed_liars & state.live)
