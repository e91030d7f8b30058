"""Benchmark v3's version file: its splits keep test values apart, every track runs, the command line lists it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.evaluation import scenarios
from swarm_env.evaluation.harness import run_episodes
from swarm_env.evaluation.scenario import episode_seed
from swarm_env.evaluation.versions import v3

V3 = scenarios.VERSIONS["v3"]


def _cfgs(split: str, track: str | None = None) -> list:
    return [c for sc in scenarios.track_scenarios(3, split, track) for _, c in sc.configs()]


def _robot_counts(cfg) -> set[int]:
    """Every robot count a config runs: its own, or each one its draw can give."""
    drawn = {name: (lo, hi) for name, lo, hi in cfg.draw}
    if "n_robots" in drawn:
        lo, hi = drawn["n_robots"]
        return set(range(int(lo), int(hi) + 1))
    return {cfg.n_robots}


def _x_ideal(value: float, cfg) -> float:
    return round(value / (2 * math.pi / cfg.n_robots), 6)


VARIED = {  # what each track's test split varies: values no train split of v3 uses
    "sparse": [lambda c: c.message_loss_prob],
    "adversarial": [lambda c: c.adversary_share],
    "bias": [lambda c: _x_ideal(c.sensor_bias_rad, c)],
    "heterogeneous": [lambda c: c.speed_factor_range, lambda c: (c.period_ticks, c.period_max_ticks)],
    "resilience": [lambda c: c.crash_rate_hz, lambda c: c.stuck_rate_hz, lambda c: c.join_rate_hz],
}


def test_v3_has_the_six_lever_tracks_each_with_a_train_and_a_test_split():
    assert list(V3.tracks) == ["sparse", "hidden", "adversarial", "bias", "heterogeneous", "resilience"]
    for track in V3.tracks:
        assert [s.split for s in scenarios.SCENARIOS.values() if s.version == 3 and s.track == track] == \
            ["train", "test"]


def test_v3_test_splits_use_seeds_and_values_no_train_split_uses():
    train_seeds = {s for sc in scenarios.track_scenarios(3, "train") for s in sc.seeds()}
    test_seeds = {s for sc in scenarios.track_scenarios(3, "test") for s in sc.seeds()}
    assert train_seeds and test_seeds and not train_seeds & test_seeds
    # robot counts: no test variant runs a count that a train split of v1, v2 or v3 runs (drawn counts included)
    trained = {n for v in (1, 2, 3) for sc in scenarios.track_scenarios(v, "train") for _, c in sc.configs()
               for n in _robot_counts(c)}
    for track in V3.tracks:
        for c in _cfgs("test", track):
            assert not _robot_counts(c) & trained, (track, sorted(_robot_counts(c) & trained))
    for track, keys in VARIED.items():
        for key in keys:
            train = {key(c) for c in _cfgs("train")}
            test = {key(c) for c in _cfgs("test", track)}
            assert test and not train & test, (track, sorted(train & test, key=str))
    # hidden: every drawn field's test range lies apart from every train range of that field
    ranges = {split: [(name, lo, hi) for c in _cfgs(split) for name, lo, hi in c.draw] for split in ("train", "test")}
    assert {name for name, _, _ in ranges["test"]} == {"n_robots", "period_ticks", "max_speed_mps", "delta_rad"}
    for name, lo, hi in ranges["test"]:
        for other, a, b in ranges["train"]:
            assert other != name or hi < a or lo > b, (name, (lo, hi), (a, b))


def test_v3_drawn_nominal_values_lie_inside_their_ranges():
    # the public view of a drawn config shows the nominal value: it must be one the draw could give
    for c in _cfgs("train", "hidden") + _cfgs("test", "hidden"):
        for name, lo, hi in c.draw:
            assert lo <= getattr(c, name) <= hi, name


def test_v3_knobs_are_the_ones_the_variants_are_built_from():
    for _, c in scenarios.get_scenario("sparse-train-v3").configs():
        g = 2 * math.pi / c.n_robots
        assert c.k_hops == 1 and c.sensing_range_rad == pytest.approx(v3.KNOBS["sparse"]["range_x_ideal"] * g)
        assert c.sensing_windows_s == ((0.0, v3.KNOBS["sparse"]["window_s"]),)
    for _, c in scenarios.get_scenario("resilience-test-v3").configs():
        g = 2 * math.pi / c.n_robots
        assert c.k_hops == v3.KNOBS["resilience"]["k_hops"]
        assert c.theta_rad == pytest.approx(v3.KNOBS["resilience"]["theta_x_ideal"] * g)


@pytest.mark.parametrize("scenario", [s.id for s in scenarios.track_scenarios(3, "train")
                                      + scenarios.track_scenarios(3, "test")])
def test_every_v3_variant_builds_and_runs_a_short_episode(scenario):
    sc = scenarios.get_scenario(scenario)
    for k, (label, cfg) in enumerate(sc.configs(episode_s=1.0)):
        (rec,) = run_episodes("midpoint", cfg, [episode_seed(sc.seed, k * sc.episodes)])
        assert rec["formed_bound_s"] is not None and rec["safe_rate_ceiling"] is not None, label
        assert 0.0 <= rec["safe_rate"] <= 1.0
        if cfg.draw:  # the episode ran on its own drawn values, which its record carries
            assert set(rec["drawn"]) == {name for name, _, _ in cfg.draw}
        assert np.isfinite(V3.scoring.score(rec, sc.score_kind)), label


def test_scenarios_command_lists_every_v3_track_with_both_splits(capsys):
    from swarm_env.cli import main

    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for track in V3.tracks:
        assert f"  {track}:" in out
        assert f"train {track}-train-v3" in out and f"test  {track}-test-v3" in out
