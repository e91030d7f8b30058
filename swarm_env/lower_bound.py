"""Physical-limit lower bound on the time to reach the goal state G(delta).

The bound answers: what is the least time ``T`` in which *any* controller, even a
centralised one with full information and no planning period, could bring a
configuration of robots into the goal state? A learned or scripted policy can never
beat it, so time-to-goal results are reported against it.

Model
-----
``n`` robots sit at angles ``p_1 <= p_2 <= ... <= p_n`` (radians, counter-clockwise;
the input may come in any order and with any real values, it is sorted mod ``2*pi``).
Robots move along the boundary and never pass each other, so their final angles
``q_i`` (real numbers, *not* wrapped: a robot may move past angle 0) keep the cyclic
order with a minimum angular separation ``s >= 0``::

    q_{i+1} - q_i >= s                 (i = 1 .. n-1)
    q_1 + 2*pi - q_n >= s              (the wrap-around gap)

The goal G(delta) asks every cyclic gap to be at most ``g = 2*pi/n + delta``.
Robot ``i`` reaches ``q_i`` within ``T`` iff ``|F(q_i) - F(p_i)| <= T``, where ``F``
is a *travel-time map* (:class:`TravelTime`): ``F(phi)`` is the time, in seconds, a
robot at full speed needs to go from angle 0 to angle ``phi``. On a circle with
angular speed limit ``v`` rad/s, ``F(phi) = phi / v`` (:class:`ConstantSpeed`).

Method
------
For a fixed ``T`` the targets must satisfy a *system of difference constraints*
(``s <= q_{i+1} - q_i <= g`` around the ring) with *interval bounds*
``q_i in [a_i(T), b_i(T)]``, ``a_i(T) = F^{-1}(F(p_i) - T)``,
``b_i(T) = F^{-1}(F(p_i) + T)``. Feasibility is monotone in ``T`` (the intervals
grow with ``T``), so the optimum ``T*`` is found by *bisection on T with an exact
O(n) feasibility sweep*:

1. Fix the unknown ``q_1 = c``. The set of values ``q_i`` can take, over all
   choices of ``q_2 .. q_{i-1}`` that satisfy the chain constraints, is an interval
   ``[L_i(c), U_i(c)]`` (proof in :func:`_feasible_c_interval`). It has the closed
   form ``L_i = max(A_i, c + (i-1)*s)``, ``U_i = min(B_i, c + (i-1)*g)``, with
   ``A_i, B_i`` running maxima / minima that do not depend on ``c`` (one vectorised
   cumulative max and min).
2. The ring closes iff ``[L_n, U_n]`` meets ``[c + 2*pi - g, c + 2*pi - s]``.
3. Every condition is a half-line in ``c``, so the feasible ``q_1`` form an interval;
   ``T`` is feasible iff that interval is non-empty.

The initial bracket is ``[0, T_even]``, where ``T_even`` is the time to move every
robot to an evenly spaced configuration (an explicit feasible solution, and the
exact optimum on the circle when ``delta = 0`` and ``s = 0``). Bisection stops when
the bracket is at most ``tol_s`` wide. The sweep is exact (no discretisation), so,
up to floating-point rounding in the sweep (about 1e-15 relative to the angles):

* :func:`lower_bound_s` returns the *lower* end of the final bracket, an infeasible
  (or zero) time: ``T* - tol_s <= result <= T*``. It never overestimates the optimum,
  so it is a valid lower bound.
* :func:`goal_targets` returns the *upper*, feasible end, ``T* <= T <= T* + tol_s``,
  with an explicit goal configuration ``q`` that every robot reaches within ``T``.

Cost: ``O(n log n)`` for sorting plus ``O(n)`` per bisection step, about
``log2(T_even / tol_s)`` (~40) steps; n = 1000 takes about 2 ms on the circle.

Scope of the bound
------------------
Only the final configuration is constrained. On the circle this loses nothing
when the start respects the separation: let every robot drive straight to its
``q_i`` at full speed and stop there. While two neighbours move the same way their
gap stays at its initial value; once one has stopped the gap only tends to its
final value, which is >= ``s``; neighbours moving towards each other stay in the
disjoint ranges ``[p_i, q_i]`` and ``[q_{i+1}, p_{i+1}]``; neighbours moving apart
only open the gap. So order and separation hold throughout and ``T*`` is the true
minimum time. On a non-uniform map (a polygon) the order is still kept, but a gap
may shrink below ``s`` for a while when two neighbours move together at different
angular speeds; the value then stays a valid lower bound.

A configuration that is in G(delta) but has a gap below ``s`` is *not* already a
solution: its robots must first spread out, so its bound is positive.

The planning clock (clock-aware bound)
--------------------------------------
Robots of the core take a command only at their planning ticks, so robot ``i`` cannot
move before its first one, ``c_i`` ticks after the start, and with an acceleration
limit it needs time to reach full speed. Given a :class:`Clock`, robot ``i``'s
reachable interval after ``K`` ticks is the clock-free one for ``(K - c_i)+ * tick_s``
seconds, intersected with ``p_i +- D((K - c_i)+)`` (``D``: the farthest the acceleration
ramp carries it, :meth:`Clock.reach_rad`). The sweep is unchanged; the search runs on
the integer ``K`` (the goal is only observed at tick ends), so the result is the least
feasible tick, exactly. On the circle it is the true minimum for robots that may change
speed at any moment: let robot ``i`` drive at full speed from its start until it reaches
``q_i``; where that would bring a robot within ``s`` of the next robot ahead in its
direction of travel, follow that robot at distance ``s`` instead. The pointwise minimum
of speed-limited trajectories is speed-limited, it keeps order and separation, and it
ends at ``q`` by tick ``K`` (``q`` itself keeps the separation). The core's robots change
speed only at planning ticks and obey an order rule that holds a robot back near a
moving neighbour, and the acceleration ramp does not survive that minimum: those
are the gaps an oracle shows against this bound (``docs/benchmark.md`` measures them).
On a polygon the core's default motion (``path_motion="integrated"``) follows the speed
limit within each tick, so a robot at full command moves exactly along the travel-time
map and any other command, or the order rule, only falls short of it: by comparison of
the two motions, the map bounds every controller, and the bound is computed as on the
circle. With ``Clock.speed_limit_radps`` (the core's ``path_motion="euler"``, which holds
the start-of-tick cap for the whole tick) the reachable intervals come from rolling that
Euler step out at full command instead. That step is not monotone in the start angle
where the cap drops at a vertex (a robot that stops just before the vertex crosses it
next tick at the old edge's cap), so a controller that uses the corners can beat that
figure by a tick. Without a clock the result is the *clock-free* bound, which lets every
robot move from t = 0 along the continuous map: a relaxation, never above the
clock-aware one up to rounding to tick ends (for the euler motion on a polygon the two
differ by up to a tick either way).

The formation event (``at_rest=True``)
-------------------------------------
*Formed* means: in G(delta) with every live robot at rest (its command 0 and its speed 0). The bound is the least
tick ``K`` at which some goal configuration, with the separation, lies in every robot's *at-rest* reachable
interval: the clock-aware interval above for ``m_i(K)`` moving ticks, where

* with an acceleration limit, ``m_i(K) = (K - 1 - c_i)+`` (``c_i``: the robot's first planning tick, as above);
* without one, ``m_i(K) = h_i * floor((K - 1 - c_i)+ / h_i)``, ``h_i`` the ticks it holds a nonzero command
  (``Clock.hold_ticks``; 1 if not given).

Proof. Take any run of the core whose robots are all at rest in a goal configuration ``q`` at the end of tick
``K``. The core keeps the cyclic order and every gap >= the separation (each robot moves by at most half the free
space towards a live neighbour, all of it towards a stuck one), so ``q`` satisfies the sweep's constraints. Robot
``i`` has speed 0 in tick ``K``, so it did not move in tick ``K``, and it did not move before its first planning
tick ``c_i + 1``: it moved in at most ``K - 1 - c_i`` ticks, and in those its displacement is at most what the
clock-aware interval allows (the travel-time map bounds the motion whatever the command, and the ramp ``D(m)``
bounds it from rest: the speed a tick plans from is the one actually driven, never above what the ramp allows).
Without a ramp a robot with command 0 does not move, and its command changes only at its planning ticks; a nonzero
command, once taken, lasts ``h_i`` ticks (the core's countdown). So a robot at rest at ``K`` took command 0 at a
planning tick ``j <= K``, and the ticks ``c_i + 1 .. j - 1`` are whole holds of nonzero commands and ticks of
command 0: its moving ticks are a multiple of ``h_i`` and at most ``K - 1 - c_i``. Hence ``q_i`` lies in robot
``i``'s at-rest interval for every ``i``: ``K`` is feasible for the sweep, and the sweep's least feasible tick is
at most ``K``. The intervals grow with ``K``, so the search on ``K`` is exact.

Braking (``Clock.steady_cap``: the circle, no stuck robots, no adversaries). A robot's speed falls by more than the
ramp allows only where the order rule holds it back, which needs a neighbour within ``s + 2 v dt`` at the start of
that tick (``v`` the top speed, ``dt`` the tick). If that happens in none of the last ``R = ceil(v / (a dt))``
ticks before ``K``, the robot's speeds obey ``|v_t| <= (K - t) a dt`` and its displacement is at most the braking
reach ``dt sum_j min(j a dt, (m + 1 - j) a dt, v)`` (``Clock.brake_reach_rad``); if it happens, that neighbour was
that close at most ``R`` ticks before ``K``, and their final gap is at most ``s + (2R + 2) v dt``. So ``K`` is at
least the smaller of the braking intervals' least tick and the least tick at which a goal configuration with a gap
that small lies in the ramp-only intervals (one sweep per gap as the closing one, ``_feasible_small_gap``). Elsewhere
(a polygon, whose speed limit drops at the vertices; obstacles; adversaries, which can stop a robot and move away)
the ramp-only intervals are the bound.

Obstacles
---------
``obstacles_rad`` are robots that cannot move (stuck): every robot's reachable interval
is clipped to the room between the nearest obstacles around it, less the separation.
They do not count for the goal. If they leave no goal configuration at all (an arc
between two of them too wide for the robots that can reach it), the bound is ``inf``.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env import checks
from swarm_env.goal import goal_bound_rad
from swarm_env.ring import TWO_PI

__all__ = ["Clock", "ConstantSpeed", "TravelTime", "goal_targets", "lower_bound_s"]


# Relative slack when checking n * s <= 2*pi, so that s = 2*pi/n computed in floating
# point (where n * s may round to a hair above 2*pi) is accepted.
_SEP_RTOL = 1e-12



@runtime_checkable
class TravelTime(Protocol):
    """Time a robot at full speed needs to travel along the boundary.

    ``forward`` is ``F``: ``F(phi)`` is the time in seconds to go from angle 0 to angle
    ``phi`` counter-clockwise. It must be defined for every real ``phi``, strictly
    increasing, with ``F(0) = 0`` and ``F(phi + 2*pi) = F(phi) + F(2*pi)``. The travel
    time from ``p`` to ``q`` is ``|F(q) - F(p)|``. Both methods are vectorised.
    """

    def forward(self, phi_rad: ArrayLike) -> NDArray[np.float64]:
        """Return ``F(phi)`` in seconds, same shape as ``phi_rad`` (radians)."""
        ...

    def inverse(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Return ``phi`` in radians with ``F(phi) = t_s``, same shape as ``t_s`` (seconds)."""
        ...


@dataclass(frozen=True)
class ConstantSpeed:
    """Travel-time map of a circle with a constant angular speed limit.

    ``F(phi) = phi / v``.

    Parameters
    ----------
    v_radps : float
        Maximum angular speed in rad/s, finite and > 0. On a circle of radius ``rad``
        with translational speed limit ``omega`` this is ``tau = omega / rad``.
    """

    v_radps: float

    def __post_init__(self) -> None:
        v = self.v_radps
        v = checks.positive(v, "v_radps", unit="rad/s", hint="pass e.g. omega / rad (0.2 m/s / 2 m = 0.1 rad/s)")
        object.__setattr__(self, "v_radps", v)

    def forward(self, phi_rad: ArrayLike) -> NDArray[np.float64]:
        """Time in seconds from angle 0 to ``phi_rad``; same shape as the input."""
        return np.asarray(phi_rad, dtype=np.float64) / self.v_radps

    def inverse(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Angle in radians reached from angle 0 after ``t_s`` seconds; same shape."""
        return np.asarray(t_s, dtype=np.float64) * self.v_radps


EULER_MAX_TICKS = 1024
"""Most ticks of the exact Euler rollout of a polygon's reachable intervals (``Clock.speed_limit_radps``); beyond
them the intervals grow at the top speed (a valid, looser bound). Keeps the bound's cost independent of the speed."""
EULER_MAX_ELEMENTS = 1 << 21
"""Most angles (ticks x robots) the Euler rollout keeps."""


@dataclass(frozen=True)
class Clock:
    """When each robot can first move, and how fast it can speed up: the robots' planning clock.

    A robot takes a new command only at its planning ticks, so it cannot move before its first one: robot ``k``
    (input order) moves during ticks ``start_ticks[k] + 1, start_ticks[k] + 2, ...``; after ``K`` ticks it has
    moved for ``m_k = (K - start_ticks[k])+`` of them. With an acceleration limit its speed changes by at most
    ``accel_radps2 * tick_s`` per tick from rest, up to ``top_speed_radps``, so within ``m`` ticks it covers at
    most ``D(m) = tick_s * sum_{j=1..m} min(j * accel_radps2 * tick_s, top_speed_radps)`` radians (the
    core's per-tick update, so the bound is exact for it on the circle, not only a continuous-time relaxation).

    With a clock the bound is counted in whole ticks: the goal is only observed at the end of a tick, so no
    episode can reach it earlier than the first tick ``K`` at which some goal configuration lies in every robot's
    reachable interval.

    Parameters
    ----------
    tick_s : float
        Seconds per tick, > 0.
    start_ticks : (n,) array_like of int
        Ticks before each robot's first planning tick (the core's countdown at the start), >= 0, input order.
    accel_radps2 : float or None
        Largest change of angular speed per second, rad/s^2, > 0; None: speed changes instantly.
    top_speed_radps : float or None
        The commanded speed limit in rad/s that the acceleration ramps up to, > 0; required with
        ``accel_radps2`` and with ``speed_limit_radps``.
    speed_limit_radps : callable or None
        ``speed_limit_radps(phi_rad) -> rad/s``, vectorised: the speed cap the core's ``path_motion="euler"``
        applies at a robot's angle at the start of each tick (an Euler step, ``x += min(speed, cap(x)) *
        tick_s``). Given, the reachable intervals come from rolling that step forward and backward at full speed
        instead of from the continuous travel-time map (the module docstring says where this falls short). None:
        the travel-time map (exact on the circle and for the core's default, integrated, motion on a polygon).
    hold_ticks : (n,) array_like of int or None
        Ticks each robot holds a nonzero command before it plans again (its planning period; the longest period
        with ``moving_wait="longest_period"``), >= 1, input order. Only the formation event's bound
        (``at_rest=True``) reads it: a robot comes to rest only at one of its planning ticks. None: 1 (a looser,
        still valid bound).
    steady_cap : bool
        The path's speed limit is the same everywhere (the circle) and every neighbour counts for the goal (no
        adversaries), so that a robot's speed falls faster than the ramp allows only where the order rule holds it
        back beside a robot that stays near it: the formation bound then charges braking (module docstring, "The
        formation event").
    speed_factor : (n,) array_like of float or None
        Each robot's share of the speed limits, in (0, 1], input order (robots slower than the nominal speed: both
        the commanded limit and the path's limit scaled). A robot's time along the travel-time map then counts
        ``speed_factor`` seconds per second; the ramp and the Euler rollout keep the nominal top speed (looser,
        still valid). None: every robot at the nominal speed.
    """

    tick_s: float
    start_ticks: NDArray[np.int64]
    accel_radps2: float | None = None
    top_speed_radps: float | None = None
    speed_limit_radps: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None
    hold_ticks: NDArray[np.int64] | None = None
    steady_cap: bool = False
    speed_factor: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        dt = checks.positive(self.tick_s, "tick_s", unit="seconds", hint="the paper uses 0.1 s")
        c = np.asarray(self.start_ticks)
        if c.ndim != 1 or (c.size and (not np.issubdtype(c.dtype, np.integer) or c.min() < 0)):
            raise ValueError(
                "start_ticks must be a 1-D sequence of integers >= 0 (ticks before each robot first plans), "
                f"got {self.start_ticks!r}"
            )
        object.__setattr__(self, "tick_s", dt)
        object.__setattr__(self, "start_ticks", c.astype(np.int64))
        if self.accel_radps2 is not None:
            a = checks.positive(self.accel_radps2, "accel_radps2", unit="rad/s^2")
            v = checks.positive(self.top_speed_radps, "top_speed_radps", unit="rad/s",
                                hint="give it with accel_radps2")
            object.__setattr__(self, "accel_radps2", a)
            object.__setattr__(self, "top_speed_radps", v)
        if self.speed_limit_radps is not None and not (
            callable(self.speed_limit_radps) and self.top_speed_radps is not None and self.top_speed_radps > 0
        ):
            raise ValueError("speed_limit_radps must be a callable phi_rad -> rad/s, given with top_speed_radps > 0")
        if self.speed_factor is not None:
            f = np.asarray(self.speed_factor, dtype=np.float64)
            if f.shape != c.shape or not np.all((f > 0) & (f <= 1)):
                raise ValueError("speed_factor must be a 1-D sequence of numbers in (0, 1] (each robot's share of the "
                                 f"speed limits), one per entry of start_ticks, got {self.speed_factor!r}")
            object.__setattr__(self, "speed_factor", f)
        if self.hold_ticks is not None:
            h = np.asarray(self.hold_ticks)
            if h.shape != c.shape or (h.size and (not np.issubdtype(h.dtype, np.integer) or h.min() < 1)):
                raise ValueError(
                    "hold_ticks must be a 1-D sequence of integers >= 1 (each robot's planning period), one per "
                    f"entry of start_ticks, got {self.hold_ticks!r}"
                )
            object.__setattr__(self, "hold_ticks", h.astype(np.int64))

    def reach_rad(self, moving_ticks: NDArray[np.int64]) -> NDArray[np.float64] | None:
        """Largest angle covered in ``moving_ticks`` ticks from rest under the acceleration limit, radians;
        None without one (the travel-time map alone limits the motion)."""
        if self.accel_radps2 is None:
            return None
        assert self.top_speed_radps is not None
        u = self.accel_radps2 * self.tick_s  # speed gained per tick, rad/s
        v = self.top_speed_radps
        m = moving_ticks.astype(np.float64)
        ramp = _ramp_ticks(v, u)  # ticks with j * u <= v
        k = np.minimum(m, ramp)
        return self.tick_s * (u * k * (k + 1) / 2 + (m - k) * v)

    def brake_reach_rad(self, moving_ticks: NDArray[np.int64]) -> NDArray[np.float64] | None:
        """Largest angle covered in ``moving_ticks`` ticks from rest by a robot that is at rest again on the tick
        after them, when its speed may also fall by at most ``accel_radps2 * tick_s`` per tick (speeds
        ``min(j, m + 1 - j) * u`` capped at the top speed). Not a bound of the core (a neighbour's order rule can
        stop a robot at once): what a controller that brakes on its own can plan for. None without a ramp."""
        if self.accel_radps2 is None:
            return None
        assert self.top_speed_radps is not None
        u = self.accel_radps2 * self.tick_s
        v = self.top_speed_radps
        m = moving_ticks.astype(np.int64)
        ramp = _ramp_ticks(v, u)

        def climb(k: NDArray[np.int64]) -> NDArray[np.float64]:  # sum_{j=1..k} min(j u, v)
            kk = np.minimum(k, ramp).astype(np.float64)
            return u * kk * (kk + 1) / 2 + (k - kk) * v

        half = m // 2
        mid = np.where(m % 2 == 1, np.minimum((half + 1) * u, v), 0.0)
        return self.tick_s * (2.0 * climb(half) + mid)


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------


def _ramp_ticks(top_radps: float, gain_radps: float) -> int:
    """Ticks of a speed ramp from rest, ``j * gain <= top``, at most 2**40 (a gain that underflows to 0 ramps for
    ever, as far as an episode can tell)."""
    if gain_radps <= 0.0 or top_radps / gain_radps >= 2**40:
        return 2**40
    return math.floor(top_radps / gain_radps)


def lower_bound_s(
    angles_rad: ArrayLike,
    *,
    delta_rad: float,
    travel: TravelTime | float,
    min_sep_rad: float = 0.0,
    tol_s: float = 1e-9,
    clock: Clock | None = None,
    obstacles_rad: ArrayLike | None = None,
    at_rest: bool = False,
) -> float:
    """Least time in which any controller could bring the robots into G(delta).

    Parameters
    ----------
    angles_rad : (n,) array_like
        Current robot angles in radians, any order, any finite real values.
    delta_rad : float
        Goal slack in radians, >= 0: the goal asks every gap <= ``2*pi/n + delta_rad``.
    travel : TravelTime or float
        Travel-time map; a float is a constant angular speed in rad/s
        (shorthand for ``ConstantSpeed(travel)``).
    min_sep_rad : float, default 0.0
        Minimum angular separation in radians between neighbours, with
        ``0 <= n * min_sep_rad <= 2*pi``.
    tol_s : float, default 1e-9
        Width of the final bisection bracket in seconds, > 0 (without a clock).
    clock : Clock, optional
        The robots' planning clock (first planning ticks, acceleration limit). Without it every robot may move
        from t = 0 at full speed (the *clock-free* bound, a relaxation of the clock-aware one).
    obstacles_rad : (m,) array_like, optional
        Angles of robots that cannot move (stuck): the robots may not pass them and keep ``min_sep_rad`` from
        them, but they do not count for the goal (their gaps are not the robots' gaps).
    at_rest : bool, default False
        The formation event instead of the goal: the least tick at which every robot can be *at rest* (command 0,
        speed 0) in a goal configuration (module docstring, "The formation event"). Needs a clock; the robots are
        at rest at the start.

    Returns
    -------
    float
        Lower bound in seconds. Without a clock: ``T* - tol_s <= result <= T*`` where ``T*`` is the exact
        continuous-time optimum (up to floating-point rounding). With a clock: ``K * tick_s`` for the least
        tick ``K`` at which a goal configuration is reachable (exact, see :class:`Clock`). 0.0 if the
        configuration already satisfies the goal and separation constraints, and for n = 1. ``math.inf`` if
        obstacles make the goal unreachable (an arc between two of them, with no robot in it, is too wide).

    Raises
    ------
    ValueError
        On empty or non-finite angles, ``delta_rad < 0``, ``min_sep_rad < 0``,
        ``n * min_sep_rad > 2*pi``, a non-positive speed, ``tol_s <= 0`` or a clock for another n.
    TypeError
        If ``travel`` is neither a number nor a :class:`TravelTime`.
    """
    prob = _Problem.build(angles_rad, delta_rad, travel, min_sep_rad, tol_s, clock, obstacles_rad,
                          _event(at_rest, False, clock))
    if prob.already_done():
        return 0.0
    if not prob.feasible_ever():
        return math.inf
    if prob.clock is not None:
        k = prob.least_tick()
        if prob.event == "rest" and _brakes(prob):
            k = _braking_least_tick(prob, k, angles_rad, delta_rad, travel, min_sep_rad, tol_s, clock)
        return k * prob.clock.tick_s
    lo, _hi = prob.bisect()
    return lo


def goal_targets(
    angles_rad: ArrayLike, *, target_sep_rad: float | None = None, brake: bool = False, **problem: Any
) -> tuple[float, NDArray[np.float64]]:
    """A goal configuration reachable in near-optimal time, for an oracle controller.

    Parameters are those of :func:`lower_bound_s` (``problem``: its keyword arguments, with its defaults), plus
    ``target_sep_rad``, optional: a wider separation (radians, >= ``min_sep_rad``) to keep between the targets
    where that costs no time. With a clock the
    returned time stays the least tick; the targets then keep the largest separation up to ``target_sep_rad``
    that is reachable by that tick (bisection, to 1e-9 rad), which leaves a controller room to arrive without
    being held back by a neighbour. ``brake`` (with ``at_rest`` and an acceleration limit): plan for a robot
    that slows down under the limit too (``Clock.brake_reach_rad``), so that it can be at rest on its target;
    the time is then that plan's least tick, at or above the bound.

    Returns
    -------
    T_s : float
        Feasible time in seconds: without a clock ``T* <= T_s <= T* + tol_s`` (up to rounding); with a clock
        the least feasible tick times ``tick_s`` (the value :func:`lower_bound_s` returns).
    q_rad : (n,) ndarray of float64
        Final angles in radians, in the same order as ``angles_rad``, not wrapped:
        robot ``k`` moves by ``q_rad[k] - angles_rad[k]`` (counter-clockwise if
        positive). The configuration keeps the cyclic order, has every gap in
        ``[min_sep_rad, 2*pi/n + delta_rad]`` and every robot reaches its target within ``T_s`` (travel time
        ``|F(q_rad[k]) - F(angles_rad[k])| <= T_s``; with a clock, within its moving ticks), all to
        floating-point rounding. If the configuration is already a solution, ``T_s = 0`` and ``q_rad`` is a
        copy of the input; if obstacles make the goal unreachable, ``T_s = inf`` and a copy of the input.

    Raises
    ------
    ValueError, TypeError
        As :func:`lower_bound_s`, and for ``target_sep_rad < min_sep_rad``.
    """
    try:
        args = inspect.signature(lower_bound_s).bind(angles_rad, **problem)
    except TypeError as err:  # an unknown keyword, or delta_rad or travel missing
        raise TypeError(f"goal_targets() {err}") from None
    args.apply_defaults()
    kw = args.arguments
    prob = _Problem.build(angles_rad, kw["delta_rad"], kw["travel"], kw["min_sep_rad"], kw["tol_s"], kw["clock"],
                          kw["obstacles_rad"], _event(kw["at_rest"], brake, kw["clock"]))
    if prob.already_done():
        return 0.0, prob.theta.copy()
    if not prob.feasible_ever():
        return math.inf, prob.theta.copy()
    if prob.clock is not None:
        k = prob.least_tick()
        t_s = k * prob.clock.tick_s
        a, b = prob.bounds_at_tick(k)
    else:
        _lo, t_s = prob.bisect()
        a, b = prob.bounds(t_s)
    sep = prob.sep
    if target_sep_rad is not None:
        wide = checks.finite(target_sep_rad, "target_sep_rad", unit="radians")
        if wide < prob.sep - 1e-15:
            raise ValueError(f"target_sep_rad must be >= min_sep_rad = {prob.sep}, got {wide}")
        sep = prob.widest_sep(a, b, min(wide, TWO_PI / prob.p.size))
    q_sorted = prob.targets(a, b, sep)
    # Express each target relative to the robot's own input angle (not its value mod
    # 2*pi), so q - input is the signed displacement the robot has to make.
    q = np.empty_like(prob.theta)
    q[prob.order] = prob.theta[prob.order] + (q_sorted - prob.p)
    return t_s, q


# --------------------------------------------------------------------------------------
# Implementation
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Problem:
    """Validated problem data with the angles sorted mod 2*pi."""

    theta: NDArray[np.float64]  # (n,) input angles, input order, radians
    order: NDArray[np.intp]  # (n,) p = theta[order] mod 2*pi is sorted
    p: NDArray[np.float64]  # (n,) sorted angles in [0, 2*pi], radians
    f_p: NDArray[np.float64]  # (n,) F(p), seconds
    gap_max: float  # g = 2*pi/n + delta, radians
    sep: float  # s, radians
    travel: TravelTime
    tol_s: float
    clock: Clock | None = None
    start: NDArray[np.int64] | None = None  # (n,) sorted order: ticks before each robot can move
    # (n,) sorted order: the nearest obstacle behind / ahead of each robot (lifts around it), radians; None: none.
    fence: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    # Rolled-out Euler reach (clock.speed_limit_radps): row m = the farthest angles after m moving ticks.
    euler: dict[str, Any] = field(default_factory=dict)
    event: str = "reach"  # "reach" (in G at the tick), "rest" (at rest in G at the tick), "brake" (rest, braking)
    hold: NDArray[np.int64] | None = None  # (n,) sorted order: ticks a nonzero command lasts (event "rest")
    factor: NDArray[np.float64] | None = None  # (n,) sorted order: each robot's share of the speed limits

    @classmethod
    def build(
        cls,
        angles_rad: ArrayLike,
        delta_rad: float,
        travel: TravelTime | float,
        min_sep_rad: float,
        tol_s: float,
        clock: Clock | None = None,
        obstacles_rad: ArrayLike | None = None,
        event: str = "reach",
    ) -> _Problem:
        theta = np.array(angles_rad, dtype=np.float64, copy=True)
        if theta.ndim != 1:
            raise ValueError(
                f"angles_rad must be a 1-D sequence of n angles, got shape {theta.shape}; "
                "call once per configuration (e.g. loop over the batch rows)."
            )
        n = theta.size
        if n == 0:
            raise ValueError("angles_rad is empty: pass the angles of at least one robot.")
        if not np.all(np.isfinite(theta)):
            bad = np.flatnonzero(~np.isfinite(theta))
            raise ValueError(
                f"angles_rad must be finite radians; entries {bad.tolist()} are NaN or inf. "
                "Drop failed robots before calling."
            )
        delta = checks.finite(delta_rad, "delta_rad", lo=0.0, unit="radians", hint="use 0 for the exact goal")
        sep = checks.finite(min_sep_rad, "min_sep_rad", lo=0.0, unit="radians", hint="use 0 for point robots")
        if n * sep > TWO_PI * (1.0 + _SEP_RTOL):
            raise ValueError(
                f"infeasible: {n} robots cannot keep min_sep_rad={sep} around a full turn "
                f"(n * min_sep_rad = {n * sep:.6g} > 2*pi); use min_sep_rad <= 2*pi/n = {TWO_PI / n:.6g}."
            )
        sep = min(sep, TWO_PI / n)
        tol = checks.positive(tol_s, "tol_s", unit="seconds", hint="the default is 1e-9")
        tmap = _as_travel(travel)
        if clock is not None and not isinstance(clock, Clock):
            raise TypeError(f"clock must be a swarm_env.lower_bound.Clock or None, got {type(clock).__name__}")
        if clock is not None and clock.start_ticks.shape != (n,):
            raise ValueError(f"clock.start_ticks has {clock.start_ticks.size} entries for {n} robots; give one each")

        p_unsorted = np.mod(theta, TWO_PI)
        order = np.argsort(p_unsorted, kind="stable")
        p = p_unsorted[order]
        f_p = np.asarray(tmap.forward(p), dtype=np.float64)
        if f_p.shape != p.shape or not np.all(np.isfinite(f_p)):
            raise ValueError(
                "travel.forward must return finite seconds with the shape of its input; "
                "check the travel-time map."
            )
        gap = TWO_PI / n + delta
        fence = None
        if obstacles_rad is not None and np.size(obstacles_rad):
            obs = np.sort(np.mod(np.asarray(obstacles_rad, dtype=np.float64).reshape(-1), TWO_PI))
            if not np.all(np.isfinite(obs)):
                raise ValueError("obstacles_rad must be finite radians (the angles of robots that cannot move)")
            k = np.searchsorted(obs, p, side="right")
            ahead = np.where(k < obs.size, obs[np.minimum(k, obs.size - 1)], obs[0] + TWO_PI)
            behind = np.where(k > 0, obs[np.maximum(k - 1, 0)], obs[-1] - TWO_PI)
            fence = (behind + sep, ahead - sep)
        if clock is None:
            return cls(theta, order, p, f_p, gap, sep, tmap, tol, fence=fence)
        # Counted in ticks, the bound is compared with times the core observes; its goal test lets a gap exceed
        # the goal by up to its tolerance, so this search does too (the bound stays below every observed time).
        hold = None if clock.hold_ticks is None else clock.hold_ticks[order]
        factor = None if clock.speed_factor is None else clock.speed_factor[order]
        return cls(theta, order, p, f_p, goal_bound_rad(n, delta), sep, tmap, tol, clock, clock.start_ticks[order],
                   fence=fence, event=event, hold=hold, factor=factor)

    # ---- checks ---------------------------------------------------------------------

    def already_done(self) -> bool:
        """True if the current configuration satisfies every target constraint."""
        if self.p.size == 1:
            return True  # the single gap is 2*pi = 2*pi/1 and 2*pi >= s (validated)
        gaps = np.diff(self.p, append=self.p[0] + TWO_PI)
        return bool(np.all(gaps <= self.gap_max) and np.all(gaps >= self.sep))

    def bounds(self, t_s: float | NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Reachable interval [a_i, b_i] of each robot within ``t_s`` seconds (a scalar, or (n,) per robot)."""
        inv = self.travel.inverse
        a = np.asarray(inv(self.f_p - t_s), dtype=np.float64)
        b = np.asarray(inv(self.f_p + t_s), dtype=np.float64)
        # Rounding in F^{-1}(F(p)) must not move p outside its own interval.
        return self._fenced(np.minimum(a, self.p), np.maximum(b, self.p))

    def _fenced(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """Clip reachable intervals to the room between the nearest obstacles (never excluding the start)."""
        if self.fence is None:
            return a, b
        lo, hi = self.fence
        return np.maximum(a, np.minimum(lo, self.p)), np.minimum(b, np.maximum(hi, self.p))

    def feasible_ever(self) -> bool:
        """Is the goal reachable at all? Only obstacles can prevent it (every robot reaching anywhere it may)."""
        if self.fence is None:
            return True
        a, b = self._fenced(np.full_like(self.p, -np.inf), np.full_like(self.p, np.inf))
        return _feasible_c_interval(a, b, self.sep, self.gap_max) is not None

    def bounds_at_tick(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Reachable interval of each robot by the end of tick ``k`` (it moves for (k - start)+ ticks)."""
        assert self.clock is not None and self.start is not None
        if self.event == "reach":
            moving = np.maximum(k - self.start, 0)
        else:
            # At rest by the end of tick k: no motion in tick k itself, and without a ramp the robot stops at one of
            # its planning ticks, after whole holds of its commands (module docstring, "The formation event").
            moving = np.maximum(k - 1 - self.start, 0)
            if self.clock.accel_radps2 is None and self.hold is not None:
                moving = (moving // self.hold) * self.hold
        if self.clock.speed_limit_radps is not None:
            # The Euler rollout is exact but costs O(ticks * n): it runs for at most EULER_MAX_TICKS ticks (and
            # EULER_MAX_ELEMENTS angles); after those a robot covers at most top_speed * tick_s per tick, so the
            # interval grows by that (a looser, still valid bound; it matters only for goals that far away).
            cap = max(1, min(EULER_MAX_TICKS, EULER_MAX_ELEMENTS // max(self.p.size, 1)))
            lo, hi = self._euler_reach(min(k, cap))
            idx = np.arange(self.p.size)
            done = np.minimum(moving, cap)
            extra = (moving - done) * (self.clock.top_speed_radps * self.clock.tick_s)
            return self._fenced(lo[done, idx] - extra, hi[done, idx] + extra)
        seconds = moving * self.clock.tick_s
        a, b = self.bounds(seconds if self.factor is None else seconds * self.factor)
        reach = self.clock.brake_reach_rad(moving) if self.event == "brake" else self.clock.reach_rad(moving)
        if reach is not None:
            a, b = np.maximum(a, self.p - reach), np.minimum(b, self.p + reach)
        return a, b

    def _euler_reach(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(k + 1, n) farthest angles backward / forward after 0..k ticks at full command, rolled out with the
        core's Euler step (speed ramp, then the cap at the start-of-tick angle); extended as needed, cached."""
        clock = self.clock
        assert clock is not None and clock.speed_limit_radps is not None and clock.top_speed_radps is not None
        cap = clock.speed_limit_radps
        dt, top = clock.tick_s, clock.top_speed_radps
        du = math.inf if clock.accel_radps2 is None else clock.accel_radps2 * dt
        if not self.euler:
            z = np.zeros_like(self.p)
            self.euler.update(lo=[self.p.copy()], hi=[self.p.copy()], s_lo=[z], s_hi=[z])
        e = self.euler
        while len(e["hi"]) <= k:
            for side, sign in (("hi", 1.0), ("lo", -1.0)):
                x, sp = e[side][-1], e["s_" + side][-1]
                sp = np.minimum(np.minimum(sp + du, top), cap(np.mod(x, TWO_PI)))
                e[side].append(x + sign * sp * dt)
                e["s_" + side].append(sp)
        if e.get("stacked") is None or len(e["stacked"][0]) != len(e["hi"]):
            e["stacked"] = (np.asarray(e["lo"]), np.asarray(e["hi"]))
        return e["stacked"]

    def feasible(self, t_s: float) -> bool:
        """Exact test: is there a goal configuration reachable within ``t_s``?"""
        a, b = self.bounds(t_s)
        return _feasible_c_interval(a, b, self.sep, self.gap_max) is not None

    def feasible_at_tick(self, k: int) -> bool:
        a, b = self.bounds_at_tick(k)
        return _feasible_c_interval(a, b, self.sep, self.gap_max) is not None

    # ---- search ---------------------------------------------------------------------

    def even_time(self) -> float:
        """Time to reach an evenly spaced configuration: an upper bound on T*.

        Targets ``c + 2*pi*i/n``; ``c`` is the mid-range of ``p_i - 2*pi*i/n``, which
        makes this the exact optimum on the circle for delta = 0, s = 0. Even gaps
        2*pi/n lie in [s, g] because n*s <= 2*pi <= n*g.
        """
        n = self.p.size
        shift = self.p - TWO_PI * np.arange(n) / n
        c = 0.5 * (shift.max() + shift.min())
        e = c + TWO_PI * np.arange(n) / n
        f_e = np.asarray(self.travel.forward(e), dtype=np.float64)
        return float(np.max(np.abs(f_e - self.f_p)))

    def bisect(self) -> tuple[float, float]:
        """Bracket ``[lo, hi]`` with ``hi - lo <= tol_s``, lo infeasible (or 0), hi feasible."""
        lo = 0.0  # infeasible: the caller checked already_done()
        hi = self.even_time()
        # The even configuration is feasible at hi in exact arithmetic; rounding in the
        # sweep may reject it by ~1 ulp, so widen until the sweep agrees.
        step = max(hi * 1e-12, self.tol_s)
        for _ in range(200):
            if self.feasible(hi):
                break
            hi += step
            step *= 2.0
        else:
            raise RuntimeError(
                "no feasible time found; the travel-time map is probably not strictly "
                "increasing or its inverse is inexact."
            )
        while hi - lo > self.tol_s:
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:  # the bracket is at floating-point resolution
                break
            if self.feasible(mid):
                hi = mid
            else:
                lo = mid
        return lo, hi

    def least_tick(self) -> int:
        """The least tick K >= 1 at which a goal configuration is reachable (integer bisection)."""
        assert self.clock is not None and self.start is not None
        lo = 0  # infeasible: the caller checked already_done()
        # Every robot can make the even configuration's trip once it has moved for that long: a first guess.
        hi = max(1, math.ceil(self.even_time() / self.clock.tick_s) + int(self.start.max()) + 1)
        if self.event != "reach":  # one more hold to come to rest on a planning tick
            hi += 1 + (int(self.hold.max()) if self.hold is not None else 0)
        for _ in range(64):
            if self.feasible_at_tick(hi):
                break
            lo, hi = hi, 2 * hi
        else:
            raise RuntimeError("no feasible tick found; check the clock and the travel-time map.")
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self.feasible_at_tick(mid):
                hi = mid
            else:
                lo = mid
        return hi

    def widest_sep(self, a: NDArray[np.float64], b: NDArray[np.float64], s_max: float) -> float:
        """The largest separation in [s, s_max] with a goal configuration inside [a, b] (to 1e-9 rad)."""
        if _feasible_c_interval(a, b, s_max, self.gap_max) is not None:
            return s_max
        lo, hi = self.sep, s_max  # lo feasible (the caller's time is), hi not
        while hi - lo > 1e-9:
            mid = 0.5 * (lo + hi)
            if _feasible_c_interval(a, b, mid, self.gap_max) is not None:
                lo = mid
            else:
                hi = mid
        return lo

    def targets(self, a: NDArray[np.float64], b: NDArray[np.float64], s: float) -> NDArray[np.float64]:
        """A goal configuration inside the reachable intervals [a, b] with separation s, sorted order, (n,)."""
        g = self.gap_max
        sweep = _feasible_c_interval(a, b, s, g)
        assert sweep is not None, "targets() called with an infeasible time"
        c_lo, c_hi, big_a, big_b = sweep
        n = self.p.size
        # Prefer the q_1 closest to where robot 1 already is (least motion).
        c = min(max(float(self.p[0]), c_lo), c_hi)
        steps = np.arange(n, dtype=np.float64)
        lo_i = np.maximum(big_a, c + steps * s)  # L_i(c)
        hi_i = np.minimum(big_b, c + steps * g)  # U_i(c)
        lo_i[0] = hi_i[0] = c
        # Backward pass: q_n in [L_n, U_n] meeting the closing gap, then each q_i in
        # [L_i, U_i] compatible with q_{i+1}; non-empty because q_{i+1} lies in
        # [L_{i+1}, U_{i+1}] = ([L_i, U_i] + [s, g]) intersected with [a_{i+1}, b_{i+1}].
        # Within each interval take the point nearest the robot (least motion).
        lo_l, hi_l, p_l = lo_i.tolist(), hi_i.tolist(), self.p.tolist()
        q = [0.0] * n
        nxt_lo, nxt_hi = c + TWO_PI - g, c + TWO_PI - s
        for i in range(n - 1, 0, -1):
            lo_q = max(lo_l[i], nxt_lo)
            hi_q = min(hi_l[i], nxt_hi)
            q[i] = min(max(p_l[i], lo_q), hi_q)
            nxt_lo, nxt_hi = q[i] - g, q[i] - s
        q[0] = c
        return np.asarray(q, dtype=np.float64)


def _brakes(prob: _Problem) -> bool:
    """Whether the formation bound charges braking: a ramp, a steady speed cap, the travel-time map (not the
    Euler rollout) and no obstacles."""
    c = prob.clock
    return (c is not None and c.accel_radps2 is not None and c.steady_cap and c.speed_limit_radps is None
            and prob.fence is None)


def _braking_least_tick(prob: _Problem, k_free: int, *args: Any) -> int:
    """The formation bound with braking charged (module docstring, "The formation event"): the least tick of the
    braking intervals, unless a goal configuration with a gap of at most ``s + beta`` lies in the ramp-only
    intervals sooner (a robot stopped by a neighbour's order rule). ``k_free`` is the ramp-only least tick."""
    clock = prob.clock
    assert clock is not None and clock.accel_radps2 is not None and clock.top_speed_radps is not None
    braking = _Problem.build(*args, event="brake")
    k_brake = braking.least_tick()
    if k_brake <= k_free:
        return k_free
    v, du = clock.top_speed_radps, clock.accel_radps2 * clock.tick_s
    g_small = prob.sep + (2 * math.ceil(v / du - 1e-12) + 2) * v * clock.tick_s + FEASIBLE_TOL_RAD

    def small(k: int) -> bool:
        a, b = prob.bounds_at_tick(k)
        return _feasible_small_gap(a, b, prob.sep, prob.gap_max, min(g_small, prob.gap_max))

    if not small(k_brake - 1):
        return k_brake
    lo, hi = k_free - 1, k_brake - 1  # lo: no small-gap configuration (k_free - 1 has none at all); hi: one
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if small(mid) else (mid, hi)
    return hi


def _event(at_rest: bool, brake: bool, clock: Clock | None) -> str:
    """The event a problem is solved for, validated: "reach", "rest" or "brake"."""
    if not isinstance(at_rest, (bool, np.bool_)) or not isinstance(brake, (bool, np.bool_)):
        raise ValueError(f"at_rest and brake must be True or False, got {at_rest!r} and {brake!r}")
    if (at_rest or brake) and clock is None:
        raise ValueError("at_rest=True needs the robots' clock (clock=Clock(...)): a robot comes to rest only at "
                         "its planning ticks")
    if brake and not at_rest:
        raise ValueError("brake=True plans a robot that is at rest on its target: give at_rest=True with it")
    return "brake" if brake else "rest" if at_rest else "reach"


FEASIBLE_TOL_RAD = 1e-12
"""Rounding allowance of the feasibility sweep, radians (far below any gap the goal or the core resolves)."""


def _feasible_c_interval(
    a: NDArray[np.float64], b: NDArray[np.float64], s: float, g: float, g_close: float | None = None
) -> tuple[float, float, NDArray[np.float64], NDArray[np.float64]] | None:
    """Exact feasibility sweep for one time ``T``.

    ``g_close`` (default ``g``): a tighter largest value of the closing gap ``q_1 + 2*pi - q_n`` only (the
    formation bound's small-gap case, :func:`_feasible_small_gap`); with it the ring also needs
    ``(n-1) g + g_close >= 2*pi``.

    Finds the set of ``q_1`` values that extend to a full solution of::

        a_i <= q_i <= b_i                  (i = 1..n)
        s <= q_{i+1} - q_i <= g            (i = 1..n-1)
        s <= q_1 + 2*pi - q_n <= g

    given sorted, per-robot bounds ``a, b`` (shape (n,), radians), with
    ``0 <= s <= 2*pi/n <= g``.

    Returns ``(c_lo, c_hi, A, B)`` when it is non-empty (then every ``q_1`` in
    ``[c_lo, c_hi]`` works; ``A, B`` of shape (n,) are as below, ``A[0] = -inf``,
    ``B[0] = +inf``), otherwise None.

    Proof (0-based indices below match the code; the text uses 1-based).
    Fix ``q_1 = c``. Let ``R_i(c)`` be the set of values ``q_i`` takes over all
    ``q_2..q_{i-1}`` meeting the bounds and the chain constraints up to ``i``. Then
    ``R_1 = {c}`` and ``R_{i+1} = (R_i + [s, g]) ∩ [a_{i+1}, b_{i+1}]``: a Minkowski
    sum of intervals is an interval and so is an intersection, so by induction
    ``R_i`` is an interval (possibly empty), ``[L_i, U_i]`` with
    ``L_{i+1} = max(a_{i+1}, L_i + s)`` and ``U_{i+1} = min(b_{i+1}, U_i + g)`` as long
    as every earlier ``R_k`` is non-empty. Unrolling the max / min,

        L_i(c) = max(A_i, c + (i-1) s),   A_i = max_{2<=j<=i} (a_j + (i-j) s),
        U_i(c) = min(B_i, c + (i-1) g),   B_i = min_{2<=j<=i} (b_j + (i-j) g).

    ``R_i`` is non-empty iff ``L_i <= U_i``, i.e. iff ``A_i <= B_i`` (independent of
    ``c``), ``c >= A_i - (i-1) g`` and ``c <= B_i - (i-1) s`` (the remaining term,
    ``(i-1) s <= (i-1) g``, always holds). The chain has a solution iff all ``R_i``
    are non-empty. The ring closes iff some ``q_n`` in ``R_n`` has
    ``q_1 + 2*pi - q_n`` in ``[s, g]``, i.e. ``[L_n, U_n]`` meets
    ``[c + 2*pi - g, c + 2*pi - s]``; with ``n s <= 2*pi <= n g`` this is exactly
    ``c >= A_n - 2*pi + s`` and ``c <= B_n - 2*pi + g``. Together with
    ``a_1 <= c <= b_1`` every condition on ``c`` is a half-line, so the feasible
    ``q_1`` form the interval ``[c_lo, c_hi]``, and the system is feasible iff it is
    non-empty and ``A_i <= B_i`` for all ``i``. Conversely any ``c`` in it extends to a
    solution by the backward pass in :meth:`_Problem.targets`. No discretisation is
    involved, so the test is exact up to rounding.
    """
    n = a.size
    big_a = np.full(n, -np.inf)
    big_b = np.full(n, np.inf)
    if n == 1:
        # One robot: its only gap is 2*pi, which lies in [s, g] after validation.
        return float(a[0]), float(b[0]), big_a, big_b
    steps = np.arange(1, n, dtype=np.float64)  # i - 1 in 1-based terms, for i = 2..n
    big_a[1:] = np.maximum.accumulate(a[1:] - steps * s) + steps * s
    big_b[1:] = np.minimum.accumulate(b[1:] - steps * g) + steps * g
    # Subtracting and adding back (i-1) g rounds: a robot that cannot move (a_i = b_i) can come out with
    # B_i a few ulps below A_i. Comparisons allow FEASIBLE_TOL_RAD, which errs towards feasible: the bound may be
    # that much low, never high.
    if np.any(big_a[1:] > big_b[1:] + FEASIBLE_TOL_RAD):
        return None
    c_lo = max(
        float(a[0]),
        float(np.max(big_a[1:] - steps * g)),
        float(big_a[-1]) - TWO_PI + s,
    )
    c_hi = min(
        float(b[0]),
        float(np.min(big_b[1:] - steps * s)),
        float(big_b[-1]) - TWO_PI + (g if g_close is None else g_close),
    )
    if g_close is not None and (n - 1) * g + g_close < TWO_PI - FEASIBLE_TOL_RAD:
        return None
    if c_lo > c_hi + FEASIBLE_TOL_RAD:
        return None
    c_lo = min(c_lo, c_hi)
    return c_lo, c_hi, big_a, big_b


def _feasible_small_gap(a: NDArray[np.float64], b: NDArray[np.float64], s: float, g: float, g_small: float) -> bool:
    """Is there a goal configuration inside the sorted intervals ``[a, b]`` with some cyclic gap at most
    ``g_small``? One sweep per gap: the robots relabelled so that it is the closing gap (O(n^2))."""
    n = a.size
    if n < 2 or (n - 1) * g + g_small < TWO_PI - FEASIBLE_TOL_RAD:
        return False
    for e in range(n):  # the gap from sorted robot e to robot e + 1 (e = n - 1: the wrap-around gap)
        a_rot = np.concatenate([a[e + 1:], a[: e + 1] + TWO_PI])
        b_rot = np.concatenate([b[e + 1:], b[: e + 1] + TWO_PI])
        if _feasible_c_interval(a_rot, b_rot, s, g, g_close=g_small) is not None:
            return True
    return False


def _as_travel(travel: TravelTime | float) -> TravelTime:
    if checks.is_real(travel) or (isinstance(travel, np.ndarray) and travel.ndim == 0):
        return ConstantSpeed(travel)
    if isinstance(travel, TravelTime):
        return travel
    raise TypeError(
        f"travel must be a constant angular speed in rad/s (float) or an object with "
        f"forward(phi_rad) and inverse(t_s) methods (TravelTime), got {type(travel).__name__}."
    )
