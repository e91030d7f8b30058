"""The consensus rules (baselines.consensus): each idea against an independent reference computed from the robots'
angles (observations built by the core's own kernel), the state kept across ticks, and the tuned-parameter file's
validation. Each test fails on a plausible slip: a flipped sign, a window off by one, the period taken for the
tick, a filter that forgets its prediction, a state that leaks across rows or episodes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import swarm_env
from swarm_env.baselines.consensus import (
    ConsensusParams,
    ConsensusPolicy,
    ConsensusState,
    consensus_step,
    load_tuned,
    tuned_params,
)
from swarm_env.baselines.paper import MidpointPolicy
from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.task import layout_for

TWO_PI = 2 * math.pi
RULES = ("window", "heavyball", "feedforward", "filtered", "faultaware")


def ring_obs(cfg: EnvConfig, angles: np.ndarray, periods: int | None = None) -> tuple[Core, np.ndarray]:
    """A core reset to ``angles`` (every robot planning now) and its observations (N, dim)."""
    core = Core(cfg, batch_size=1)
    n = len(angles)
    opts = {"angles": np.asarray(angles, float), "phases": np.zeros(n)}
    if periods is not None:
        opts["periods"] = np.full(n, periods)
    core.reset(seed=0, options=opts)
    return core, core.observe()[0].copy()


def offsets(angles: np.ndarray, i: int, hops: int) -> tuple[np.ndarray, np.ndarray]:
    """(ahead, behind) positions (radians from robot i, ahead positive) of its 1..hops neighbours, from the angles."""
    order = np.argsort(np.mod(angles, TWO_PI))
    pos = np.mod(angles[order], TWO_PI)
    k = int(np.flatnonzero(order == i)[0])
    n = len(angles)
    assert hops < n
    ahead = np.array([(pos[(k + j) % n] - pos[k]) % TWO_PI for j in range(1, hops + 1)])
    behind = np.array([-((pos[k] - pos[(k - j) % n]) % TWO_PI) for j in range(1, hops + 1)])
    return ahead, behind


def random_ring(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    gaps = rng.uniform(0.5, 1.5, n)
    return np.cumsum(gaps / gaps.sum() * TWO_PI)


# ---------------------------------------------------------------------------------------------- wide window
@pytest.mark.parametrize("window", [1, 2, 3])
def test_window_heads_for_the_mean_of_its_w_nearest_neighbours(window):
    cfg = EnvConfig(n_robots=12, k_hops=2, robot_radius_m=0.0)
    angles = random_ring(12, window)
    _, obs = ring_obs(cfg, angles)
    gain = 0.01  # small: no command reaches tau, so the clip hides nothing
    pol = ConsensusPolicy(cfg, window=window, gain=gain)
    act, _ = pol.predict(obs, episode_start=np.ones(12, bool))
    period_s = cfg.period_ticks * cfg.tick_s
    for i in range(12):
        ahead, behind = offsets(angles, i, window)
        x = (ahead.sum() + behind.sum()) / (2 * window)
        assert act[i] * cfg.tau_radps == pytest.approx(gain * x / period_s, rel=1e-4, abs=1e-7), i


def test_the_default_parameters_are_the_midpoint_rule():
    cfg = EnvConfig(n_robots=9)
    _, obs = ring_obs(cfg, random_ring(9, 3))
    a, _ = ConsensusPolicy(cfg).predict(obs, episode_start=np.ones(9, bool))
    b, _ = MidpointPolicy(cfg).predict(obs)
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_a_window_wider_than_the_view_is_refused():
    with pytest.raises(ValueError, match="k_hops"):
        ConsensusPolicy(EnvConfig(k_hops=2), window=4)


# ---------------------------------------------------------------------------------------------- the period
@pytest.mark.parametrize("period_ticks", [2, 5, 9])
def test_the_gain_divides_by_the_planning_period_in_seconds(period_ticks):
    cfg = EnvConfig(n_robots=6, period_ticks=period_ticks, tick_s=0.1, robot_radius_m=0.0)
    angles = np.array([0.0, 1.0, 2.2, 3.1, 4.4, 5.5])
    _, obs = ring_obs(cfg, angles, periods=period_ticks)
    act, _ = ConsensusPolicy(cfg, gain=0.01).predict(obs, episode_start=np.ones(6, bool))
    ahead, behind = offsets(angles, 2, 1)
    want = 0.01 * (ahead[0] + behind[0]) / 2 / (period_ticks * cfg.tick_s)
    assert act[2] * cfg.tau_radps == pytest.approx(want, rel=1e-4)


def test_period_mix_sits_between_the_shortest_and_the_longest_period():
    cfg = EnvConfig(n_robots=6, period_ticks=3, period_max_ticks=8, robot_radius_m=0.0)
    angles = np.array([0.0, 1.0, 2.2, 3.1, 4.4, 5.5])
    _, obs = ring_obs(cfg, angles, periods=3)
    act, _ = ConsensusPolicy(cfg, gain=0.01, period_mix=0.4).predict(obs, episode_start=np.ones(6, bool))
    ahead, behind = offsets(angles, 2, 1)
    want = 0.01 * (ahead[0] + behind[0]) / 2 / ((3 + 0.4 * 5) * cfg.tick_s)
    assert act[2] * cfg.tau_radps == pytest.approx(want, rel=1e-4)


def _one_row(cfg: EnvConfig, ahead_rad: float, behind_rad: float, plans: bool, own_speed=0.0, nb_speed=0.0,
             live=1.0) -> np.ndarray:
    """One robot's observation: gaps of ``ahead_rad`` ahead and ``behind_rad`` behind, the others even."""
    lay = layout_for(cfg)
    k = cfg.k_hops
    o = np.zeros((1, lay.dim), np.float32)
    g = np.full(2 * k + 2, 0.5)
    g[k], g[k + 1] = behind_rad, ahead_rad
    o[0, lay.gaps] = g / math.pi
    o[0, lay.speeds] = nb_speed / cfg.tau_radps
    o[0, lay.own_speed] = own_speed / cfg.tau_radps
    o[0, lay.neighbour_live] = live
    o[0, lay.plans] = float(plans)
    return o


def test_learn_period_divides_by_the_ticks_between_its_own_planning_ticks():
    cfg = EnvConfig(n_robots=6, period_ticks=3, period_max_ticks=8, robot_radius_m=0.0)
    pol = ConsensusPolicy(cfg, gain=0.02, learn_period=True, period_mix=0.0)
    o = _one_row(cfg, 0.6, 0.5, plans=True)
    first, _ = pol.predict(o, episode_start=np.array([True]))
    assert first[0] * cfg.tau_radps == pytest.approx(0.02 * 0.05 / (3 * 0.1), rel=1e-4)  # before a period is known
    for _ in range(6):  # moving, not planning
        pol.predict(_one_row(cfg, 0.6, 0.5, plans=False), episode_start=np.array([False]))
    act, _ = pol.predict(o, episode_start=np.array([False]))  # 7 ticks after the last planning tick
    assert act[0] * cfg.tau_radps == pytest.approx(0.02 * 0.05 / (7 * 0.1), rel=1e-4)


def test_a_stopped_robot_does_not_measure_its_period():
    # A stopped robot plans on the next tick: the interval between two plans says nothing about its period.
    cfg = EnvConfig(n_robots=6, period_ticks=5, period_max_ticks=8, robot_radius_m=0.0)
    pol = ConsensusPolicy(cfg, gain=0.02, learn_period=True, period_mix=1.0)
    pol.predict(_one_row(cfg, 0.5, 0.5, plans=True), episode_start=np.array([True]))  # even: stops
    act, _ = pol.predict(_one_row(cfg, 0.6, 0.5, plans=True), episode_start=np.array([False]))
    assert act[0] * cfg.tau_radps == pytest.approx(0.02 * 0.05 / (8 * 0.1), rel=1e-4)


def test_a_command_is_held_between_planning_ticks():
    cfg = EnvConfig(n_robots=6, robot_radius_m=0.0)
    pol = ConsensusPolicy(cfg, gain=0.02)
    a0, _ = pol.predict(_one_row(cfg, 0.6, 0.5, plans=True), episode_start=np.array([True]))
    a1, _ = pol.predict(_one_row(cfg, 0.9, 0.2, plans=False), episode_start=np.array([False]))
    assert a1[0] == a0[0] != 0.0


# ------------------------------------------------------------------------------------ momentum, feed-forward
def test_heavy_ball_adds_beta_times_the_robots_own_speed():
    cfg = EnvConfig(n_robots=6)
    pol = ConsensusPolicy(cfg, window=3, momentum=0.4)
    act, _ = pol.predict(_one_row(cfg, 0.5, 0.5, plans=True, own_speed=0.05), episode_start=np.array([True]))
    assert act[0] * cfg.tau_radps == pytest.approx(0.4 * 0.05, rel=1e-4)


@pytest.mark.parametrize("window", [1, 2, 3])
def test_feedforward_adds_the_mean_broadcast_speed_of_the_window(window):
    cfg = EnvConfig(n_robots=8, k_hops=2)
    lay = layout_for(cfg)
    o = _one_row(cfg, 0.5, 0.5, plans=True)
    speeds = np.array([0.01, 0.02, 0.0, 0.04, 0.08])  # r_-2 .. r_2 rad/s (own speed 0)
    o[0, lay.speeds] = speeds / cfg.tau_radps
    act, _ = ConsensusPolicy(cfg, window=window, feedforward=0.7).predict(o, episode_start=np.array([True]))
    ext = np.concatenate([[speeds[0]], speeds, [speeds[-1]]])  # r_+-3: the speed of r_+-2 (not observed)
    want = 0.7 * np.mean([ext[3 + j] for j in range(1, window + 1)] + [ext[3 - j] for j in range(1, window + 1)])
    assert act[0] * cfg.tau_radps == pytest.approx(want, rel=1e-4)


# ------------------------------------------------------------------------------------------- filtered gaps
def test_the_filter_blends_its_prediction_with_the_measurement():
    cfg = EnvConfig(n_robots=8, tick_s=0.1)
    alpha, v = 0.25, 0.03  # r_1 moves ahead at v: the gap ahead grows by v * tick per tick
    pol = ConsensusPolicy(cfg, gain=0.01, filter_alpha=alpha)
    lay = layout_for(cfg)

    def obs(ahead):
        o = _one_row(cfg, ahead, 0.5, plans=True)
        o[0, lay.own_speed + 1] = v / cfg.tau_radps
        return o

    pol.predict(obs(0.5), episode_start=np.array([True]))
    act, _ = pol.predict(obs(0.6), episode_start=np.array([False]))  # measured 0.6, predicted 0.5 + v * 0.1
    pred = 0.5 + v * 0.1
    est = pred + alpha * (0.6 - pred)
    assert act[0] * cfg.tau_radps == pytest.approx(0.01 * (est - 0.5) / 2 / 0.5, rel=1e-3)


def test_a_jump_restarts_the_filter_and_a_lost_neighbour_boosts_the_gain():
    cfg = EnvConfig(n_robots=8)
    pol = ConsensusPolicy(cfg, gain=0.01, filter_alpha=0.1, jump=0.5, boost=3.0, alarm_periods=2.0)
    pol.predict(_one_row(cfg, 0.5, 0.5, plans=True), episode_start=np.array([True]))
    act, _ = pol.predict(_one_row(cfg, 1.0, 0.5, plans=True), episode_start=np.array([False]))  # r_1 lost
    assert act[0] * cfg.tau_radps == pytest.approx(3.0 * 0.01 * 0.5 / 2 / 0.5, rel=1e-3)
    # the alarm ends after alarm_periods * period ticks (10): then the plain gain again
    for _ in range(10):
        act, _ = pol.predict(_one_row(cfg, 1.0, 0.5, plans=True), episode_start=np.array([False]))
    assert act[0] * cfg.tau_radps == pytest.approx(0.01 * 0.5 / 2 / 0.5, rel=1e-3)


def test_without_a_jump_the_filter_keeps_smoothing():
    cfg = EnvConfig(n_robots=8)
    pol = ConsensusPolicy(cfg, gain=0.01, filter_alpha=0.1, jump=math.inf, boost=3.0)
    pol.predict(_one_row(cfg, 0.5, 0.5, plans=True), episode_start=np.array([True]))
    act, _ = pol.predict(_one_row(cfg, 1.0, 0.5, plans=True), episode_start=np.array([False]))
    assert act[0] * cfg.tau_radps == pytest.approx(0.01 * 0.05 / 2 / 0.5, rel=1e-3)


# ---------------------------------------------------------------------------------------------- faults
def test_skip_stuck_averages_over_live_neighbours_only():
    cfg = EnvConfig(n_robots=12, k_hops=2, robot_radius_m=0.0)
    angles = random_ring(12, 7)
    core, _ = ring_obs(cfg, angles)
    i = 5
    order = np.argsort(np.mod(angles, TWO_PI))
    k = int(np.flatnonzero(order == i)[0])
    stuck = int(order[(k + 1) % 12])  # r_1 of robot i gets stuck
    core.live[0, stuck] = False
    obs = core.observe()[0]
    pol = ConsensusPolicy(cfg, window=2, gain=0.01, skip_stuck=True)
    act, _ = pol.predict(obs, episode_start=np.ones(12, bool))
    ahead, behind = offsets(angles, i, 3)
    x = (ahead[1] + ahead[2] + behind[0] + behind[1]) / 4  # ahead: r_2, r_3 (the live ones)
    assert act[i] * cfg.tau_radps == pytest.approx(0.01 * x / 0.5, rel=1e-4)
    plain, _ = ConsensusPolicy(cfg, window=2, gain=0.01).predict(obs, episode_start=np.ones(12, bool))
    x_plain = (ahead[0] + ahead[1] + behind[0] + behind[1]) / 4
    assert plain[i] * cfg.tau_radps == pytest.approx(0.01 * x_plain / 0.5, rel=1e-4)


def test_the_deadband_stops_a_robot_near_its_target():
    cfg = EnvConfig(n_robots=8)
    pol = ConsensusPolicy(cfg, gain=1.0, deadband=0.1)  # mean gap 0.5: stop within 0.05 rad
    near, _ = pol.predict(_one_row(cfg, 0.58, 0.5, plans=True), episode_start=np.array([True]))  # x = 0.04
    far, _ = pol.predict(_one_row(cfg, 0.62, 0.5, plans=True), episode_start=np.array([True]))  # x = 0.06
    assert near[0] == 0.0 and far[0] > 0.0


# ------------------------------------------------------------------------------------------------ state
def test_state_is_per_row_and_resets_with_episode_start():
    cfg = EnvConfig(n_robots=8)
    params = dict(gain=0.01, filter_alpha=0.2, learn_period=True)
    rows = [_one_row(cfg, 0.5 + 0.1 * j, 0.5, plans=True) for j in range(3)]
    batch = ConsensusPolicy(cfg, **params)
    alone = [ConsensusPolicy(cfg, **params) for _ in range(3)]
    for t in range(4):
        o = np.concatenate([r + 0.01 * t for r in rows])
        o[:, layout_for(cfg).plans] = 1.0
        a, _ = batch.predict(o, episode_start=np.full(3, t == 0))
        b = [p.predict(o[j : j + 1], episode_start=np.array([t == 0]))[0][0] for j, p in enumerate(alone)]
        np.testing.assert_array_equal(a, b)
    fresh = ConsensusPolicy(cfg, **params).predict(rows[0], episode_start=np.array([True]))[0]
    again = alone[0].predict(rows[0], episode_start=np.array([True]))[0]
    np.testing.assert_array_equal(fresh, again)


def test_a_robot_that_joins_starts_with_a_fresh_filter():
    cfg = EnvConfig(n_robots=8)
    pol = ConsensusPolicy(cfg, gain=0.01, filter_alpha=0.1)
    zero = np.zeros_like(_one_row(cfg, 0.5, 0.5, plans=True))
    pol.predict(_one_row(cfg, 0.5, 0.5, plans=True), episode_start=np.array([True]))
    pol.predict(zero, episode_start=np.array([False]))  # the slot is idle (its robot crashed) ...
    act, _ = pol.predict(_one_row(cfg, 1.0, 0.5, plans=True), episode_start=np.array([False]))  # ... then joined
    assert act[0] * cfg.tau_radps == pytest.approx(0.01 * 0.5 / 2 / 0.5, rel=1e-3)


def test_consensus_step_is_the_policy_as_a_function():
    cfg = EnvConfig(n_robots=10, sensor_noise_rad=0.01)
    core = Core(cfg, batch_size=2)
    core.reset(seed=1)
    params = ConsensusParams(window=3, gain=0.8, feedforward=0.5, filter_alpha=0.5)
    pol = ConsensusPolicy(cfg, params)
    state = ConsensusState(20, 2 * cfg.k_hops + 2)
    for t in range(30):
        obs = core.observe().reshape(20, -1)
        a, _ = pol.predict(obs, episode_start=np.full(20, t == 0))
        u = consensus_step(obs, layout_for(cfg), params, cfg, state, np.full(20, t == 0))
        np.testing.assert_allclose(a, (u / cfg.tau_radps).astype(np.float32))
        core.step(a.reshape(2, 10))


# ------------------------------------------------------------------------------------------ closed loop
def _time_to_goal(name: str, cfg: EnvConfig, seeds: list[int]) -> np.ndarray:
    from swarm_env.evaluation.harness import run_episodes

    recs = run_episodes(name, cfg, seeds)
    return np.array([r["time_to_goal_s"] if r["reached_goal"] else np.inf for r in recs])


@pytest.mark.parametrize("name", RULES)
def test_every_rule_reaches_a_tight_goal_faster_than_midpoint(name):
    cfg = EnvConfig(n_robots=20, delta_rad=0.05 * TWO_PI / 20, episode_s=60.0)
    seeds = list(range(6))
    mid = _time_to_goal("midpoint", cfg, seeds)
    t = _time_to_goal(name, cfg, seeds)
    assert np.all(np.isfinite(t)), t
    assert np.median(t) < np.median(mid), (t, mid)


@pytest.mark.parametrize("name", RULES)
def test_every_rule_is_registered_as_a_local_scripted_policy_with_a_summary(name):
    spec = swarm_env.policies.policy_spec(name)
    assert spec.scripted_local and spec.summary and not spec.env_overrides
    pol = swarm_env.make_policy(name, EnvConfig(action_type="discrete"))
    act, _ = pol.predict(_one_row(EnvConfig(), 0.9, 0.5, plans=True), episode_start=np.array([True]))
    assert act.dtype == np.int64 and act[0] == 2


def test_scripted_local_policies_lists_the_tagged_rules_and_not_the_privileged_or_learned_ones():
    names = swarm_env.policies.scripted_local_policies()
    assert set(RULES) | {"alg2", "midpoint"} <= set(names)
    assert not {"alg1", "oracle", "ppo", "hold", "random"} & set(names)


# ------------------------------------------------------------------------------------- tuned parameters
def _good_file() -> dict:
    return {"suite": "v1", "tracks": {"precision": {"params": ConsensusParams(window=3, gain=1.2).to_dict()}}}


def test_a_complete_tuned_file_loads():
    data = load_tuned("v1", json.dumps(_good_file()))
    assert ConsensusParams.from_dict(data["tracks"]["precision"]["params"]).gain == 1.2


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda p: p.pop("gain"), "missing \\['gain'\\]"),
        (lambda p: p.update(speedup=2.0), "unknown \\['speedup'\\]"),
        (lambda p: p.update(gain=float("nan")), "gain must be a finite number"),
        (lambda p: p.update(momentum="inf"), "momentum must be a finite number"),
        (lambda p: p.update(feedforward=float("inf")), "feedforward must be a finite number"),
        (lambda p: p.update(window=2.5), "window must be a whole number"),
        (lambda p: p.update(skip_stuck=1), "skip_stuck must be true or false"),
    ],
)
def test_a_tuned_file_with_a_missing_extra_or_non_finite_value_is_refused_in_one_line(edit, match):
    data = _good_file()
    edit(data["tracks"]["precision"]["params"])
    text = json.dumps(data)  # NaN and Infinity go through as JSON's non-standard literals
    with pytest.raises(ValueError, match=match) as err:
        load_tuned("v1", text)
    assert "\n" not in str(err.value) and "precision" in str(err.value)


def test_a_tuned_file_without_tracks_is_refused():
    with pytest.raises(ValueError, match="tracks"):
        load_tuned("v1", json.dumps({"suite": "v1"}))
    with pytest.raises(ValueError, match="not valid JSON"):
        load_tuned("v1", "{")


def test_headroom_is_measured_against_the_strongest_tagged_rule_and_new_rules_join(monkeypatch):
    from swarm_env import policies
    from swarm_env.evaluation import track_board

    def row(name, iqm):
        return {"policy": name, "iqm": iqm, "fail_rate": 0.0}

    privileged = [row("oracle", 1.0), row("alg1", 0.85)]
    rows = [row("ppo_v1", 0.9), row("mine", 0.8), row("window", 0.7), row("midpoint", 0.3)]
    h = track_board._headroom(rows, privileged)
    assert h["best_scripted"] == "window" and not h["has_headroom"]
    monkeypatch.setitem(policies._REGISTRY, "mine", policies.PolicySpec(
        "mine", "swarm_env.baselines.simple:HoldPolicy", tags=(policies.SCRIPTED_LOCAL_TAG,)))
    assert track_board._headroom(rows, privileged)["best_scripted"] == "mine"
    assert track_board._headroom([row("midpoint", 0.3)], privileged)["has_headroom"]


@pytest.mark.parametrize("suite", ["v1", "v2"])
def test_the_shipped_tuned_files_hold_every_formation_track_and_the_tuned_rules_use_v2(suite):
    data = load_tuned(suite)
    assert data["tuned_on"] == f"{suite}-train"
    for track in ("precision", "scale", "resilience", "realism", "bodies"):
        entry = data["tracks"][track]
        assert entry["trials"] >= 1 and 0.0 < entry["train_iqm"] <= 1.0
        pol = swarm_env.make_policy(f"tuned_{track}", EnvConfig(), tuned_suite=suite)
        assert pol.params == ConsensusParams.from_dict(entry["params"])
        assert swarm_env.policies.policy_spec(f"tuned_{track}").scripted_local
    assert swarm_env.make_policy("tuned_scale", EnvConfig()).params == ConsensusPolicy(
        EnvConfig(), tuned="scale", tuned_suite="v2").params
    with pytest.raises(ValueError, match="no tuned parameters for track"):
        ConsensusPolicy(EnvConfig(), tuned="juggling")




def test_the_v3_tuned_consensus_rules_read_the_v3_file_and_run_on_their_train_splits():
    from swarm_env.evaluation.scenarios import get_scenario

    names = [n for n in swarm_env.policies.scripted_local_policies() if n.startswith("consensus_tuned_")]
    tracks = [n.removeprefix("consensus_tuned_") for n in names]
    assert sorted(tracks) == sorted(load_tuned("v3")["tracks"])
    for track in tracks:
        want = tuned_params(track, "v3")
        for _, cfg in get_scenario(f"{track}-train-v3").configs():
            assert swarm_env.make_policy(f"consensus_tuned_{track}", cfg.public()).params == want.validate(cfg.k_hops)
    # the v2 rule of the same track name reads the v2 file: another parameter set
    assert tuned_params("resilience", "v3") != tuned_params("resilience", "v2")
