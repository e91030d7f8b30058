"""The oracle's hold mode: every leg ends on a planning tick, so the oracle reaches G and stays there."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.config import EnvConfig
from swarm_env.evaluation.harness import run_episodes


def _records(name: str, cfg: EnvConfig, n: int = 6) -> list[dict]:
    return run_episodes(name, cfg, list(range(100, 100 + n)))


def test_the_plain_oracle_leaves_g_after_the_bound_and_the_hold_oracle_stays():
    cfg = EnvConfig(n_robots=20, delta_rad=0.05 * 2 * math.pi / 20, episode_s=30.0)
    plain, hold = _records("oracle", cfg), _records("oracle_hold", cfg)
    # the plain oracle reaches G at the bound's tick and coasts out of it (its settle time is later)
    assert all(r["time_to_goal_s"] == pytest.approx(r["lower_bound_s"]) for r in plain)
    assert any(r["settle_time_s"] > r["time_to_goal_s"] + 1e-9 for r in plain)
    # the hold oracle: in G from its first entry to the end, within a period minus a tick of the bound
    slack = (cfg.period_ticks - 1) * cfg.tick_s + 1e-9
    for r in hold:
        assert r["settle_time_s"] == pytest.approx(r["time_to_goal_s"])
        assert r["lower_bound_s"] - 1e-9 <= r["settle_time_s"] <= r["lower_bound_s"] + slack
    assert np.median([r["settle_time_s"] for r in hold]) < np.median([r["settle_time_s"] for r in plain])


def test_hold_must_be_a_bool():
    from swarm_env.baselines.oracle import OraclePolicy

    with pytest.raises(ValueError, match="hold"):
        OraclePolicy(EnvConfig(), hold="yes")
