"""Training groups of a drawn config (the hidden track's): each core simulates one draw, the policy side reads the
nominal values, as a policy does at evaluation."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from swarm_env.agents.residual import feature_values  # noqa: E402
from swarm_env.config import EnvConfig  # noqa: E402
from swarm_env.train.ppo import training_groups  # noqa: E402
from swarm_env.train.vec_env import SwarmVecEnv  # noqa: E402

DRAW = (("n_robots", 9, 14), ("period_ticks", 2, 7), ("max_speed_mps", 0.1, 0.4), ("delta_rad", 0.03, 0.06))
MEMORY = {"max_hops": 2, "history": 2, "stride": 2, "features": ["reach", "tolerance"],
          "rules": [{"name": "stop", "rule": "stop", "params": {}}]}


def _nominal() -> EnvConfig:
    return EnvConfig(n_robots=11, period_ticks=4, max_speed_mps=0.25, delta_rad=0.045, draw=DRAW, episode_s=5.0)


def test_a_drawn_group_simulates_its_draw_and_the_policy_reads_the_nominal_values():
    cfg = _nominal()
    venv = SwarmVecEnv([cfg, cfg, cfg], [1, 1, 1], draw_seeds=[3, 4, 3], memory=MEMORY)
    for core, c, seed in zip(venv.cores, venv.configs, [3, 4, 3], strict=True):
        want = cfg.resolve(seed)
        assert c == want and core.config == want  # the core simulates the draw
        assert core.N == want.n_robots
    assert venv.configs[0] == venv.configs[2] and venv.configs[0] != venv.configs[1]
    nominal = feature_values(cfg, ["reach", "tolerance"])
    drawn = feature_values(venv.configs[1], ["reach", "tolerance"])
    assert not np.allclose(nominal, drawn)
    for enc in venv.encoders:  # the policy side: the public view's nominal values, never the draw
        np.testing.assert_array_equal(enc.feature_values, nominal)
        assert enc.config.n_robots == cfg.n_robots


def test_an_undrawn_config_is_simulated_and_read_as_given():
    cfg = EnvConfig(n_robots=9, episode_s=5.0)
    venv = SwarmVecEnv([cfg], [2], draw_seeds=[7], memory=MEMORY)
    assert venv.configs[0] == cfg and venv.encoders[0].config == cfg


def test_a_curriculum_table_with_draws_is_that_many_groups_each_a_draw_of_its_own():
    base, groups = training_groups({}, [{"envs": 1, "scenario": "hidden-train-v3", "draws": 4,
                                         "teacher": "goal_stop:adaptive_heavyball"}])
    assert [g["draw_seed"] for g in groups] == [0, 1, 2, 3]
    venv = SwarmVecEnv.from_groups(base, [{k: v for k, v in g.items() if k != "teacher"} for g in groups])
    draws = {c.drawn for c in venv.configs}
    assert len(draws) == 4  # four different draws, each inside the train ranges
    ranges = {name: (lo, hi) for name, lo, hi in groups[0]["draw"]}
    for c in venv.configs:
        for name, value in c.drawn:
            assert ranges[name][0] <= value <= ranges[name][1]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_draws_must_be_a_whole_count(bad):
    with pytest.raises(ValueError, match="draws must be an integer >= 1"):
        training_groups({}, [{"envs": 1, "scenario": "hidden-train-v3", "draws": bad}])


def test_a_draw_seed_per_group_is_checked():
    with pytest.raises(ValueError, match="draw seeds"):
        SwarmVecEnv([_nominal()], [1], draw_seeds=[1, 2])
    with pytest.raises(ValueError, match="draws or draw_seed"):
        training_groups({}, [{"envs": 1, "scenario": "hidden-train-v3", "draws": 2, "draw_seed": 1}])
