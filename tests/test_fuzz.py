"""Config and action fuzz: whatever a user passes, only ValueError or TypeError with a message escapes, and what
is accepted resets, steps and stays inside its spaces.

Each run draws ``FUZZ_CONFIGS`` configurations (2000 by default): extreme floats, wrong types, numpy scalars, bodies
of every kind (presets, vertex lists good and bad) and fault schedules (explicit events and Poisson rates). Accepted
configs are built as a batched core and as the PettingZoo env, reset, and stepped with drawn actions: finite, NaN,
inf, wrong shapes, wrong types, unknown agents.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env.config import EnvConfig
from swarm_env.core import make_core

N_CONFIGS = int(os.environ.get("FUZZ_CONFIGS", "2000"))
ALLOWED = (ValueError, TypeError)

EXTREME = [0.0, -0.0, 5e-324, 1e-300, 1e-9, -1.0, 1e9, 1e18, 1e300, -1e300, 1.7976931348623157e308,
           math.nan, math.inf, -math.inf]
WRONG_TYPES = ["2", "", None, [], {}, (1.0,), [1, 2], True, False, 1j, b"x", object()]
NUMPY_FLOATS = [np.float32, np.float64, np.float16]
NUMPY_INTS = [np.int8, np.int32, np.int64, np.uint64]
NUMPY_SCALAR_TYPES = [*NUMPY_FLOATS, *NUMPY_INTS, np.bool_]


def numpy_scalar(values: st.SearchStrategy, types: list = NUMPY_SCALAR_TYPES) -> st.SearchStrategy:
    def make(t, v):
        try:
            with np.errstate(all="ignore"):
                return t(v)
        except (OverflowError, ValueError, TypeError):
            return t(0)

    return st.builds(make, st.sampled_from(types), values)


def weird() -> st.SearchStrategy:
    return st.one_of(
        st.sampled_from(EXTREME),
        st.sampled_from(WRONG_TYPES),
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(2**70), 2**70),
        numpy_scalar(st.sampled_from([0, 1, 3, 1e-300, 1e300, -5, math.nan, 2**40])),
    )


def field(good: st.SearchStrategy, types: list = NUMPY_FLOATS) -> st.SearchStrategy:
    """A plausible value, sometimes as a numpy scalar (weird values come in through ``corrupted``)."""
    return st.one_of(good, good, good, numpy_scalar(good, types))


def ints(lo: int, hi: int) -> st.SearchStrategy:
    return field(st.integers(lo, hi), NUMPY_INTS)


def flags() -> st.SearchStrategy:
    return field(st.booleans(), [np.bool_])


def pos(lo: float, hi: float) -> st.SearchStrategy:
    return st.floats(lo, hi, allow_nan=False)


def convex(radii: list[float], turn: float, scale: float) -> list[tuple[float, float]]:
    """A convex polygon: points at increasing angles on a circle, jittered radially (may come out non-convex)."""
    k = len(radii)
    t = turn + 2 * math.pi * np.arange(k) / k
    r = scale * np.asarray(radii)
    return [(float(x), float(y)) for x, y in zip(r * np.cos(t), r * np.sin(t))]


POLYGON = st.lists(st.tuples(pos(-5, 5), pos(-5, 5)), min_size=0, max_size=9)
CONVEX = st.builds(convex, st.lists(pos(0.95, 1.0), min_size=3, max_size=10), pos(0, 6.3),
                   st.sampled_from([0.5, 2.0, 10.0, 1e-5, 1e5]))
PRESET = st.sampled_from(["circle", "triangle", "square", "rectangle", "ngon", "random"])
BODY = st.one_of(
    PRESET, PRESET, PRESET, CONVEX, CONVEX,
    st.sampled_from(["blob", "", "Circle"]),
    POLYGON,
    st.lists(st.tuples(st.sampled_from(EXTREME), pos(-1, 1)), min_size=3, max_size=5),
    st.lists(st.lists(pos(-1, 1), min_size=0, max_size=3), min_size=3, max_size=5),
    st.just([[0.0, 0.0], [1e300, 0.0], [0.0, 1e300]]),
    st.just([[0.0, 0.0], [1e-160, 0.0], [0.0, 1e-160]]),
    weird(),
)
EVENT = st.one_of(
    st.tuples(
        field(pos(0, 30)),
        st.sampled_from(["crash", "stuck", "join", "corrupt", "explode", 3]),
        ints(-2, 12),
    ),
    st.tuples(field(pos(0, 30)), st.just("join"), ints(-1, 12), field(pos(-10, 10))),
    st.tuples(st.sampled_from([1e18, 1e300, 2**63, -1.0]), st.sampled_from(["crash", "corrupt"]), st.just(1)),
    st.tuples(pos(0, 5), st.just("corrupt"), st.sampled_from([10**30, 2**63, 5])),
    weird(),
)
RATE = field(st.sampled_from([0.0, 0.0, 0.05, 0.5, 3.0, 1e4, 1e5]))
FIELDS = {
    "n_robots": ints(1, 24),
    "n_spare": ints(0, 4),
    "body": BODY,
    "body_radius_m": field(pos(0.3, 5)),
    "body_aspect": field(pos(0.2, 5)),
    "body_sides": ints(3, 12),
    "body_seed": ints(0, 100),
    "robot_radius_m": field(pos(0, 0.1)),
    "max_speed_mps": field(pos(0.01, 2)),
    "max_accel_radps2": st.one_of(st.none(), field(pos(0.01, 5))),
    "tick_s": field(pos(0.01, 0.5)),
    "period_ticks": ints(1, 8),
    "period_max_ticks": st.one_of(st.none(), ints(1, 12)),
    "synchronous": flags(),
    "replan_when_stopped": flags(),
    "moving_wait": st.sampled_from(["own_period", "longest_period", "own", None]),
    "backend": st.sampled_from(["kinematic", "kinematic", "kinematic", "pymunk", "box2d", None]),
    "theta_rad": field(pos(0.1, math.pi)),
    "delta_rad": field(pos(0, 1)),
    "episode_s": field(pos(0.5, 100)),
    "k_hops": ints(1, 4),
    "action_type": st.sampled_from(["continuous", "discrete", "binary", None]),
    "privileged_obs": flags(),
    "fault_events": st.one_of(st.lists(EVENT, max_size=4), weird()),
    "crash_rate_hz": RATE,
    "stuck_rate_hz": RATE,
    "join_rate_hz": RATE,
    "corrupt_rate_hz": RATE,
    "min_live_robots": ints(0, 5),
    "sensor_noise_rad": field(pos(0, 0.5)),
    "message_loss_prob": field(pos(0, 0.99)),
    "reward_var": field(pos(-2, 2)),
    "reward_unsafe": field(pos(-2, 2)),
    "reward_goal": field(pos(-2, 2)),
    "reward_local": field(pos(-2, 2)),
}


@st.composite
def corrupted(draw: st.DrawFn) -> dict:
    """Plausible fields; in about half of the configs, one to three of them get a weird value."""
    kwargs = draw(st.fixed_dictionaries({}, optional=FIELDS))
    if draw(st.booleans()):
        for name in draw(st.lists(st.sampled_from(sorted(FIELDS)), min_size=1, max_size=3)):
            kwargs[name] = draw(weird())
    return kwargs


CONFIGS = corrupted()

ACTION_VALUE = st.one_of(
    pos(-3, 3),
    st.integers(-1, 3),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, "1", None, [0.5], [0.1, 0.2], [[1.0]], 1j]),
    numpy_scalar(st.sampled_from([0, 1, 2, 0.5, math.nan])),
    st.builds(np.array, st.lists(pos(-1, 1), min_size=0, max_size=3)),
)


def allowed(err: BaseException) -> None:
    """The error a user gets for bad input: ValueError or TypeError, with a message."""
    assert isinstance(err, ALLOWED), f"{type(err).__name__} escaped: {err}"
    assert str(err).strip(), f"{type(err).__name__} without a message"


def check_core(cfg: EnvConfig, data: st.DataObject) -> None:
    B = data.draw(st.integers(1, 3), label="batch")
    core = make_core(cfg, batch_size=B)
    core.reset(seed=data.draw(st.integers(0, 2**32), label="seed"))
    low, high = core.layout.bounds()
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32), label="action seed"))
    for _ in range(data.draw(st.integers(1, 4), label="steps")):
        kind = data.draw(st.sampled_from(["good", "good", "nan", "inf", "shape", "commands", "noise"]), label="act")
        shape = (core.B, core.N)
        if cfg.action_type == "continuous":
            act = rng.uniform(-2, 2, shape)
        else:
            act = rng.integers(0, 3, shape)
        before = core.angle_rad.copy()
        if kind == "good":
            core.step(act)
        elif kind in ("nan", "inf"):
            bad = act.astype(float)
            bad.flat[data.draw(st.integers(0, bad.size - 1))] = math.nan if kind == "nan" else -math.inf
            with pytest.raises(ValueError):
                core.step(bad)
            with pytest.raises(ValueError):
                core.step_commands(bad)
            assert np.array_equal(core.angle_rad, before)
        elif kind == "shape":
            wrong = data.draw(
                st.sampled_from([(core.B, core.N + 1), (core.B + 1, core.N), (0,), (core.B * core.N + 1,)])
            )
            with pytest.raises(ValueError):
                core.step(np.zeros(wrong))
            with pytest.raises(ValueError):
                core.step_commands(np.zeros(wrong))
            assert np.array_equal(core.angle_rad, before)
        elif kind == "commands":
            core.step_commands(core.commands_from_actions(act))
        else:
            G = 2 * cfg.k_hops + 2
            bad_noise = data.draw(
                st.sampled_from([np.zeros((core.B, core.N, G + 1)), np.full((core.B, core.N, G), math.nan),
                                 np.zeros((core.B + 1, core.N, G)), np.zeros(3)])
            )
            with pytest.raises(ValueError):
                core.observe(gap_noise_rad=bad_noise)
            core.observe(gap_noise_rad=np.full((core.B, core.N, G), 1e300))
        obs = core.observe()
        assert obs.shape == (core.B, core.N, core.layout.dim)
        assert np.all(np.isfinite(obs)) and np.all(obs >= low) and np.all(obs <= high)
        assert np.all(np.isfinite(core.angle_rad)) and np.all((core.angle_rad >= 0) & (core.angle_rad < 2 * math.pi))
        assert np.all(np.isfinite(core.rewards()))
        assert np.all(np.isfinite(core.metrics.max_gap_rad))


def check_env(cfg: EnvConfig, data: st.DataObject) -> None:
    env = swarm_env.parallel_env(cfg)
    obs, infos = env.reset(seed=data.draw(st.integers(0, 2**32), label="env seed"))
    for _ in range(data.draw(st.integers(1, 3), label="env steps")):
        if not env.agents:
            break
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), (a, o)
        actions = {a: env.action_space(a).sample() for a in env.agents}
        mode = data.draw(st.sampled_from(["good", "good", "value", "unknown", "missing"]), label="env act")
        if mode == "value":
            actions[data.draw(st.sampled_from(env.agents))] = data.draw(ACTION_VALUE, label="value")
        elif mode == "unknown":
            actions[data.draw(st.sampled_from(["robot_99999", "robot_-1", "robot", 7, None, ("robot_0",)]))] = 0
        elif mode == "missing":
            actions = {}
        try:
            obs, rewards, term, trunc, infos = env.step(actions)
        except ALLOWED as err:
            allowed(err)
            continue
        assert all(math.isfinite(r) for r in rewards.values())
    for a, o in obs.items():
        assert env.observation_space(a).contains(o), (a, o)


@settings(max_examples=N_CONFIGS, suppress_health_check=list(HealthCheck), deadline=None, derandomize=False)
@given(kwargs=CONFIGS, data=st.data())
def test_config_fuzz_only_clean_errors_escape_and_accepted_configs_step(kwargs, data):
    try:
        cfg = EnvConfig(**kwargs)
    except ALLOWED as err:
        allowed(err)
        return
    if cfg.backend == "pymunk" and cfg.n_slots > 12:
        cfg = cfg.replace(n_robots=min(cfg.n_robots, 6), n_spare=0, join_rate_hz=0.0)  # pymunk: ~1 ms a robot per step
    check_core(cfg, data)
    check_env(cfg, data)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"body_radius_m": 1e300},
        {"body": [[0.0, 0.0], [1e300, 0.0], [0.0, 1e300]]},
        {"body_radius_m": 1e-300},
        {"episode_s": 1e300, "tick_s": 1e-300},
        {"period_ticks": 10**30},
        {"n_robots": 2**40, "robot_radius_m": 0.0},
        {"k_hops": 10**12},
        {"crash_rate_hz": 1e5},
        {"corrupt_rate_hz": 1e4},
        {"fault_events": [(1e18, "crash", 0)]},
        {"fault_events": [(1.0, "corrupt", 10**30)]},
        {"n_robots": np.int64(5), "body_sides": np.int32(7), "body": "ngon", "tick_s": np.float32(0.1)},
    ],
)
def test_known_escapes_are_clean_errors_or_work(kwargs):
    """The inputs that once escaped as OverflowError/TypeError, hung, or overflowed at reset."""
    try:
        cfg = EnvConfig(**kwargs)
    except ALLOWED as err:
        allowed(err)
        return
    core = make_core(cfg, batch_size=2)
    core.reset(seed=0)
    core.step(np.zeros((core.B, core.N)))
    assert np.all(np.isfinite(core.observe()))


@pytest.mark.parametrize("backend", ["kinematic", "pymunk"])
def test_every_public_core_method_checks_its_arguments(backend):
    core = make_core(EnvConfig(n_robots=4, backend=backend), batch_size=2)
    core.reset(seed=0)
    before = core.angle_rad.copy()
    calls = [
        lambda: core.reset(seed=1.5),
        lambda: core.reset(seed=[1]),
        lambda: core.reset(env_ids=[0.5]),
        lambda: core.reset(env_ids=[2]),
        lambda: core.step_commands(np.full((2, 4), math.nan)),
        lambda: core.step_commands(np.zeros((2, 5))),
        lambda: core.step_commands(np.full((2, 4), "x")),
        lambda: core.step(np.zeros((2, 4), dtype=complex)),
        lambda: core.observe(gap_noise_rad=np.zeros((2, 4, 3))),
        lambda: core.observe(gap_noise_rad=np.full((2, 4, 6), math.inf)),
        lambda: core.schedule_events(-1, [(1.0, "crash", 0)]),
        lambda: core.schedule_events(0, [(1e18, "crash", 0)]),
        lambda: core.schedule_events(0, [(1.0, "crash", 4)]),
        lambda: core.relink(np.ones(3, dtype=bool)),
        lambda: core.monitor.lower_bound_s(core, [5]),
        lambda: core.monitor.bounds.lower_bound_of(np.array([0.0, math.nan])),
        lambda: core.env_index(-1),
        lambda: core.env_index(2),
    ]
    for k, call in enumerate(calls):
        with pytest.raises(ValueError):
            call()
        assert np.array_equal(core.angle_rad, before), k
    core.step(np.zeros((2, 4)))  # still usable
    assert np.all(np.isfinite(core.observe()))


def _depth(value) -> int:
    if isinstance(value, dict):
        return 1 + max((_depth(v) for v in value.values()), default=0)
    if isinstance(value, list):
        return 1 + max((_depth(v) for v in value), default=0)
    return 0


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(alphabet=st.sampled_from('[]{}"\\,: ab\n\u00e9'), max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(alphabet='[]{}"\\a', max_size=4), inner,
                                                                max_size=4),
    max_leaves=30,
)


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow])
@given(_JSON, st.sampled_from([None, 1, 2]))
def test_json_depth_is_the_nesting_of_the_value_whatever_its_strings_hold(value, indent):
    """The depth check that runs before metadata and --policy-kwargs are parsed counts only the brackets of arrays
    and objects: brackets, quotes and backslashes inside strings do not count (a count of every bracket in the text
    refuses good sidecars; one that ends a string at an escaped quote is fooled by a crafted one)."""
    import json

    from swarm_env.io import json_depth, parse_json

    text = json.dumps(value, indent=indent)
    assert json_depth(text) == _depth(value)
    if _depth(value) <= 3:
        assert parse_json(text, "x", max_depth=3) == value
    else:
        with pytest.raises(ValueError, match="levels deep"):
            parse_json(text, "x", max_depth=3)
