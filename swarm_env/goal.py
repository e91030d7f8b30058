"""The goal and safe tests, in one place: G(delta) and S(theta) on the largest gap between live robots.

- **S(theta)** (Definition 1): at least 2 live robots and every gap <= theta.
- **G(delta)** (Definition 2): every gap <= 2*pi/n + delta, n the live robots (n >= 1).

Equalities are tested with a tolerance of ``EPS_RAD`` = 1e-9 rad, so that a gap of exactly a bound counts as
within it (floating-point angles rarely land on a bound exactly). Every view uses these: the per-tick metrics
(``swarm_env.metrics``), the renderer's gap colours, the lower bound's goal search and the oracle's targets.
The functions are numba-compiled with ``inline="always"`` so that kernels inline them; they are callable from
Python too.
"""

from __future__ import annotations

import numba

from swarm_env.ring import TWO_PI

EPS_RAD = 1e-9
"""Tolerance of every gap comparison, radians."""


@numba.njit(inline="always", cache=True)
def goal_bound_rad(n_alive, delta_rad):
    """The largest gap that G(delta) allows with ``n_alive`` live robots, tolerance included (radians)."""
    return TWO_PI / n_alive + delta_rad + EPS_RAD


@numba.njit(inline="always", cache=True)
def safe_bound_rad(theta_rad):
    """The largest gap that S(theta) allows, tolerance included (radians)."""
    return theta_rad + EPS_RAD


@numba.njit(inline="always", cache=True)
def in_goal(max_gap_rad, n_alive, delta_rad):
    """G(delta): the largest gap between the ``n_alive`` >= 1 live robots is within 2*pi/n + delta."""
    return n_alive >= 1 and max_gap_rad <= goal_bound_rad(n_alive, delta_rad)


@numba.njit(inline="always", cache=True)
def in_safe(max_gap_rad, n_alive, theta_rad):
    """S(theta): at least 2 live robots and the largest gap is within theta."""
    return n_alive >= 2 and max_gap_rad <= safe_bound_rad(theta_rad)
