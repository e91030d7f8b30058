"""The paper's scripted policies (baselines.paper): decisions on hand-made observations, shapes, absent rows,
warnings and errors, an independent loop-based reference for Algorithm 1, and every policy run by name through
``swarm_env.make_policy`` on the PettingZoo env and on the batched core."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env.baselines.paper import Alg1Policy, Alg2Policy, MidpointPolicy, ThresholdWarning
from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.observations import GAP_SCALE_RAD, ObsLayout

TWO_PI = 2.0 * math.pi
ACTION_TYPES = ("continuous", "discrete")
# Continuous fraction of tau -> discrete action, for the three speeds a scripted rule can take.
DISCRETE = {-1.0: 0, 0.0: 1, 1.0: 2}
QUIET = settings(max_examples=60, deadline=None, database=None)


def quiet_alg2(cfg: EnvConfig, **kw) -> Alg2Policy:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThresholdWarning)
        return Alg2Policy(cfg, **kw)


def local_rows(cfg: EnvConfig, ahead_rad, behind_rad) -> np.ndarray:
    """Observations (M, dim) of live robots with the given own gaps (other features arbitrary but plausible)."""
    lay = ObsLayout(cfg.k_hops, cfg.n_slots, cfg.privileged_obs, cfg.tau_radps)
    ahead = np.atleast_1d(np.asarray(ahead_rad, dtype=np.float64))
    behind = np.atleast_1d(np.asarray(behind_rad, dtype=np.float64))
    obs = np.zeros((ahead.size, lay.dim), dtype=np.float32)
    obs[:, lay.gaps] = 0.3  # neighbours' gaps: irrelevant to these local rules
    obs[:, lay.own_gap_ahead] = ahead / GAP_SCALE_RAD
    obs[:, lay.own_gap_behind] = behind / GAP_SCALE_RAD
    obs[:, lay.neighbour_live] = 1.0
    obs[:, lay.plans] = 1.0
    return obs


def ring_rows(cfg: EnvConfig, gaps_rad: np.ndarray) -> np.ndarray:
    """Privileged observations of every robot of one ring with the given gaps (gaps[m] = ahead of robot m)."""
    lay = ObsLayout(cfg.k_hops, cfg.n_slots, True, cfg.tau_radps)
    n = len(gaps_rad)
    obs = np.zeros((n, lay.dim), dtype=np.float32)
    for i in range(n):
        ring = np.roll(gaps_rad, -i)
        obs[i, lay.ring_gaps] = -1.0
        obs[i, lay.ring_gaps.start : lay.ring_gaps.start + n] = ring / GAP_SCALE_RAD
        obs[i, lay.own_gap_ahead] = ring[0] / GAP_SCALE_RAD
        obs[i, lay.own_gap_behind] = ring[-1] / GAP_SCALE_RAD
        obs[i, lay.plans] = 1.0
    return obs


def expect(cfg: EnvConfig, fracs) -> np.ndarray:
    """The action encoding of speeds given as fractions of tau."""
    f = np.asarray(fracs, dtype=np.float64)
    if cfg.action_type == "discrete":
        return np.rint(np.clip(f, -1, 1)).astype(np.int64) + 1
    return f.astype(np.float32)


# --------------------------------------------------------------------------------------------- Algorithm 2
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_alg2_decisions(action_type):
    cfg = EnvConfig(n_robots=6, action_type=action_type)
    pol = quiet_alg2(cfg)
    behind = np.array([0.5, 0.5, 0.5, 0.5, 0.9, 0.5, 1.0])
    ahead = np.array([0.75, 0.69, 0.31, 0.2, 0.9, 0.5001 + 0.2, 1.0 - 0.2001])
    # +tau: ahead wins by > psi; within psi (either side): stop; -tau: behind wins by > psi
    want = [1.0, 0.0, 0.0, -1.0, 0.0, 1.0, -1.0]
    act, state = pol.predict(local_rows(cfg, ahead, behind))
    assert state is None
    np.testing.assert_array_equal(act, expect(cfg, want))
    assert act.dtype == (np.int64 if action_type == "discrete" else np.float32)


@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_alg2_psi_is_configurable(action_type):
    cfg = EnvConfig(n_robots=6, action_type=action_type)
    rows = local_rows(cfg, [0.6, 0.6], [0.5, 0.7])
    np.testing.assert_array_equal(quiet_alg2(cfg).predict(rows)[0], expect(cfg, [0, 0]))
    np.testing.assert_array_equal(quiet_alg2(cfg, psi_rad=0.05).predict(rows)[0], expect(cfg, [1, -1]))
    with pytest.raises(ValueError, match="psi_rad"):
        Alg2Policy(cfg, psi_rad=-0.1)


def test_alg2_warns_on_the_table1_boundary(monkeypatch):
    import swarm_env.baselines.paper as paper

    monkeypatch.setattr(paper, "_WARNED", set())  # whatever warned earlier in this process
    cfg = EnvConfig()
    with pytest.warns(ThresholdWarning, match=r"exactly on.*4 \* tau \* Delta_t.*own Table 1 values.*kept on purpose"):
        Alg2Policy(cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Alg2Policy(cfg, psi_rad=0.25)  # psi > 4 tau Delta_t = 0.2: no warning
    # Delta_t is the longest planning period: 10 ticks = 1 s makes the bound 0.4 rad
    with pytest.warns(ThresholdWarning, match="below"):
        Alg2Policy(cfg.replace(period_max_ticks=10), psi_rad=0.25)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Alg2Policy(cfg)  # once per process and value: a run builds the policy many times


# --------------------------------------------------------------------------------------------- midpoint
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_midpoint_decisions(action_type):
    cfg = EnvConfig(n_robots=6, action_type=action_type)  # period 0.5 s, tau 0.1 rad/s
    pol = MidpointPolicy(cfg)
    ahead = np.array([0.52, 0.48, 0.6, 0.2, 0.7])
    behind = np.array([0.48, 0.52, 0.4, 0.6, 0.7])
    # command = (ahead - behind) / 2 / 0.5 s: 0.04 rad/s = 0.4 tau; saturates at +-tau; 0 when even
    want = np.array([0.4, -0.4, 1.0, -1.0, 0.0])
    act, _ = pol.predict(local_rows(cfg, ahead, behind))
    if action_type == "continuous":
        np.testing.assert_allclose(act, want, atol=1e-5)
    else:
        np.testing.assert_array_equal(act, [1, 1, 2, 0, 1])  # nearest of -tau, 0, +tau
    half, _ = MidpointPolicy(cfg, gain=0.5).predict(local_rows(cfg, ahead[:2], behind[:2]))
    if action_type == "continuous":
        np.testing.assert_allclose(half, [0.2, -0.2], atol=1e-5)
    with pytest.raises(ValueError, match="gain"):
        MidpointPolicy(cfg, gain=0.0)


# --------------------------------------------------------------------------------------------- Algorithm 1
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_alg1_hand_made_ring(action_type):
    cfg = EnvConfig(n_robots=5, privileged_obs=True, action_type=action_type)
    # gaps ahead of robots 0..4. Robot 0: behind xi_4 = 1.0 = ahead xi_0 (LE); robot 1: 1.0 / 1.0 (LE);
    # robot 2: behind 1.0 < ahead 1.5 (UE, +tau); robot 3: 1.5 < 1.783 (UE, +tau); robot 4: 1.783 > 1.0 (UE, -tau).
    g = np.array([1.0, 1.0, 1.5, 0.0, 1.0])
    g[3] = TWO_PI - g.sum()
    pol = Alg1Policy(cfg)
    s = pol.speeds_radps(ring_rows(cfg, g)) / cfg.tau_radps
    # robot 0: minR = 2 (robot 2, +tau), minL = 1 (robot 4, -tau): (1 * 1 + 2 * -1) / 3 = -1/3
    # robot 1: minR = 1 (robot 2, +tau), minL = 2 (robot 4, -tau): (2 * 1 + 1 * -1) / 3 = +1/3
    np.testing.assert_allclose(s, [-1 / 3, 1 / 3, 1.0, 1.0, -1.0], atol=1e-6)
    act, _ = pol.predict(ring_rows(cfg, g))
    if action_type == "continuous":
        np.testing.assert_allclose(act, [-1 / 3, 1 / 3, 1, 1, -1], atol=1e-6)
    else:
        np.testing.assert_array_equal(act, [1, 1, 2, 2, 0])


def test_alg1_global_even_state_and_tolerance():
    cfg = EnvConfig(n_robots=6, privileged_obs=True)
    even = np.full(6, TWO_PI / 6)
    np.testing.assert_array_equal(Alg1Policy(cfg).predict(ring_rows(cfg, even))[0], np.zeros(6))
    # neighbouring gaps differing by 4e-4 rad: equal within the default 1e-3 tolerance, not within 1e-4
    g = even + 2e-4 * np.array([1, -1, 1, -1, 1, -1])
    np.testing.assert_array_equal(Alg1Policy(cfg).predict(ring_rows(cfg, g))[0], np.zeros(6))
    tight = Alg1Policy(cfg, tol_rad=1e-4).predict(ring_rows(cfg, g))[0]
    np.testing.assert_array_equal(np.abs(tight), np.ones(6))
    with pytest.raises(ValueError, match="tol_rad"):
        Alg1Policy(cfg, tol_rad=-1.0)


def test_alg1_needs_privileged_obs():
    with pytest.raises(ValueError, match="privileged_obs=True"):
        Alg1Policy(EnvConfig(n_robots=4))
    pol = Alg1Policy(EnvConfig(n_robots=4, privileged_obs=True))
    short = local_rows(EnvConfig(n_robots=4), [0.5], [0.4])
    with pytest.raises(ValueError, match="privileged_obs=True"):
        pol.predict(short)
    with pytest.raises(ValueError, match="privileged_obs"):
        swarm_env.make_policy("alg1", EnvConfig(n_robots=4))


def reference_alg1(angles: np.ndarray, tau: float, tol: float) -> np.ndarray:
    """Algorithm 1 written robot by robot from the angles, walking the ring (independent of the policy code)."""
    n = len(angles)
    order = np.argsort(angles)
    p = angles[order]
    gaps = [(p[(m + 1) % n] - p[m]) % TWO_PI if n > 1 else TWO_PI for m in range(n)]

    def diff(m):
        return gaps[m % n] - gaps[(m - 1) % n]

    def rule(m):
        d = diff(m)
        return tau if d > 0 else -tau

    def ue(m):
        return abs(diff(m)) > tol

    out_sorted = np.zeros(n)
    for m in range(n):
        if ue(m):
            out_sorted[m] = rule(m)
            continue
        min_r = next((k for k in range(1, n) if ue(m + k)), -1)
        min_l = next((k for k in range(1, n) if ue(m - k)), -1)
        s_r = rule(m + min_r) if min_r != -1 else 0.0
        s_l = rule(m - min_l) if min_l != -1 else 0.0
        out_sorted[m] = 0.0 if min_l == -1 and min_r == -1 else (min_l * s_r + min_r * s_l) / (min_l + min_r)
    out = np.empty(n)
    out[order] = out_sorted
    return out


@st.composite
def runs_of_equal_gaps(draw):
    """Gaps made of runs of equal values (so that LocalEven robots exist), scaled to sum to 2 pi."""
    n_runs = draw(st.integers(1, 5))
    lengths = draw(st.lists(st.integers(1, 4), min_size=n_runs, max_size=n_runs))
    values = draw(st.lists(st.floats(1.0, 3.0), min_size=n_runs, max_size=n_runs))
    gaps = np.repeat(values, lengths)
    gaps = gaps / gaps.sum() * TWO_PI
    shift = draw(st.integers(0, len(gaps) - 1))
    return np.roll(gaps, shift), draw(st.floats(0.0, TWO_PI))


@QUIET
@given(runs_of_equal_gaps())
def test_alg1_matches_a_loop_reference_on_the_core(case):
    gaps, start = case
    n = len(gaps)
    assume(n >= 2)
    vals = np.unique(np.round(gaps, 9))
    # keep clear of the tolerance: two different gap values differ by much more than tol (float32 observations)
    assume(vals.size == 1 or np.diff(vals).min() > 1e-2)
    cfg = EnvConfig(n_robots=n, privileged_obs=True)
    assume(gaps.min() > cfg.min_separation_rad * 1.01)
    angles = np.mod(start + np.concatenate([[0.0], np.cumsum(gaps)[:-1]]), TWO_PI)
    core = Core(cfg)
    core.reset(seed=0, options={"angles": angles})
    pol = Alg1Policy(cfg)
    got = pol.speeds_radps(core.observe()[0])
    want = reference_alg1(core.angle_rad[0], cfg.tau_radps, pol.tol_rad)
    np.testing.assert_allclose(got, want, atol=1e-9)


# --------------------------------------------------------------------------------------------- shared
@pytest.mark.parametrize("name", ["alg1", "alg2", "midpoint"])
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_shapes_and_absent_rows(name, action_type):
    cfg = EnvConfig(n_robots=3, n_spare=2, privileged_obs=True, action_type=action_type)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThresholdWarning)
        pol = swarm_env.make_policy(name, cfg)
    core = Core(cfg, batch_size=4)
    core.reset(seed=1)
    obs = core.observe()  # (4, 5, dim); slots 3 and 4 are absent: all-zero rows
    assert not obs[:, 3:].any()
    flat, _ = pol.predict(obs.reshape(-1, obs.shape[-1]))
    assert flat.shape == (20,)
    stop = 1 if action_type == "discrete" else 0.0
    np.testing.assert_array_equal(flat.reshape(4, 5)[:, 3:], stop)
    batched, _ = pol.predict(obs)
    assert batched.shape == (4, 5)
    np.testing.assert_array_equal(batched.reshape(-1), flat)
    one, _ = pol.predict(obs[0, 0])
    assert one.shape == ()
    assert one == flat[0]
    zeros, _ = pol.predict(np.zeros((7, obs.shape[-1]), dtype=np.float32))
    np.testing.assert_array_equal(zeros, np.full(7, stop))
    state = object()
    assert pol.predict(obs, state=state, episode_start=np.ones(20, bool))[1] is state
    with pytest.raises(ValueError, match="features"):
        pol.predict(obs[..., :5])


def test_registered_with_summaries():
    specs = {s.name: s for s in swarm_env.registered_policies()}
    for name, cls in (("alg1", "Alg1Policy"), ("alg2", "Alg2Policy"), ("midpoint", "MidpointPolicy")):
        assert specs[name].entry_point == f"swarm_env.baselines.paper:{cls}"
        assert specs[name].summary


@pytest.mark.parametrize("name", ["alg1", "alg2", "midpoint"])
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_runs_by_name_on_the_pettingzoo_env(name, action_type):
    cfg = EnvConfig(n_robots=6, privileged_obs=True, action_type=action_type, episode_s=20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThresholdWarning)
        pol = swarm_env.make_policy(name, cfg)
    env = swarm_env.parallel_env(cfg, seed=3)
    obs, infos = env.reset(seed=3)
    start = infos["robot_0"]["gap_var"]
    steps = 0
    while env.agents:
        names = list(env.agents)
        act, _ = pol.predict(np.stack([obs[a] for a in names]))
        for a, x in zip(names, act):
            assert env.action_space(a).contains(np.asarray([x], np.float32) if action_type == "continuous" else int(x))
        obs, rewards, terms, truncs, infos = env.step({a: act[i] for i, a in enumerate(names)})
        steps += 1
    assert steps == cfg.max_ticks
    assert infos["robot_0"]["gap_var"] < start  # every one of them spreads the robots out from this start


@pytest.mark.parametrize("name", ["alg1", "alg2", "midpoint"])
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_runs_by_name_on_the_batched_core(name, action_type):
    cfg = EnvConfig(n_robots=8, privileged_obs=True, action_type=action_type)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThresholdWarning)
        pol = swarm_env.make_policy(name, cfg)
    core = Core(cfg, batch_size=16)
    core.reset(seed=11)
    start = core.metrics.gap_var.copy()
    for _ in range(300):
        act, _ = pol.predict(core.observe().reshape(16 * core.N, -1))
        core.step(act)
    assert np.all(core.metrics.gap_var < start)
    assert np.mean(core.metrics.safe) == 1.0
