"""The oracle: a centralised controller with full information that realises the clock-aware lower bound.

At the start of an episode, and again after every fault event, it solves for the goal targets of the bound
(``swarm_env.lower_bound.goal_targets`` with the robots' planning clock: the same solver, the same least tick
``K`` as the episode's ``lower_bound_s``) and has every robot arrive at its target exactly at tick ``K``:

- a robot can only change its command at its planning ticks, so at each of them it takes the constant command
  that covers what is left of its trip in the ticks left until ``K`` (with an acceleration limit, the command
  whose speed ramp covers exactly that distance: the distance is increasing in the command, so a bisection finds
  it). The robot the bound is critical for drives at full speed from its first planning tick;
- the core's order rule holds a robot back when it closes more than half the free space to a live neighbour in a
  tick. Where it costs no time, the targets keep a wider separation (the least separation plus two ticks of
  travel at full speed), which is enough for two neighbours to arrive together without either being held back;
- a robot that was held back anyway catches up at its next planning tick; past ``K`` what is left is spread
  over one planning period;
- stuck robots are obstacles: the targets never ask a robot to pass one; where they wall off G(delta) (an arc
  between two of them too wide for the robots that can reach it), the oracle aims at the tightest ring they
  leave reachable instead, which is what keeps the structure safe.

On the circle, with every robot planning every tick, it reaches the goal at the bound's tick (tested). How far
it stays above the bound elsewhere, and why, is measured in ``docs/benchmark.md``.

It needs the full state, not the robots' local observations: it is a privileged policy (``privileged = True``),
so the rollout hands ``observe_state`` a read-only snapshot of the state before every ``predict``
(``swarm_env.snapshot``), and ``predict`` plans on that snapshot. It never gets the core.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from swarm_env.config import EnvConfig
from swarm_env.dynamics import path_advance, speed_cap
from swarm_env.goal import EPS_RAD, goal_bound_rad
from swarm_env.lower_bound import goal_targets, lower_bound_s
from swarm_env.ring import TWO_PI
from swarm_env.snapshot import StateSnapshot


class OraclePolicy:
    """Drive every robot to its clock-aware minimax-time target (see the module docstring). A privileged policy: the
    rollout calls ``observe_state(state)`` with a ``StateSnapshot`` before every ``predict``.

    ``hold=True`` (registered as ``oracle_hold``) reaches G and stays: a robot's command lasts until its next
    planning tick, so a trip that ends at the bound's tick between two planning ticks runs on past the target and
    leaves G; with ``hold`` every leg ends on one of the robot's planning ticks, where it stops. It then reaches G
    up to a planning period minus a tick after the bound's tick and holds it to the end.

    ``rest=True`` meets the formation event's bound (G(delta) with every robot at rest, held to the end;
    ``swarm_env.lower_bound``, ``at_rest=True``): it solves for the targets of that bound and brings every robot to
    rest on its target by the bound's tick, with a command of exactly 0 from then on. Without an acceleration limit
    each robot moves in whole holds of its command that end on its last planning tick before the bound's tick (the
    bound's own schedule). On the circle, where moving every robot at once would bring one within reach of the
    core's order rule (it would be held back, and could then come to rest only a planning period late), it staggers
    the robots' starts instead (``rest_schedule``: a linear program for the displacements per choice of first
    ticks, which are repaired until no robot is held back; where none is found, ``held_commands`` raises the steps
    of the robots that are held back so that they still arrive; up to ``STAGGER_MAX_ROBOTS`` live robots). With an
    acceleration limit, the targets are those of a robot that also brakes under the limit (``goal_targets(brake=
    True)``), and each robot drives as fast as it can while it can still stop on its target at the end of its next
    hold: that plan's tick is later than the bound by about the braking time, which the bound does not charge (a
    neighbour's order rule can stop a robot at once).
    Where G(delta) allows a gap wider than theta (after crashes), the rest mode aims inside S(theta) as well, so
    that the ring it forms is safe.

    ``aim="safe"`` plans for S(theta) alone (the goal's largest gap set to theta for the robots then live) instead
    of G(delta): the fastest re-entry into the safe state after every event, a resilience reference that does not
    form G(delta)."""

    privileged = True

    def __init__(self, config: EnvConfig, hold: bool = False, rest: bool = False, aim: str = "goal") -> None:
        if aim not in ("goal", "safe"):
            raise ValueError(f"aim must be 'goal' (G(delta)) or 'safe' (S(theta) alone), got {aim!r}")
        if not isinstance(hold, (bool, np.bool_)):
            raise ValueError(f"hold must be True or False, got {hold!r}")
        if not isinstance(rest, (bool, np.bool_)):
            raise ValueError(f"rest must be True or False, got {rest!r}")
        if hold and rest:
            raise ValueError("hold and rest are two modes of the oracle: choose one")
        self.config = config
        self.hold = bool(hold)  # every leg ends on a planning tick (see the class docstring)
        self.rest = bool(rest)  # at rest in G at the formation bound's tick (see the class docstring)
        self.aim = aim  # "safe": plan for S(theta) alone (the largest gap theta), not for G(delta)
        self.snapshot: StateSnapshot | None = None  # this tick's snapshot of the full state

    def observe_state(self, state: StateSnapshot) -> None:
        """This tick's read-only snapshot of the full state; the first of a rollout starts the oracle's memory."""
        if state.first:
            self._start(state)
        self.snapshot = state

    def _start(self, state: StateSnapshot) -> None:
        """Forget the last rollout: follow the robots of a new batch from their present angles."""
        shape = state.angle_rad.shape
        self.target = np.zeros(shape)  # unwrapped target angles
        self.position = np.zeros(shape)  # unwrapped current angles, consistent with target
        self.last_angle = state.angle_rad.copy()
        self.planned_events = np.full(state.B, -1)
        self.planned_tick = np.full(state.B, -1)
        self.arrival_tick = np.zeros(state.B, dtype=np.int64)  # the tick by which every robot is at its target
        # The rest mode's staggered schedule (``_stagger``): robot i moves on the ticks after the snapshots
        # sched_start[b, i] .. sched_end[b, i] - 1 and rests otherwise; for the envs in ``scheduled`` only.
        self.scheduled = np.zeros(state.B, dtype=bool)
        self.sched_start = np.zeros(shape, dtype=np.int64)
        self.sched_end = np.zeros(shape, dtype=np.int64)
        self.sched_step = np.zeros(shape)  # radians a tick within the window (it allows for being held back)
        # The core's per-tick speed cap: on the circle the geometric limit, elsewhere tau (the path clips more).
        self.top_radps = float(getattr(state.travel, "v_radps", state.tau_radps))

    def _plan(self, b: int) -> None:
        state = self.snapshot
        cfg = state.config
        # With adversaries the goal is the honest robots' (the monitor's view): plan for them, and keep every other
        # live robot out of their way, spread between its honest neighbours' targets.
        honest = state.live[b] if state.honest is None else state.live[b] & state.honest[b]
        live = np.flatnonzero(honest)
        others = np.flatnonzero(state.live[b] & ~honest)
        self.position[b] = state.angle_rad[b]
        self.target[b] = state.angle_rad[b]
        self.arrival_tick[b] = state.tick[b]
        self.scheduled[b] = False
        if len(live) > 1:
            # The bound's own clock: stopped robots wait for their next planning tick, moving ones are free now.
            start = np.where(state.cmd_radps[b, live] == 0.0, state.countdown_ticks[b, live], 0)
            at_rest = bool(np.all(state.speed_radps[b, live] == 0.0))
            room = state.min_sep_rad + 2.0 * self.top_radps * cfg.tick_s
            stuck = state.angle_rad[b, state.present[b] & ~state.live[b]]  # obstacles: never passed
            # Aim a hair inside the goal so that rounding cannot leave a gap just outside it.
            goal = cfg.delta_rad if self.aim == "goal" else max(cfg.theta_rad - TWO_PI / len(live), 0.0)
            delta = max(goal - EPS_RAD, 0.0)
            if stuck.size:
                delta = self._reachable_delta(state.angle_rad[b, live], delta, stuck)
            factor = None if state.speed_factor is None else state.speed_factor[b, live]
            if self.rest:
                hold = self._hold_ticks(b)[live]
                clock = state.bounds.clock_of(start, from_rest=at_rest, hold_ticks=hold, speed_factor=factor)
                # Aim further inside the goal: a robot stops on its target to within the braking plan's rounding;
                # and inside S(theta) too where G(delta) allows a wider gap (after crashes), for the safe time.
                aim = max(goal - REST_AIM_RAD, 0.0)
                if cfg.theta_rad - TWO_PI / len(live) - REST_AIM_RAD >= 0.0:
                    aim = min(aim, cfg.theta_rad - TWO_PI / len(live) - REST_AIM_RAD)
                delta = self._reachable_delta(state.angle_rad[b, live], aim, stuck) if stuck.size else aim
            else:
                clock = state.bounds.clock_of(start, from_rest=at_rest, speed_factor=factor)
            ticks, q = goal_targets(
                state.angle_rad[b, live], delta_rad=delta, travel=state.travel, min_sep_rad=state.min_sep_rad,
                clock=clock, target_sep_rad=min(room, TWO_PI / len(live)), obstacles_rad=stuck,
                at_rest=self.rest, brake=self.rest and at_rest and cfg.max_accel_radps2 is not None,
            )
            if math.isfinite(ticks):
                self.target[b, live] = q
                self.arrival_tick[b] = state.tick[b] + round(ticks / cfg.tick_s)
                if (self.rest and cfg.max_accel_radps2 is None and state.body.is_circle and not stuck.size
                        and not others.size and at_rest and not np.any(state.cmd_radps[b, live])
                        and len(live) <= STAGGER_MAX_ROBOTS):
                    self._stagger(b, live, start, hold, round(ticks / cfg.tick_s), delta, factor)
                if others.size:
                    self.target[b, others] = self._between(state.angle_rad[b], live, q, others)
        self.planned_events[b] = state.n_events[b]
        self.planned_tick[b] = state.tick[b]

    def _stagger(self, b: int, live: np.ndarray, start: np.ndarray, hold: np.ndarray, k: int, delta: float,
                 factor: np.ndarray | None) -> None:
        """The rest mode without an acceleration limit on the circle: when moving every robot at once to the
        bound's targets would bring one within reach of the order rule (it would be held back, and could then come
        to rest only a planning period late), look for a staggered schedule that reaches the bound's tick ``k``
        instead (``rest_schedule``); keep the plain plan if there is none."""
        state = self.snapshot
        cfg = state.config
        ang = np.mod(state.angle_rad[b, live], TWO_PI)
        order = np.argsort(ang, kind="stable")
        p = ang[order]
        c, h = start[order].astype(np.int64), hold[order].astype(np.int64)
        step = self.top_radps * cfg.tick_s * (np.ones(p.size) if factor is None else factor[order])
        gap = goal_bound_rad(p.size, delta)
        moves = (np.maximum(k - 1 - c, 0) // h) * h
        plain = (self.target[b, live] - state.angle_rad[b, live])[order]
        if _order_rule_free(p, c + 1, moves, plain, state.min_sep_rad):
            return
        found = rest_schedule(p, c, h, k, step, state.min_sep_rad, gap,
                              replan_when_stopped=bool(cfg.replan_when_stopped))
        if found is None:
            return
        d, first, exact = found
        w = np.where(moves > 0, d / np.maximum(moves, 1), 0.0) if exact else held_commands(
            p, first, moves, d, step, state.min_sep_rad)
        if w is None:
            return
        rows = live[order]
        self.target[b, rows] = state.angle_rad[b, rows] + d
        self.sched_start[b, rows] = state.tick[b] + first - 1
        self.sched_end[b, rows] = state.tick[b] + first - 1 + moves
        self.sched_step[b, rows] = w
        self.scheduled[b] = True

    @staticmethod
    def _between(angle: np.ndarray, live: np.ndarray, q: np.ndarray, others: np.ndarray) -> np.ndarray:
        """Targets (unwrapped, relative to each robot's own angle) of the robots ``others``: the k robots between two
        consecutive robots of ``live`` (whose targets are ``q``) spread evenly between those two targets, in their
        present order, so that they keep the cyclic order and stay out of the way."""
        a = np.mod(angle[live], TWO_PI)
        order = np.argsort(a)
        a, shift = a[order], (q - angle[live])[order]
        out = np.empty(others.size)
        x = np.mod(angle[others], TWO_PI)
        prev = (np.searchsorted(a, x, side="right") - 1) % a.size  # the live robot behind each other robot
        offset = np.mod(x - a[prev], TWO_PI)  # how far ahead of it, radians
        for h in np.unique(prev):
            sel = np.flatnonzero(prev == h)
            sel = sel[np.argsort(offset[sel])]
            nxt = (h + 1) % a.size
            gap = TWO_PI if a.size == 1 else np.mod(a[nxt] - a[h], TWO_PI) + shift[nxt] - shift[h]
            for r, k in enumerate(sel):
                out[k] = angle[others[k]] + shift[h] + (r + 1) / (sel.size + 1) * gap - offset[k]
        return out

    def _hold_ticks(self, b: int) -> np.ndarray:
        """(N,) how long each robot of env b holds a nonzero command (its period, or the longest of all)."""
        state = self.snapshot
        per = state.period_ticks[b]
        if state.config.moving_wait == "own_period":
            return per
        # The core's longest period: of every robot's period (a spare slot's is the shortest) and kappa_max.
        return np.full_like(per, max(state.config.period_range_ticks[1], int(per.max())))

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        snap = self.snapshot
        if snap is None:
            raise ValueError("the oracle needs the full state: call observe_state(state) with a "
                             "swarm_env.snapshot.StateSnapshot before predict() (the rollout does)")
        cfg = snap.config
        # Follow the robots' motion in unwrapped angles.
        step = np.mod(snap.angle_rad - self.last_angle + math.pi, TWO_PI) - math.pi
        self.position += step
        self.last_angle = snap.angle_rad.copy()
        n_events = snap.n_events
        # Plan at a new episode (the tick went back, or never planned) and after every fault event.
        stale = (n_events != self.planned_events) | (snap.tick < self.planned_tick) | (self.planned_tick < 0)
        for b in np.flatnonzero(stale):
            self._plan(int(b))
        remaining = np.where(snap.live, self.target - self.position, 0.0)
        # A robot planning now moves in this tick and the next ones: the ticks up to the arrival tick are its
        # budget; past it, leftover corrections are spread over one planning period.
        left = (self.arrival_tick - snap.tick)[:, None]
        per = snap.period_ticks
        if self.rest:
            return self._rest_actions(snap, remaining, left, state)
        if self.hold:
            # A moving robot keeps its command until its next planning tick: a trip that ends between two of them
            # carries on past its target. Each leg lasts whole planning periods, up to the first planning tick at
            # or after the arrival tick, so that the robot stops on its target there and holds.
            m = np.where(left >= 1, -(-left // per) * per, per).astype(np.float64)
        else:
            m = np.where(left >= 1, left, per).astype(np.float64)
        speed = np.zeros(snap.angle_rad.shape)
        plans = snap.plans
        if snap.body.is_circle and cfg.max_accel_radps2 is None:
            speed[plans] = remaining[plans] / (m[plans] * cfg.tick_s)
        elif plans.any():
            speed[plans] = self._command(remaining[plans], m[plans], plans)
        frac = (speed / snap.tau_radps).reshape(-1)
        if self.config.action_type == "discrete":
            return np.where(np.abs(frac) < 0.5, 1, np.where(frac > 0, 2, 0)).astype(np.int64), state
        # float64, not the action space's float32: a float32 speed misses a target by ~1e-7 rad, more than the
        # goal test's tolerance, and the targets sit on the goal's boundary.
        return np.clip(frac, -1.0, 1.0), state

    def _rest_actions(self, snap: StateSnapshot, remaining: np.ndarray, left: np.ndarray, state: Any):
        """The rest mode's commands (class docstring): exactly 0 for a robot on its target."""
        cfg = snap.config
        plans = snap.plans
        hold = np.stack([self._hold_ticks(b) for b in range(snap.B)])
        speed = np.zeros(snap.angle_rad.shape)
        if plans.any():
            if cfg.max_accel_radps2 is None:
                # Whole holds that end on the last planning tick before the arrival tick, then rest.
                blocks = np.maximum(left - 1, 0) // hold
                m = np.where(blocks >= 1, blocks * hold, hold)
                if self.scheduled.any():
                    # A staggered schedule: rest before the robot's window, cover what is left in the ticks left of
                    # it, and past it (held back after all) the plain plan's correction over one hold.
                    tick = snap.tick[:, None]
                    sched = self.scheduled[:, None] & snap.live
                    inside = sched & (tick >= self.sched_start) & (tick < self.sched_end)
                    m = np.where(inside, 1, np.where(sched & (tick >= self.sched_end), hold, m))
                    remaining = np.where(sched & (tick < self.sched_start), 0.0,
                                         np.where(inside, self.sched_step, remaining))
                if snap.body.is_circle:
                    speed[plans] = remaining[plans] / (m[plans] * cfg.tick_s)
                else:
                    speed[plans] = self._command(remaining[plans], m[plans], plans)
                speed[plans & (np.abs(remaining) <= REST_TOL_RAD)] = 0.0
            else:
                speed[plans] = self._brake_command(remaining[plans], hold[plans], plans)
        frac = (speed / snap.tau_radps).reshape(-1)
        if self.config.action_type == "discrete":
            return np.where(np.abs(frac) < 0.5, 1, np.where(frac > 0, 2, 0)).astype(np.int64), state
        return np.clip(frac, -1.0, 1.0), state

    def _brake_command(self, remaining: np.ndarray, hold: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """For the robots ``rows``: the command that, held for ``hold`` ticks and then 0, stops the robot on its
        target; the full command while that cannot reach it; exactly 0 when stopping now does (``brake_kernel``)."""
        state, cfg = self.snapshot, self.snapshot.config
        body = state.body
        out = np.empty(remaining.shape)
        f = self._factor(rows)
        brake_kernel(
            remaining, hold.astype(np.int64), state.speed_radps[rows], state.angle_rad[rows],
            cfg.max_accel_radps2 * cfg.tick_s, state.tau_radps * f, cfg.tick_s, body.is_circle,
            body.path_vertex_angle, body.path_normal_angle, body.path_h_m, cfg.max_speed_mps * f,
            cfg.path_motion == "integrated" and not body.is_circle, REST_TOL_RAD, out,
        )
        return out

    def _factor(self, rows: np.ndarray) -> np.ndarray:
        """Each robot's share of the speed limits, for the robots ``rows`` (a (B, N) mask)."""
        f = self.snapshot.speed_factor
        return np.ones(int(rows.sum())) if f is None else np.asarray(f[rows], dtype=np.float64)

    def _reachable_delta(self, angles: np.ndarray, delta: float, stuck: np.ndarray) -> float:
        """``delta``, or, when stuck robots wall off G(delta), the least goal slack they leave reachable (to
        1e-6 rad): the goal is then out of reach for anyone, and the tightest reachable ring is what keeps the
        structure safe."""
        state = self.snapshot

        def reachable(d: float) -> bool:
            return math.isfinite(lower_bound_s(angles, delta_rad=d, travel=state.travel, min_sep_rad=state.min_sep_rad,
                                               obstacles_rad=stuck, tol_s=1e-3))

        if reachable(delta):
            return delta
        lo, hi = delta, TWO_PI
        while hi - lo > 1e-6:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if reachable(mid) else (mid, hi)
        return hi

    def _command(self, remaining: np.ndarray, m: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The constant command (rad/s) that covers ``remaining`` radians in ``m`` ticks for the robots ``rows``
        (a (B, N) mask): see ``command_kernel``."""
        state, cfg = self.snapshot, self.snapshot.config
        body = state.body
        du = -1.0 if cfg.max_accel_radps2 is None else cfg.max_accel_radps2 * cfg.tick_s
        out = np.empty(remaining.shape)
        f = self._factor(rows)
        command_kernel(
            remaining, m.astype(np.int64), state.speed_radps[rows], state.angle_rad[rows], du, state.tau_radps * f,
            cfg.tick_s, body.is_circle, body.path_vertex_angle, body.path_normal_angle, body.path_h_m,
            cfg.max_speed_mps * f, cfg.path_motion == "integrated" and not body.is_circle, out,
        )
        return out


def _order_rule_rows(p: np.ndarray, first: np.ndarray, moves: np.ndarray, sep: float, g: float,
                     slack: bool) -> tuple[Any, np.ndarray]:
    """The linear constraints ``A @ x <= rhs`` on the displacements ``d`` (radians, sorted order; then one slack
    per pair of neighbours when ``slack``) of robots at the sorted angles ``p`` that each move at a constant speed
    ``d_i / moves_i`` on the ``moves_i`` ticks from tick ``first_i`` (relative ticks, 1: the next one) and rest
    otherwise (see ``rest_schedule``): on every tick a robot moves, by at most half the free space to each
    neighbour at the start of the tick (the core's order rule, so that it is never held back), and the final gaps
    in ``[sep, g]``. Sparse ``A``, dense ``rhs``."""
    from scipy.sparse import coo_matrix

    n = p.size
    nxt = (np.arange(n) + 1) % n
    span = np.append(p[1:], p[0] + TWO_PI) - p  # the gap of pair i (robot i and the next one), radians
    half = 0.5 * (span - sep) - ORDER_MARGIN_RAD
    m = np.maximum(moves, 1)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[np.ndarray] = []
    rhs: list[np.ndarray] = []
    count = 0

    def add(entries: list[tuple[np.ndarray, np.ndarray]], bound: np.ndarray) -> None:
        nonlocal count
        k = np.arange(count, count + bound.size)
        for col, val in entries:
            rows.append(k)
            cols.append(col)
            vals.append(val)
        rhs.append(bound)
        count += bound.size

    for i in range(n):
        j = nxt[i]
        for mover, other, sign in ((i, j, 1.0), (j, i, -1.0)):
            if moves[mover] == 0:
                continue
            t = np.arange(first[mover], first[mover] + moves[mover])
            done_mover = (t - first[mover]) / m[mover]  # share of its trip done at the start of tick t
            done_other = np.clip((t - first[other]) / m[other], 0.0, 1.0) if moves[other] else np.zeros(t.size)
            # The mover's step (sign: towards the other robot) <= half of (gap + d_j * done_j - d_i * done_i - sep).
            own = sign / m[mover] + (0.5 if mover == i else -0.5) * done_mover
            entries = [(np.full(t.size, mover), own), (np.full(t.size, other),
                                                       (-0.5 if other == j else 0.5) * done_other)]
            if slack:
                entries.append((np.full(t.size, n + i), -np.ones(t.size)))
            add(entries, np.full(t.size, half[i]))
    add([(nxt, np.ones(n)), (np.arange(n), -np.ones(n))], g - span)  # final gap <= g
    add([(nxt, -np.ones(n)), (np.arange(n), np.ones(n))], span - sep - ORDER_MARGIN_RAD)  # final gap >= sep
    a = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(count, n + (n if slack else 0))).tocsr()
    return a, np.concatenate(rhs)


def _order_rule_free(p: np.ndarray, first: np.ndarray, moves: np.ndarray, d: np.ndarray, sep: float) -> bool:
    """Whether moving the robots by ``d`` on their windows (``_order_rule_rows``) never meets the order rule."""
    a, rhs = _order_rule_rows(p, first, moves, sep, math.inf, slack=False)
    return bool(np.all(a @ d <= rhs + 1e-15))


def _schedule_lp(p, first, moves, step, sep, g, slack):
    """Solve ``_order_rule_rows``'s program (displacements within each robot's reach ``moves * step``): with
    ``slack``, the least total violation per pair. (d, slack per pair) or None."""
    from scipy.optimize import linprog

    n = p.size
    a, rhs = _order_rule_rows(p, first, moves, sep, g, slack)
    reach = moves * step
    bounds = list(zip(-reach, reach)) + ([(0.0, None)] * n if slack else [])
    cost = np.r_[np.zeros(n), np.ones(n)] if slack else np.zeros(n)
    res = linprog(cost, A_ub=a, b_ub=rhs, bounds=bounds, method="highs")
    if res.status != 0:
        return None
    return res.x[:n], (res.x[n:] if slack else np.zeros(n))


def rest_schedule(p: np.ndarray, start: np.ndarray, hold: np.ndarray, k: int, step: np.ndarray, sep: float,
                  g: float, *, replan_when_stopped: bool = True) -> tuple[np.ndarray, np.ndarray, bool] | None:
    """A plan that brings robots at rest at the sorted angles ``p`` (radians) to rest in a goal configuration (every
    gap in ``[sep, g]``) at the end of tick ``k``, without any robot ever being held back by the core's order rule
    (no acceleration limit; the circle). Robot i first plans on tick ``start_i + 1``, holds a nonzero command for
    ``hold_i`` ticks and covers at most ``step_i`` radians a tick; it moves on ``m_i = hold_i * floor((k - 1 -
    start_i)+ / hold_i)`` consecutive ticks (the formation bound's moving ticks), at one speed, from a tick
    ``first_i`` between ``start_i + 1`` and ``k - m_i`` (a stopped robot plans again the next tick when
    ``replan_when_stopped``; otherwise only ``start_i + 1``). For fixed ``first`` the displacements solve a linear
    program (each robot's position is linear in its own displacement on every tick). The search starts from the
    earliest first ticks, then from the latest, and repairs: where the least total violation is not 0, a robot
    that closes in on a neighbour moving the same way starts after it (or a tick later still), and where that is
    not possible a random one of the two is moved within its range (a generator seeded by the problem, so the plan
    is reproducible). Returns (displacements (n,), first ticks (n,), exact): exact, no robot is ever held back;
    otherwise the candidate of least total violation seen (``held_commands`` then finds the commands that still
    arrive on it, if any). None if the program has no solution at all."""
    n = p.size
    moves = (np.maximum(k - 1 - start, 0) // hold) * hold
    earliest = start + 1
    latest = np.maximum(k - moves, earliest) if replan_when_stopped else earliest
    rng = np.random.default_rng([n, k, int(start.sum())])
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for first in (earliest.copy(), latest.copy()):
        for _ in range(SCHEDULE_ROUNDS):
            out = _schedule_lp(p, first, moves, step, sep, g, slack=True)
            if out is None:
                return None
            d, over = out
            if best is None or over.sum() < best[0]:
                best = (float(over.sum()), d.copy(), first.copy())
            bad = np.flatnonzero(over > 1e-12)
            if not bad.size:
                exact = _schedule_lp(p, first, moves, step, sep, g, slack=False)
                if exact is not None:
                    return exact[0], first, True
                break
            for i in bad:
                j = (i + 1) % n
                if d[i] > 1e-12 and d[j] >= -1e-12:
                    chaser, led = i, j  # i closes in on j, both counter-clockwise: i should start after j
                elif d[j] < -1e-12 and d[i] <= 1e-12:
                    chaser, led = j, i
                else:
                    chaser, led = (i, j) if rng.random() < 0.5 else (j, i)
                if first[chaser] <= first[led] and first[led] + 1 <= latest[chaser]:
                    first[chaser] = first[led] + 1
                elif first[chaser] <= first[led] and first[chaser] - 1 >= earliest[led]:
                    first[led] = first[chaser] - 1
                elif first[chaser] > first[led] and first[chaser] < latest[chaser]:
                    first[chaser] += 1
                elif first[chaser] > first[led] and first[led] > earliest[led]:
                    first[led] -= 1
                else:
                    r = chaser if rng.random() < 0.5 else led
                    first[r] = rng.integers(earliest[r], latest[r] + 1)
    return None if best is None else (best[1], best[2], False)


def held_commands(p: np.ndarray, first: np.ndarray, moves: np.ndarray, d: np.ndarray, step: np.ndarray,
                  sep: float) -> np.ndarray | None:
    """Per-tick steps (radians, sorted order) that bring every robot of ``rest_schedule``'s plan onto its target
    ``p + d`` by the end of its window although the order rule holds some back on the way: the whole ring is rolled
    out with the core's rule (a robot moves by at most half the free space to each neighbour at the start of the
    tick) and each robot's step is raised by what it fell short, over its window, until every robot ends within
    ``REST_TOL_RAD`` of its target. None when that does not settle (a robot would need more than its top speed)."""
    n = p.size
    if not np.any(moves):
        return np.zeros(n)
    w = np.where(moves > 0, d / np.maximum(moves, 1), 0.0)
    nxt, prv = (np.arange(n) + 1) % n, (np.arange(n) - 1) % n
    last = int((first + moves).max())
    for _ in range(HELD_ROUNDS):
        x = p.copy()
        for t in range(1, last):
            want = np.where((t >= first) & (t < first + moves), w, 0.0)
            ahead = np.mod(x[nxt] - x, TWO_PI)
            behind = np.mod(x - x[prv], TWO_PI)
            dx = np.minimum(np.maximum(want, -0.5 * np.maximum(behind - sep, 0.0)), 0.5 * np.maximum(ahead - sep, 0.0))
            x = x + dx
        short = (p + d) - x
        if np.all(np.abs(short) <= REST_TOL_RAD):
            return w
        w = np.where(moves > 0, w + short / np.maximum(moves, 1), 0.0)
        if np.any(np.abs(w) > step * (1.0 + 1e-12)):
            return None
    return None


HELD_ROUNDS = 60
"""Most roll-outs of ``held_commands``."""


SCHEDULE_ROUNDS = 40
"""Most repairs of ``rest_schedule``'s first ticks from each of its two starts."""
STAGGER_MAX_ROBOTS = 128
"""Most live robots the rest mode staggers (``rest_schedule``'s programs grow with robots x ticks; larger rings keep
the plain plan, whose robots are rarely held back where the ideal gap spans several ticks of travel)."""
ORDER_MARGIN_RAD = 1e-10
"""How far inside the order rule's reach a scheduled robot's step stays (radians): room for rounding."""
REST_TOL_RAD = 1e-9
"""How close to its target (radians) the rest mode stops a robot with a command of exactly 0."""
REST_AIM_RAD = 1e-7
"""How far inside the goal's largest gap the rest mode aims (radians): room for the braking plan's rounding."""
BRAKE_MAX_TICKS = 100_000
"""Most ticks a braking robot is followed to rest (a guard of the loop; a ramp of 1e-6 rad/s per tick takes this)."""


@numba.njit(cache=True, inline="always")
def _tick_motion(s, w, x, du, tau, dt, circle, v_angle, v_normal, v_h, omega, integrated):
    """One tick of the core's actuation and motion without neighbours for a robot at angle x with speed s that
    holds command w: (new speed, distance moved)."""
    s = s + min(max(w - s, -du), du)
    if integrated:
        d = path_advance(x % TWO_PI, s, dt, v_angle, v_normal, v_h, omega)
        return d / dt, d
    lim = speed_cap(x % TWO_PI, circle, v_angle, v_normal, v_h, omega)
    s = min(max(s, -lim), lim)
    return s, s * dt


@numba.njit(cache=True)
def _brake_distance(w, hold, s, x, du, tau, dt, circle, v_angle, v_normal, v_h, omega, integrated):
    """Distance covered holding command w for ``hold`` ticks and then 0 until at rest (radians)."""
    dist = 0.0
    for _j in range(hold):
        s, d = _tick_motion(s, w, x, du, tau, dt, circle, v_angle, v_normal, v_h, omega, integrated)
        x += d
        dist += d
    for _j in range(BRAKE_MAX_TICKS):
        if s == 0.0:
            break
        s, d = _tick_motion(s, 0.0, x, du, tau, dt, circle, v_angle, v_normal, v_h, omega, integrated)
        x += d
        dist += d
    return dist


@numba.njit(cache=True)
def brake_kernel(remaining, hold, s0, x0, du, tau, dt, circle, v_angle, v_normal, v_h, omega, integrated, tol, out):
    """For every robot k: 0 if stopping now ends within ``tol`` of ``remaining[k]``; else the command in
    [-tau, tau] whose hold of ``hold[k]`` ticks followed by a stop covers ``remaining[k]`` (bisection on the
    increasing map command -> distance), the full command where even that falls short. ``tau`` and ``omega``: each
    robot's own limits (its share of the speed limits)."""
    for r in range(remaining.shape[0]):
        h, s, x, top, om = hold[r], s0[r], x0[r], tau[r], omega[r]
        if abs(_brake_distance(0.0, 0, s, x, du, top, dt, circle, v_angle, v_normal, v_h, om, integrated)
               - remaining[r]) <= tol:
            out[r] = 0.0
            continue
        lo, hi = -top, top
        if _brake_distance(hi, h, s, x, du, top, dt, circle, v_angle, v_normal, v_h, om, integrated) <= remaining[r]:
            out[r] = hi
            continue
        if _brake_distance(lo, h, s, x, du, top, dt, circle, v_angle, v_normal, v_h, om, integrated) >= remaining[r]:
            out[r] = lo
            continue
        for _ in range(50):
            w = 0.5 * (lo + hi)
            d = _brake_distance(w, h, s, x, du, top, dt, circle, v_angle, v_normal, v_h, om, integrated)
            if d < remaining[r]:
                lo = w
            else:
                hi = w
        out[r] = 0.5 * (lo + hi)


@numba.njit(cache=True)
def command_kernel(remaining, m, s0, x0, du, tau, dt, circle, v_angle, v_normal, v_h, omega, integrated, out):
    """For every robot k, the constant command in [-tau, tau] that covers ``remaining[k]`` radians in ``m[k]``
    ticks, by bisection on the increasing map command -> distance: the core's actuation rolled forward without
    neighbours (the speed moves towards the command by at most ``du`` rad/s per tick, ``du < 0``: at once, and
    is capped by the path's speed limit omega * cos(phi - a)**2 / h, as in the step kernel: along the path within
    the tick when ``integrated`` (``path_advance``; the speed the next tick ramps from is the tick's mean), at the
    start-of-tick angle otherwise). ``tau`` and ``omega``: each robot's own limits (its share of the speed limits).
    """
    for r in range(remaining.shape[0]):
        top, om = tau[r], omega[r]
        lo, hi = -top, top
        for _ in range(40):
            w = 0.5 * (lo + hi)
            s = s0[r]
            x = x0[r]
            dist = 0.0
            for _j in range(m[r]):
                if du < 0.0:
                    s = w
                else:
                    s = s + min(max(w - s, -du), du)
                if integrated:
                    d = path_advance(x % TWO_PI, s, dt, v_angle, v_normal, v_h, om)
                    s = d / dt
                else:
                    lim = speed_cap(x % TWO_PI, circle, v_angle, v_normal, v_h, om)
                    s = min(max(s, -lim), lim)
                    d = s * dt
                x += d
                dist += d
            if dist < remaining[r]:
                lo = w
            else:
                hi = w
        out[r] = 0.5 * (lo + hi)
