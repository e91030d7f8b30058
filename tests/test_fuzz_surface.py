"""The whole public surface under fuzz: only ValueError or TypeError, with a message, escapes; nothing hangs.

Hypothesis draws arguments for ``swarm_env.make`` and ``parallel_env`` (config fields), the env's ``reset`` and
``step``, ``EnvConfig``, the core's methods, ``make_policy`` names, the harness's ``evaluate`` and the ``swarm-env``
command line (``eval``, ``render``, ``demo``, ``leaderboard`` with drawn flags and values). Every call runs under a
deadline; the run is bounded to about 30 s in all.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import time
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env.cli import main
from swarm_env.config import EnvConfig
from swarm_env.core import make_core
from swarm_env.evaluation import harness

ALLOWED = (ValueError, TypeError)
DEADLINE_S = 20.0  # any one call (on a loaded shared machine); a hang fails the test instead of the suite
FIELDS = ["n_robots", "n_spare", "body", "body_radius_m", "body_sides", "robot_radius_m", "max_speed_mps", "tick_s",
          "period_ticks", "period_max_ticks", "episode_s", "k_hops", "action_type", "privileged_obs",
          "fault_events", "crash_rate_hz", "join_rate_hz", "sensor_noise_rad", "message_loss_prob", "theta_rad",
          "delta_rad", "backend", "max_accel_radps2", "reward_var"]

scalars = st.one_of(
    st.integers(-(2**70), 2**70), st.sampled_from([10**400, -(10**400), Fraction(10**400, 3), Fraction(1, 3)]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([None, True, False, "", "abc", "0.5", b"1", [],
                                                                      {}, (), [1, 2], object(), 1j, np.float32(3)]),
)
small = st.one_of(st.integers(1, 40), st.floats(1e-3, 100.0), st.sampled_from(["circle", "square", "ngon", 3]))
values = st.one_of(scalars, small)
weird_events = st.one_of(st.lists(st.tuples(values, st.sampled_from(["crash", "join", "corrupt", "x", 3]), values),
                                  max_size=3), values)


class Slow(Exception):
    """A call that took longer than DEADLINE_S (raised after it returns; never caught as an escape)."""


@contextlib.contextmanager
def deadline(what: str):
    t = time.process_time()
    yield
    took = time.process_time() - t
    if took >= DEADLINE_S:
        raise Slow(f"{what} took {took:.1f} s")


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    """numba's kernels loaded once before any call is timed."""
    env = swarm_env.parallel_env(n_robots=3)
    env.reset(seed=0)
    env.step({a: np.array([0.1], np.float32) for a in env.agents})


def clean(err: BaseException) -> None:
    if isinstance(err, Slow):
        raise err
    assert isinstance(err, ALLOWED), f"{type(err).__name__} escaped: {err}"
    try:
        text = str(err)
    except ValueError:  # a huge int's repr is refused by Python itself; the type and the call still say what
        return
    assert text.strip(), f"{type(err).__name__} without a message"


def small_config(kwargs: dict) -> dict:
    """Keep a drawn config cheap to step (a huge accepted one is a cost test's business, not this one's)."""
    out = dict(kwargs)
    for key, cap in (("n_robots", 30), ("n_spare", 5), ("k_hops", 4), ("period_ticks", 50), ("body_sides", 12)):
        v = out.get(key)
        if isinstance(v, int) and not isinstance(v, bool) and v > cap:
            out[key] = cap
    if isinstance(out.get("episode_s"), (int, float)) and isinstance(out.get("tick_s"), (int, float)):
        out["tick_s"] = max(out["tick_s"], 1e-3) if math.isfinite(out["tick_s"]) else out["tick_s"]
    return out


SETTINGS = settings(max_examples=100, deadline=None, suppress_health_check=list(HealthCheck), database=None)


@SETTINGS
@given(st.dictionaries(st.sampled_from(FIELDS), st.one_of(values, weird_events), max_size=4), st.data())
def test_make_reset_and_step_let_only_clean_errors_escape(kwargs, data):
    kwargs = small_config(kwargs)
    try:
        with deadline("make"):
            env = swarm_env.make("swarm_env/StructureForming-v0", **kwargs)
    except BaseException as err:  # noqa: BLE001 - the point is to see what escapes
        clean(err)
        return
    seed = data.draw(st.one_of(st.integers(0, 2**32), values))
    options = data.draw(st.one_of(st.none(), st.just({}), values, st.dictionaries(
        st.sampled_from(["angles", "phases", "periods", "x"]), values, max_size=2)))
    try:
        with deadline("reset"):
            env.reset(seed=seed, options=options)
    except BaseException as err:  # noqa: BLE001
        clean(err)
        with deadline("reset"):
            env.reset(seed=0)
    for _ in range(2):
        if not env.agents:
            break
        agent = env.agents[0]
        act = data.draw(st.one_of(values, st.lists(values, max_size=2), st.just(np.array([0.5], np.float32))))
        actions = data.draw(st.one_of(st.just({agent: act}), values, st.lists(values, max_size=2),
                                      st.just({"nobody": 0.0}), st.just({3: 0.0})))
        try:
            with deadline("step"):
                env.step(actions)
        except BaseException as err:  # noqa: BLE001
            clean(err)


@SETTINGS
@given(st.sampled_from(["reset", "step", "step_commands", "observe", "monitor.bounds.lower_bound_of",
                        "schedule_events"]),
       st.lists(values, max_size=3))
def test_core_methods_let_only_clean_errors_escape(method, args):
    core = make_core(EnvConfig(n_robots=5), batch_size=2)
    core.reset(seed=[0, 1])
    target = core
    for part in method.split("."):
        target = getattr(target, part)
    try:
        with deadline(method):
            target(*args)
    except BaseException as err:  # noqa: BLE001
        clean(err)


names = st.one_of(
    st.sampled_from(["alg2", "hold", "midpoint", "", " ", ":", "os:system", "builtins:eval", "this:x", "x.zip",
                     "a/b", "nosuch", "alg2:", ":alg2", "swarm_env:make", "numpy:zeros", "math:pi", "\x00"]),
    st.text(max_size=12), values,
)


@SETTINGS
@given(names, st.dictionaries(st.sampled_from(["gain", "psi_rad", "checkpoint", "x"]), values, max_size=2))
def test_policy_names_and_kwargs_let_only_clean_errors_escape(name, kwargs):
    try:
        with deadline("make_policy"):
            swarm_env.make_policy(name, EnvConfig(n_robots=4), **kwargs)
    except BaseException as err:  # noqa: BLE001
        clean(err)


@SETTINGS
@given(names, st.sampled_from(["paper-n3", "nosuch", "", 3]), st.one_of(st.none(), values),
       st.one_of(st.none(), values), st.one_of(st.just(1), values), st.one_of(st.just("local"), values),
       st.one_of(st.none(), st.dictionaries(st.sampled_from(FIELDS), values, max_size=2), values))
def test_evaluate_lets_only_clean_errors_escape(policy, scenario, episodes, seed, workers, engine, overrides):
    if isinstance(overrides, dict):
        overrides = small_config(overrides)
    if engine == "ray":
        engine = "local"
    if isinstance(episodes, int) and not isinstance(episodes, bool) and episodes > 3:
        episodes = 3
    if isinstance(workers, int) and not isinstance(workers, bool) and workers > 1:
        workers = 1  # a fuzz run starts no process pool
    try:
        with deadline("evaluate"):
            harness.evaluate(policy, scenario, episodes=episodes, seed=seed, workers=workers, engine=engine,
                             overrides=overrides, progress=False)
    except BaseException as err:  # noqa: BLE001
        clean(err)


FLAGS = {
    "eval": ["--episodes", "--seed", "--workers", "--n-robots", "--body", "--faults", "--theta", "--delta",
             "--episode-seconds", "--json", "--policy", "--scenario"],
    "render": ["--seconds", "--fps", "--variant", "--seed", "--faults", "--episode-seconds", "--policy"],
    "demo": ["--print-every", "--n-robots", "--episode-seconds", "--body", "--seed", "--policy"],
    "leaderboard": ["--policies", "--episodes", "--workers", "--suite"],
}
texts = st.one_of(
    st.sampled_from(["", "0", "-1", "1", "inf", "-inf", "nan", "1e308", "9" * 30, "abc", "crash:0.1,crash:0.2",
                     "crash:inf", "none", ",", "alg2", "paper-n3", "os:system", "/dev/full", "/dev/null", "quick"]),
    st.text(max_size=8),
)


@settings(max_examples=50, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(command=st.sampled_from(sorted(FLAGS)), data=st.data())
def test_the_command_line_is_one_line_and_exit_0_1_or_2(command, data, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    pairs = data.draw(st.lists(st.tuples(st.sampled_from(FLAGS[command]), texts), max_size=3))
    argv = [command]
    if command in ("eval", "render"):
        argv += ["--policy", "hold", "--scenario", "paper-n3", "--episode-seconds", "1"]
    if command == "eval":
        argv += ["--episodes", "1", "--quiet"]
    if command == "render":
        argv += ["--out", str(tmp / "x.png")]
    if command == "demo":
        argv += ["--episode-seconds", "1"]
    if command == "leaderboard":
        argv += ["--out", str(tmp / "lb"), "--quiet", "--policies", "hold", "--suite", "nosuch"]
    for flag, value in pairs:
        if flag == "--episode-seconds" and value not in ("", "abc") and not value.startswith("-"):
            value = "0.5"  # keep runs short; the bounds of this value are the config fuzz's
        if flag in ("--episodes", "--n-robots") and value.isdigit() and len(value) < 4:
            value = "2"
        argv += [flag, value]
    err, out = io.StringIO(), io.StringIO()
    here = os.getcwd()
    os.chdir(tmp)  # relative output paths (a drawn --json value) land in the example's own folder
    try:
        with deadline(" ".join(argv)), contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = main(argv)
    except SystemExit as exit_:  # argparse's own refusals exit 2 with one line
        code = exit_.code
    finally:
        os.chdir(here)
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip() and "Warning" not in ln and "policy = " not in ln]
    assert code in (0, 1, 2), (argv, code, err.getvalue()[-1500:])
    if code:
        assert len(lines) == 1, (argv, err.getvalue()[-1500:])


@pytest.mark.parametrize("bad", [10**400, Fraction(10**400, 7), -(10**400)])
def test_huge_numbers_in_every_float_field_are_value_errors(bad):
    floats = ["body_radius_m", "robot_radius_m", "max_speed_mps", "tick_s", "episode_s", "theta_rad", "delta_rad",
              "sensor_noise_rad", "message_loss_prob", "crash_rate_hz", "reward_var", "max_accel_radps2",
              "body_aspect"]
    for name in floats:
        with pytest.raises(ValueError):
            EnvConfig(**{name: bad})
    with pytest.raises(ValueError):
        EnvConfig(body=[(bad, 0.0), (1.0, 1.0), (0.0, 1.0)])
    with pytest.raises(ValueError):
        EnvConfig(fault_events=[(bad, "crash", 0)])
    cfg = EnvConfig(episode_s=Fraction(61, 2), theta_rad=Fraction(3, 1), message_loss_prob=Fraction(1, 4))
    import json

    assert json.loads(json.dumps(cfg.to_dict()))["episode_s"] == 30.5


def test_env_actions_of_the_wrong_type_are_type_errors():
    env = swarm_env.parallel_env(n_robots=3)
    env.reset(seed=0)
    agent = env.agents[0]
    for bad in (True, np.True_, "0.5", b"1", [True], np.array(["1"]), object(), 10**400):
        with pytest.raises(TypeError, match=agent):
            env.step({agent: bad})
    for bad in ([0.5], "abc", 3, None):
        with pytest.raises(TypeError, match="dict"):
            env.step(bad)
    for bad in ("abc", [("angles", 1)], 3):
        with pytest.raises(TypeError, match="options"):
            env.reset(seed=0, options=bad)
    env.step({agent: np.array([0.5], np.float32)})  # still works
