"""Local observations of a robot, of a size independent of the number of robots, built for a whole batch.

Robot i sees its ring neighbourhood r_-k .. r_-1, r_0 = i, r_1 .. r_k (r_1 is the next robot counter-clockwise,
r_-1 the previous one; neighbours are the robots physically present, stuck ones included, since they are
obstacles). With k = ``k_hops`` the observation is, in this order:

========================  ==========  ===============================================  ====  ====
slice                     size        meaning                                          min   max
========================  ==========  ===============================================  ====  ====
``gaps``                  2k + 2      gaps (r_m, r_m+1) for m = -k-1 .. k, rad / pi    0     2
``speeds``                2k + 1      angular speeds of r_-k .. r_k, / tau             -1    1
``neighbour_live``        2k          1 if r_m (m != 0) is live, 0 if stuck            0     1
``plans``                 1           1 if robot i takes a new command this tick       0     1
========================  ==========  ===============================================  ====  ====

so the robot's own gaps are ``gaps[k]`` (behind, clockwise) and ``gaps[k + 1]`` (ahead, counter-clockwise) and its
own speed is ``speeds[k]``. Gaps are scaled by 1/pi so that they lie in [0, 2]; speeds by 1/tau (tau = omega/rad).
With few robots the neighbourhood wraps around the ring (with one robot, every gap is the full turn).

With ``privileged_obs`` the observation continues with the whole ring starting at robot i: the gap ahead of each
of the next N robots (rad / pi, -1 past the last robot) and their speeds (/ tau, 0 past the last robot), N being
the number of slots: the idealised global information of the paper's Algorithm 1.
Slots of absent robots observe zeros.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

TWO_PI = 2.0 * math.pi
GAP_SCALE_RAD = math.pi  # multiply a gap feature by this to get radians


@dataclass(frozen=True)
class ObsLayout:
    """Index ranges of the observation vector, and the scales that undo its normalisation."""

    k_hops: int
    n_slots: int
    privileged: bool
    tau_radps: float

    @property
    def gaps(self) -> slice:
        return slice(0, 2 * self.k_hops + 2)

    @property
    def own_gap_behind(self) -> int:
        return self.k_hops

    @property
    def own_gap_ahead(self) -> int:
        return self.k_hops + 1

    @property
    def speeds(self) -> slice:
        s = 2 * self.k_hops + 2
        return slice(s, s + 2 * self.k_hops + 1)

    @property
    def own_speed(self) -> int:
        return 2 * self.k_hops + 2 + self.k_hops

    @property
    def neighbour_live(self) -> slice:
        s = 4 * self.k_hops + 3
        return slice(s, s + 2 * self.k_hops)

    @property
    def plans(self) -> int:
        return 6 * self.k_hops + 3

    @property
    def local_dim(self) -> int:
        return 6 * self.k_hops + 4

    @property
    def ring_gaps(self) -> slice:
        return slice(self.local_dim, self.local_dim + self.n_slots)

    @property
    def ring_speeds(self) -> slice:
        return slice(self.local_dim + self.n_slots, self.local_dim + 2 * self.n_slots)

    @property
    def dim(self) -> int:
        return self.local_dim + (2 * self.n_slots if self.privileged else 0)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) arrays of the observation space."""
        low = np.zeros(self.dim, dtype=np.float32)
        high = np.ones(self.dim, dtype=np.float32)
        low[self.gaps], high[self.gaps] = 0.0, 2.0
        low[self.speeds] = -1.0
        if self.privileged:
            low[self.ring_gaps], high[self.ring_gaps] = -1.0, 2.0
            low[self.ring_speeds] = -1.0
        return low, high


@numba.njit(cache=True)
def _gap(angle_b: np.ndarray, i: int, j: int) -> float:
    """Counter-clockwise angle from robot i to robot j (the full turn when j is i)."""
    if i == j:
        return TWO_PI
    g = angle_b[j] - angle_b[i]
    if g < 0.0:
        g += TWO_PI
    return g


@numba.njit(cache=True, error_model="numpy")
def observe_kernel(angle, present, live, speed, msg_speed, countdown, nxt, prv, k, inv_tau, gap_noise, privileged, out):
    """Fill ``out`` (B, N, dim) float32 with every present, live robot's observation (zeros elsewhere).

    ``gap_noise`` is (B, N, 2k + 2) radians added to each robot's measurements of the gaps it sees (pass a
    (0, 0, 0) array for none); noisy gaps are clipped to [0, 2*pi]. Indexes ``out`` element by element: taking
    row views inside a numba loop costs more than filling them.
    """
    B, N = angle.shape
    D = out.shape[2]
    ring = np.empty(2 * k + 3, dtype=np.int64)
    noisy = gap_noise.shape[0] > 0
    inv_scale = 1.0 / GAP_SCALE_RAD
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
            for m in range(2 * k + 2):
                p, q = ring[m], ring[m + 1]
                if p == q:
                    g = TWO_PI
                else:
                    g = angle[b, q] - angle[b, p]
                    if g < 0.0:
                        g += TWO_PI
                if noisy:
                    g = min(max(g + gap_noise[b, i, m], 0.0), TWO_PI)
                out[b, i, m] = g * inv_scale
            s = 2 * k + 2
            for m in range(2 * k + 1):
                j = ring[m + 1]
                out[b, i, s + m] = (msg_speed[b, j] if j != i else speed[b, i]) * inv_tau
            s = 4 * k + 3
            c = 0
            for m in range(2 * k + 1):
                if m == k:
                    continue
                out[b, i, s + c] = 1.0 if live[b, ring[m + 1]] else 0.0
                c += 1
            out[b, i, 6 * k + 3] = 1.0 if countdown[b, i] == 0 else 0.0
            if privileged:
                base = 6 * k + 4
                for m in range(N):
                    out[b, i, base + m] = -1.0
                    out[b, i, base + N + m] = 0.0
                j = i
                for m in range(count):
                    nj = nxt[b, j]
                    out[b, i, base + m] = _gap(angle[b], j, nj) * inv_scale
                    out[b, i, base + N + m] = (msg_speed[b, j] if j != i else speed[b, i]) * inv_tau
                    j = nj
