"""The adaptive classical rules (swarm_env.baselines.adaptive): layouts, W-MSR's trimming, the bias filter, the
momentum that follows the ring's size, batching."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from swarm_env.baselines import adaptive
from swarm_env.baselines.adaptive import (
    WMSR,
    AdaptiveHeavyBall,
    BiasFilter,
    RestingHeavyBall,
    critical_momentum,
    rest_allowed,
)
from swarm_env.config import EnvConfig
from swarm_env.core import make_core
from swarm_env.evaluation.harness import run_episodes
from swarm_env.policies import make_policy, policy_spec
from swarm_env.rollout import rollout
from swarm_env.task import layout_for

RULES = ("adaptive_heavyball", "wmsr", "bias_filter", "heavyball_rest")
MOVING = RULES[:3]
"""The rules with no rest test of their own (the resting rule rests beside the near-ideal gaps of some tests below)."""
SPARSE = {"sensing_range_rad": 0.8 * 2 * math.pi / 12, "sensing_windows_s": ((0.0, 5.0),), "message_loss_prob": 0.3}


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("k", [1, 2])
def test_each_rule_forms_on_k1_and_k2_layouts(rule, k):
    cfg = EnvConfig(n_robots=12, k_hops=k, delta_rad=0.1, episode_s=25.0)
    recs = run_episodes(rule, cfg, [0, 1, 2])
    assert all(r["reached_goal"] for r in recs)
    assert policy_spec(rule).scripted_local


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("k", [1, 2])
def test_each_rule_reads_the_seen_flags_and_forms_after_the_sparse_window(rule, k):
    cfg = EnvConfig(n_robots=12, k_hops=k, delta_rad=0.1, episode_s=25.0, **SPARSE)
    assert layout_for(cfg).sensing
    recs = run_episodes(rule, cfg, [0, 1])
    assert all(r["reached_goal"] for r in recs)


def _row(k: int, gaps_rad, speeds_frac) -> np.ndarray:
    """One robot's local observation: gaps (rad), speeds (/ tau), every neighbour live, planning now."""
    row = np.zeros(6 * k + 4, dtype=np.float32)
    row[: 2 * k + 2] = np.asarray(gaps_rad) / math.pi
    row[2 * k + 2 : 4 * k + 3] = speeds_frac
    row[4 * k + 3 : 6 * k + 3] = 1.0
    row[6 * k + 3] = 1.0
    return row[None, :]


def _command(policy, row) -> float:
    policy.state = None
    return float(policy.predict(row, episode_start=np.ones(1, dtype=bool))[0][0])


def test_wmsr_command_is_unchanged_by_one_liar_within_the_trimmed_band_and_a_plain_mean_is_not():
    cfg = EnvConfig(n_robots=12, k_hops=1)
    # k = 1: gaps (r_-2, r_-1), own behind, own ahead, (r_1, r_2) relayed by r_1; speeds of r_-1, r_0, r_1
    honest = _row(1, [0.50, 0.45, 0.55, 0.60], [0.0, 0.0, 0.0])
    lying_gap = _row(1, [0.50, 0.45, 0.55, 1.20], [0.0, 0.0, 0.0])  # r_1 relays its gap doubled
    lying_speed = _row(1, [0.50, 0.45, 0.55, 0.60], [0.0, 0.0, 1.0])  # r_1 broadcasts +tau
    trimmed = WMSR(cfg, window=2, trim=1, gain=0.2, feedforward=1.0)
    plain = WMSR(cfg, window=2, trim=0, gain=0.2, feedforward=1.0)
    base = _command(trimmed, honest)
    assert 0.05 < base < 0.5  # moving, not saturated
    assert _command(trimmed, lying_gap) == pytest.approx(base, abs=1e-6)
    assert _command(trimmed, lying_speed) == pytest.approx(base, abs=1e-6)
    assert abs(_command(plain, lying_gap) - _command(plain, honest)) > 0.05
    assert abs(_command(plain, lying_speed) - _command(plain, honest)) > 0.05


@pytest.mark.parametrize("rule", MOVING)
def test_a_gap_not_seen_is_no_real_gap(rule):
    """Ahead, nothing within range (0.3 rad, below the 0.5 rad gaps behind): the neighbour is at least that far,
    so the robot must not back away from it as a rule that takes the reading for a gap does."""
    cfg = EnvConfig(n_robots=12, k_hops=1, sensing_range_rad=0.3)
    row = np.zeros((1, 14), dtype=np.float32)
    row[0, :10] = _row(1, [0.5, 0.5, 0.3, 0.3], [0.0, 0.0, 0.0])[0]
    row[0, 10:] = [1.0, 1.0, 0.0, 0.0]  # seen: the two gaps behind
    row[0, 8] = 0.0  # r_1 not seen: its live flag reads 0
    blind = make_policy(rule, EnvConfig(n_robots=12, k_hops=1))  # the same numbers, without the seen flags
    assert _command(blind, row[:, :10]) < -0.05
    assert _command(make_policy(rule, cfg), row) >= 0.0


def test_the_resting_rule_rests_beside_near_ideal_gaps_and_moves_beside_a_wide_one_or_an_unseen_one():
    """12 robots, delta 0.1 rad: the ideal gap g = 2 pi / 12, the rest test allows g-hat + delta and g + 0.75 delta.
    A robot whose own gaps are g + 0.06 and g - 0.06 is sent a move by the heavy-ball rule and rests; at g + 0.09
    (within g-hat + delta, beyond g + 0.75 delta: the ring stretched over a long arc) it moves as the heavy-ball rule
    does, and so it does where the far end of an own gap is out of its sensing range."""
    g = 2 * math.pi / 12
    cfg = EnvConfig(n_robots=12, k_hops=1, delta_rad=0.1)
    near = _row(1, [g, g + 0.06, g - 0.06, g], [0.0, 0.0, 0.0])
    wide = _row(1, [g - 0.03, g + 0.09, g - 0.03, g - 0.03], [0.0, 0.0, 0.0])
    ahb, rest = AdaptiveHeavyBall(cfg), make_policy("heavyball_rest", cfg)
    assert isinstance(rest, RestingHeavyBall)
    assert abs(_command(ahb, near)) > 0.01
    assert _command(rest, near) == 0.0
    assert abs(_command(ahb, wide)) > 0.01
    assert _command(rest, wide) == pytest.approx(_command(ahb, wide), abs=1e-9)
    # the same near-ideal gaps, the one ahead not seen (a sensing range of 0.5 rad, the reading at the range)
    sensing = EnvConfig(n_robots=12, k_hops=1, delta_rad=0.1, sensing_range_rad=0.5)
    row = np.zeros((1, 14), dtype=np.float32)
    row[0, :10] = _row(1, [g, g + 0.06, 0.5, 0.5], [0.0, 0.0, 0.0])[0]
    row[0, 10:] = [1.0, 1.0, 0.0, 0.0]
    row[0, 8] = 0.0
    assert _command(make_policy("heavyball_rest", sensing), row) == pytest.approx(
        _command(AdaptiveHeavyBall(sensing), row), abs=1e-9)
    assert _command(AdaptiveHeavyBall(sensing), row) != 0.0


def test_the_rest_test_is_one_function_for_numpy_and_torch_rows():
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    own = rng.uniform(0.4, 0.7, (200, 2))
    seen = rng.uniform(size=(200, 2)) > 0.1
    tol = np.full(200, 0.1)
    refs = [(rng.uniform(0.45, 0.6, 200), 1.0), (np.full(200, 0.52), 0.75)]
    a = rest_allowed(own, seen, tol, refs)
    b = rest_allowed(torch.tensor(own), torch.tensor(seen), torch.tensor(tol),
                     [(torch.tensor(r), s) for r, s in refs]).numpy()
    np.testing.assert_array_equal(a, b)
    assert 0 < a.sum() < 200
    want = seen.all(1) & np.all(own <= np.minimum(refs[0][0] + 0.1, 0.52 + 0.075)[:, None], axis=1)
    np.testing.assert_array_equal(a, want)


def test_the_resting_rules_shares_are_parameters_and_a_heavy_ball_parameter_set_carries_over():
    """The shares of the rest test are the resting rule's parameters (what a tuning study searches): with a share of
    the nominal ideal gap's 0.5 instead of 0.75, the robot beside g + 0.06 (0.6 delta over g) moves; a plain
    heavy-ball parameter set builds the resting rule with the default shares."""
    g = 2 * math.pi / 12
    cfg = EnvConfig(n_robots=12, k_hops=1, delta_rad=0.1)
    near = _row(1, [g, g + 0.06, g - 0.06, g], [0.0, 0.0, 0.0])
    assert _command(RestingHeavyBall(cfg), near) == 0.0
    tight = RestingHeavyBall(cfg, ideal_share=0.5)
    assert tight.params.ideal_share == 0.5 and tight.shares == (1.0, 0.5)
    assert _command(tight, near) == pytest.approx(_command(AdaptiveHeavyBall(cfg), near), abs=1e-9)
    carried = RestingHeavyBall(cfg, params=adaptive.HeavyBallParams(window=2, gain=0.7))
    assert (carried.params.gain, carried.params.window, carried.shares) == (0.7, 2, (1.0, 0.75))
    with pytest.raises(ValueError, match="takes RestingHeavyBallParams, got WMSRParams"):
        RestingHeavyBall(cfg, params=adaptive.WMSRParams())


def _tuned_text(iqms: dict[str, float | None]) -> str:
    """A tuned file with an entry for the track 'hidden' of each rule of ``iqms``, with a train IQM where given; each
    rule's gain tells which one was built."""
    import json

    rules = {}
    for i, (rule, iqm) in enumerate(iqms.items()):
        params = adaptive.RULES[rule].PARAMS(window=2, gain=0.5 + 0.25 * i).to_dict()
        entry = {"params": params} if iqm is None else {"params": params, "train_iqm": iqm}
        rules[rule] = {"tracks": {"hidden": entry}}
    return json.dumps({"rules": rules})


def test_the_tuned_rule_of_a_track_is_the_adaptive_rule_with_the_highest_train_score(monkeypatch):
    cfg = EnvConfig(n_robots=12, k_hops=2)
    load = adaptive.load_tuned_adaptive
    for iqms, want in [({"adaptive_heavyball": 0.4, "heavyball_rest": 0.3}, "adaptive_heavyball"),
                       ({"adaptive_heavyball": 0.3, "heavyball_rest": 0.4}, "heavyball_rest"),
                       ({"adaptive_heavyball": 0.4, "heavyball_rest": 0.4}, "adaptive_heavyball"),
                       ({"adaptive_heavyball": 0.4, "wmsr": 0.5, "bias_filter": 0.45}, "wmsr"),
                       ({"wmsr": 0.1, "bias_filter": 0.2}, "bias_filter"),
                       ({"adaptive_heavyball": None, "heavyball_rest": 0.1}, "heavyball_rest")]:
        text = _tuned_text(iqms)
        monkeypatch.setattr(adaptive, "load_tuned_adaptive", lambda t=text: load(t))
        pol = adaptive.tuned_rule(cfg, "hidden")
        assert type(pol) is adaptive.RULES[want], iqms
        assert pol.params.gain == 0.5 + 0.25 * list(iqms).index(want)
    with pytest.raises(ValueError, match="no tuned adaptive rule for track 'sparse'"):
        adaptive.tuned_rule(cfg, "sparse")


def test_every_v3_track_has_a_registered_tuned_rule_that_runs_on_its_train_split():
    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.policies import scripted_local_policies

    names = [n for n in scripted_local_policies() if n.startswith("adaptive_tuned_")]
    assert sorted(names) == sorted(f"adaptive_tuned_{t}" for t in adaptive.TUNED_TRACKS)
    for track in adaptive.TUNED_TRACKS:
        for _, cfg in get_scenario(f"{track}-train-v3").configs():
            pol = make_policy(f"adaptive_tuned_{track}", cfg.public())
            assert isinstance(pol, adaptive.RULES[pol.params.RULE])
            assert pol.params == adaptive.tuned_params_adaptive(pol.params.RULE, track)


@pytest.mark.parametrize("share", [-0.1, 11.0, float("nan"), True, "1"])
def test_the_resting_rule_refuses_a_share_outside_0_to_10(share):
    with pytest.raises(ValueError, match="heavyball_rest parameter estimate_share must be a"):
        RestingHeavyBall(EnvConfig(n_robots=12), estimate_share=share)


def test_the_resting_rule_brings_the_ring_to_rest_in_g_sooner_than_the_heavy_ball_rule():
    """v3's formation event: every live robot at rest in G, held to the end. The heavy-ball rule rests only inside
    its dead band around its target; the resting rule as soon as its own gaps are near ideal."""
    cfg = EnvConfig(n_robots=12, k_hops=1, delta_rad=0.15 * 2 * math.pi / 12, episode_s=30.0)
    seeds = list(range(6))
    formed = {r: [rec.get("formed_at_s") for rec in run_episodes(r, cfg, seeds)]
              for r in ("adaptive_heavyball", "heavyball_rest")}
    assert all(t is not None for t in formed["heavyball_rest"])
    ahb = [t if t is not None else math.inf for t in formed["adaptive_heavyball"]]
    assert np.median(formed["heavyball_rest"]) < np.median(ahb)


def test_the_resting_rule_holds_the_rest_it_sends_so_long_planning_periods_still_form():
    """A robot at rest replans every tick; a rule that kept the heavy-ball command it did not send would take those
    ticks for its planning period and never settle on a ring of 9-tick periods (every episode below then fails)."""
    cfg = EnvConfig(n_robots=30, k_hops=2, period_ticks=9, max_speed_mps=0.35, delta_rad=0.05, episode_s=30.0)
    recs = run_episodes("heavyball_rest", cfg, [0, 1, 2, 3])
    assert all(r.get("formed_at_s") is not None for r in recs)


@pytest.mark.parametrize("behaviour", ["lie_speed", "split"])
def test_wmsr_detectors_leave_a_liar_or_a_splitter_out_and_the_honest_ring_forms(behaviour):
    """One adversary in 12 robots at k = 1: the honest goal asks the honest robots to space as if it were absent.
    With the detectors every episode reaches it; trimming alone never does."""
    cfg = EnvConfig(n_robots=12, k_hops=1, delta_rad=0.1 * 2 * math.pi / 12, episode_s=40.0,
                    adversary_share=(0.1, 0.1), adversary_behaviours=(behaviour,))
    seeds = [0, 1, 2, 3]
    found = run_episodes(WMSR(cfg.public(), window=1, trim=0, distrust=0.5, glue=0.35, deadband=0.0), cfg, seeds)
    assert all(r["reached_goal"] for r in found)
    trimming = run_episodes(WMSR(cfg.public(), window=2, trim=1), cfg, seeds)
    assert not any(r["reached_goal"] for r in trimming)


def _pinned_bias_run(policy, bias_rad: float, k: int, seeds=(0, 1, 2)):
    cfg = EnvConfig(n_robots=12, k_hops=k, delta_rad=0.1, episode_s=60.0, sensor_bias_rad=0.05)
    core = make_core(cfg, batch_size=len(seeds))
    core.reset(seed=list(seeds))
    core.bias_rad[:] = bias_rad  # one bias for every robot: the ring's common bias
    pol = make_policy(policy[0], cfg, **policy[1])
    rollout(core, pol)
    return core, pol


@pytest.mark.parametrize("k", [1, 2])
def test_bias_filter_estimate_converges_to_the_true_bias_and_the_ring_comes_to_rest(k):
    b = 0.04
    core, pol = _pinned_bias_run(("bias_filter", {"deadband": 0.0}), b, k)
    est = pol.state.bias_rad
    assert np.mean(est) == pytest.approx(b, abs=0.004)
    assert np.median(np.abs(est - b)) < 0.4 * b  # each robot's own estimate: near it, not on it
    assert np.max(np.abs(core.speed_radps)) < 0.05 * core.tau_radps
    # the same rule without the filter never rests: every robot heads for a target b off its place, which moves on
    core0, pol0 = _pinned_bias_run(("bias_filter", {"bias_rate": 0.0, "deadband": 0.0}), b, k)
    assert np.all(pol0.state.bias_rad == 0.0)
    assert np.mean(np.abs(core0.speed_radps)) > 0.5 * core.tau_radps


def test_bias_filter_stays_near_zero_without_a_bias():
    cfg = EnvConfig(n_robots=12, k_hops=2, delta_rad=0.1, episode_s=40.0)
    core = make_core(cfg, batch_size=3)
    core.reset(seed=[0, 1, 2])
    pol = make_policy("bias_filter", cfg)
    rollout(core, pol)
    assert np.mean(np.abs(pol.state.bias_rad)) < 0.005 and np.max(np.abs(pol.state.bias_rad)) < 0.03


def test_adaptive_heavyball_momentum_follows_the_ring_size():
    betas, ns = {}, {}
    for n in (12, 48):
        cfg = EnvConfig(n_robots=n, k_hops=2, delta_rad=0.05, episode_s=30.0)
        core = make_core(cfg, batch_size=2)
        core.reset(seed=[0, 1])
        pol = make_policy("adaptive_heavyball", cfg)
        rollout(core, pol)
        betas[n], ns[n] = np.median(pol.state.momentum), np.median(pol.state.n_estimate)
    assert ns[12] == pytest.approx(12, rel=0.1) and ns[48] == pytest.approx(48, rel=0.1)
    assert betas[12] == pytest.approx(critical_momentum(12, 3), abs=0.03)
    assert betas[48] == pytest.approx(critical_momentum(48, 3), abs=0.05)
    assert betas[48] > betas[12] + 0.3


def test_adaptive_heavyball_estimates_a_hidden_drawn_robot_count():
    cfg = EnvConfig(n_robots=20, k_hops=2, delta_rad=0.1, episode_s=30.0, draw={"n_robots": (10, 40)})
    for seed in (3, 4):
        episode = cfg.resolve(seed)
        core = make_core(episode, batch_size=1)
        core.reset(seed=[seed])
        pol = make_policy("adaptive_heavyball", cfg)  # the public view: the nominal 20 robots
        rollout(core, pol)
        live = core.live.reshape(-1)
        assert np.median(pol.state.n_estimate[live]) == pytest.approx(episode.n_robots, rel=0.1)


def test_critical_momentum_is_polyaks_coefficient_of_the_slowest_mode():
    mu1 = 1 - np.mean(np.cos(2 * np.pi * np.arange(1, 4) / 12))
    assert critical_momentum(12, 3) == pytest.approx((1 - math.sqrt(mu1)) ** 2)
    assert np.all(np.diff(critical_momentum(np.array([8, 16, 32, 64, 128]), 3)) > 0)


@pytest.mark.parametrize("rule", RULES)
def test_batched_equals_row_by_row(rule):
    cfg = EnvConfig(n_robots=8, k_hops=1, delta_rad=0.1, episode_s=6.0, period_max_ticks=8, sensor_bias_rad=0.03,
                    **SPARSE)
    core = make_core(cfg, batch_size=2)
    core.reset(seed=[5, 6])
    driver = make_policy("midpoint", cfg)
    batched = make_policy(rule, cfg)
    singles = [make_policy(rule, cfg) for _ in range(core.B * core.N)]
    start = np.ones(core.B * core.N, dtype=bool)
    for _ in range(40):
        obs = core.observe().reshape(core.B * core.N, -1)
        a = batched.predict(obs, episode_start=start)[0]
        b = np.array([p.predict(obs[i : i + 1], episode_start=start[i : i + 1])[0][0] for i, p in enumerate(singles)])
        np.testing.assert_array_equal(a, b)
        start[:] = False
        core.step(driver.predict(obs)[0].reshape(core.B, core.N))


@pytest.mark.parametrize(
    ("cls", "kw", "says"),
    [
        (AdaptiveHeavyBall, {"window": 3}, "raise the config's k_hops"),
        (WMSR, {"window": 1, "trim": 2}, "lower trim"),
        (BiasFilter, {"gain": math.nan}, "gain must be a finite number"),
        (WMSR, {"trim": 0.5}, "whole number"),
        (WMSR, {"glue": 2.0}, "glue must be a finite number in"),
        (BiasFilter, {"bias_rat": 0.1}, "unknown bias_filter parameter"),
    ],
)
def test_bad_parameters_raise_saying_what_to_do(cls, kw, says):
    with pytest.raises(ValueError, match=says):
        cls(EnvConfig(k_hops=1), **kw)


def test_tuned_file_is_valid_and_its_entries_build():
    data = adaptive.load_tuned_adaptive()
    for rule, entry in data["rules"].items():
        for track in entry["tracks"]:
            pol = adaptive.RULES[rule](EnvConfig(k_hops=2), tuned=track)
            assert pol.params == adaptive.tuned_params_adaptive(rule, track)
    with pytest.raises(ValueError, match="unknown rule"):
        adaptive.load_tuned_adaptive('{"rules": {"nope": {"tracks": {}}}}')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="no tuned parameters"):
            adaptive.tuned_params_adaptive("wmsr", "no-such-track")


