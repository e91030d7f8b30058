"""Episode records: the typed schema of one evaluated episode, and the one function that builds it.

Every number the evaluation harness, the training summaries, the transport phase and the leaderboard report comes
from these records. ``EpisodeRecord`` is the schema (one JSON object per episode; times in seconds, angles in
radians; None, JSON null, where undefined); ``episode_records`` builds the records of a core whose episodes have
ended; ``label_records`` adds which policy ran which scenario. No other module writes a record field.

=================================  =================================================================================
``policy``, ``scenario``           policy name (or checkpoint path) and scenario id
``variant``, ``body``              the scenario's variant label and the body's name
``seed``, ``episode``              the episode's seed and its index in the scenario
``n_robots``, ``theta``,           robots at the start, the safe-state angle, the goal tolerance
``delta``, ``episode_s``           and the episode length
``reached_goal``                   whether the state entered G(delta)
``time_to_goal_s``                 first entry into G (None if never)
``settle_time_s``                  last entry into G after which it stayed there to the end (None if not in G)
``lower_bound_s``                  least time any controller needs from the start to G, counting each robot's
                                   first planning tick and the acceleration limit (``swarm_env.lower_bound``,
                                   clock-aware; of the fault-free task)
``lower_bound_clock_free_s``       the same if every robot could move at t = 0 at full speed (the v0 bound)
``time_to_goal_over_lower_bound``  time_to_goal_s / lower_bound_s (None if not reached or the bound is 0)
``first_event_s``                  time of the first fault event that took effect (crash, stuck, corrupt, join;
                                   None without events): until then the fault-free bound holds
``below_lower_bound``              the episode reached G sooner than its lower bound while the bound held (no
                                   fault event before it): physically impossible, so the policy reached the state
                                   some other way (or the bound is wrong); ``below_lower_bound(record)`` decides
                                   it, and the leaderboard refuses to rank such records
``formed_bound_s``                 least time from the start at which every robot can be at rest in G(delta)
                                   (the formation event's clock-aware bound, ``swarm_env.lower_bound``; of the
                                   fault-free task)
``formed_at_s``                    the time from which the state was *formed* to the end: in G(delta) with every
                                   live robot at rest (command 0, speed 0); None if not formed at the end
``safe_rate``, ``goal_rate``       fraction of ticks in S(theta) / in G(delta)
``safe_rate_ceiling``              an upper bound on the safe_rate any controller could reach given the episode's
                                   events: ticks before the clock-aware bound on re-entering S(theta) after the
                                   start or an event cannot be safe (``EpisodeStats.safe_rate_ceiling``)
``safe_rate_after_bound``          fraction of the ticks from the bound's tick (lower_bound_s) to the end in
                                   S(theta): the part of the episode in which the structure could have been formed
``min_fault_margin``               the smallest fault margin of the episode (-1: it was unsafe at some tick)
``failures``                       crash, stuck and corrupt events that took effect
``recovery_times_s``               per failure, the time to the next entry into G (None: never recovered)
``safe_during_recovery``           every failure's recovery stayed safe (None without failures)
``distance_rad``, ``reversals``    angle travelled and direction changes, summed over robots
``final_max_gap_rad``              the largest gap at the end, and its excess over 2*pi/n
``final_max_gap_excess_rad``
``n_alive_final``                  live robots at the end
``order_violations``               ticks on which robots passed each other (always 0 on the kinematic core; the
                                   pymunk backend counts what its contacts let through, ``docs/physics.md``)
``transport_success``              transport scenarios only (None elsewhere): the body reached its target
``transport_time_s``               without tipping; seconds from gripping to arrival (None if it did not);
``tipped``, ``max_load_share``     the body lost static equilibrium; the largest single robot's share of the
                                   weight while carried (``swarm_env.physics.loads``)
``drawn``                          only in episodes of a config with levers: what the episode drew, hidden from
                                   the policy (``swarm_env.state.State.drawn_values``: the drawn config fields,
                                   the robots' biases and speed factors, the adversaries)
=================================  =================================================================================

A transport episode's other fields cover the whole episode, forming and carrying.

A record of an episode whose policy failed in its own process (``swarm_env.evaluation.isolation``: no answer in
time, its process died, it raised, its actions were not numbers) has one more field, ``policy_error`` (why), and
counts as failed: not in G (``reached_goal`` False, no times), no tick safe or in G, not carried
(``policy_failed``). Its other fields are what the core measured until the failure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, NotRequired, TypedDict

import numpy as np

if TYPE_CHECKING:
    from swarm_env.metrics import Monitor
    from swarm_env.state import State

FAILURE_KINDS = ("crash", "stuck", "corrupt")
"""Fault events that count as failures (a join is not one)."""


class TransportFields(TypedDict):
    """The fields of the transport phase (``swarm_env.physics.transport``); all None for other episodes."""

    transport_success: bool | None
    transport_time_s: float | None
    tipped: bool | None
    max_load_share: float | None


class EpisodeRecord(TransportFields):
    """One evaluated episode (field meanings in the module docstring). The label fields (``policy``,
    ``scenario``, ``variant``, ``episode``) are added by ``label_records``."""

    seed: int
    n_robots: int
    body: str
    theta: float
    delta: float
    episode_s: float
    reached_goal: bool
    time_to_goal_s: float | None
    settle_time_s: float | None
    lower_bound_s: float | None
    lower_bound_clock_free_s: float | None
    time_to_goal_over_lower_bound: float | None
    first_event_s: float | None
    below_lower_bound: bool
    safe_rate: float
    safe_rate_after_bound: float | None
    goal_rate: float
    min_fault_margin: int
    failures: int
    recovery_times_s: list[float | None]
    safe_during_recovery: bool | None
    distance_rad: float
    reversals: int
    final_max_gap_rad: float
    final_max_gap_excess_rad: float
    n_alive_final: int
    order_violations: int
    formed_bound_s: float | None
    formed_at_s: float | None
    safe_rate_ceiling: float
    policy: str
    scenario: str
    variant: str
    episode: int
    drawn: NotRequired[dict[str, Any]]


OPTIONAL_RECORD_FIELDS = ("drawn",)
"""Fields only some records have (``drawn``: episodes of a config with levers)."""
RECORD_FIELDS = tuple(k for k in EpisodeRecord.__annotations__ if k not in OPTIONAL_RECORD_FIELDS)
"""Every field of a labelled record (besides the ``OPTIONAL_RECORD_FIELDS``)."""


BOUND_TOLERANCE_S = 1e-6
"""Slack of the impossibility test (seconds): times and bounds are whole ticks computed in floating point."""


def below_lower_bound(record: Mapping[str, Any]) -> bool:
    """Whether a record reached G(delta) sooner than its lower bound allows while that bound held (before its first
    fault event): a physically impossible time. Decided from the record's times, not from its stored flag, so a
    record whose time was lowered by hand is caught as well."""
    t, lb = record.get("time_to_goal_s"), record.get("lower_bound_s")
    if not record.get("reached_goal") or t is None or lb is None:
        return False
    first = record.get("first_event_s")
    if first is None and "first_event_s" not in record and record.get("failures"):
        return False  # a record from before first_event_s existed, with fault events: the bound is not known to hold
    if first is not None and first <= t:
        return False  # a fault event changed the task first: the fault-free bound no longer applies
    return bool(t < lb - BOUND_TOLERANCE_S)


def no_transport() -> TransportFields:
    """The transport fields of an episode without a transport phase."""
    return TransportFields(transport_success=None, transport_time_s=None, tipped=None, max_load_share=None)


def episode_records(
    core: State, monitor: Monitor, seeds: Sequence[int], transport: Sequence[TransportFields] | None = None
) -> list[EpisodeRecord]:
    """The records of every env of a state whose episodes have ended, from what its monitor measured (unlabelled:
    see ``label_records``; ``Core.records`` calls this).

    ``transport`` gives each env's transport fields (a transport phase's outcome); None elsewhere."""
    cfg, ep, m = core.config, monitor.episode, monitor.tick
    lbs = monitor.lower_bound_s(core)
    free = monitor.lower_bound_clock_free_s(core)
    formed_lbs = monitor.formed_bound_s(core)
    ticks = np.maximum(core.tick, 1)
    out: list[EpisodeRecord] = []
    for b in range(core.B):
        ttg = float(ep.time_to_goal_s[b])
        lb = float(lbs[b])
        events = ep.event_records(core, b)
        fails = [e for e in events if e["kind"] in FAILURE_KINDS]
        n = int(m.n_alive[b])
        rec = {
            "seed": int(seeds[b]),
            "n_robots": cfg.n_robots,
            "body": core.body.name,
            "theta": cfg.theta_rad,
            "delta": cfg.delta_rad,
            "episode_s": cfg.episode_s,
            "reached_goal": not math.isnan(ttg),
            "time_to_goal_s": None if math.isnan(ttg) else ttg,
            "settle_time_s": None if math.isnan(ep.goal_since_s[b]) else float(ep.goal_since_s[b]),
            "lower_bound_s": None if math.isnan(lb) else lb,
            "lower_bound_clock_free_s": None if math.isnan(free[b]) else float(free[b]),
            "time_to_goal_over_lower_bound": ttg / lb if (not math.isnan(ttg) and lb > 0) else None,
            "first_event_s": min(e["time_s"] for e in events) if events else None,
            "safe_rate": float(ep.ticks_safe[b] / ticks[b]),
            "safe_rate_after_bound": (
                None if math.isnan(lb) else ep.safe_rate_after(b, round(lb / cfg.tick_s), int(core.tick[b]))
            ),
            "goal_rate": float(ep.ticks_goal[b] / ticks[b]),
            "min_fault_margin": int(ep.min_fault_margin[b]),
            "failures": len(fails),
            "recovery_times_s": [e["recovery_time_s"] for e in fails],
            "safe_during_recovery": all(e["safe_during_recovery"] is True for e in fails) if fails else None,
            "distance_rad": float(core.distance_rad[b].sum()),
            "reversals": int(core.reversals[b].sum()),
            "final_max_gap_rad": float(m.max_gap_rad[b]),
            "final_max_gap_excess_rad": float(m.max_gap_rad[b] - 2 * math.pi / max(n, 1)),
            "n_alive_final": n,
            "order_violations": int(core.order_violations[b]),
            "formed_bound_s": None if math.isnan(formed_lbs[b]) else float(formed_lbs[b]),
            "formed_at_s": None if math.isnan(ep.formed_since_s[b]) else float(ep.formed_since_s[b]),
            "safe_rate_ceiling": float(ep.safe_rate_ceiling(b, int(core.tick[b]))),
            **(no_transport() if transport is None else transport[b]),
        }
        rec["below_lower_bound"] = below_lower_bound(rec)
        drawn = core.drawn_values(b)
        if drawn:  # a config with levers only: the records of every other config keep their fields
            rec["drawn"] = drawn
        out.append(rec)  # type: ignore[arg-type]  # labelled later
    return out


class FailedRecord(EpisodeRecord):
    """A record whose policy failed in its own process (module docstring)."""

    policy_error: str


def policy_failed(record: EpisodeRecord, reason: str, *, transport: bool = False) -> FailedRecord:
    """``record`` (built when its policy failed) as a failed episode that says why: ``policy_error`` is ``reason``,
    the outcome fields are those of an episode that never formed, was never safe and (``transport``) was not
    carried. Changes ``record`` in place and returns it."""
    record.update(  # type: ignore[typeddict-item]
        reached_goal=False, time_to_goal_s=None, settle_time_s=None, time_to_goal_over_lower_bound=None,
        below_lower_bound=False, safe_rate=0.0, goal_rate=0.0,
        safe_rate_after_bound=None if record["safe_rate_after_bound"] is None else 0.0,
        recovery_times_s=[None for _ in record["recovery_times_s"]],
        safe_during_recovery=False if record["failures"] else None, policy_error=str(reason),
    )
    if transport:
        record.update(transport_success=False, transport_time_s=None)
    return record  # type: ignore[return-value]


def label_records(
    records: list[EpisodeRecord], *, policy: str, scenario: str, variant: str, first_episode: int
) -> list[EpisodeRecord]:
    """Add the label fields in place (episode indices from ``first_episode`` on); returns ``records``."""
    for k, r in enumerate(records):
        r.update(policy=policy, scenario=scenario, variant=variant, episode=first_episode + k)
    return records
