"""One place for each rule: the number checks (numpy scalars accepted everywhere, bools nowhere) and the goal test's
tolerance, shared by the metrics and the lower bound."""

import math

import numpy as np
import pytest

from swarm_env.checks import finite_float, is_int, is_real
from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.faults import parse_events
from swarm_env.geometry import ConvexBody
from swarm_env.goal import EPS_RAD, goal_bound_rad, safe_bound_rad
from swarm_env.lower_bound import Clock, lower_bound_s
from swarm_env.physics.params import PhysicsParams

TWO_PI = 2 * math.pi


@pytest.mark.parametrize("x", [3, np.int64(3), np.uint8(3), np.int32(-2)])
def test_integers_python_and_numpy(x):
    assert is_int(x) and is_real(x)


@pytest.mark.parametrize("x", [2.5, np.float64(2.5), np.float32(2.5), np.float16(1.0)])
def test_reals_python_and_numpy(x):
    assert is_real(x) and not is_int(x)
    assert finite_float(x, "x") == float(x) and type(finite_float(x, "x")) is float


@pytest.mark.parametrize("x", [True, np.bool_(False), "1.0", 1 + 2j, np.complex128(1), None, [1.0], np.ones(2)])
def test_bools_strings_complex_and_arrays_are_not_numbers(x):
    assert not is_int(x) and not is_real(x)
    with pytest.raises(ValueError, match="speed must be a finite real number"):
        finite_float(x, "speed")


def test_finite_float_takes_0d_arrays_and_refuses_nan_and_inf():
    assert finite_float(np.array(0.25), "x") == 0.25
    for bad in (math.nan, np.float32("inf"), np.array(np.nan)):
        with pytest.raises(ValueError, match="finite"):
            finite_float(bad, "x")


def test_numpy_scalars_are_accepted_by_every_entry_point():
    p = PhysicsParams(substeps=np.int64(8), robot_mass_kg=np.float32(2.0), robot_friction=np.float64(0.0))
    assert p.substeps == 8 and type(p.substeps) is int and type(p.robot_mass_kg) is float
    body = ConvexBody.preset("rectangle", radius_m=np.float64(2.0), aspect=np.float32(3.0),
                             standoff_m=np.float64(0.05))
    assert body == ConvexBody.preset("rectangle", radius_m=2.0, aspect=3.0, standoff_m=0.05)
    assert ConvexBody(circle_radius_m=np.int64(2)).rad_m == 2.0
    (ev,) = parse_events([(np.float64(1.5), "crash", np.int64(2))], 4)
    assert (ev.time_s, ev.target) == (1.5, 2)
    a = lower_bound_s([0.0, 0.1, 0.2], delta_rad=np.float32(0.1), travel=np.float64(0.1),
                      clock=Clock(np.float64(0.1), np.zeros(3, dtype=np.int64)))
    assert a == lower_bound_s([0.0, 0.1, 0.2], delta_rad=float(np.float32(0.1)), travel=0.1,
                              clock=Clock(0.1, np.zeros(3, dtype=np.int64)))
    assert EnvConfig(n_robots=np.int64(5), delta_rad=np.float32(0.5)).n_robots == 5


@pytest.mark.parametrize("make", [
    lambda: PhysicsParams(substeps=True),
    lambda: PhysicsParams(robot_mass_kg=np.bool_(True)),
    lambda: ConvexBody(circle_radius_m=True),
    lambda: ConvexBody.preset("square", radius_m=True),
    lambda: parse_events([(True, "crash", 1)], 4),
    lambda: parse_events([(1.0, "crash", np.bool_(True))], 4),
])
def test_bools_are_refused_as_numbers(make):
    with pytest.raises(ValueError):
        make()


def test_the_goal_test_and_the_bound_share_one_tolerance():
    """A ring whose largest gap is 2*pi/n + delta plus half the tolerance is in the goal for the metrics, and the
    clock-aware bound (counted on what the core observes) calls it done; twice the tolerance is out for both."""
    n, delta = 4, 0.2
    assert goal_bound_rad(n, delta) == TWO_PI / n + delta + EPS_RAD
    assert safe_bound_rad(1.0) == 1.0 + EPS_RAD
    for excess, inside in ((0.5 * EPS_RAD, True), (2 * EPS_RAD, False)):
        big = TWO_PI / n + delta + excess
        rest = (TWO_PI - big) / (n - 1)
        angles = np.concatenate([[0.0], big + rest * np.arange(n - 1)])
        core = Core(n_robots=n, delta_rad=delta, robot_radius_m=0.0, period_ticks=1)
        core.reset(seed=0, options={"angles": angles})
        core.step(np.zeros((1, n)))
        assert bool(core.metrics.goal[0]) is inside
        bound = core.lower_bound_of(angles, np.zeros(n, dtype=np.int64))
        assert (bound == 0.0) is inside
