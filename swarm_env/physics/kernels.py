"""The numeric inner loops of the pymunk backend, batched over environments (numba).

pymunk hands the bodies of one space over as a flat float record per body (``pymunk.batch``): the backend copies
each space's records into one (B, R, F) array, ``drive_kernel`` turns them into the records to set (one per body
again, same layout), and after the last substep ``writeback_kernel`` turns the robots' real positions back
into the core's angles. A record is identified by ``rec_kind`` (what the body is) and ``rec_slot`` (whose it is):
"""

from __future__ import annotations

import math

import numba
import numpy as np

from swarm_env.dynamics import account_motion
from swarm_env.ring import TWO_PI, ccw, sector_of, wrap_angle, wrap_half_pi, wrap_pi

KIND_OTHER = 0  # the space's static body (and anything we do not drive)
KIND_ROBOT = 1  # a robot's dynamic (or, when stuck, kinematic) body
KIND_CONTROL = 2  # the kinematic control body that drags a robot at its wheel velocity, force-limited
KIND_CARRIED = 3  # the convex body once it is lifted (transport)

MODE_ABSENT = 0  # not in the space
MODE_LIVE = 1  # dynamic, driven through its control body
MODE_STUCK = 2  # kinematic with zero velocity: an obstacle
MODE_LEFT = 3  # stuck robot left on the floor when the body is lifted: not in the space

# Indices into drive_kernel's scalar parameters ``par``.
P_GCX, P_GCY, P_CIRCLE, P_OMEGA, P_RADIUS, P_KTHETA, P_KE, P_TILT, P_VEPS, P_TRGAIN, P_TRROT = range(11)
N_PAR = 11


@numba.njit(cache=True)
def drive_kernel(
    state, n_rec, rec, off, mode, target_radps, par, path, seg, tr_on, tr_rec, tr_target, tr_speed, pose, out
):
    """Records (B, R, F) to set on every body (same layout as ``state``), from the bodies' records ``state``.

    Each live robot is a differential-drive robot with wheels ``radius`` from its centre, wheel speeds bounded by
    ``omega`` (m/s).

    Forming: it tracks the path at the angular speed ``target_radps`` around gc. The path is the body grown by
    ``radius`` (edges joined by arcs around the corners: the centres of all discs touching the body). The linear
    speed is s = target * d**2 / (p . n), exact at the robot's real position p (distance d from gc, n the path's
    outward normal there). The heading axis is the path tangent turned toward the path by atan(k_e * e), at most
    ``max_tilt`` (e: signed distance outside the path; the turn is for the way the robot really moves, its
    tangential velocity beyond ``v_eps`` m/s, else the commanded way), followed with gain ``k_theta`` plus the
    path's curvature as feed-forward. The robot drives forwards or backwards along its axis (reversing does not turn
    it around).

    Transport (``tr_on[b]``): every gripping robot drives at the velocity its grip point needs for the carried body
    to go to ``tr_target[b]`` at ``min(tr_speed, tr_gain * distance)`` while turning back to its original
    orientation at ``tr_rot_gain`` rad/s per rad.

    Wheel speeds v +/- omega_turn * radius are scaled down together when one exceeds ``omega`` (keeps the
    curvature). The control body is put on its robot with the robot's heading, the linear velocity along it and the
    turning rate; the robot gets the turning rate; every other body keeps its state, stuck robots are held still.

    ``par`` holds the scalars (indices ``P_*``); ``path`` (4, E) the path sectors' start angles, outward normal
    angles, path line distances from gc and body edge line distances from the origin; ``seg`` (E, 4) the body edge
    of each sector as (ax, ay, bx, by); ``rec`` (B, R, 2) each record's kind and slot. ``pose`` (B, N, 3) is scratch
    (x, y, heading of each robot). Returns how many non-finite values it met.
    """
    B = state.shape[0]
    N = pose.shape[1]
    E = path.shape[1]
    oa, ox, oy, ovx, ovy, ow = off[0], off[1], off[2], off[3], off[4], off[5]
    gcx, gcy = par[P_GCX], par[P_GCY]
    circle = par[P_CIRCLE] != 0.0
    omega, radius, k_theta, k_e = par[P_OMEGA], par[P_RADIUS], par[P_KTHETA], par[P_KE]
    max_tilt, v_eps, tr_gain, tr_rot_gain = par[P_TILT], par[P_VEPS], par[P_TRGAIN], par[P_TRROT]
    v_angle = path[0]
    v_normal = path[1]
    v_h = path[2]
    seg_h = path[3]
    lin = np.zeros(N)
    turn = np.zeros(N)
    rr = np.zeros(N, dtype=np.int64)
    bad = 0
    for b in range(B):
        n = n_rec[b]
        for r in range(n):
            if rec[b, r, 0] == KIND_ROBOT:
                i = rec[b, r, 1]
                rr[i] = r
                pose[b, i, 0] = state[b, r, ox]
                pose[b, i, 1] = state[b, r, oy]
                pose[b, i, 2] = state[b, r, oa]
        transport = tr_on[b]
        cx = cy = vbx = vby = spin = 0.0
        if transport:
            tr = tr_rec[b]
            cx = state[b, tr, ox]
            cy = state[b, tr, oy]
            beta = state[b, tr, oa]
            dx = tr_target[b, 0] - cx
            dy = tr_target[b, 1] - cy
            dist = math.sqrt(dx * dx + dy * dy)
            vb = min(tr_speed[b], tr_gain * dist)
            vbx = vb * dx / dist if dist > 0.0 else 0.0
            vby = vb * dy / dist if dist > 0.0 else 0.0
            spin = -tr_rot_gain * wrap_pi(beta)
        for i in range(N):
            lin[i] = 0.0
            turn[i] = 0.0
            if mode[b, i] != MODE_LIVE:
                continue
            x = pose[b, i, 0]
            y = pose[b, i, 1]
            th = pose[b, i, 2]
            ux = math.cos(th)
            uy = math.sin(th)
            if transport:
                wx = vbx - spin * (y - cy)
                wy = vby + spin * (x - cx)
                sp = math.sqrt(wx * wx + wy * wy)
                if sp > 1e-12:
                    dirx = wx / sp
                    diry = wy / sp
                    err = wrap_half_pi(math.atan2(diry, dirx) - th)
                    v = sp * (ux * dirx + uy * diry)
                else:
                    err = 0.0
                    v = 0.0
                w = spin + k_theta * err
            else:
                px = x - gcx
                py = y - gcy
                d = math.sqrt(px * px + py * py)
                if circle:
                    nx = px / d
                    ny = py / d
                    hl = d
                    e = d - v_h[0]
                    curv = 1.0 / d
                else:
                    # The path is the body grown by the robot radius: edges offset by r joined by arcs of radius r
                    # around the corners (where a disc touching the body can be). The nearest body point lies on
                    # the edge of the robot's angular sector or on one of its neighbours (segments, corners incl.).
                    k = sector_of(ccw(math.atan2(py, px)), v_angle)
                    inside = -1e300
                    kin = k
                    for q in range(E):
                        hq = x * math.cos(v_normal[q]) + y * math.sin(v_normal[q]) - seg_h[q]
                        if hq > inside:
                            inside = hq
                            kin = q
                    if inside <= 0.0:  # the centre is inside the body (deep penetration): push out by the edge
                        nx = math.cos(v_normal[kin])
                        ny = math.sin(v_normal[kin])
                        e = inside - radius
                        curv = 0.0
                    else:
                        best = 1e300
                        qx = qy = 0.0
                        on_corner = False
                        for dk in range(-1, 2):
                            q = (k + dk) % E
                            ax = seg[q, 0]
                            ay = seg[q, 1]
                            bx = seg[q, 2]
                            by = seg[q, 3]
                            ex = bx - ax
                            ey = by - ay
                            u = ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)
                            corner = u <= 0.0 or u >= 1.0
                            u = min(max(u, 0.0), 1.0)
                            cx2 = ax + u * ex
                            cy2 = ay + u * ey
                            dd = (x - cx2) * (x - cx2) + (y - cy2) * (y - cy2)
                            if dd < best:
                                best = dd
                                qx = cx2
                                qy = cy2
                                on_corner = corner
                        dist = math.sqrt(best)
                        nx = (x - qx) / dist
                        ny = (y - qy) / dist
                        e = dist - radius
                        curv = 1.0 / dist if on_corner else 0.0
                    hl = px * nx + py * ny
                tx = -ny
                ty = nx
                s = target_radps[b, i] * d * d / hl
                if s > omega:
                    s = omega
                elif s < -omega:
                    s = -omega
                sg = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
                # Steer toward the path for the way the robot actually moves (a robot pushed backwards by a
                # neighbour must not be steered outwards by its own correction): the heading axis is the tangent
                # turned by atan(k_e * e), at most max_tilt, toward the inside for motion along +t.
                vt = state[b, rr[i], ovx] * tx + state[b, rr[i], ovy] * ty
                sm = 1.0 if vt > v_eps else (-1.0 if vt < -v_eps else sg)
                tilt = math.atan(k_e * e)
                if tilt > max_tilt:
                    tilt = max_tilt
                elif tilt < -max_tilt:
                    tilt = -max_tilt
                err = wrap_half_pi(math.atan2(ty, tx) + sm * tilt - th)
                # Drive forwards or backwards, whichever way along the robot's axis is the commanded way along the
                # path; only translate once the axis is within 45 degrees of its target and the motion turns the
                # shadow angle the way commanded (at a polygon's corner the robot first turns on the spot).
                fwd = 1.0 if sg * (ux * tx + uy * ty) >= 0.0 else -1.0
                gate = math.cos(2.0 * err)
                if gate < 0.0 or sg * fwd * (ux * -py + uy * px) <= 0.0:
                    gate = 0.0
                v = fwd * abs(s) * gate
                w = s * curv + k_theta * err
            vr = v + w * radius
            vl = v - w * radius
            m = max(abs(vr), abs(vl))
            if m > omega:
                vr *= omega / m
                vl *= omega / m
            v = 0.5 * (vr + vl)
            w = 0.5 * (vr - vl) / radius
            if not (math.isfinite(v) and math.isfinite(w)):
                bad += 1
                v = 0.0
                w = 0.0
            lin[i] = v
            turn[i] = w
        for r in range(n):
            kind = rec[b, r, 0]
            i = rec[b, r, 1]
            for c in range(6):
                out[b, r, off[c]] = state[b, r, off[c]]
            if kind == KIND_CONTROL:
                # Put the control body on its robot, heading as it does, moving at the wheel velocity: its joints
                # (velocity-only) then act along and across the robot's current heading.
                th = pose[b, i, 2]
                out[b, r, oa] = th
                out[b, r, ox] = pose[b, i, 0]
                out[b, r, oy] = pose[b, i, 1]
                out[b, r, ovx] = lin[i] * math.cos(th)
                out[b, r, ovy] = lin[i] * math.sin(th)
                out[b, r, ow] = turn[i]
            elif kind == KIND_ROBOT:
                if mode[b, i] == MODE_LIVE:
                    out[b, r, ow] = turn[i]
                else:
                    out[b, r, ovx] = 0.0
                    out[b, r, ovy] = 0.0
                    out[b, r, ow] = 0.0
            for c in range(6):
                if not math.isfinite(out[b, r, off[c]]):
                    bad += 1
    return bad


@numba.njit(cache=True)
def writeback_kernel(
    state, n_rec, rec, off, mode, gc, tr_on, tr_rec, angle, speed, distance, reversals, last_dir, present, nxt, dt,
    tau, still, position, heading, held, order_ok,
):
    """Measured state of the tick: each live robot's shadow angle (around gc; during transport around the carried
    body's centre and in its frame), the wrapped angle change / dt as its speed (clipped to +/- ``tau``), and the
    bookkeeping the kinematic kernel does when it moves (distance, reversals, last direction; changes below
    ``still`` rad count as none).
    ``position`` (B, N, 2) and ``heading`` (B, N) get every robot in the space; ``held`` the angles written, so that
    a later change by someone else (a fault event) is detected. ``order_ok[b]`` is False where the present robots'
    cyclic order around gc changed (their gaps no longer sum to one turn). Returns the number of non-finite values.
    """
    B = state.shape[0]
    N = angle.shape[1]
    oa, ox, oy = off[0], off[1], off[2]
    bad = 0
    for b in range(B):
        n = n_rec[b]
        cx = gc[0]
        cy = gc[1]
        beta = 0.0
        if tr_on[b]:
            tr = tr_rec[b]
            cx = state[b, tr, ox]
            cy = state[b, tr, oy]
            beta = state[b, tr, oa]
        cb = math.cos(beta)
        sb = math.sin(beta)
        for r in range(n):
            if rec[b, r, 0] != KIND_ROBOT:
                continue
            i = rec[b, r, 1]
            x = state[b, r, ox]
            y = state[b, r, oy]
            th = state[b, r, oa]
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                bad += 1
                continue
            position[b, i, 0] = x
            position[b, i, 1] = y
            heading[b, i] = th
            if mode[b, i] != MODE_LIVE:
                continue
            qx = cb * (x - cx) + sb * (y - cy)
            qy = -sb * (x - cx) + cb * (y - cy)
            a = wrap_angle(math.atan2(qy, qx))
            d = wrap_pi(a - angle[b, i])
            angle[b, i] = a
            held[b, i] = a
            # The observation promises |speed| <= tau: a robot's real motion can beat the kinematic limit by a hair
            # (heading lag near a corner arc, a push), so the reported speed is clipped there; distance is not. A
            # contact's jitter (below ``still``) is no change of direction.
            account_motion(b, i, d, dt, still, tau, speed, distance, reversals, last_dir)
        total = 0.0
        count = 0
        for i in range(N):
            if not present[b, i]:
                continue
            count += 1
            j = nxt[b, i]
            if j < 0 or j == i:
                continue
            total += ccw(angle[b, j] - angle[b, i])
        order_ok[b] = count < 2 or abs(total - TWO_PI) < 1e-6
    return bad


@numba.njit(cache=True, inline="always")
def mode_of(live, present, transporting):
    """The mode a slot's robot should have in its space: live, stuck (left on the floor while the body is carried)
    or absent."""
    if live:
        return MODE_LIVE
    if present:
        return MODE_LEFT if transporting else MODE_STUCK
    return MODE_ABSENT


@numba.njit(cache=True)
def want_kernel(live, present, transporting, out):
    """out (B, N) = each slot's wanted mode (``mode_of``)."""
    B, N = live.shape
    for b in range(B):
        for i in range(N):
            out[b, i] = mode_of(live[b, i], present[b, i], transporting[b])


@numba.njit(cache=True)
def sync_needed(live, present, transporting, mode, angle, held, out):
    """out[b] = True where env b's space may not hold what the arrays say: a slot's wanted mode differs from the one
    its space holds, or a placed robot's angle differs from the one last written (someone moved it)."""
    B, N = live.shape
    for b in range(B):
        need = False
        for i in range(N):
            want = mode_of(live[b, i], present[b, i], transporting[b])
            if want != mode[b, i] or ((want == MODE_LIVE or want == MODE_STUCK) and angle[b, i] != held[b, i]):
                need = True
                break
        out[b] = need
