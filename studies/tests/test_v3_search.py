"""The v3 track search's tools: the blind diagnostic's wrapper, and the power study of a version's test split."""

from __future__ import annotations

import numpy as np
import pytest

from studies.power_table import power_rows
from studies.v3_search import LEVER_OFF, BlindPolicy, markdown
from swarm_env.evaluation import scenarios


class _Recorder:
    """A policy that remembers every observation it got and answers with their row sums."""

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.seen.append(np.array(observation))
        return observation.sum(axis=1), state


def test_blind_policy_sees_the_first_observation_and_zeros_after_it():
    inner = _Recorder()
    blind = BlindPolicy(inner)
    obs = np.arange(12.0).reshape(3, 4) + 1.0
    actions, _ = blind.predict(obs, episode_start=np.ones(3, dtype=bool))
    assert np.array_equal(inner.seen[0], obs) and np.array_equal(actions, obs.sum(axis=1))
    for _ in range(3):
        blind.predict(obs, episode_start=np.zeros(3, dtype=bool))
    assert all(not s.any() and s.shape == obs.shape for s in inner.seen[1:])
    # a new rollout (episode_start all True again) shows the observation once more
    blind.predict(obs, episode_start=np.ones(3, dtype=bool))
    assert np.array_equal(inner.seen[-1], obs)
    with pytest.raises(ValueError, match="predict"):
        BlindPolicy(object())


def test_lever_off_fields_name_the_formation_tracks_and_are_config_fields():
    from swarm_env.config import EnvConfig

    v3 = scenarios.VERSIONS["v3"]
    assert set(LEVER_OFF) == set(v3.tracks) - {"resilience"}
    for track, off in LEVER_OFF.items():
        (sc,) = scenarios.track_scenarios(3, "train", track)
        for _, cfg in sc.configs(**off):
            assert isinstance(cfg, EnvConfig) and not cfg.draw and cfg.sensor_bias_rad == 0.0
            assert cfg.adversary_share == (0.0, 0.0) and cfg.speed_factor_range == (1.0, 1.0)
            assert cfg.sensing_range_rad is None


def test_search_table_counts_headroom_and_flags_a_blind_rule_that_scores_like_the_sighted_one():
    rows = [
        {"track": "a", "rules": {"r": {"iqm": 0.6}}, "refused": ["s"], "strongest": "r", "iqm": 0.6,
         "fail_rate": 0.1, "blind_iqm": 0.55, "lever_off_iqm": 0.9, "oracle_iqm": 1.0, "oracle_fail_rate": 0.0},
        {"track": "b", "rules": {"r": {"iqm": 0.8}}, "refused": [], "strongest": "r", "iqm": 0.8,
         "fail_rate": 0.0, "blind_iqm": 0.1, "lever_off_iqm": None, "oracle_iqm": 0.9, "oracle_fail_rate": 0.0},
    ]
    out = markdown(rows, 3)
    assert "tracks with headroom: 1 of 2" in out
    line_a = next(line for line in out.splitlines() if line.startswith("| a |"))
    line_b = next(line for line in out.splitlines() if line.startswith("| b |"))
    assert line_a.endswith("| yes | no |") and line_b.endswith("| no | yes |")
    assert "| s | refuses | - |" in out


def _record(policy: str, scenario: str, variant: str, episode: int, formed_at: float | None) -> dict:
    return {"policy": policy, "scenario": scenario, "variant": variant, "episode": episode, "seed": episode,
            "formed_at_s": formed_at, "formed_bound_s": 10.0, "first_event_s": None, "safe_rate": 1.0,
            "safe_rate_ceiling": 1.0}


def test_power_study_of_v3_reads_the_v3_scores_and_the_v3_test_split():
    (sc,) = scenarios.track_scenarios(3, "train", "bias")
    rng = np.random.default_rng(0)
    records = []
    for policy, scale in (("midpoint", 2.0), ("faultaware", 1.4)):  # faultaware: about 0.7, midpoint about 0.5
        for label, _ in sc.configs():
            records += [_record(policy, sc.id, label, e, 10.0 * scale * rng.uniform(0.9, 1.1)) for e in range(16)]
    (row,) = power_rows(records, sims=4, version=3)
    assert row["track"] == "bias" and row["reference"] == "faultaware"
    assert row["iqm"] == pytest.approx(1 / 1.4, abs=0.05)  # the v3 formation score: bound over formed_at_s
    assert row["test_tasks"] == sum(len(s.variants) for s in scenarios.track_scenarios(3, "test", "bias"))
    assert set(row["powers"]) and all(0.0 <= p <= 1.0 for p in row["powers"].values())


def test_test_split_cost_counts_every_variants_robot_slots_ticks_and_the_chosen_episodes():
    from studies.power_table import robot_ticks

    by_hand = sum(sc.episodes * cfg.n_slots * cfg.max_ticks for sc in scenarios.track_scenarios(3, "test")
                  for _, cfg in sc.configs())
    assert robot_ticks(3, "test") == by_hand
    doubled = {t: 2 * scenarios.track_scenarios(3, "test", t)[0].episodes for t in scenarios.VERSIONS["v3"].tracks}
    assert robot_ticks(3, "test", doubled) == 2 * by_hand
