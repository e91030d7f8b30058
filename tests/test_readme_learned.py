"""The README block of a tracks board sets the learned policy's row against the strongest scripted local rule."""

from __future__ import annotations

from swarm_env.evaluation.track_board import learned_against_strongest, readme_block


def track(pairs, rows=("tuned_x", "ppo", "midpoint")):
    return {
        "rows": [{"policy": p, "iqm": 0.9 - 0.1 * i, "fail_rate": 0.05 * i, "rank": i + 1} for i, p in enumerate(rows)],
        "pairs": pairs,
        "headroom": {"best_scripted": "tuned_x", "best_scripted_iqm": 0.9, "best_scripted_fail_rate": 0.0,
                     "oracle_iqm": 1.0},
    }


def test_the_probability_is_the_learned_policys_whichever_side_of_the_pair_it_is_on():
    as_x = track([{"x": "ppo", "y": "tuned_x", "p": 0.3, "ci95": [0.2, 0.4]}])
    as_y = track([{"x": "tuned_x", "y": "ppo", "p": 0.7, "ci95": [0.6, 0.8]}])
    assert learned_against_strongest(as_x) == "0.80, 5%; P(> tuned_x) 0.30 [0.20, 0.40]"
    assert learned_against_strongest(as_y) == "0.80, 5%; P(> tuned_x) 0.30 [0.20, 0.40]"
    # a pair of two other policies is not read
    other = track([{"x": "midpoint", "y": "tuned_x", "p": 0.1, "ci95": [0.0, 0.2]}])
    assert learned_against_strongest(other) == "0.80, 5%"


def test_the_column_appears_only_when_the_learned_policy_ran():
    result = {"suite": "v2", "split": "test", "command": "swarm-env leaderboard", "tracks_with_headroom": 0,
              "tracks": {"precision": track([{"x": "ppo", "y": "tuned_x", "p": 0.75, "ci95": [0.6, 0.9]}])}}
    block = readme_block(result, "leaderboard/v2")
    assert "learned `ppo`" in block and "P(> tuned_x) 0.75 [0.60, 0.90]" in block
    result["tracks"]["precision"] = track([], rows=("tuned_x", "midpoint"))
    block = readme_block(result, "leaderboard/v2")
    assert "learned" not in block and block.splitlines()[-1].count("|") == 5


def test_the_block_names_the_suites_own_learned_policy():
    from swarm_env.evaluation.scores import V2_SCORING, V3_SCORING

    result = {"suite": "v3", "split": "test", "command": "swarm-env leaderboard", "tracks_with_headroom": 1,
              "learned": V3_SCORING.learned,
              "tracks": {"bias": track([{"x": "tuned_x", "y": V3_SCORING.learned, "p": 0.2, "ci95": [0.1, 0.3]}],
                                       rows=(V3_SCORING.learned, "tuned_x"))}}
    block = readme_block(result, "leaderboard/v3")
    assert f"learned `{V3_SCORING.learned}`" in block and "P(> tuned_x) 0.80 [0.70, 0.90]" in block
    # each suite's block shows the learned policy trained on its own train splits
    from swarm_env.evaluation.scores import V1_SCORING

    assert V3_SCORING.learned == "ppo"
    assert V2_SCORING.learned == V1_SCORING.learned == "ppo_switching"
