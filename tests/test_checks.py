"""One place for each rule: what a number is (swarm_env.checks), the same at every public entry that takes one,
and the goal test's tolerance, shared by the metrics and the lower bound."""

import ast
import fractions
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

import swarm_env
from swarm_env import checks
from swarm_env.config import EnvConfig
from swarm_env.core import Core, make_core
from swarm_env.faults import parse_events
from swarm_env.geometry import ConvexBody
from swarm_env.goal import EPS_RAD, goal_bound_rad, safe_bound_rad
from swarm_env.lower_bound import Clock, ConstantSpeed, goal_targets, lower_bound_s
from swarm_env.physics.params import PhysicsParams

TWO_PI = 2 * math.pi

NUMPY_REALS = [np.float32(0.5), np.float64(0.5), np.float16(0.5), np.int64(3), np.int32(2), np.uint8(1), np.array(0.5)]
NOT_NUMBERS = [True, False, np.bool_(True), "0.5", b"1", None, [0.5], complex(1, 0)]
NOT_FINITE = [math.nan, math.inf, -math.inf, np.float32("nan"), np.float64("inf"), 10**400, fractions.Fraction(10**400)]


# ----------------------------------------------------------------------------------------------- the helpers
@pytest.mark.parametrize("x", NUMPY_REALS + [3, 0.5, fractions.Fraction(1, 2)])
def test_a_real_is_any_python_or_numpy_real(x):
    assert checks.finite_or_none(x) == float(x)
    assert checks.finite(x, "x", lo=0.0) == float(x)
    assert type(checks.finite(x, "x")) is float


@pytest.mark.parametrize("x", NOT_NUMBERS + NOT_FINITE)
def test_bools_strings_and_non_finite_values_are_refused(x):
    assert checks.finite_or_none(x) is None
    with pytest.raises(ValueError, match=r"^speed must be a finite number > 0 \(m/s\), got .*; slow down$"):
        checks.positive(x, "speed", unit="m/s", hint="slow down")


def test_bounds_are_open_or_closed_as_asked():
    assert checks.finite(0.0, "a", lo=0.0) == 0.0
    with pytest.raises(ValueError, match="a must be a finite number > 0"):
        checks.positive(0.0, "a")
    assert checks.finite(1.0, "b", hi=1.0) == 1.0
    with pytest.raises(ValueError, match="b must be a finite number < 1"):
        checks.finite(1.0, "b", hi=1.0, hi_open=True)
    with pytest.raises(ValueError, match=r"c must be a finite number >= -1 and <= 1, got 1\.5"):
        checks.finite(1.5, "c", lo=-1.0, hi=1.0)


def test_integers_are_python_or_numpy_integers_not_bools_or_floats():
    assert checks.integer(np.int64(3), "k", lo=1) == 3 and type(checks.integer(np.int64(3), "k")) is int
    assert checks.integer(np.array(4), "k") == 4
    for bad in (True, np.bool_(False), 3.0, np.float32(3), "3", None):
        with pytest.raises(ValueError, match="k must be an integer >= 1, got"):
            checks.integer(bad, "k", lo=1)
    with pytest.raises(ValueError, match=r"k must be an integer in \[1, 5\], got 6"):
        checks.integer(6, "k", lo=1, hi=5)


def test_a_huge_value_is_shown_cut_short():
    with pytest.raises(ValueError) as e:
        checks.positive(10**400, "x")
    assert len(str(e.value)) < 150 and str(e.value).endswith("...")


@pytest.mark.parametrize("x", [3, np.int64(3), np.uint8(3), np.int32(-2)])
def test_integers_python_and_numpy(x):
    assert checks.is_int(x) and checks.is_real(x)


@pytest.mark.parametrize("x", [2.5, np.float64(2.5), np.float32(2.5), np.float16(1.0)])
def test_reals_python_and_numpy(x):
    assert checks.is_real(x) and not checks.is_int(x)
    assert checks.finite(x, "x") == float(x) and type(checks.finite(x, "x")) is float


@pytest.mark.parametrize("x", [True, np.bool_(False), "1.0", 1 + 2j, np.complex128(1), None, [1.0], np.ones(2)])
def test_bools_strings_complex_and_arrays_are_not_numbers(x):
    assert not checks.is_int(x) and not checks.is_real(x)
    with pytest.raises(ValueError, match="speed must be a finite number"):
        checks.finite(x, "speed")


def test_finite_takes_0d_arrays_and_refuses_nan_and_inf():
    assert checks.finite(np.array(0.25), "x") == 0.25
    for bad in (math.nan, np.float32("inf"), np.array(np.nan)):
        with pytest.raises(ValueError, match="finite"):
            checks.finite(bad, "x")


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
        bound = core.monitor.bounds.lower_bound_of(angles, np.zeros(n, dtype=np.int64))
        assert (bound == 0.0) is inside


# ----------------------------------------------------------------------------------------------- every entry
def test_env_config_takes_numpy_scalars_as_plain_numbers():
    cfg = EnvConfig(episode_s=np.float32(30.0), n_robots=np.int64(4), sensor_noise_rad=np.float64(0.01),
                    message_loss_prob=np.float32(0.25), theta_rad=fractions.Fraction(1, 2))
    assert cfg.episode_s == 30.0 and cfg.n_robots == 4 and cfg.message_loss_prob == 0.25 and cfg.theta_rad == 0.5
    for name in ("episode_s", "n_robots", "sensor_noise_rad", "message_loss_prob", "theta_rad"):
        assert checks.is_plain(getattr(cfg, name)), name


@pytest.mark.parametrize("bad", [True, math.nan, math.inf, "30", 10**400])
def test_env_config_refuses_what_is_not_a_finite_number(bad):
    with pytest.raises(ValueError, match="episode_s must be a finite number"):
        EnvConfig(episode_s=bad)
    with pytest.raises(ValueError, match="message_loss_prob must lie in"):
        EnvConfig(message_loss_prob=bad)


def test_fault_events_take_numpy_times_angles_and_slots():
    cfg = EnvConfig(n_robots=4, n_spare=1, fault_events=[(np.float32(1.5), "crash", np.int64(2)),
                                                         (np.int64(2), "join", 4, np.float32(1.0))])
    times = [e[0] for e in cfg.fault_events]
    assert times == [1.5, 2.0] and all(checks.is_plain(t) for t in times)
    for bad in (True, math.nan, "1.0", 10**400):
        with pytest.raises(ValueError, match="time_s must be a number of seconds"):
            EnvConfig(n_robots=4, fault_events=[(bad, "crash", 1)])
        with pytest.raises(ValueError, match="join angle must be a finite number"):
            EnvConfig(n_robots=4, n_spare=1, fault_events=[(1.0, "join", 4, bad)])
    with pytest.raises(ValueError, match="target must be an integer"):
        EnvConfig(n_robots=4, fault_events=[(1.0, "crash", True)])


def test_lower_bound_takes_numpy_scalars_and_refuses_the_rest():
    angles = [0.0, 1.0, 2.0]
    want = lower_bound_s(angles, delta_rad=0.1, travel=1.0, min_sep_rad=0.05)
    got = lower_bound_s(angles, delta_rad=np.float64(0.1), travel=np.int64(1), min_sep_rad=np.array(0.05),
                        tol_s=np.float32(1e-9))
    assert got == pytest.approx(want, abs=1e-8)
    assert ConstantSpeed(np.float32(0.25)).v_radps == 0.25
    clock = Clock(tick_s=np.float32(0.25), start_ticks=np.zeros(3, int), accel_radps2=np.int64(2),
                  top_speed_radps=np.float64(1.0))
    assert clock.tick_s == 0.25 and type(clock.accel_radps2) is float
    for bad in (True, math.nan, math.inf, "0.1", 10**400):
        for func in (lower_bound_s, goal_targets):
            with pytest.raises(ValueError, match="delta_rad must be a finite number >= 0"):
                func(angles, delta_rad=bad, travel=1.0)
        with pytest.raises(ValueError, match="tick_s must be a finite number > 0"):
            Clock(tick_s=bad, start_ticks=np.zeros(3, int))
        with pytest.raises(ValueError, match="v_radps must be a finite number > 0"):
            ConstantSpeed(bad)


def test_body_geometry_takes_numpy_scalars_and_refuses_bools():
    a = ConvexBody.preset("rectangle", radius_m=np.float32(1.5), aspect=np.int64(2), standoff_m=np.float64(0.1))
    b = ConvexBody.preset("rectangle", radius_m=1.5, aspect=2, standoff_m=0.1)
    assert np.array_equal(a.vertices, b.vertices) and a.standoff_m == b.standoff_m
    for bad in (True, math.nan, "1.5"):
        with pytest.raises(ValueError, match="standoff_m must be a finite number"):
            ConvexBody.preset("circle", radius_m=1.5, standoff_m=bad)
        with pytest.raises(ValueError, match="body radius must be a finite number"):
            ConvexBody.preset("circle", radius_m=bad)


needs_pymunk = pytest.mark.skipif(importlib.util.find_spec("pymunk") is None, reason="pymunk is not installed")


@needs_pymunk
def test_physics_params_take_numpy_scalars_as_plain_numbers():
    p = PhysicsParams(substeps=np.int64(4), robot_mass_kg=np.float32(0.5), robot_friction=np.float64(0.3))
    assert p.substeps == 4 and p.robot_mass_kg == 0.5 and p.robot_friction == 0.3
    assert all(checks.is_plain(getattr(p, n)) for n in ("substeps", "robot_mass_kg", "robot_friction"))
    for bad in (True, math.nan, math.inf, "1"):
        with pytest.raises(ValueError, match="PhysicsParams.robot_mass_kg must be a finite number > 0"):
            PhysicsParams(robot_mass_kg=bad)
        with pytest.raises(ValueError, match="PhysicsParams.robot_friction must be a finite number >= 0"):
            PhysicsParams(robot_friction=bad)
        with pytest.raises(ValueError, match="PhysicsParams.substeps must be an integer >= 1"):
            PhysicsParams(substeps=bad)


@needs_pymunk
def test_start_transport_takes_numpy_scalars_and_refuses_the_rest():
    def core():
        c = make_core(n_robots=4, backend="pymunk")
        c.reset(seed=0, options={"angles": np.arange(4) * 2 * math.pi / 4})
        return c

    def start(c, **kw):  # the pymunk core's own call, or its backend's
        return (c.start_transport if hasattr(c, "start_transport") else c.backend.start_transport)(
            target_m=(0.5, 0.0), **kw)

    a, b = core(), core()
    start(a, body_mass_kg=np.float32(10.0), gravity_mps2=np.int64(9), speed_mps=np.float64(0.05),
          gain_per_s=np.float32(0.5), turn_gain_per_s=np.int64(1))
    start(b, body_mass_kg=10.0, gravity_mps2=9, speed_mps=0.05, gain_per_s=0.5, turn_gain_per_s=1)
    for _ in range(5):
        a.step_commands(np.zeros((1, 4)))
        b.step_commands(np.zeros((1, 4)))
    pa, pb = getattr(a, "backend", a), getattr(b, "backend", b)
    assert np.array_equal(pa.body_pose, pb.body_pose) and np.array_equal(pa.load_n, pb.load_n, equal_nan=True)
    assert not np.array_equal(pa.body_pose, core().backend.body_pose)  # it moved: the comparison means something
    for name in ("body_mass_kg", "gravity_mps2", "speed_mps", "gain_per_s", "turn_gain_per_s"):
        for bad in (True, math.nan, math.inf, "1"):
            c = core()
            with pytest.raises(ValueError, match=f"{name} must be a finite number"):
                start(c, **{name: bad})


@needs_pymunk
def test_run_transport_takes_numpy_scalars_and_refuses_the_rest():
    from swarm_env.physics.transport import run_transport

    kw = dict(n_robots=4, seed=0, target_m=(0.3, 0.0), delta_rad=0.6)
    plain = run_transport(**kw, form_s=2.0, hold_s=0, transport_s=1.0, tolerance_m=0.05, body_mass_kg=10.0)
    numpy = run_transport(**kw, form_s=np.float32(2.0), hold_s=np.int64(0), transport_s=np.float64(1.0),
                          tolerance_m=np.float64(0.05), body_mass_kg=np.int64(10))
    assert plain["record"] == numpy["record"]
    for name in ("form_s", "hold_s", "transport_s", "tolerance_m", "body_mass_kg", "gravity_mps2", "speed_mps"):
        for bad in (True, math.nan, math.inf, "1"):
            with pytest.raises(ValueError, match=f"{name} must be a finite number"):
                run_transport(**kw, **{name: bad})


# ----------------------------------------------------------------------------------------------- the rule stays
def _number_isinstance_calls(tree: ast.AST) -> list[int]:
    """Lines of ``isinstance(v, (int, float))``-like checks: a tuple naming ``int`` and ``float`` (or ``Real``)
    and no numpy type, which refuses ``np.float32(0.5)`` or lets ``True`` through."""
    lines = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "isinstance" and len(node.args) == 2):
            continue
        spec = node.args[1]
        elts = spec.elts if isinstance(spec, ast.Tuple) else [spec]
        names = {getattr(e, "id", None) or getattr(e, "attr", None) for e in elts}
        numpy = any(isinstance(e, ast.Attribute) and getattr(e.value, "id", None) in ("np", "numpy") for e in elts)
        if ({"int", "float"} <= names or "Real" in names) and not numpy:
            lines.append(node.lineno)
    return lines


def test_no_entry_checks_numbers_by_isinstance_int_float():
    root = Path(swarm_env.__file__).parent
    found = {}
    for path in sorted(root.rglob("*.py")):
        if path.name == "checks.py":
            continue
        lines = _number_isinstance_calls(ast.parse(path.read_text(encoding="utf-8")))
        if lines:
            found[str(path.relative_to(root))] = lines
    assert found == {}, f"check numbers with swarm_env.checks (is_real, finite, positive, integer): {found}"


def test_the_isinstance_scan_finds_the_old_pattern():
    old = "def f(v):\n    if not (isinstance(v, (int, float)) and math.isfinite(v)):\n        raise ValueError\n"
    assert _number_isinstance_calls(ast.parse(old)) == [2]
    assert _number_isinstance_calls(ast.parse("isinstance(v, Real)")) == [1]
    assert _number_isinstance_calls(ast.parse("isinstance(v, (int, float, np.number))")) == []


def test_row_flags_give_one_flag_per_row_or_say_how_many_are_needed():
    from swarm_env.checks import row_flags

    assert row_flags(None, 3).tolist() == [False, False, False]
    assert row_flags(True, 3).tolist() == [True, True, True] and row_flags([1], 2).tolist() == [True, True]
    assert row_flags(np.array([[1, 0, 1]]), 3).tolist() == [True, False, True]
    with pytest.raises(ValueError, match=r"episode_start must have one flag per row \(3\), got \(2,\)"):
        row_flags([True, False], 3)
