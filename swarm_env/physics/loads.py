"""Vertical loads on the robots that carry a lifted body: static equilibrium, least-norm, non-negative.

K robots grip a body of weight W = m * g at horizontal points x_i; they push up with forces f_i >= 0 (a robot
cannot pull the body down). Static equilibrium asks

    sum_i f_i = W                  (forces)
    sum_i f_i (x_i - gc) = 0       (moments about the two horizontal axes through gc)

Three equations, K unknowns: with K > 3 robots the load sharing is statically indeterminate, and we report the
least-norm solution (the one that spreads the weight most evenly, what a compliant, evenly stiff set of grippers
converges to). It exists iff gc lies in the convex hull of the grip points (f / W are convex weights with
sum (f_i / W) x_i = gc); otherwise the body tips over. For grip points around gc that is exactly the structure's
safe state S(pi): no angular gap between consecutive grippers exceeds pi (docs/paper.md, definition 1).

The solver is the least-distance program min ||f|| s.t. G f >= h of Lawson & Hanson (Solving Least Squares
Problems, ch. 23), solved with one non-negative least-squares problem (``scipy.optimize.nnls``), with the
equalities written as two inequalities each; then the solution is polished on its support (the least-norm solution
of the equalities restricted to the robots that carry something, exact to rounding) and checked.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.ring import TWO_PI


def supported(points_m: ArrayLike, gc_m: ArrayLike, tol_rad: float = 1e-9) -> bool:
    """True iff gc lies in the convex hull of the points (closed: on an edge counts), i.e. no angular gap between
    consecutive points, seen from gc, exceeds pi (+ ``tol_rad``). A point at gc itself supports it alone."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2) - np.asarray(gc_m, dtype=np.float64)
    if len(p) == 0:
        return False
    r = np.hypot(p[:, 0], p[:, 1])
    if np.any(r <= 1e-12):
        return True
    a = np.sort(np.mod(np.arctan2(p[:, 1], p[:, 0]), TWO_PI))
    gaps = np.diff(np.append(a, a[0] + TWO_PI))
    return bool(gaps.max() <= math.pi + tol_rad)


def vertical_loads(points_m: ArrayLike, gc_m: ArrayLike, weight_n: float) -> NDArray[np.float64] | None:
    """The least-norm non-negative vertical forces (K,) in newtons that hold a body of weight ``weight_n`` N,
    centre of gravity ``gc_m`` (2,), on grip points ``points_m`` (K, 2) metres; None when no such forces exist
    (gc outside the grippers' convex hull: the body tips over).

    The result satisfies sum f = W and sum f (x - gc) = 0 to about 1e-12 W (relative), f >= 0.
    """
    from scipy.optimize import nnls

    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    g = np.asarray(gc_m, dtype=np.float64).reshape(2)
    if not (math.isfinite(weight_n) and weight_n >= 0):
        raise ValueError(f"weight_n must be a finite number of newtons >= 0, got {weight_n!r}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(g))):
        raise ValueError("grip points and gc must be finite numbers of metres")
    k = len(p)
    if k == 0 or not supported(p, g):
        return None
    if weight_n == 0:
        return np.zeros(k)
    rel = p - g
    scale = float(np.hypot(rel[:, 0], rel[:, 1]).max()) or 1.0
    # Unknowns z = f / W; equalities A z = c with A = [1; x/scale; y/scale], c = (1, 0, 0).
    A = np.vstack([np.ones(k), rel[:, 0] / scale, rel[:, 1] / scale])
    c = np.array([1.0, 0.0, 0.0])
    G = np.vstack([A, -A, np.eye(k)])
    h = np.concatenate([c, -c, np.zeros(k)])
    E = np.vstack([G.T, h[None, :]])  # (k + 1, m)
    F = np.zeros(k + 1)
    F[-1] = 1.0
    u, _ = nnls(E, F, maxiter=50 * E.shape[1])
    res = E @ u - F
    if abs(res[-1]) < 1e-14:
        # gc on the hull's boundary: only the grippers on the line through gc and the boundary can carry.
        z = _on_boundary(rel / scale, A, c)
        return None if z is None else z * weight_n
    z = np.maximum(-res[:k] / res[-1], 0.0)
    z = _polish(A, c, z)
    return z * weight_n


def _on_boundary(q: NDArray[np.float64], A: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """Least-norm loads when gc lies on the hull's boundary: on the points collinear with the widest gap's ends."""
    a = np.mod(np.arctan2(q[:, 1], q[:, 0]), TWO_PI)
    order = np.argsort(a)
    gaps = np.diff(np.append(a[order], a[order[0]] + TWO_PI))
    m = int(np.argmax(gaps))
    d = q[order[m]] / np.hypot(*q[order[m]])
    on = np.abs(d[0] * q[:, 1] - d[1] * q[:, 0]) <= 1e-9
    z = np.zeros(len(q))
    zs = np.linalg.lstsq(A[:, on], c, rcond=None)[0]
    if np.all(zs >= -1e-12) and np.allclose(A[:, on] @ zs, c, atol=1e-9, rtol=0):
        z[on] = np.maximum(zs, 0.0)
        return z
    return None


def _polish(A: NDArray[np.float64], c: NDArray[np.float64], z: NDArray[np.float64]) -> NDArray[np.float64]:
    """Re-solve the equalities exactly on the support of z (least-norm there); keep z if that leaves f >= 0."""
    s = z > 1e-12 * max(float(z.max()), 1e-300)
    As = A[:, s]
    zs = np.linalg.lstsq(As, c, rcond=None)[0]  # the least-norm solution of As zs = c (also when rank-deficient)
    if np.all(zs >= -1e-12) and np.allclose(As @ zs, c, atol=1e-12, rtol=0):
        out = np.zeros_like(z)
        out[s] = np.maximum(zs, 0.0)
        return out
    return z
