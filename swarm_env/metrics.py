"""Per-tick metrics of the supporting structure, for a whole batch.

Gaps here are measured between *live* robots (those that support the body), in radians around gc:

- ``max_gap_rad`` / ``min_gap_rad``: the largest / smallest gap; a lone robot's gap is the full turn 2*pi and with
  no live robot the max gap is 2*pi and the min gap 0.
- ``gap_var``: the paper's Lemma 2 variance, sum over gaps of (gap - 2*pi/n)**2, rad^2.
- ``gap_var_rel``: the same relative to the ideal gap, mean((gap / (2*pi/n) - 1)**2), dimensionless.
- ``safe``: the safe state S(theta) of Definition 1, max gap <= theta (so never with fewer than 2 robots).
- ``goal``: the goal state G(delta) of Definition 2, max gap <= 2*pi/n + delta, with n the live robots (n >= 1).
- ``n_alive``: the number of live robots.

Equalities are tested with a tolerance of 1e-9 rad so that a gap of exactly theta counts as safe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

if TYPE_CHECKING:
    from swarm_env.core import Core

TWO_PI = 2.0 * math.pi
EPS_RAD = 1e-9


@numba.njit(cache=True)
def gap_stats_kernel(angle, live, lnxt, env_mask, max_gap, min_gap, gap_var, gap_var_rel, n_alive):
    B, N = angle.shape
    for b in range(B):
        if not env_mask[b]:
            continue
        n = 0
        for i in range(N):
            if live[b, i]:
                n += 1
        n_alive[b] = n
        if n == 0:
            max_gap[b] = TWO_PI
            min_gap[b] = 0.0
            gap_var[b] = 0.0
            gap_var_rel[b] = 0.0
            continue
        ideal = TWO_PI / n
        mx = 0.0
        mn = TWO_PI
        sq = 0.0
        for i in range(N):
            if not live[b, i]:
                continue
            j = lnxt[b, i]
            if j == i:
                g = TWO_PI
            else:
                g = angle[b, j] - angle[b, i]
                if g < 0.0:
                    g += TWO_PI
            if g > mx:
                mx = g
            if g < mn:
                mn = g
            sq += (g - ideal) * (g - ideal)
        max_gap[b] = mx
        min_gap[b] = mn
        gap_var[b] = sq
        gap_var_rel[b] = sq / (ideal * ideal * n)


@dataclass
class TickMetrics:
    """(B,) arrays of the current tick's metrics (definitions in the module docstring)."""

    max_gap_rad: np.ndarray
    min_gap_rad: np.ndarray
    gap_var: np.ndarray
    gap_var_rel: np.ndarray
    n_alive: np.ndarray
    safe: np.ndarray
    goal: np.ndarray

    @classmethod
    def empty(cls, batch_size: int) -> TickMetrics:
        z = np.zeros(batch_size)
        return cls(
            max_gap_rad=z.copy(),
            min_gap_rad=z.copy(),
            gap_var=z.copy(),
            gap_var_rel=z.copy(),
            n_alive=np.zeros(batch_size, dtype=np.int64),
            safe=np.zeros(batch_size, dtype=bool),
            goal=np.zeros(batch_size, dtype=bool),
        )

    def update(self, core: Core, env_mask: np.ndarray) -> None:
        """Recompute the metrics of the environments in ``env_mask`` from the core's state."""
        gap_stats_kernel(
            core.angle_rad, core.live, core.lnxt, env_mask, self.max_gap_rad, self.min_gap_rad, self.gap_var,
            self.gap_var_rel, self.n_alive,
        )
        cfg = core.config
        n = np.maximum(self.n_alive, 1)
        np.copyto(self.safe, (self.max_gap_rad <= cfg.theta_rad + EPS_RAD) & (self.n_alive >= 2), where=env_mask)
        goal = (self.max_gap_rad <= TWO_PI / n + cfg.delta_rad + EPS_RAD) & (self.n_alive >= 1)
        np.copyto(self.goal, goal, where=env_mask)

