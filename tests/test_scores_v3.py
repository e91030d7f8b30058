"""V3_SCORING: each score over a proved ceiling of its own event, uncapped, and the rest oracle that meets it."""

from __future__ import annotations

import math

import pytest

from swarm_env.config import EnvConfig
from swarm_env.evaluation.harness import run_episodes
from swarm_env.evaluation.scores import V2_SCORING, V3_SCORING

BASE = {"scenario": "s", "variant": "v", "seed": 1, "policy": "p", "first_event_s": None, "safe_rate": 0.5,
        "safe_rate_ceiling": 0.8, "formed_bound_s": 4.0, "formed_at_s": 5.0, "final_max_gap_rad": 0.1, "theta": 1.0}


def test_formation_is_the_bound_over_the_formed_time_uncapped():
    assert V3_SCORING.score(BASE, "formation") == pytest.approx(0.8)
    assert V3_SCORING.score({**BASE, "formed_at_s": None}, "formation") == 0.0
    assert V3_SCORING.failed({**BASE, "formed_at_s": None}, "formation")
    assert V3_SCORING.score({**BASE, "formed_bound_s": 0.0, "formed_at_s": 0.0}, "formation") == 1.0
    early = {**BASE, "formed_at_s": 3.0}  # formed before the bound: impossible, and shown as such
    assert V3_SCORING.score(early, "formation") > 1.0 and V3_SCORING.impossible(early)
    assert not V3_SCORING.impossible(BASE)
    assert not V3_SCORING.impossible({**early, "first_event_s": 2.0})  # a fault event changed the task first


def test_resilience_is_the_safe_rate_over_the_ceiling_uncapped():
    assert V3_SCORING.score(BASE, "resilience") == pytest.approx(0.625)
    assert V3_SCORING.score({**BASE, "safe_rate": 0.0, "safe_rate_ceiling": 0.0}, "resilience") == 1.0
    beyond = {**BASE, "safe_rate": 0.9}
    assert V3_SCORING.score(beyond, "resilience") > 1.0 and V3_SCORING.impossible(beyond)


def test_the_oracle_ratio_is_a_reported_figure_from_the_reference_records():
    ref = {**BASE, "policy": "oracle", "safe_rate": 0.4}
    scorer = V3_SCORING.prepare([ref, BASE])
    assert scorer.oracle_ratio(BASE) == pytest.approx(1.25)
    assert scorer.score(BASE, "resilience") == V3_SCORING.score(BASE, "resilience")  # the score needs no reference
    assert V3_SCORING.references == ("oracle_rest", "oracle") and V3_SCORING.oracle_ratio(BASE) is None


def test_a_record_from_before_the_v3_fields_is_refused():
    old = {k: v for k, v in BASE.items() if k not in ("formed_at_s", "formed_bound_s", "safe_rate_ceiling")}
    with pytest.raises(ValueError, match="formed_at_s"):
        V3_SCORING.score(old, "formation")
    with pytest.raises(ValueError, match="safe_rate_ceiling"):
        V3_SCORING.score(old, "resilience")


def test_the_rest_oracle_scores_one_where_the_hold_oracle_never_counts_as_formed():
    """The rest mode stops every robot with a command of exactly 0 on the bound's targets at the bound's tick; the
    v2 hold mode keeps sending the tiny corrections of a float target, so it is never at rest."""
    from swarm_env.baselines.oracle import OraclePolicy

    n = 10
    cfg = EnvConfig(n_robots=n, delta_rad=0.05 * 2 * math.pi / n, episode_s=20.0)
    seeds = [5, 6, 7]
    rest = run_episodes(OraclePolicy(cfg, rest=True), cfg, seeds)
    assert [V3_SCORING.score(r, "formation") for r in rest] == [1.0, 1.0, 1.0]
    assert all(r["formed_at_s"] == r["formed_bound_s"] for r in rest)
    hold = run_episodes("oracle_hold", cfg, seeds)
    assert all(r["formed_at_s"] is None for r in hold)
    assert all(V2_SCORING.score(r, "formation") > 0.9 for r in hold)  # what v2 credits it with


def test_rest_and_hold_are_two_modes():
    from swarm_env.baselines.oracle import OraclePolicy

    with pytest.raises(ValueError, match="choose one"):
        OraclePolicy(EnvConfig(), hold=True, rest=True)
    with pytest.raises(ValueError, match="rest"):
        OraclePolicy(EnvConfig(), rest="yes")


def test_v3_headroom_is_measured_against_its_own_target_and_ceiling_policy():
    from swarm_env.evaluation import track_board

    def row(p, iqm, fail=0.0):
        return {"policy": p, "iqm": iqm, "fail_rate": fail}

    rules = [row("tuned_precision", 0.74, 0.6)]
    # v3: 0.74 <= 0.75 and the rest oracle at 0.96 -> headroom; the plain oracle is not the ceiling policy
    h = track_board._headroom(rules, [row("oracle_rest", 0.96), row("oracle", 0.2)], V3_SCORING)
    assert h["has_headroom"] and h["oracle"] == "oracle_rest" and h["oracle_iqm"] == 0.96
    assert not track_board._headroom(rules, [row("oracle_rest", 0.94)], V3_SCORING)["has_headroom"]
    assert not track_board._headroom([row("tuned_precision", 0.76, 0.9)], [row("oracle_rest", 1.0)],
                                     V3_SCORING)["has_headroom"]  # a failure rate does not count in v3
    # without a target of its own, a scoring keeps v1's (0.6 or fails >= 30 %, the oracle)
    assert track_board._headroom([row("tuned_precision", 0.7, 0.4)], [row("oracle", 0.96)])["has_headroom"]
    assert "scripted IQM <= 0.75, oracle_rest IQM >= 0.95" in track_board._headroom_md(h)
