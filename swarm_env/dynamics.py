"""The dynamics of one tick, shared by every backend: planning, actuation, the speed limit, the kinematic motion
under the order rule, the motion bookkeeping and the ring links. Numba kernels over a ``State``'s arrays.

1. Planning (``plan``). A robot whose countdown is 0 takes its new command (the action, scaled to rad/s); it plans
   again after its period (``period_ticks``, per robot in [kappa_min, kappa_max]; the longest period of all the
   robots with ``moving_wait="longest_period"``, the paper's Wait(Delta_t)), or after one tick if it chose to stop
   and ``replan_when_stopped`` (Algorithm 2's ``Wait(lambda)``). Other robots keep their last command.
2. Actuation (``plan``). The actual angular speed follows the command, at most ``max_accel_radps2 * tick_s`` per
   tick (instantly by default), and is clipped to the body's geometric limit omega * h / d**2 at the robot's angle
   (``speed_cap``).
3. Motion and order (``move``, the kinematic backend's motion). A robot moves at min(|speed|, the limit where it
   is) all tick long, the limit followed along its edge and across a vertex it reaches (``path_advance``, exact;
   ``path_motion="integrated"``), or by speed * tick_s with the start-of-tick limit (``path_motion="euler"``,
   suites v0 and v1). It moves towards a neighbour by at most half the free space between them (all of it if the
   neighbour is stuck), the free space being the gap minus the least separation: neighbours never collide or pass,
   whatever both do, and no sequential resolution is needed. Every backend keeps the same bookkeeping of speed,
   distance and reversals (``account_motion``).

``relink`` rebuilds the ring links (``nxt``, ``prv``, ``lnxt``) after robots appeared, vanished or were moved.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from swarm_env.ring import TWO_PI, ccw, sector_of, wrap_angle
from swarm_env.state import State


@numba.njit(cache=True, error_model="numpy")
def plan_kernel(
    angle, live, cmd, speed, period, countdown, command, replan_stopped, max_dv, circle, v_angle, v_normal, v_h,
    omega, want, edge, speed_factor,
):
    """Planning and actuation of one tick, for every backend: afterwards ``speed`` holds the angular speed each live
    robot drives at this tick (0 for the others), which the backend's motion then realises as far as it can.

    A robot whose countdown is 0 takes its new command; the speed steps towards the command by at most ``max_dv``
    (< 0: instantly): that speed goes to ``want`` (what the robot asks of its wheels all tick long, which the
    integrated motion caps wherever the robot is, ``path_advance``); ``speed`` is it clipped to the geometric limit
    omega * h / d**2 = omega * cos(phi - a)**2 / h on the path edge at the robot's start-of-tick angle
    (``speed_cap``, written out), and ``edge`` gets that edge on a polygon. A robot's omega is ``omega`` times its
    ``speed_factor`` (B, N) (1: exactly omega)."""
    B, N = angle.shape
    for b in range(B):
        for i in range(N):
            if not live[b, i]:
                speed[b, i] = 0.0
                want[b, i] = 0.0
                continue
            om = omega * speed_factor[b, i]
            if countdown[b, i] == 0:
                c = command[b, i]
                cmd[b, i] = c
                countdown[b, i] = 1 if (c == 0.0 and replan_stopped) else period[b, i]
            countdown[b, i] -= 1
            v = cmd[b, i]
            if max_dv >= 0.0:
                dv = v - speed[b, i]
                if dv > max_dv:
                    dv = max_dv
                elif dv < -max_dv:
                    dv = -max_dv
                v = speed[b, i] + dv
            want[b, i] = v
            if circle:
                lim = om / v_h[0]
            else:  # speed_cap written out, to keep the edge for the motion
                k = sector_of(angle[b, i], v_angle)
                edge[b, i] = k
                cs = math.cos(angle[b, i] - v_normal[k])
                lim = om * cs * cs / v_h[k]
            if v > lim:
                v = lim
            elif v < -lim:
                v = -lim
            speed[b, i] = v


@numba.njit(cache=True, inline="always")
def speed_cap(phi, circle, v_angle, v_normal, v_h, omega):
    """The geometric speed limit omega * h / d**2 = omega * cos(phi - a)**2 / h (rad/s) on the path edge at angle
    ``phi``; on the circle omega / h. Inlined into the oracle's command search; plan_kernel writes it out, keeping the
    edge for the motion."""
    if circle:
        return omega / v_h[0]
    k = sector_of(phi, v_angle)
    cs = math.cos(phi - v_normal[k])
    return omega * cs * cs / v_h[k]


@numba.njit(cache=True, inline="always")
def _edge_time(u, v, h, omega, tan_uc, uc):
    """The antiderivative of the time density max(1 / v, h / (omega * cos(u)**2)) (seconds per radian) at local
    angle ``u`` on an edge at distance ``h`` (a robot at angular speed ``v`` where the path allows it: within
    |u| < uc, tan(uc) = ``tan_uc``); continuous and increasing in u."""
    lo = math.tan(min(u, -uc)) * h / omega
    mid = (min(max(u, -uc), uc) + uc) / v
    hi = (math.tan(max(u, uc)) - tan_uc) * h / omega
    return lo + mid + hi


@numba.njit(cache=True, inline="always")
def _edge_angle(t, v, h, omega, tan_uc, uc):
    """The local angle u with ``_edge_time(u) = t`` (its inverse)."""
    t_lo = -tan_uc * h / omega
    t_hi = t_lo + 2.0 * uc / v
    if t < t_lo:
        return math.atan(t * omega / h)
    if t > t_hi:
        return math.atan(tan_uc + (t - t_hi) * omega / h)
    return -uc + (t - t_lo) * v


@numba.njit(cache=True, inline="always")
def path_advance(phi, w, dt, v_angle, v_normal, v_h, omega):
    """How far (radians, signed) a robot at angle ``phi`` in [0, 2*pi) moves in ``dt`` seconds on a polygon's path
    when it asks for the angular speed ``w`` (rad/s): it moves at min(|w|, omega * cos(phi - a)**2 / h) wherever
    it is, the limit of the edge it is on, so a robot that reaches a vertex within the tick goes on at the next
    edge's limit for the rest of it. Exact: on an edge the time to cover an angle has a closed form (``_edge_time``;
    the geometric limit is unimodal on an edge, so a robot whose limit allows |w| at both ends of its step moves
    w * dt, the fast path)."""
    return path_advance_on(sector_of(phi, v_angle), phi, w, dt, v_angle, v_normal, v_h, omega)


@numba.njit(cache=True, inline="always")
def path_advance_on(k, phi, w, dt, v_angle, v_normal, v_h, omega):
    """``path_advance`` for a robot known to be on edge ``k`` (``sector_of(phi, v_angle)``)."""
    if w == 0.0 or dt <= 0.0:
        return 0.0
    v = abs(w)
    sgn = 1.0 if w > 0.0 else -1.0
    E = v_angle.shape[0]
    start = v_angle[k]
    end = v_angle[k + 1] if k + 1 < E else v_angle[0] + TWO_PI
    x = phi + TWO_PI if phi < start else phi  # unwrapped: start <= x < end
    # Two fast paths on one edge, in local coordinates mirrored for the motion backwards (u0 grows with the motion;
    # the limit omega * cos(u)**2 / h is even in u and largest at u = 0).
    h = v_h[k]
    u = x - v_normal[k]
    u0 = sgn * (u - TWO_PI * math.floor(u / TWO_PI + 0.5))
    room = end - x if sgn > 0.0 else x - start
    cs0 = math.cos(u0)
    if omega * cs0 * cs0 >= v * h:
        # |w| allowed at the start: if it is at the end too, it is all along (the limit is unimodal).
        step = v * dt
        if step <= room:
            cs1 = math.cos(u0 + step)
            if omega * cs1 * cs1 >= v * h:
                return w * dt
    else:
        # The limit binds at the start: tan(u) grows at omega / h while it binds; it binds all along if it still
        # does at the end and the limit never rose above |w| on the way (past u = 0 it only falls).
        u1 = math.atan(math.tan(u0) + omega * dt / h)
        if u1 - u0 <= room:
            cs1 = math.cos(u1)
            if u0 >= 0.0 or (u1 <= 0.0 and omega * cs1 * cs1 <= v * h):
                return sgn * (u1 - u0)
    moved = 0.0
    left = dt
    for _ in range(64 * E):  # a robot crosses at most a few vertices a tick; the cap only guards the loop
        a = v_normal[k]
        h = v_h[k]
        c = h * v / omega
        tan_uc = math.sqrt((1.0 - c) / c) if c < 1.0 else 0.0
        uc = math.atan(tan_uc)
        u = x - a
        u = u - TWO_PI * math.floor(u / TWO_PI + 0.5)
        # The motion backwards mirrors the motion forwards (the density is even in u).
        u0 = sgn * u
        u_end = u0 + (end - x if sgn > 0.0 else x - start)
        t0 = _edge_time(u0, v, h, omega, tan_uc, uc)
        need = _edge_time(u_end, v, h, omega, tan_uc, uc) - t0
        if need >= left:
            u1 = _edge_angle(t0 + left, v, h, omega, tan_uc, uc)
            moved += sgn * min(max(u1 - u0, 0.0), u_end - u0)
            return moved
        left -= need
        if sgn > 0.0:
            moved += end - x
            k = k + 1 if k + 1 < E else 0
            start = v_angle[k]
            end = v_angle[k + 1] if k + 1 < E else v_angle[0] + TWO_PI
            x = start
        else:
            moved -= x - start
            k = k - 1 if k > 0 else E - 1
            start = v_angle[k]
            end = v_angle[k + 1] if k + 1 < E else v_angle[0] + TWO_PI
            x = end
    return moved


@numba.njit(cache=True, inline="always")
def account_motion(b, i, d, dt, still, max_speed, speed, distance, reversals, last_dir):
    """The bookkeeping of a robot that moved by ``d`` rad this tick, for every backend: its speed d / dt (clipped to
    +/- ``max_speed``), the distance travelled, and its direction for the reversal count (changes of at most
    ``still`` rad count as no motion; a direction change counts once the robot moves the other way)."""
    v = d / dt
    speed[b, i] = v if abs(v) <= max_speed else (max_speed if v > 0.0 else -max_speed)
    distance[b, i] += abs(d)
    s = (d > still) - (d < -still)
    last = last_dir[b, i]
    reversals[b, i] += (s * last) < 0
    last_dir[b, i] = s if s != 0 else last


@numba.njit(cache=True, error_model="numpy")
def move_kernel(
    angle, live, speed, nxt, prv, dt, min_sep, distance, reversals, last_dir, integrated, want, edge, v_angle,
    v_normal, v_h, omega, speed_factor,
):
    """The kinematic motion of one tick, in place: every live robot moves by ``speed * dt`` (``plan_kernel``'s
    speeds; ``integrated``: as far as ``want`` takes it along the path within the speed limit, ``path_advance``),
    at most half the free space towards a live neighbour and all of it towards a stuck one (module docstring),
    then the bookkeeping (``account_motion``)."""
    B, N = angle.shape
    dx = np.zeros(N)
    inf = math.inf
    for b in range(B):
        for i in range(N):
            if not live[b, i]:
                continue
            d = speed[b, i] * dt
            if integrated:
                om = omega * speed_factor[b, i]
                # plan_kernel left the speed unclipped where the start-of-tick limit allows it: then the step is
                # w * dt if it stays on the edge and the limit allows w at its end (the limit is unimodal on an
                # edge), which spares most robots path_advance's closed form.
                w = want[b, i]
                k = edge[b, i]
                x = angle[b, i]
                fast = False
                if w == speed[b, i]:
                    y = x + d
                    lo = v_angle[k]
                    hi = v_angle[k + 1] if k + 1 < v_angle.shape[0] else v_angle[0] + TWO_PI
                    if x < lo:
                        y += TWO_PI
                    if lo <= y <= hi:
                        cs = math.cos(y - v_normal[k])
                        fast = om * cs * cs >= abs(w) * v_h[k]
                if not fast:
                    d = path_advance_on(k, x, w, dt, v_angle, v_normal, v_h, om)
            # Free space ahead and behind (half of it towards a live neighbour, which may move too); computed
            # both ways and clipped without branches, since random commands make branches unpredictable.
            j = nxt[b, i]
            k = prv[b, i]
            fa = max(ccw(angle[b, j] - angle[b, i]) - min_sep, 0.0) * (0.5 if live[b, j] else 1.0)
            fb = max(ccw(angle[b, i] - angle[b, k]) - min_sep, 0.0) * (0.5 if live[b, k] else 1.0)
            if j == i:  # alone on the ring
                fa = fb = TWO_PI
            dx[i] = min(max(d, -fb), fa)
        for i in range(N):
            if not live[b, i]:
                continue
            d = dx[i]
            angle[b, i] = wrap_angle(angle[b, i] + d)
            account_motion(b, i, d, dt, 0.0, inf, speed, distance, reversals, last_dir)


@numba.njit(cache=True)
def relink_kernel(angle, present, live, env_mask, nxt, prv, lnxt):
    """Recompute the ring links of the environments in ``env_mask`` from the angles.

    nxt/prv link present robots (the physical ring); lnxt links live robots (the supporting ring used by the
    metrics). Absent slots get -1. A lone robot links to itself.
    """
    B, N = angle.shape
    for b in range(B):
        if not env_mask[b]:
            continue
        order = np.argsort(angle[b])
        for i in range(N):
            nxt[b, i] = -1
            prv[b, i] = -1
            lnxt[b, i] = -1
        first = -1
        last = -1
        lfirst = -1
        llast = -1
        for m in range(N):
            i = order[m]
            if present[b, i]:
                if first < 0:
                    first = i
                else:
                    nxt[b, last] = i
                    prv[b, i] = last
                last = i
                if live[b, i]:
                    if lfirst < 0:
                        lfirst = i
                    else:
                        lnxt[b, llast] = i
                    llast = i
        if first >= 0:
            nxt[b, last] = first
            prv[b, first] = last
        if lfirst >= 0:
            lnxt[b, llast] = lfirst


def plan(state: State, command_radps: NDArray[np.float64]) -> None:
    """Planning and actuation of one tick (``plan_kernel``), the first thing every backend's motion does: afterwards
    ``state.speed_radps`` holds each live robot's target angular speed for the tick."""
    cfg, body = state.config, state.body
    max_dv = -1.0 if cfg.max_accel_radps2 is None else cfg.max_accel_radps2 * cfg.tick_s
    # How long a moving robot holds its command: its own period, or the longest of all (the paper's Wait(Delta_t)).
    hold = state.period_ticks if cfg.moving_wait == "own_period" else state.longest_period_ticks
    plan_kernel(
        state.angle_rad, state.live, state.cmd_radps, state.speed_radps, hold, state.countdown_ticks,
        command_radps, cfg.replan_when_stopped, max_dv, body.is_circle, body.path_vertex_angle,
        body.path_normal_angle, body.path_h_m, cfg.max_speed_mps, state.want_radps, state.path_edge,
        state.speed_factor,
    )


def move(state: State) -> None:
    """The kinematic motion of one tick at the planned speeds, under the order rule (``move_kernel``)."""
    s, body = state, state.body
    move_kernel(
        s.angle_rad, s.live, s.speed_radps, s.nxt, s.prv, s.config.tick_s, s.min_sep_rad, s.distance_rad,
        s.reversals, s.last_dir, s.integrated_motion, s.want_radps, s.path_edge, body.path_vertex_angle,
        body.path_normal_angle, body.path_h_m, s.config.max_speed_mps, s.speed_factor,
    )


def relink(state: State, env_mask: NDArray[np.bool_]) -> None:
    """Rebuild the ring links of the envs in ``env_mask`` ((B,) bool), and the honest robots' links ``hnxt`` when the
    config has adversaries."""
    relink_kernel(state.angle_rad, state.present, state.live, env_mask, state.nxt, state.prv, state.lnxt)
    if state.has_adversaries:
        honest_links(state, env_mask)


def honest_links(state: State, env_mask: NDArray[np.bool_]) -> None:
    """``hnxt``: the next honest live robot around the ring (-1 for the others), for the envs in ``env_mask``."""
    mine = state.honest & state.present
    scratch = np.empty_like(state.nxt)
    relink_kernel(state.angle_rad, mine, mine & state.live, env_mask, scratch, scratch.copy(), state.hnxt)
