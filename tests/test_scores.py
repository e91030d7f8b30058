"""Normalised scores, the rliable-style aggregates, the v1 splits and the v1 leaderboard."""

import json
import math

import numpy as np
import pytest
from scipy.stats import trim_mean

from swarm_env.evaluation import board, scenarios, suites, track_board
from swarm_env.evaluation.scores import (
    episode_failed,
    episode_score,
    iqm_with_ci,
    median_with_ci,
    performance_profile,
    probability_of_improvement,
)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def rec(**kw):
    base = {"reached_goal": True, "time_to_goal_s": 10.0, "lower_bound_s": 5.0, "safe_rate_after_bound": 0.9,
            "transport_success": True, "max_load_share": 0.25, "n_alive_final": 8, "final_max_gap_rad": 0.5,
            "theta": 1.0}
    return {**base, **kw}


def test_formation_score_is_bound_over_time_and_zero_when_never_reached():
    assert episode_score(rec(), "formation") == pytest.approx(0.5)
    assert episode_score(rec(reached_goal=False, time_to_goal_s=None), "formation") == 0.0
    assert episode_score(rec(time_to_goal_s=0.0, lower_bound_s=0.0), "formation") == 1.0
    assert episode_failed(rec(reached_goal=False), "formation") and not episode_failed(rec(), "formation")


def test_resilience_and_transport_scores():
    assert episode_score(rec(), "resilience") == pytest.approx(0.9)
    assert episode_score(rec(safe_rate_after_bound=None), "resilience") == 0.0
    assert episode_failed(rec(final_max_gap_rad=1.5), "resilience")
    assert episode_score(rec(max_load_share=0.125), "transport") == pytest.approx(1.0)  # the even share of 8
    assert episode_score(rec(max_load_share=0.25), "transport") == pytest.approx(0.5)
    assert episode_score(rec(transport_success=False), "transport") == 0.0
    with pytest.raises(ValueError, match="score kind"):
        episode_score(rec(), "speed")


def test_iqm_is_the_interquartile_mean_and_its_ci_covers_it():
    rng = np.random.default_rng(0)
    tasks = [rng.uniform(0, 1, 30), rng.uniform(0.5, 1, 20)]
    point, lo, hi = iqm_with_ci(tasks)
    assert point == pytest.approx(trim_mean(np.concatenate(tasks), 0.25))
    assert lo < point < hi


def test_median_ci_covers_the_median_is_stratified_and_narrows_with_data():
    rng = np.random.default_rng(1)
    few, many = [rng.exponential(3.0, 12)], [rng.exponential(3.0, 600)]
    point, lo, hi = median_with_ci(few)
    assert point == pytest.approx(np.median(few[0])) and lo <= point <= hi
    p2, lo2, hi2 = median_with_ci(many)
    assert hi2 - lo2 < hi - lo and lo2 < 3.0 * np.log(2) < hi2  # the exponential's median, 3 ln 2 s
    assert median_with_ci([np.full(9, 2.0), np.full(9, 4.0)])[1:] == (3.0, 3.0)  # within-task resampling only


def test_bootstrap_is_stratified_by_task():
    """Two tasks of constant, different scores: resampling within each task keeps every resample identical, so
    the CI collapses onto the point; resampling the pooled scores (unstratified) would not."""
    tasks = [np.zeros(10), np.ones(30)]
    point, lo, hi = iqm_with_ci(tasks)
    assert lo == hi == point == pytest.approx(1.0)
    tasks = [np.zeros(20), np.ones(20)]
    point, lo, hi = iqm_with_ci(tasks)
    assert lo == hi == point == pytest.approx(0.5)


def test_performance_profile_is_the_task_averaged_share_above_tau():
    tasks = [np.array([0.1, 0.5, 0.9]), np.array([0.2, 0.3, 0.4, 1.0])]
    taus = np.array([0.0, 0.25, 0.45, 0.95])
    prof, lo, hi = performance_profile(tasks, taus)
    want = [np.mean([np.mean(t > tau) for t in tasks]) for tau in taus]
    np.testing.assert_allclose(prof, want)
    assert np.all(lo <= prof + 1e-12) and np.all(prof <= hi + 1e-12)


def test_probability_of_improvement_matches_the_pair_count():
    rng = np.random.default_rng(1)
    xs = [rng.integers(0, 5, 12).astype(float), rng.uniform(0, 1, 9)]
    ys = [rng.integers(0, 5, 10).astype(float), rng.uniform(0, 1, 7)]
    want = np.mean([np.mean((x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])) for x, y in zip(xs, ys)])
    p, lo, hi = probability_of_improvement(xs, ys)
    assert p == pytest.approx(want)
    assert lo <= p <= hi
    # Always better: P = 1 with a degenerate CI; the same policy: 0.5 inside its CI (cannot be told apart).
    assert probability_of_improvement([np.ones(5)], [np.zeros(6)]) == (1.0, 1.0, 1.0)
    p, lo, hi = probability_of_improvement(xs, xs)
    assert p == pytest.approx(0.5) and lo < 0.5 < hi


def test_v1_splits_have_disjoint_seeds_and_test_only_parameter_values():
    for track in scenarios.VERSIONS["v1"].tracks:
        train, test = scenarios.track_scenarios(1, "train", track), scenarios.track_scenarios(1, "test", track)
        assert train and test
        train_seeds = {s for sc in train for s in sc.seeds()}
        test_seeds = {s for sc in test for s in sc.seeds()}
        assert not train_seeds & test_seeds, track
        train_cfgs = [cfg for sc in train for _, cfg in sc.configs()]
        for sc in test:
            for label, cfg in sc.configs():
                assert all(cfg != c for c in train_cfgs), f"{sc.id}/{label} repeats a train configuration"
    # What each track's test split varies, and the train split never uses.
    keys = {
        "precision": lambda c: c.n_robots,
        "scale": lambda c: c.n_robots,
        "resilience": lambda c: (c.n_robots, c.crash_rate_hz, c.stuck_rate_hz),
        "realism": lambda c: (c.sensor_noise_rad, c.message_loss_prob, c.max_accel_radps2),
        "bodies": lambda c: (c.body, c.body_aspect if c.body == "rectangle" else None, c.body_seed, c.body_sides),
        "transport": lambda c: (c.body, c.n_robots),
    }
    for track, key in keys.items():
        train = {key(cfg) for sc in scenarios.track_scenarios(1, "train", track) for _, cfg in sc.configs()}
        test = {key(cfg) for sc in scenarios.track_scenarios(1, "test", track) for _, cfg in sc.configs()}
        assert test and not train & test, track
    assert [s for s, _ in suites.suite("v1")] == scenarios.track_scenarios(1, "test")
    assert all(s.split == "test" for s, _ in suites.suite("v1-quick"))
    assert all(s.split == "train" for s, _ in suites.suite("v1-train"))
    assert all(s.version == 0 for s, _ in suites.suite("full"))
    with pytest.raises(ValueError, match="split"):
        scenarios.track_scenarios(1, "validation")


def test_v1_leaderboard_writes_tables_headroom_and_profiles(tmp_path, suite_episodes):
    suite_episodes("v1", entries=[("precision-test-v1", 3), ("resilience-test-v1", 3)])
    res = suites.run_leaderboard("v1", tmp_path, policies=["oracle", "midpoint", "hold"], progress=False)
    md = (tmp_path / "LEADERBOARD.md").read_text()
    assert "## precision" in md and "## resilience" in md and "## Overall" in md
    assert md.count("Headroom:") == 2 and "performance_profiles.png" in md
    assert (tmp_path / "performance_profiles.png").stat().st_size > 10_000
    data = json.loads((tmp_path / "leaderboard.json").read_text())
    rows = data["tracks"]["precision"]["rows"]
    oracle = data["tracks"]["precision"]["privileged_rows"]
    assert [r["policy"] for r in oracle] == ["oracle"] and oracle[0]["iqm"] > 0.95  # ranked apart: privileged
    assert [r["rank"] for r in rows] == [1, 2]
    assert all(r["iqm"] >= s["iqm"] for r, s in zip(rows, rows[1:]))  # ranked by IQM
    formation = data["overall"]["formation"]
    assert {p["x"] for p in formation["pairs"]} | {p["y"] for p in formation["pairs"]} == {"midpoint", "hold"}
    assert len(formation["pairs"]) == 1  # every pair of local policies
    assert set(data["overall"]) == {"formation", "resilience"}  # one table per score kind
    assert data["tracks"]["precision"]["headroom"]["best_scripted"] == "midpoint"
    assert "tracks" in res and not math.isnan(res["overall"]["formation"]["rows"][0]["iqm"])
    assert "hold" in track_board.board_text(res)
    # resilience shows the median recovery time with its CI wherever a policy recovered
    assert "its 95% CI (s)" in md
    for r in data["tracks"]["resilience"]["rows"]:
        ci = r["recovery_median_ci95_s"]
        assert (ci is None) == (r["recovery_median_s"] is None)
        assert ci is None or ci[0] <= r["recovery_median_s"] <= ci[1]


def test_scenarios_command_shows_tracks_and_splits(capsys):
    from swarm_env.cli import main

    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for track in scenarios.VERSIONS["v1"].tracks:
        assert f"{track}:" in out
    assert "train precision-train-v1" in out and "test  precision-test-v1" in out and "paper-n10-v0" in out


def test_v1_leaderboard_does_not_rank_a_policy_on_variants_it_did_not_run(tmp_path, monkeypatch, suite_episodes):
    """Algorithm 1's privileged observation is not run above PRIVILEGED_MAX_SLOTS: it is left out of the ranking
    of a track with such a variant, shown on the variants every policy ran; the overall table keeps every task and
    lists Algorithm 1 as missing one."""
    suite_episodes("v1", entries=[("resilience-test-v1", 2)])  # variants with 30 and 18 slots
    monkeypatch.setattr(board, "PRIVILEGED_MAX_SLOTS", 20)
    res = suites.run_leaderboard("v1", tmp_path, policies=["alg1", "midpoint"], progress=False)
    track = res["tracks"]["resilience"]
    assert [r["policy"] for r in track["rows"]] == ["midpoint"]
    assert [r["policy"] for r in track["partial_rows"]] == ["alg1"] and track["partial_rows"][0]["rank"] is None
    assert track["partial_rows"][0]["privileged"]
    assert track["not_run"] == ["alg1 on n20-crash0.04-burst3"]
    overall = res["overall"]["resilience"]
    assert overall["tasks"] == [["resilience-test-v1", label] for label in ("n20-crash0.04-burst3",
                                                                               "n12-crash0.02-burst2")]
    assert [r["policy"] for r in overall["rows"] + overall["privileged_rows"]] == ["midpoint"]
    assert overall["missing"] == {"alg1": ["resilience-test-v1/n20-crash0.04-burst3"]}
    assert {r["episodes"] for r in overall["rows"]} == {4}
    assert not any(r["policy"] == "alg1" and r["variant"].startswith("n20") for r in res["records"])


def test_a_new_suite_is_one_registry_entry_that_the_cli_offers_and_runs(tmp_path, monkeypatch, capsys):
    from swarm_env.cli import main

    new = board.Suite("tiny-train", "one precision variant", (("precision-train-v1", 2),), suites.SUITES["v1"].board,
                      scoring=suites.SUITES["v1"].scoring, out=str(tmp_path / "tiny"), split="train",
                      ranks_on="v1", tracks=suites.SUITES["v1"].tracks)
    monkeypatch.setitem(suites.SUITES, new.name, new)
    assert main(["leaderboard", "--suite", "tiny-train", "--policies", "hold,midpoint", "--quiet"]) == 0
    data = json.loads((tmp_path / "tiny" / "leaderboard.json").read_text())
    assert data["suite"] == "tiny-train" and data["split"] == "train"
    assert len(data["records"]) == 2 * 2 * 3  # 2 policies x 2 episodes x 3 variants
    assert "--suite v1" in (tmp_path / "tiny" / "LEADERBOARD.md").read_text()
    assert "precision:" in capsys.readouterr().out  # the suite's board prints its text
    with pytest.raises(ValueError, match="fixes its own episodes"):
        new.entries(episodes=3)
    with pytest.raises(ValueError, match="already exists"):
        suites.register_suite(new)
    monkeypatch.delitem(suites.SUITES, new.name)
    with pytest.raises(SystemExit):
        main(["leaderboard", "--suite", "tiny-train"])
