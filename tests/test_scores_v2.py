"""Suite v2: scores that ask for holding G and for recovering, splits that hold what they claim, the tuner's entry
point, and refusal of test-split tasks given to training as raw config fields."""

import math

import numpy as np
import pytest

from swarm_env.evaluation import scenarios, suites
from swarm_env.evaluation.scores import V1_SCORING, V2_SCORING, probability_of_improvement

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def rec(**kw):
    base = {"policy": "p", "scenario": "s-v2", "variant": "a", "seed": 7, "reached_goal": True,
            "time_to_goal_s": 5.0, "settle_time_s": 10.0, "lower_bound_s": 5.0, "safe_rate": 0.6,
            "final_max_gap_rad": 0.5, "theta": 1.0, "transport_success": None}
    return {**base, **kw}


def test_v2_formation_scores_the_time_from_which_g_was_held_and_zero_when_left():
    assert V2_SCORING.score(rec(), "formation") == pytest.approx(0.5)  # bound 5 s over settle 10 s
    left = rec(time_to_goal_s=5.0, settle_time_s=None)  # reached G at the bound, was not in G at the end
    assert V1_SCORING.score(left, "formation") == pytest.approx(1.0)
    assert V2_SCORING.score(left, "formation") == 0.0 and V2_SCORING.failed(left, "formation")
    assert V2_SCORING.score(rec(settle_time_s=0.0, lower_bound_s=0.0), "formation") == 1.0
    assert not V2_SCORING.failed(rec(), "formation")


def test_v2_resilience_is_the_safe_time_over_the_oracles_on_the_same_seed():
    oracle = rec(policy="oracle", safe_rate=0.8)
    scorer = V2_SCORING.prepare([oracle, rec(policy="oracle", seed=8, safe_rate=0.1)])
    assert scorer.score(rec(safe_rate=0.6), "resilience") == pytest.approx(0.75)
    assert scorer.score(rec(safe_rate=0.9), "resilience") == 1.0  # at most 1
    assert scorer.score(rec(seed=8, safe_rate=0.05), "resilience") == pytest.approx(0.5)
    assert scorer.score(oracle, "resilience") == 1.0
    with pytest.raises(ValueError, match="oracle"):
        scorer.score(rec(seed=9), "resilience")


def _train_values(key):
    return {key(c) for v in (1, 2) for sc in scenarios.track_scenarios(v, "train") for _, c in sc.configs()}


def _cfgs(split, track):
    return [c for sc in scenarios.track_scenarios(2, split, track) for _, c in sc.configs()]


def test_v2_test_splits_use_values_no_train_split_of_any_track_uses_some_outside_the_train_ranges():
    for track in scenarios.VERSIONS["v2"].tracks:
        train, test = scenarios.track_scenarios(2, "train", track), scenarios.track_scenarios(2, "test", track)
        assert train and test
        assert not {s for sc in train for s in sc.seeds()} & {s for sc in test for s in sc.seeds()}, track
        # robot counts: no test split reuses a count that any train split (v1 or v2, any track) trains on
        assert not {c.n_robots for c in _cfgs("test", track)} & _train_values(lambda c: c.n_robots), track
    varied = {  # what a track's test split varies: values no train split of any track uses
        "resilience": [lambda c: c.crash_rate_hz, lambda c: c.stuck_rate_hz, lambda c: c.join_rate_hz],
        "realism": [lambda c: c.sensor_noise_rad, lambda c: c.message_loss_prob, lambda c: c.max_accel_radps2],
        "bodies": [lambda c: (c.body, c.body_aspect if c.body == "rectangle" else None, c.body_seed, c.body_sides)],
        "transport": [lambda c: (c.body, c.body_aspect if c.body == "rectangle" else None, c.body_sides)],
    }
    for track, keys in varied.items():
        for key in keys:
            assert not {key(c) for c in _cfgs("test", track)} & _train_values(key), track
    # extrapolation: beyond the largest value the track trains on
    beyond = {"precision": lambda c: c.n_robots, "scale": lambda c: c.n_robots,
              "resilience": lambda c: c.crash_rate_hz, "realism": lambda c: c.sensor_noise_rad,
              "bodies": lambda c: c.body_aspect if c.body == "rectangle" else 0, "transport": lambda c: c.n_robots}
    for track, key in beyond.items():
        assert max(map(key, _cfgs("test", track))) > max(map(key, _cfgs("train", track))), track
    assert min(c.max_accel_radps2 for c in _cfgs("test", "realism")) < min(
        c.max_accel_radps2 for c in _cfgs("train", "realism"))


def test_training_refuses_a_test_variants_task_given_as_raw_config_fields():
    from swarm_env.train import ppo
    from swarm_env.train.evaluate import eval_configs

    for sc in scenarios.track_scenarios(2, "test"):
        if sc.transport is not None:
            continue
        for label, cfg in sc.variants:
            raw = {**scenarios.PAPER, **cfg, "episode_s": 15.0}  # another length: the same task
            with pytest.raises(ValueError, match=f"test-split variant .*/{label}"):
                ppo.training_groups({}, [{"envs": 2, **raw}])
            with pytest.raises(ValueError, match="held out"):
                eval_configs([{"name": "x", **raw}])
            with pytest.raises(ValueError, match="test split"):
                ppo.training_groups({}, [{"envs": 2, "scenario": sc.id}])
    # the train splits' tasks, raw or by id, are accepted
    for sc in scenarios.track_scenarios(2, "train"):
        if sc.transport is None:
            ppo.training_groups({}, [{"envs": 2, "scenario": sc.id}] +
                                [{"envs": 2, **scenarios.PAPER, **cfg} for _, cfg in sc.variants])
    assert scenarios.matching_test_variant(scenarios.get_scenario("precision-test-v2").configs()[0][1].replace(
        n_robots=16)) is None


def test_v2_suites_are_registered_with_enough_quick_episodes():
    for name, split in (("v2", "test"), ("v2-quick", "test"), ("v2-train", "train")):
        s = suites.get_suite(name)
        assert s.scoring is V2_SCORING and s.split == split and set(s.tracks) == set(scenarios.VERSIONS["v2"].tracks)
        assert {sc.split for sc, _ in s.entries()} == {split} and {sc.version for sc, _ in s.entries()} == {2}
    assert min(eps for _, eps in suites.get_suite("v2-quick").scenarios) >= 5
    assert [i for i, _ in suites.get_suite("v2-quick").scenarios] == [i for i, _ in suites.get_suite("v2").scenarios]


def test_evaluate_scenario_scores_a_name_and_an_object_alike():
    from swarm_env.baselines.paper import MidpointPolicy

    sc = scenarios.get_scenario("precision-train-v2")
    by_name = suites.evaluate_scenario("midpoint", sc.id, episodes=2)
    by_obj = suites.evaluate_scenario(MidpointPolicy(sc.configs()[0][1]), sc.id, episodes=2)
    assert by_name["tasks"] == by_obj["tasks"] and set(by_name["tasks"]) == {"n10", "n20", "n40"}
    assert all(len(v) == 2 for v in by_name["tasks"].values())
    flat = [x for v in by_name["tasks"].values() for x in v]
    from scipy.stats import trim_mean

    assert by_name["iqm"] == pytest.approx(trim_mean(flat, 0.25))
    with pytest.raises(ValueError, match="no suite"):
        suites.evaluate_scenario("midpoint", "paper-n10-v0")


def test_touch_and_leave_scores_low_on_v2_formation_though_v1_gave_it_full_marks():
    from swarm_env.baselines.adversaries import TouchAndLeave

    sc = scenarios.get_scenario("precision-train-v2")
    res = suites.evaluate_scenario(TouchAndLeave(sc.configs()[0][1]), sc.id, episodes=3)
    v1 = [V1_SCORING.score(r, "formation") for r in res["records"]]
    assert all(r["reached_goal"] for r in res["records"]) and np.mean(v1) > 0.7  # v1 rewarded the touch
    assert res["iqm"] == 0.0 and res["fail_rate"] == 1.0
    oracle = suites.evaluate_scenario("oracle", sc.id, episodes=3)
    assert oracle["iqm"] > 0.7 and oracle["fail_rate"] == 0.0


def test_form_then_freeze_falls_clearly_below_every_rule_that_recovers():
    from swarm_env.baselines.adversaries import FormThenFreeze

    sc = scenarios.get_scenario("resilience-train-v2")
    freeze = suites.evaluate_scenario(FormThenFreeze(sc.configs()[0][1]), sc.id, episodes=8)
    assert freeze["fail_rate"] == 1.0  # it never recovers from the bursts
    for rule in ("alg2", "midpoint"):
        res = suites.evaluate_scenario(rule, sc.id, episodes=8)
        assert res["iqm"] > freeze["iqm"] + 0.05, rule
        p, lo, hi = probability_of_improvement(list(res["tasks"].values()), list(freeze["tasks"].values()))
        assert lo > 0.5, (rule, p, lo, hi)
    assert not math.isnan(freeze["iqm"])


def test_detection_power_grows_with_episodes_and_stays_at_the_false_positive_rate_without_a_gain():
    from swarm_env.evaluation.power import detection_power, episodes_for_power

    rng = np.random.default_rng(3)
    tasks = [rng.uniform(0.3, 0.7, 20), rng.uniform(0.4, 0.8, 20)]
    few, many = detection_power(tasks, 2, gain=0.3, sims=60), detection_power(tasks, 24, gain=0.3, sims=60)
    assert few < 0.5 < 0.9 < many
    assert detection_power(tasks, 24, gain=0.0, sims=60) <= 0.1  # a one-sided 2.5 % test
    assert detection_power([np.ones(10)], 24, sims=10) == 0.0  # at the ceiling nothing can be gained
    n, powers = episodes_for_power(tasks, [2, 8, 24, 48], gain=0.3, sims=30)
    assert n is not None and powers[n] >= 0.8 and all(p < 0.8 for m, p in powers.items() if m < n)
    with pytest.raises(ValueError, match="episodes"):
        detection_power(tasks, 0)


def test_a_v2_board_runs_the_oracle_for_the_resilience_score_and_leaves_a_track_without_ceiling_uncounted(
        tmp_path, suite_episodes, monkeypatch):
    import dataclasses
    import json

    suite_episodes("v2-train", entries=[("resilience-train-v2", 2), ("precision-train-v2", 2)])
    s = dataclasses.replace(suites.SUITES["v2-train"], no_ceiling={"precision": "a reason the board prints."})
    monkeypatch.setitem(suites.SUITES, "v2-train", s)
    res = suites.run_leaderboard("v2-train", tmp_path / "b", policies=["midpoint"], progress=False)
    track = res["tracks"]["resilience"]
    rows = {r["policy"]: r for r in track["rows"] + track["privileged_rows"]}
    assert set(rows) == {"midpoint", "oracle"} and rows["oracle"]["iqm"] == 1.0  # run beside, as the normaliser
    assert res["tracks"]["precision"]["headroom"]["not_counted"] == "a reason the board prints."
    assert res["tracks_counted"] == 1 and not res["tracks"]["precision"]["headroom"]["has_headroom"]
    md = (tmp_path / "b" / "LEADERBOARD.md").read_text()
    assert "left out of the headroom count: a reason the board prints." in md and "of 1 (precision left out" in md
    assert "oracle's safe time" in md
    assert json.loads((tmp_path / "b" / "leaderboard.json").read_text())["suite"] == "v2-train"


def test_training_measures_a_v2_train_scenario_with_the_v2_score():
    from swarm_env.train.evaluate import evaluate_scenario as train_score

    for sid in ("resilience-train-v2", "precision-train-v2"):
        board = suites.evaluate_scenario("midpoint", sid, episodes=2)
        mine = train_score("midpoint", sid, episodes=2)
        assert mine["score_iqm"] == pytest.approx(board["iqm"]) and mine["fail_rate"] == board["fail_rate"]
        for label, s in board["tasks"].items():
            assert mine[f"score/{label}"] == pytest.approx(np.mean(s))
