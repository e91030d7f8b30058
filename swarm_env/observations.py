"""The observation kernel: every live robot's local observation, built for a whole batch in one pass.

The layout it fills (which feature sits where, and its scale) is part of the task's contract: the table is in
``swarm_env.task``, the index ranges in ``swarm_env.layout.ObsLayout``. Slots without a live robot observe zeros.
The kernel also poses the levers that act on what a robot perceives: the sensing range (``seen`` flags), the sensor
bias and the lying adversaries' relayed gaps (``EnvConfig``'s lever fields).
"""

from __future__ import annotations

import numba
import numpy as np

from swarm_env.layout import GAP_SCALE_RAD, ObsLayout
from swarm_env.ring import TWO_PI, ring_gap

__all__ = ["GAP_SCALE_RAD", "ObsLayout", "observe_kernel"]



@numba.njit(cache=True, error_model="numpy")
def observe_kernel(
    angle, present, live, speed, msg_speed, countdown, nxt, prv, k, inv_tau, gap_noise, privileged, range_rad, bias,
    gap_factor, out,
):
    """Fill ``out`` (B, N, dim) float32 with every present, live robot's observation (zeros elsewhere).

    ``gap_noise`` is (B, N, 2k + 2) radians added to each robot's measurements of the gaps it sees (pass a
    (0, 0, 0) array for none); noisy gaps are clipped to [0, 2*pi]. The levers, each off with an empty array:
    ``range_rad`` (B,) the sensing range of each env this tick (inf: unlimited; given, the layout has the ``seen``
    flags); ``bias`` (B, N) radians each robot adds to the gaps ahead of it that it measures or relays and takes
    from those behind it; ``gap_factor`` (B, N) what a robot multiplies the gaps it relays to others by. Gap m is
    measured by its near end (robot i for its own two gaps, r_m for a gap ahead, r_m+1 for one behind). Biased or
    lying gaps are clipped to [0, 2*pi] too. Indexes ``out`` element by element: taking row views inside a numba
    loop costs more than filling them.
    """
    B, N = angle.shape
    D = out.shape[2]
    ring = np.empty(2 * k + 3, dtype=np.int64)
    seen = np.ones(2 * k + 3, dtype=np.bool_)  # per ring position, as ring
    noisy = gap_noise.shape[0] > 0
    sensing = range_rad.shape[0] > 0
    biased = bias.shape[0] > 0
    lying = gap_factor.shape[0] > 0
    inv_scale = 1.0 / GAP_SCALE_RAD
    n_seen = 2 * k + 2 if sensing else 0
    for b in range(B):
        count = 0
        if privileged:
            for j in range(N):
                if present[b, j]:
                    count += 1
        for i in range(N):
            if not live[b, i]:
                for m in range(D):
                    out[b, i, m] = 0.0
                continue
            # ring[k + 1 + m] = r_m for m = -k-1 .. k+1
            ring[k + 1] = i
            for m in range(1, k + 2):
                ring[k + 1 + m] = nxt[b, ring[k + m]]
                ring[k + 1 - m] = prv[b, ring[k + 2 - m]]
            if sensing:
                r = range_rad[b]
                ahead = 0.0
                behind = 0.0
                for m in range(1, k + 2):
                    ahead += ring_gap(angle, b, ring[k + m], ring[k + 1 + m])
                    seen[k + 1 + m] = ahead <= r
                    behind += ring_gap(angle, b, ring[k + 1 - m], ring[k + 2 - m])
                    seen[k + 1 - m] = behind <= r
            for m in range(2 * k + 2):
                g = ring_gap(angle, b, ring[m], ring[m + 1])
                if sensing and not seen[m if m <= k else m + 1]:
                    out[b, i, m] = range_rad[b] * inv_scale
                    continue
                if biased or lying:
                    rep = ring[m + 1] if m <= k else ring[m]
                    if lying and rep != i:
                        g *= gap_factor[b, rep]
                    if biased:
                        g += bias[b, rep] if m > k else -bias[b, rep]
                    g = min(max(g, 0.0), TWO_PI)
                if noisy:
                    g = min(max(g + gap_noise[b, i, m], 0.0), TWO_PI)
                out[b, i, m] = g * inv_scale
            s = 2 * k + 2
            for m in range(2 * k + 1):
                j = ring[m + 1]
                if sensing and not seen[m + 1]:
                    out[b, i, s + m] = 0.0
                else:
                    out[b, i, s + m] = (msg_speed[b, j] if j != i else speed[b, i]) * inv_tau
            s = 4 * k + 3
            c = 0
            for m in range(2 * k + 1):
                if m == k:
                    continue
                out[b, i, s + c] = 1.0 if (live[b, ring[m + 1]] and seen[m + 1]) else 0.0
                c += 1
            out[b, i, 6 * k + 3] = 1.0 if countdown[b, i] == 0 else 0.0
            if sensing:
                s = 6 * k + 4
                for m in range(2 * k + 2):
                    out[b, i, s + m] = 1.0 if seen[m if m <= k else m + 1] else 0.0
            if privileged:
                base = 6 * k + 4 + n_seen
                for m in range(N):
                    out[b, i, base + m] = -1.0
                    out[b, i, base + N + m] = 0.0
                j = i
                for m in range(count):
                    nj = nxt[b, j]
                    out[b, i, base + m] = ring_gap(angle, b, j, nj) * inv_scale
                    out[b, i, base + N + m] = (msg_speed[b, j] if j != i else speed[b, i]) * inv_tau
                    j = nj
