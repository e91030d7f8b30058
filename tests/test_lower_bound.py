"""Tests for the physical-limit lower bound on the time to reach G(delta).

References used here are independent of the module under test: a closed form on
the circle, a linear program solved by HiGHS, and a grid search for a non-uniform
travel-time map.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import linprog

from swarm_env.lower_bound import Clock, ConstantSpeed, TravelTime, goal_targets, lower_bound_s

TWO_PI = 2.0 * math.pi
TOL_S = 1e-9  # bisection tolerance used throughout, seconds
ROUND = 1e-11  # slack for floating-point rounding, seconds or radians

# No example database: the tests must not write into the working tree.
FAST = settings(max_examples=150, deadline=None, database=None)
MEDIUM = settings(max_examples=60, deadline=None, database=None)
SLOW = settings(max_examples=12, deadline=None, database=None)

angle = st.floats(min_value=-20.0, max_value=20.0, allow_nan=False, allow_infinity=False)
speed = st.floats(min_value=0.05, max_value=5.0)


def angles(min_size: int = 2, max_size: int = 12) -> st.SearchStrategy[list[float]]:
    return st.lists(angle, min_size=min_size, max_size=max_size)


class Wobbly:
    """Non-uniform travel map F(phi) = (phi + eps * sin(phi)) / v, speed varies with angle.

    F' = (1 + eps cos phi) / v > 0 for eps < 1, and F(phi + 2 pi) = F(phi) + 2 pi / v.
    """

    def __init__(self, v_radps: float = 1.0, eps: float = 0.3) -> None:
        self.v = v_radps
        self.eps = eps

    def forward(self, phi_rad):
        phi = np.asarray(phi_rad, dtype=np.float64)
        return (phi + self.eps * np.sin(phi)) / self.v

    def inverse(self, t_s):
        # Solve phi + eps sin(phi) = y (Kepler's equation) by Newton from phi = y: the
        # slope stays in [1 - eps, 1 + eps], so it converges to rounding in a few steps;
        # test_wobbly_reference_map_is_consistent checks the result.
        y = np.asarray(t_s, dtype=np.float64) * self.v
        phi = y.copy()
        for _ in range(8):
            phi = phi - (phi + self.eps * np.sin(phi) - y) / (1.0 + self.eps * np.cos(phi))
        return phi

    @property
    def max_rate_spr(self) -> float:
        """Largest F', seconds per radian: the Lipschitz constant of travel time."""
        return (1.0 + self.eps) / self.v


def sorted_mod(theta) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    p = np.mod(np.asarray(theta, dtype=np.float64), TWO_PI)
    order = np.argsort(p, kind="stable")
    return p[order], order


def closed_form_s(theta, v: float) -> float:
    """delta = 0, s = 0 on the circle: half the spread of p_i - 2 pi i / n, over v."""
    p, _ = sorted_mod(theta)
    d = p - TWO_PI * np.arange(p.size) / p.size
    return 0.5 * float(d.max() - d.min()) / v


def lp_reference_s(theta, v: float, delta: float, s: float) -> float:
    """Minimum time on the circle as an LP over (q_1..q_n, t), solved by HiGHS."""
    p, _ = sorted_mod(theta)
    n = p.size
    g = TWO_PI / n + delta
    rows, rhs = [], []

    def row(coef: dict[int, float], bound: float) -> None:
        r = np.zeros(n + 1)
        for k, c in coef.items():
            r[k] += c
        rows.append(r)
        rhs.append(bound)

    for i in range(n - 1):
        row({i: 1.0, i + 1: -1.0}, -s)  # q_{i+1} - q_i >= s
        row({i + 1: 1.0, i: -1.0}, g)  # q_{i+1} - q_i <= g
    row({n - 1: 1.0, 0: -1.0}, TWO_PI - s)  # q_1 + 2 pi - q_n >= s
    row({0: 1.0, n - 1: -1.0}, g - TWO_PI)  # q_1 + 2 pi - q_n <= g
    for i in range(n):
        row({i: 1.0, n: -v}, p[i])  # q_i - p_i <= v t
        row({i: -1.0, n: -v}, -p[i])  # p_i - q_i <= v t
    cost = np.zeros(n + 1)
    cost[n] = 1.0
    bounds = [(None, None)] * n + [(0.0, None)]
    res = linprog(cost, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    assert res.status == 0, res.message
    return float(res.fun)


def assert_valid_goal(theta, q, t_s: float, travel, delta: float, s: float) -> None:
    """q keeps the cyclic order of theta, has gaps in [s, 2pi/n + delta], reachable in t_s."""
    theta = np.asarray(theta, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    assert q.shape == theta.shape
    assert np.all(np.isfinite(q))
    n = theta.size
    g = TWO_PI / n + delta
    p, order = sorted_mod(theta)
    x = p + (q - theta)[order]  # final positions as lifts of the sorted start angles
    gaps = np.diff(x, append=x[0] + TWO_PI)
    tol_rad = 1e-9
    assert np.all(gaps >= s - tol_rad), f"separation/order broken: min gap {gaps.min()} < {s}"
    assert np.all(gaps <= g + tol_rad), f"not in G: max gap {gaps.max()} > {g}"
    tmap = ConstantSpeed(travel) if isinstance(travel, float) else travel
    times = np.abs(tmap.forward(q) - tmap.forward(theta))
    assert np.all(times <= t_s + TOL_S), f"robot needs {times.max()} s > T = {t_s} s"


# --------------------------------------------------------------------------------------
# Exactness against independent references
# --------------------------------------------------------------------------------------


@FAST
@given(theta=angles(), v=speed)
def test_circle_delta0_matches_closed_form(theta: list[float], v: float) -> None:
    """With delta = 0 and s = 0 every gap must be exactly 2 pi / n, so q_i = c + 2 pi i / n.

    The best c is the mid-range of d_i = p_i - 2 pi i / n, giving T v = (max d - min d) / 2.
    Which robot is labelled first does not matter: relabelling from robot k uses the
    lifts p_k, ..., p_n, p_1 + 2 pi, ..., p_{k-1} + 2 pi, and every d_i becomes
    d_i + 2 pi k / n (for j >= k: p_j - 2 pi (j - k) / n; for j < k:
    p_j + 2 pi - 2 pi (n - k + j) / n), the same shift for all robots, so the spread
    and the closed form are unchanged.
    """
    expected = closed_form_s(theta, v)
    got = lower_bound_s(theta, delta_rad=0.0, travel=v, tol_s=TOL_S)
    assert expected - TOL_S - ROUND <= got <= expected + ROUND


@FAST
@given(theta=angles(), v=speed, k=st.integers(min_value=0, max_value=11))
def test_closed_form_does_not_depend_on_first_robot(theta: list[float], v: float, k: int) -> None:
    """The relabelling argument of the closed-form test, checked numerically."""
    p, _ = sorted_mod(theta)
    n = p.size
    k %= n
    lifted = np.concatenate([p[k:], p[:k] + TWO_PI])
    d = lifted - TWO_PI * np.arange(n) / n
    assert 0.5 * (d.max() - d.min()) / v == pytest.approx(closed_form_s(theta, v), abs=ROUND)


@MEDIUM
@given(
    theta=angles(max_size=9),
    v=st.floats(min_value=0.1, max_value=3.0),
    delta_frac=st.floats(min_value=0.0, max_value=1.5),
    sep_frac=st.floats(min_value=0.0, max_value=1.0),
)
def test_circle_matches_linprog(theta: list[float], v: float, delta_frac: float, sep_frac: float) -> None:
    """Random delta >= 0 and s in [0, 2 pi / n] against the LP solved by HiGHS."""
    n = len(theta)
    delta = delta_frac * TWO_PI / n
    s = sep_frac * TWO_PI / n
    expected = lp_reference_s(theta, v, delta, s)
    got = lower_bound_s(theta, delta_rad=delta, travel=v, min_sep_rad=s, tol_s=TOL_S)
    assert got == pytest.approx(expected, abs=1e-6 * (1.0 + expected))
    t_s, q = goal_targets(theta, delta_rad=delta, travel=v, min_sep_rad=s, tol_s=TOL_S)
    assert 0.0 <= t_s - got <= TOL_S + ROUND
    assert_valid_goal(theta, q, t_s, v, delta, s)


@MEDIUM
@given(theta=angles(), v=speed, delta=st.floats(min_value=0.0, max_value=2.0))
def test_full_separation_forces_even_spacing(theta: list[float], v: float, delta: float) -> None:
    """s = 2 pi / n leaves only evenly spaced goals, whatever delta: the closed form holds."""
    n = len(theta)
    got = lower_bound_s(theta, delta_rad=delta, travel=v, min_sep_rad=TWO_PI / n)
    expected = closed_form_s(theta, v)
    assert expected - TOL_S - ROUND <= got <= expected + ROUND


def brute_force_s(theta, tmap: Wobbly, delta: float, s: float, n_q1: int, n_d: int) -> tuple[float, float]:
    """Grid search for n = 2 or 3; returns (best time found, its worst-case grid error).

    Grid over q_1 (and over d = q_2 - q_1 for n = 3) with the last robot placed exactly
    (clipped to its feasible interval, nearest its start). Every grid point is feasible,
    so the best value is >= the optimum; travel time is Lipschitz in the grid variables
    with constant max F', which bounds how far above the optimum it can be.
    """
    p, _ = sorted_mod(theta)
    n = p.size
    g = TWO_PI / n + delta
    f = tmap.forward
    fp = f(p)
    # An explicit feasible configuration (even spacing from robot 1) bounds the optimum,
    # so every optimal q_1 lies in the window robot 1 reaches within that time.
    t_ub = float(np.max(np.abs(f(p[0] + TWO_PI * np.arange(n) / n) - fp)))
    q1 = np.linspace(tmap.inverse(fp[0] - t_ub), tmap.inverse(fp[0] + t_ub), n_q1)
    h1 = float(q1[1] - q1[0])
    if n == 2:
        q2 = np.clip(p[1], q1 + max(s, TWO_PI - g), q1 + min(g, TWO_PI - s))
        t = np.maximum(np.abs(f(q1) - fp[0]), np.abs(f(q2) - fp[1]))
        return float(t.min()), tmap.max_rate_spr * h1 / 2
    assert n == 3
    d_lo, d_hi = max(s, TWO_PI - 2 * g), min(g, TWO_PI - 2 * s)
    d = np.linspace(d_lo, d_hi, n_d)
    hd = float(d[1] - d[0])
    q1g, dg = np.meshgrid(q1, d, indexing="ij")
    q2 = q1g + dg
    q3 = np.clip(p[2], np.maximum(q2 + s, q1g + TWO_PI - g), np.minimum(q2 + g, q1g + TWO_PI - s))
    t = np.maximum(np.abs(f(q1g) - fp[0]), np.abs(f(q2) - fp[1]))
    t = np.maximum(t, np.abs(f(q3) - fp[2]))
    return float(t.min()), tmap.max_rate_spr * (h1 + hd) / 2


@SLOW
@given(
    theta=angles(min_size=2, max_size=3),
    v=st.floats(min_value=0.5, max_value=2.0),
    delta_frac=st.floats(min_value=0.0, max_value=0.8),
    sep_frac=st.floats(min_value=0.0, max_value=0.9),
)
def test_non_uniform_map_matches_brute_force(
    theta: list[float], v: float, delta_frac: float, sep_frac: float
) -> None:
    """The bound never exceeds an achievable time, and is within the grid's error of it."""
    n = len(theta)
    delta, s = delta_frac * TWO_PI / n, sep_frac * TWO_PI / n
    tmap = Wobbly(v)
    sizes = (20001, 1) if n == 2 else (1201, 601)
    brute, grid_err = brute_force_s(theta, tmap, delta, s, *sizes)
    got = lower_bound_s(theta, delta_rad=delta, travel=tmap, min_sep_rad=s, tol_s=TOL_S)
    assert got <= brute + ROUND  # a lower bound: never above a feasible time
    assert brute - got <= grid_err + TOL_S + ROUND  # and tight
    t_s, q = goal_targets(theta, delta_rad=delta, travel=tmap, min_sep_rad=s, tol_s=TOL_S)
    assert 0.0 <= t_s - got <= TOL_S + ROUND
    assert_valid_goal(theta, q, t_s, tmap, delta, s)


def test_wobbly_reference_map_is_consistent() -> None:
    """The test's own map: inverse really inverts forward, and F has period 2 pi / v."""
    tmap = Wobbly(0.7)
    t = np.linspace(-30.0, 30.0, 1001)
    np.testing.assert_allclose(tmap.forward(tmap.inverse(t)), t, rtol=0, atol=1e-12)
    phi = np.linspace(-10.0, 10.0, 101)
    np.testing.assert_allclose(tmap.forward(phi + TWO_PI) - tmap.forward(phi), TWO_PI / 0.7, atol=1e-12)
    assert isinstance(tmap, TravelTime)


# --------------------------------------------------------------------------------------
# goal_targets gives a usable goal configuration
# --------------------------------------------------------------------------------------


@MEDIUM
@given(
    theta=angles(max_size=40),
    v=speed,
    delta=st.floats(min_value=0.0, max_value=1.0),
    sep_frac=st.floats(min_value=0.0, max_value=1.0),
)
def test_goal_targets_are_in_goal_ordered_and_reachable(
    theta: list[float], v: float, delta: float, sep_frac: float
) -> None:
    s = sep_frac * TWO_PI / len(theta)
    t_s, q = goal_targets(theta, delta_rad=delta, travel=v, min_sep_rad=s)
    assert_valid_goal(theta, q, t_s, float(v), delta, s)
    lb = lower_bound_s(theta, delta_rad=delta, travel=v, min_sep_rad=s)
    assert 0.0 <= t_s - lb <= TOL_S + ROUND


def test_goal_targets_large_n() -> None:
    rng = np.random.default_rng(7)
    theta = rng.uniform(-10.0, 10.0, 1000)
    for s in (0.0, 0.5 * TWO_PI / 1000, TWO_PI / 1000):
        t_s, q = goal_targets(theta, delta_rad=0.001, travel=0.1, min_sep_rad=s)
        assert_valid_goal(theta, q, t_s, 0.1, 0.001, s)
    t_s, q = goal_targets(theta, delta_rad=0.001, travel=Wobbly(0.1), min_sep_rad=0.001)
    assert_valid_goal(theta, q, t_s, Wobbly(0.1), 0.001, 0.001)


def test_targets_are_relative_to_each_input_angle() -> None:
    """Adding 2 pi k to one input angle is the same robot: T is unchanged, its q moves by 2 pi k."""
    theta = np.array([0.1, 0.2, 0.35, 4.0])
    shifted = theta.copy()
    shifted[2] += 3 * TWO_PI
    tmap = Wobbly(0.4)
    t1, q1 = goal_targets(theta, delta_rad=0.05, travel=tmap, min_sep_rad=0.02)
    t2, q2 = goal_targets(shifted, delta_rad=0.05, travel=tmap, min_sep_rad=0.02)
    assert t2 == pytest.approx(t1, abs=1e-12)
    np.testing.assert_allclose(q2 - q1, shifted - theta, atol=1e-9)


def test_oracle_hint_known_answer() -> None:
    """Two robots together at 0 on a unit-speed circle: each moves pi/2 apart, T = pi/2."""
    t_s, q = goal_targets([0.0, 0.0], delta_rad=0.0, travel=1.0)
    assert t_s == pytest.approx(math.pi / 2, abs=TOL_S)
    assert sorted(q) == pytest.approx([-math.pi / 2, math.pi / 2], abs=1e-8)


# --------------------------------------------------------------------------------------
# Trivial cases and invariances
# --------------------------------------------------------------------------------------


@FAST
@given(
    n=st.integers(min_value=2, max_value=30),
    delta=st.floats(min_value=1e-3, max_value=1.0),
    offset=angle,
    jitter=st.lists(st.floats(min_value=-0.49, max_value=0.49), min_size=30, max_size=30),
    v=speed,
)
def test_already_in_goal_gives_zero(
    n: int, delta: float, offset: float, jitter: list[float], v: float
) -> None:
    """Moving evenly spaced robots by less than delta/2 each keeps every gap <= 2 pi/n + delta."""
    theta = offset + TWO_PI * np.arange(n) / n + delta * np.asarray(jitter[:n])
    theta = theta[::-1].copy()  # any input order
    assert lower_bound_s(theta, delta_rad=delta, travel=v) == 0.0
    t_s, q = goal_targets(theta, delta_rad=delta, travel=v)
    assert t_s == 0.0
    np.testing.assert_array_equal(q, theta)
    assert q is not theta


@FAST
@given(theta=angle, v=speed, delta=st.floats(min_value=0.0, max_value=3.0))
def test_single_robot_gives_zero(theta: float, v: float, delta: float) -> None:
    assert lower_bound_s([theta], delta_rad=delta, travel=v) == 0.0
    assert lower_bound_s([theta], delta_rad=delta, travel=v, min_sep_rad=TWO_PI) == 0.0
    t_s, q = goal_targets([theta], delta_rad=delta, travel=Wobbly())
    assert t_s == 0.0
    np.testing.assert_array_equal(q, [theta])


def test_in_goal_but_too_close_must_still_move() -> None:
    """Being in G is not enough when a gap is below the minimum separation."""
    theta = [0.0, 0.01, math.pi]
    assert lower_bound_s(theta, delta_rad=10.0, travel=1.0) == 0.0
    t_s, q = goal_targets(theta, delta_rad=10.0, travel=1.0, min_sep_rad=0.1)
    assert t_s == pytest.approx(0.045, abs=TOL_S)  # both close robots move 0.045 rad apart
    assert_valid_goal(theta, q, t_s, 1.0, 10.0, 0.1)


@FAST
@given(
    theta=angles(),
    rot=angle,
    v=speed,
    delta=st.floats(min_value=0.0, max_value=1.0),
    sep_frac=st.floats(min_value=0.0, max_value=1.0),
)
def test_rotation_invariant_on_circle(
    theta: list[float], rot: float, v: float, delta: float, sep_frac: float
) -> None:
    """Rotating every robot by the same angle changes nothing on the circle (labels may rotate)."""
    s = sep_frac * TWO_PI / len(theta)
    kw = {"delta_rad": delta, "travel": v, "min_sep_rad": s}
    t0 = lower_bound_s(theta, **kw)
    t1 = lower_bound_s(np.asarray(theta) + rot, **kw)
    assert t1 == pytest.approx(t0, abs=TOL_S + 1e-10)


@FAST
@given(
    theta=angles(max_size=15),
    data=st.data(),
    delta=st.floats(min_value=0.0, max_value=1.0),
    sep_frac=st.floats(min_value=0.0, max_value=1.0),
)
def test_permutation_invariant_and_q_follows_input(
    theta: list[float], data: st.DataObject, delta: float, sep_frac: float
) -> None:
    p = np.sort(np.mod(theta, TWO_PI))
    assume(np.all(np.diff(p) > 1e-9))  # ties make robot identities interchangeable
    perm = np.asarray(data.draw(st.permutations(range(len(theta)))))
    s = sep_frac * TWO_PI / len(theta)
    tmap = Wobbly(0.8)
    kw = {"delta_rad": delta, "travel": tmap, "min_sep_rad": s}
    theta_arr = np.asarray(theta)
    t0, q0 = goal_targets(theta_arr, **kw)
    t1, q1 = goal_targets(theta_arr[perm], **kw)
    assert t1 == t0
    np.testing.assert_allclose(q1, q0[perm], rtol=0, atol=1e-12)
    assert lower_bound_s(theta_arr[perm], **kw) == lower_bound_s(theta_arr, **kw)


@FAST
@given(
    theta=angles(),
    v=speed,
    d1=st.floats(min_value=0.0, max_value=1.5),
    d2=st.floats(min_value=0.0, max_value=1.5),
    sep_frac=st.floats(min_value=0.0, max_value=1.0),
)
def test_larger_delta_never_larger_time(
    theta: list[float], v: float, d1: float, d2: float, sep_frac: float
) -> None:
    small, large = sorted((d1, d2))
    s = sep_frac * TWO_PI / len(theta)
    t_small = lower_bound_s(theta, delta_rad=small, travel=v, min_sep_rad=s)
    t_large = lower_bound_s(theta, delta_rad=large, travel=v, min_sep_rad=s)
    assert t_large <= t_small + TOL_S + ROUND


@FAST
@given(theta=angles(), v=speed, delta=st.floats(min_value=0.0, max_value=1.0))
def test_float_speed_is_constant_speed_map(theta: list[float], v: float, delta: float) -> None:
    a = lower_bound_s(theta, delta_rad=delta, travel=v)
    b = lower_bound_s(theta, delta_rad=delta, travel=ConstantSpeed(v))
    assert a == b


def test_constant_speed_map() -> None:
    tmap = ConstantSpeed(0.1)
    assert isinstance(tmap, TravelTime)
    np.testing.assert_allclose(tmap.forward([0.0, math.pi, -TWO_PI]), [0.0, 10 * math.pi, -20 * math.pi])
    np.testing.assert_allclose(tmap.inverse(tmap.forward([0.3, -7.0])), [0.3, -7.0])


def test_paper_scale_bound_is_below_algorithm_i_bound() -> None:
    """Table 1 circle (tau = 0.1 rad/s): no configuration needs more than pi / tau = 31.4 s."""
    rng = np.random.default_rng(3)
    for n in (2, 5, 20, 39):
        for _ in range(20):
            theta = rng.uniform(0.0, TWO_PI, n)
            assert lower_bound_s(theta, delta_rad=0.0, travel=0.1) <= math.pi / 0.1


# --------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"angles_rad": []}, "empty"),
        ({"angles_rad": [0.0, math.nan]}, r"finite.*\[1\]"),
        ({"angles_rad": [0.0, math.inf]}, "finite"),
        ({"angles_rad": [[0.0, 1.0]]}, "1-D"),
        ({"delta_rad": -0.1}, "delta_rad must be a finite number >= 0 \\(radians\\).*use 0 for the exact goal"),
        ({"delta_rad": math.nan}, "delta_rad must be a finite"),
        ({"min_sep_rad": -0.1}, "min_sep_rad must be a finite number >= 0"),
        ({"min_sep_rad": 2.2}, r"infeasible.*min_sep_rad <= 2\*pi/n"),
        ({"travel": 0.0}, "v_radps must be a finite number > 0 \\(rad/s\\)"),
        ({"travel": -1.0}, "> 0"),
        ({"travel": math.inf}, "finite"),
        ({"tol_s": 0.0}, "tol_s must be a finite number > 0"),
        ({"tol_s": math.nan}, "tol_s must be a finite"),
    ],
)
@pytest.mark.parametrize("func", [lower_bound_s, goal_targets])
def test_bad_input_raises_helpful_value_error(func, kwargs: dict, match: str) -> None:
    args = {"angles_rad": [0.0, 1.0, 2.0], "delta_rad": 0.1, "travel": 1.0} | kwargs
    angles_rad = args.pop("angles_rad")
    with pytest.raises(ValueError, match=match):
        func(angles_rad, **args)


def test_travel_of_wrong_type_raises_type_error() -> None:
    with pytest.raises(TypeError, match="forward.*inverse"):
        lower_bound_s([0.0, 1.0], delta_rad=0.1, travel="fast")


def test_constant_speed_rejects_bad_speed() -> None:
    for bad in (0.0, -2.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="rad/s"):
            ConstantSpeed(bad)


def test_exact_full_separation_is_accepted() -> None:
    """s = 2 pi / n is feasible (all gaps equal); rounding in n * s must not reject it."""
    for n in (3, 7, 10, 1000):
        theta = np.linspace(0.0, 1.0, n)
        t_s, q = goal_targets(theta, delta_rad=0.0, travel=1.0, min_sep_rad=TWO_PI / n)
        assert_valid_goal(theta, q, t_s, 1.0, 0.0, TWO_PI / n)


# --------------------------------------------------------------------------------------
# The planning clock: start delays and the acceleration ramp
# --------------------------------------------------------------------------------------


def ramp_reach_rad(moving_ticks: int, dt: float, accel: float | None, top: float) -> float:
    """Farthest a robot gets in ``moving_ticks`` ticks from rest, by stepping its speed tick by tick."""
    speed, pos = 0.0, 0.0
    for _ in range(moving_ticks):
        speed = top if accel is None else min(speed + accel * dt, top)
        pos += speed * dt
    return pos


def lp_feasible(a: NDArray[np.float64], b: NDArray[np.float64], g: float, s: float) -> bool:
    """Is there q with a <= q <= b (sorted robots) and every cyclic gap in [s, g]? (HiGHS)"""
    n = a.size
    rows, rhs = [], []
    for i in range(n - 1):
        r = np.zeros(n)
        r[i], r[i + 1] = 1.0, -1.0
        rows.append(r.copy())
        rhs.append(-s)  # q_{i+1} - q_i >= s
        rows.append(-r)
        rhs.append(g)  # q_{i+1} - q_i <= g
    r = np.zeros(n)
    r[n - 1], r[0] = 1.0, -1.0
    rows.append(r.copy())
    rhs.append(TWO_PI - s)  # q_1 + 2 pi - q_n >= s
    rows.append(-r)
    rhs.append(g - TWO_PI)  # q_1 + 2 pi - q_n <= g
    res = linprog(np.zeros(n), A_ub=np.array(rows), b_ub=np.array(rhs), bounds=list(zip(a, b)), method="highs")
    return res.status == 0


def euler_reach_rad(p: float, moving_ticks: int, dt: float, accel: float | None, top: float, cap, sign: float):
    """Where a robot starting at rest at p gets in ``moving_ticks`` ticks at full command, one Euler step at a
    time: speed ramps towards top, then is capped at cap(start-of-tick angle)."""
    x, speed = p, 0.0
    for _ in range(moving_ticks):
        speed = min(top if accel is None else speed + accel * dt, top, float(cap(np.mod(x, TWO_PI))))
        x += sign * speed * dt
    return x


def lp_least_tick(theta, tmap, start, delta, s, dt, accel=None, top=None, cap=None) -> int:
    """Scan K = 0, 1, ... for the first tick at which HiGHS finds a goal configuration in reach (the reach from
    the travel map, or, with ``cap``, from Euler steps)."""
    p, order = sorted_mod(theta)
    c = np.asarray(start)[order]
    g = TWO_PI / p.size + delta + 1e-9  # the core's goal tolerance
    fp = tmap.forward(p)
    for k in range(0, 100000):
        m = np.maximum(k - c, 0)
        if cap is not None:
            a = np.array([euler_reach_rad(pi, int(mi), dt, accel, top, cap, -1.0) for pi, mi in zip(p, m)])
            b = np.array([euler_reach_rad(pi, int(mi), dt, accel, top, cap, 1.0) for pi, mi in zip(p, m)])
        else:
            a = np.minimum(tmap.inverse(fp - m * dt), p)
            b = np.maximum(tmap.inverse(fp + m * dt), p)
            if accel is not None:
                reach = np.array([ramp_reach_rad(int(mi), dt, accel, top) for mi in m])
                a, b = np.maximum(a, p - reach), np.minimum(b, p + reach)
        if lp_feasible(a, b, g, s):
            return k
    raise AssertionError("no feasible tick")


clock_case = {
    "theta": angles(min_size=2, max_size=8),
    # No separations or slacks of a few ulps: HiGHS accepts those within its feasibility tolerance.
    "delta_frac": st.one_of(st.just(0.0), st.floats(min_value=1e-4, max_value=0.8)),
    "sep_frac": st.one_of(st.just(0.0), st.floats(min_value=1e-4, max_value=0.9)),
    "starts": st.lists(st.integers(0, 7), min_size=8, max_size=8),
    "accel": st.one_of(st.none(), st.floats(min_value=0.5, max_value=20.0)),
}


@MEDIUM
@given(**clock_case, model=st.sampled_from(["circle", "wobbly-map", "wobbly-euler"]))
def test_clock_aware_bound_matches_linprog_with_start_delays(theta, delta_frac, sep_frac, starts, accel, model):
    """The least tick agrees with an LP scan (HiGHS) over ticks, for delayed starts and an acceleration ramp,
    on the circle, on a non-uniform travel map and with a speed cap applied per Euler step."""
    n = len(theta)
    delta, s, dt, top = delta_frac * TWO_PI / n, sep_frac * TWO_PI / n, 0.1, 1.0
    tmap = ConstantSpeed(top) if model == "circle" else Wobbly(top)
    start = np.array(starts[:n])

    def cap(phi):  # the wobbly map's local speed, rad/s, applied at the start of each tick
        return top / (1.0 + 0.3 * np.cos(phi))

    euler = model == "wobbly-euler"
    clock = Clock(dt, start, accel_radps2=accel, top_speed_radps=top if (accel or euler) else None,
                  speed_limit_radps=cap if euler else None)
    got = lower_bound_s(theta, delta_rad=delta, travel=tmap, min_sep_rad=s, clock=clock)
    want = lp_least_tick(theta, tmap, start, delta, s, dt, accel, top, cap if euler else None)
    assert got == pytest.approx(want * dt, abs=1e-12)
    t_s, q = goal_targets(theta, delta_rad=delta, travel=tmap, min_sep_rad=s, clock=clock)
    assert t_s == got
    # Every robot reaches its target in the ticks it has (and with the ramp, within its reach).
    k = round(t_s / dt)
    moving = np.maximum(k - start, 0)
    th = np.asarray(theta)
    if euler:
        p0 = np.mod(th, TWO_PI)
        lo = np.array([euler_reach_rad(x, int(m), dt, accel, top, cap, -1.0) for x, m in zip(p0, moving)])
        hi = np.array([euler_reach_rad(x, int(m), dt, accel, top, cap, 1.0) for x, m in zip(p0, moving)])
        assert np.all(p0 + (q - th) >= lo - 1e-9) and np.all(p0 + (q - th) <= hi + 1e-9)
        return
    assert np.all(np.abs(tmap.forward(q) - tmap.forward(th)) <= moving * dt + 1e-9)
    if accel is not None:
        reach = np.array([ramp_reach_rad(int(m), dt, accel, top) for m in moving])
        assert np.all(np.abs(q - th) <= reach + 1e-9)


@MEDIUM
@given(**clock_case)
def test_clock_aware_bound_is_at_least_the_clock_free_one(theta, delta_frac, sep_frac, starts, accel):
    """Delays and the ramp only shrink what a robot reaches: the clock-aware bound is never below the clock-free
    one (less a tick of rounding to tick ends and the goal tolerance), and without delays or a ramp it is the
    clock-free bound rounded up to a tick."""
    n = len(theta)
    delta, s, dt = delta_frac * TWO_PI / n, sep_frac * TWO_PI / n, 0.1
    free = lower_bound_s(theta, delta_rad=delta, travel=1.0, min_sep_rad=s)
    aware = lower_bound_s(theta, delta_rad=delta, travel=1.0, min_sep_rad=s,
                          clock=Clock(dt, np.array(starts[:n]), accel, 1.0 if accel else None))
    zero = lower_bound_s(theta, delta_rad=delta, travel=1.0, min_sep_rad=s, clock=Clock(dt, np.zeros(n, int)))
    assert aware >= zero - 1e-12
    # The goal tolerance (1e-9 rad) can save at most a tick at a knife edge.
    assert zero - dt - 1e-9 <= free <= zero + 1e-9


def brute_force_ticks(theta, tmap, start, delta, s, dt, n_grid: int) -> int:
    """Grid search for n = 2: the least tick by which some grid goal configuration is reached, robot by robot
    (a robot that stays put needs no tick at all). Every grid point is a goal configuration, so the result is
    at least the optimum."""
    p, order = sorted_mod(theta)
    c = np.asarray(start)[order]
    g = TWO_PI / 2 + delta
    t_ub = TWO_PI / tmap.v + dt * (c.max() + 1)
    lo_d, hi_d = max(s, TWO_PI - g), min(g, TWO_PI - s)  # the range of q2 - q1
    # The grid, plus the points where one robot need not move at all (q1 = p1, or q2 = p2 at either end).
    q1 = np.concatenate([np.linspace(tmap.inverse(tmap.forward(p[0]) - t_ub),
                                     tmap.inverse(tmap.forward(p[0]) + t_ub), n_grid),
                         [p[0], p[1] - lo_d, p[1] - hi_d]])
    q2 = np.clip(p[1], q1 + lo_d, q1 + hi_d)
    best = 10**9
    for qa, qb in zip(q1, q2):
        ticks = 0
        for i, q in ((0, qa), (1, qb)):
            if abs(q - p[i]) > 1e-12:
                ticks = max(ticks, int(c[i]) + math.ceil(abs(tmap.forward(q) - tmap.forward(p[i])) / dt - 1e-9))
        best = min(best, ticks)
    return best


@SLOW
@given(theta=angles(min_size=2, max_size=2), delta_frac=st.floats(0.0, 0.8), sep_frac=st.floats(0.0, 0.9),
       starts=st.lists(st.integers(0, 7), min_size=2, max_size=2))
def test_clock_aware_bound_never_exceeds_a_brute_force_schedule(theta, delta_frac, sep_frac, starts):
    """On a non-uniform map, no grid goal configuration is reachable before the bound's tick, and the best one
    is at most a tick later (the grid's resolution)."""
    delta, s, dt = delta_frac * math.pi, sep_frac * math.pi, 0.1
    tmap = Wobbly(1.0)
    got = lower_bound_s(theta, delta_rad=delta, travel=tmap, min_sep_rad=s, clock=Clock(dt, np.array(starts)))
    brute = brute_force_ticks(theta, tmap, starts, delta, s, dt, 4001)
    assert got <= brute * dt + 1e-12
    assert brute * dt - got <= dt + 1e-12


def test_start_delay_of_the_critical_robot_adds_to_the_bound() -> None:
    """Two robots side by side must spread to opposite sides: each moves (pi - 0.2) / 2; the one that starts
    3 ticks late sets the time, and so do the ticks the ramp needs (known answers)."""
    theta = [0.0, 0.2]
    dt, v = 0.1, 1.0
    need = (math.pi - 0.2) / 2  # each robot's share, radians
    free = lower_bound_s(theta, delta_rad=0.0, travel=v)
    assert free == pytest.approx(need / v, abs=1e-8)
    late = lower_bound_s(theta, delta_rad=0.0, travel=v, clock=Clock(dt, np.array([0, 3])))
    # The early robot may take more than its share, so the answer is the least K with
    # K*dt*v + (K-3)*dt*v >= pi - 0.2.
    assert late == pytest.approx(math.ceil(((math.pi - 0.2) / (v * dt) + 3) / 2) * dt, abs=1e-12)
    ramp = lower_bound_s(theta, delta_rad=0.0, travel=v, clock=Clock(dt, np.array([0, 0]), 2.0, v))
    k = next(k for k in range(1, 100) if 2 * ramp_reach_rad(k, dt, 2.0, v) >= math.pi - 0.2 - 2e-9)
    assert ramp == pytest.approx(k * dt, abs=1e-12)


def test_goal_targets_keep_the_wider_separation_where_it_costs_nothing() -> None:
    rng = np.random.default_rng(3)
    n, dt = 40, 0.1
    theta = rng.uniform(0, TWO_PI, n)
    clock = Clock(dt, rng.integers(0, 5, n))
    base = lower_bound_s(theta, delta_rad=0.05, travel=0.1, min_sep_rad=0.01, clock=clock)
    for wide in (0.01, 0.03, 0.2):
        t_s, q = goal_targets(theta, delta_rad=0.05, travel=0.1, min_sep_rad=0.01, clock=clock, target_sep_rad=wide)
        assert t_s == base
        p, order = sorted_mod(theta)
        x = p + (q - theta)[order]
        gaps = np.diff(x, append=x[0] + TWO_PI)
        assert gaps.min() >= 0.01 - 1e-9
        if wide == 0.03:
            assert gaps.min() > 0.01 + 1e-6  # room was left: it widened
    with pytest.raises(ValueError, match="target_sep_rad"):
        goal_targets(theta, delta_rad=0.05, travel=0.1, min_sep_rad=0.01, clock=clock, target_sep_rad=0.001)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"tick_s": 0.0}, "tick_s must be a finite number > 0 \\(seconds\\)"),
        ({"start_ticks": np.array([-1, 0, 0])}, "start_ticks"),
        ({"start_ticks": np.array([0.5, 0, 0])}, "start_ticks"),
        ({"start_ticks": np.array([0, 0])}, "entries for 3 robots"),
        ({"accel_radps2": 1.0}, "top_speed_radps"),
        ({"accel_radps2": -1.0, "top_speed_radps": 1.0}, "> 0"),
    ],
)
def test_bad_clock_raises_helpful_value_error(kwargs, match) -> None:
    args = {"tick_s": 0.1, "start_ticks": np.zeros(3, int)} | kwargs
    with pytest.raises(ValueError, match=match):
        lower_bound_s([0.0, 0.1, 0.2], delta_rad=0.0, travel=1.0, clock=Clock(**args))


def lp_feasible_ring(x0: NDArray[np.float64], live: NDArray[np.bool_], a, b, g: float, s: float) -> bool:
    """HiGHS on the full ring (robots and obstacles, sorted start angles x0): every neighbour pair keeps s,
    obstacles stay put, every gap between consecutive *live* robots is at most g."""
    n = x0.size
    live_idx = np.flatnonzero(live)
    rows, rhs = [], []

    def row(i: int, j: int, lift: float, lo: float | None, hi: float | None) -> None:
        # lo <= q_j + lift - q_i <= hi
        r = np.zeros(n)
        r[j] += 1.0
        r[i] -= 1.0
        if lo is not None:
            rows.append(-r)
            rhs.append(lift - lo)
        if hi is not None:
            rows.append(r.copy())
            rhs.append(hi - lift)

    for i in range(n):
        j = (i + 1) % n
        row(i, j, TWO_PI if j == 0 else 0.0, s, None)
    for k, i in enumerate(live_idx):
        j = live_idx[(k + 1) % live_idx.size]
        row(i, j, TWO_PI if j <= i else 0.0, None, g)
    bounds = []
    it = iter(zip(a, b))
    for i in range(n):
        bounds.append(next(it) if live[i] else (x0[i], x0[i]))
    res = linprog(np.zeros(n), A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    return res.status == 0


@MEDIUM
@given(
    theta=angles(min_size=2, max_size=6),
    n_obs=st.integers(1, 3),
    delta_frac=st.floats(min_value=0.2, max_value=1.5),
    sep_frac=st.one_of(st.just(0.0), st.floats(min_value=1e-3, max_value=0.3)),
    starts=st.lists(st.integers(0, 5), min_size=9, max_size=9),
)
def test_stuck_robots_are_obstacles_never_passed(theta, n_obs, delta_frac, sep_frac, starts):
    """With immovable robots in the ring, the least tick agrees with an LP over the whole ring (HiGHS) in which
    the obstacles keep their place and only the movable robots' gaps count for the goal."""
    rng = np.random.default_rng(len(theta) * 7 + n_obs)
    n = len(theta)
    delta, s, dt, v = delta_frac * TWO_PI / n, sep_frac * TWO_PI / (n + n_obs), 0.1, 1.0
    obstacles = rng.uniform(0, TWO_PI, n_obs)
    every = np.concatenate([np.mod(theta, TWO_PI), obstacles])
    srt = np.sort(every)
    assume(np.all(np.diff(srt, append=srt[0] + TWO_PI) >= s + 1e-6))  # the start keeps the separation
    start = np.array(starts[:n])
    clock = Clock(dt, start)
    got = lower_bound_s(theta, delta_rad=delta, travel=v, min_sep_rad=s, clock=clock, obstacles_rad=obstacles)
    order = np.argsort(every, kind="stable")
    x0 = every[order]
    live = order < n
    c_sorted = start[order[live]]
    want = math.inf
    for k in range(0, 400):
        m = np.maximum(k - c_sorted, 0)
        p = x0[live]
        if lp_feasible_ring(x0, live, p - m * dt * v, p + m * dt * v, TWO_PI / n + delta + 1e-9, s):
            want = k * dt
            break
    if math.isinf(want):
        # No feasible tick in 400: the bound must say the goal cannot be reached (or is that far).
        assert got > 399 * dt
    else:
        assert got == pytest.approx(want, abs=1e-12)


def test_a_robot_that_cannot_move_yet_does_not_round_a_feasible_tick_away():
    """Found by the obstacle property test: a robot whose reachable interval is a point (it plans only at tick 1)
    made the sweep's subtract-and-add-back of (i-1) g round B_i an ulp below A_i, and the bound came out a tick
    late (0.2 s, while an LP and the hand solution below reach G at 0.1 s)."""
    theta = np.array([0.0, 1.0, 2.0, 3.85, 0.9])
    delta = 0.875 * TWO_PI / 5
    clock = Clock(0.1, np.array([0, 0, 0, 0, 1]))
    got = lower_bound_s(theta, delta_rad=delta, travel=1.0, min_sep_rad=0.0, clock=clock)
    # By hand: in tick 1 the robots at 0 and 3.85 close the wrap gap (2.43 rad) below 2 pi / 5 + delta = 2.356 rad.
    q = np.array([-0.05, 1.0, 2.0, 3.88, 0.9])
    gaps = np.diff(np.sort(np.mod(q, TWO_PI)), append=np.sort(np.mod(q, TWO_PI))[0] + TWO_PI)
    assert gaps.max() <= TWO_PI / 5 + delta and np.all(np.abs(q - theta) <= 0.1 + 1e-12)
    assert got == pytest.approx(0.1, abs=1e-12)


def test_goal_targets_take_the_keywords_of_lower_bound_s_with_its_defaults() -> None:
    theta = [0.0, 0.3, 0.35, 2.0, 4.0]
    explicit = goal_targets(theta, delta_rad=0.05, travel=0.2, min_sep_rad=0.0, tol_s=1e-9, clock=None,
                            obstacles_rad=None, at_rest=False)
    t_s, q = goal_targets(theta, delta_rad=0.05, travel=0.2)
    assert t_s == explicit[0] and np.array_equal(q, explicit[1])
    assert lower_bound_s(theta, delta_rad=0.05, travel=0.2, tol_s=1e-9) <= t_s <= lower_bound_s(
        theta, delta_rad=0.05, travel=0.2) + 1e-9
    # a misspelt keyword is an error, not a silently ignored option
    with pytest.raises(TypeError, match="goal_targets.*unexpected keyword argument 'obstacle_rad'"):
        goal_targets(theta, delta_rad=0.05, travel=0.2, obstacle_rad=[1.0])
    with pytest.raises(TypeError, match="goal_targets.*'delta_rad'"):
        goal_targets(theta, travel=0.2)
