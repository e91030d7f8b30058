"""Suite v1 stays reproducible: rerunning episodes of the committed v1 test board gives its records back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from swarm_env.evaluation.harness import policy_config, run_episodes
from swarm_env.evaluation.scenarios import get_scenario
from swarm_env.records import label_records

BOARD = Path(__file__).resolve().parents[1] / "leaderboard" / "v1" / "leaderboard.json"
NEW_FIELDS = {"first_event_s", "below_lower_bound", "formed_bound_s", "formed_at_s", "safe_rate_ceiling"}
"""Fields added to the record schema after the board was written."""
REL = 1e-12
"""Floating-point slack: the random bodies' bounds differ in their last digits from machine to machine."""

pytestmark = pytest.mark.filterwarnings("ignore::swarm_env.baselines.paper.ThresholdWarning")


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=REL, abs_tol=REL)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


@pytest.mark.expensive
@pytest.mark.parametrize("policy", ["oracle", "alg1", "midpoint"])
def test_rerunning_the_committed_v1_board_gives_its_records(policy):
    records = json.loads(BOARD.read_text())["records"]
    checked = 0
    for scenario in ("precision-test-v1", "resilience-test-v1", "realism-test-v1", "bodies-test-v1"):
        sc = get_scenario(scenario)
        for label, cfg in sc.configs():
            committed = sorted((r for r in records if r["policy"] == policy and r["scenario"] == scenario
                                and r["variant"] == label), key=lambda r: r["episode"])[:2]
            assert committed, (policy, scenario, label)
            got = run_episodes(policy, policy_config(policy, cfg), [r["seed"] for r in committed])
            for old, new in zip(committed, label_records(got, policy=policy, scenario=scenario, variant=label,
                                                         first_episode=committed[0]["episode"])):
                new["episode"] = old["episode"]
                assert set(old) <= set(new) and set(new) - set(old) <= NEW_FIELDS  # a board from before or after
                # the new fields
                diff = [k for k in old if not _same(old[k], new[k])]
                assert not diff, (policy, scenario, label, old["episode"], diff)
                checked += 1
    assert checked >= 16
