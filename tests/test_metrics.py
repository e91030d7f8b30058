"""Per-tick and per-episode metrics against hand-made configurations."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env.core import Core

TWO_PI = 2 * math.pi


def core_at(angles, **cfg):
    core = Core(n_robots=len(angles), robot_radius_m=0.0, **cfg)
    core.reset(seed=0, options={"angles": angles})
    return core


def brute_fault_margin(angles, theta):
    """Largest k such that removing ANY k robots leaves max gap <= theta (and >= 2 robots); -1 when unsafe."""
    from itertools import combinations

    a = np.sort(np.mod(angles, TWO_PI))
    n = len(a)

    def safe(sub):
        if len(sub) < 2:
            return False
        g = np.diff(np.append(sub, sub[0] + TWO_PI))
        return g.max() <= theta + 1e-9

    if not safe(a):
        return -1
    k = 0
    while k + 1 < n and all(safe(np.delete(a, list(c))) for c in combinations(range(n), k + 1)):
        k += 1
    return k


def test_wrap_around_gap():
    core = core_at([6.0, 0.2, 3.0])  # the largest gap runs from 3.0 to 6.0; 6.0 -> 0.2 wraps
    m = core.metrics
    assert m.max_gap_rad[0] == pytest.approx(3.0)
    assert m.min_gap_rad[0] == pytest.approx(TWO_PI - 6.0 + 0.2)


def test_one_robot_and_two():
    one = core_at([1.0])
    assert one.metrics.max_gap_rad[0] == pytest.approx(TWO_PI)
    assert not one.metrics.safe[0] and one.metrics.goal[0] and one.metrics.fault_margin[0] == -1
    two = core_at([0.0, math.pi], theta_rad=math.pi)
    assert two.metrics.safe[0] and two.metrics.fault_margin[0] == 0  # losing either leaves one robot


def test_a_gap_of_exactly_theta_is_safe():
    theta = 2.5
    core = core_at([0.0, theta, 2 * theta], theta_rad=theta)
    assert core.metrics.max_gap_rad[0] == theta
    assert core.metrics.safe[0]
    core = core_at([0.0, theta + 1e-6, 2 * theta], theta_rad=theta)
    assert not core.metrics.safe[0] and core.metrics.fault_margin[0] == -1


def test_figure_3_even_absorbs_one_failure_uneven_none():
    theta = 2 * math.pi / 3
    even = core_at(np.arange(7) * TWO_PI / 7, theta_rad=theta)
    assert even.metrics.safe[0] and even.metrics.fault_margin[0] == 1
    # Fig. 3(a): safe, but robots 1..6 bunched so that losing robot 7 opens a gap > 2*pi/3
    uneven = [0.0, 0.45, 0.9, 1.6, 2.3, 3.0, 4.2]
    core = core_at(uneven, theta_rad=theta)
    assert core.metrics.safe[0] and core.metrics.fault_margin[0] == 0


@settings(max_examples=60)
@given(st.lists(st.floats(0, TWO_PI, exclude_max=True), min_size=1, max_size=8, unique=True), st.floats(0.5, math.pi))
def test_fault_margin_matches_brute_force(angles, theta):
    a = np.array(angles)
    if len(a) > 1:
        s = np.sort(a)
        if np.diff(np.append(s, s[0] + TWO_PI)).min() < 1e-6:
            return
    core = core_at(a, theta_rad=theta)
    assert core.metrics.fault_margin[0] == brute_fault_margin(a, theta)


def test_gap_var_is_lemma_2_sum():
    a = [0.0, 1.0, 2.5, 4.0]
    core = core_at(a)
    g = np.diff(np.append(a, TWO_PI))
    assert core.metrics.gap_var[0] == pytest.approx(np.sum((g - TWO_PI / 4) ** 2))


def test_goal_uses_live_robots_only():
    core = Core(n_robots=4, robot_radius_m=0.0, delta_rad=0.05, fault_events=[(0.1, "crash", 3)])
    core.reset(seed=0, options={"angles": [0.0, TWO_PI / 3, 2 * TWO_PI / 3, 0.3]})
    assert not core.metrics.goal[0]  # the 0.3 robot makes gaps of 0.3 and 1.79: 2*pi/4 + 0.05 = 1.62 < 1.79
    core.step(np.zeros((1, 4)))
    assert core.metrics.n_alive[0] == 3 and core.metrics.goal[0]  # three evenly spaced robots remain


def test_time_to_goal_settle_time_distance_reversals():
    # Two robots at 0 and 2: the first drives clockwise until they are opposite (pi apart).
    core = Core(n_robots=2, robot_radius_m=0.0, delta_rad=0.0, synchronous=True, period_ticks=1)
    core.reset(seed=0, options={"angles": [0.0, 2.0]})
    ticks_needed = math.ceil((math.pi - 2.0) / (core.tau_radps * 0.1) - 1e-9)
    a = np.array([[-1.0, 0.0]])
    for _ in range(ticks_needed - 1):
        core.step(a)
        assert np.isnan(core.episode.time_to_goal_s[0])
    core.step(np.array([[-(math.pi - 2.0) / (core.tau_radps * 0.1) + ticks_needed - 1, 0.0]]))
    assert core.metrics.goal[0]
    assert core.episode.time_to_goal_s[0] == pytest.approx(ticks_needed * 0.1)
    assert core.episode.goal_since_s[0] == pytest.approx(ticks_needed * 0.1)
    assert core.distance_rad[0, 0] == pytest.approx(math.pi - 2.0)
    core.step(np.array([[1.0, 0.0]]))  # leave the goal: a reversal, and settle time resets
    assert core.reversals[0, 0] == 1 and np.isnan(core.episode.goal_since_s[0])
    core.step(np.array([[-1.0, 0.0]]))
    assert core.reversals[0, 0] == 2 and core.episode.goal_since_s[0] == pytest.approx(core.time_s[0])
    assert core.episode.time_to_goal_s[0] == pytest.approx(ticks_needed * 0.1)


def test_lower_bound_on_the_circle_has_the_closed_form_for_delta_0():
    """Clock-free: the closed form; clock-aware with every robot planning at tick 0: that, rounded up to a tick;
    with random first planning ticks: never less."""
    rng = np.random.default_rng(0)
    for k in range(10):
        core = Core(n_robots=9, robot_radius_m=0.0, delta_rad=0.0, synchronous=k % 2 == 0)
        core.reset(seed=int(rng.integers(1000)))
        p = np.sort(core.angle_rad[0])
        dev = p - TWO_PI * np.arange(9) / 9
        v = min(core.tau_radps, 0.2 / 2.0)
        free = (dev.max() - dev.min()) / 2 / v
        assert core.monitor.lower_bound_clock_free_s(core)[0] == pytest.approx(free, abs=1e-6)
        if k % 2 == 0:
            assert core.monitor.lower_bound_s(core)[0] == pytest.approx(math.ceil(free / 0.1 - 1e-6) * 0.1, abs=1e-9)
        else:
            assert core.countdown_ticks[0].max() > 0
            assert core.monitor.lower_bound_s(core)[0] >= free - 1e-9


@pytest.mark.parametrize(
    ("body", "extra"),
    [
        ("circle", {"period_ticks": 1, "synchronous": True}),
        ("square", {"period_ticks": 1, "synchronous": True}),
        ("circle", {"period_ticks": 3, "period_max_ticks": 6, "max_accel_radps2": 0.3}),
        ("square", {"period_ticks": 5}),
    ],
)
def test_lower_bound_never_exceeds_the_time_a_policy_took(body, extra):
    core = Core(n_robots=5, body=body, delta_rad=0.1, batch_size=64, **extra)
    core.reset(seed=3)
    L = core.layout
    rng = np.random.default_rng(0)
    for _ in range(600):  # toward the larger gap, with random hesitation
        o = core.observe()
        a = np.sign(o[..., L.own_gap_ahead] - o[..., L.own_gap_behind]) * rng.uniform(0.3, 1.0, (64, 5))
        core.step(a)
    reached = ~np.isnan(core.episode.time_to_goal_s)
    assert reached.sum() > 40
    assert np.all(core.monitor.lower_bound_s(core)[reached] <= core.episode.time_to_goal_s[reached] + 1e-9)
    # On a polygon the clock-free figure uses the continuous travel time and the clock-aware one the core's Euler
    # step, which may be up to a tick faster; on the circle the two agree.
    slack = 1e-9 if body == "circle" else core.config.tick_s + 1e-9
    assert np.all(core.monitor.lower_bound_clock_free_s(core) <= core.monitor.lower_bound_s(core) + slack)


def test_metrics_are_in_the_env_infos():
    env = swarm_env.parallel_env(n_robots=5, theta_rad=2.0)
    _, infos = env.reset(seed=0)
    info = infos["robot_0"]
    for key in (
        "max_gap_rad",
        "min_gap_rad",
        "gap_var",
        "safe",
        "goal",
        "fault_margin",
        "time_to_goal_s",
        "settle_time_s",
        "lower_bound_s",
        "distance_rad",
        "reversals",
        "n_events",
        "n_alive",
        "time_s",
    ):
        assert key in info, key
    assert info["lower_bound_s"] > 0
