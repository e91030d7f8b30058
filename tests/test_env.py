"""The PettingZoo view (its API tests: test_pettingzoo_api.py): registry, bad input, determinism, pickling."""

import copy
import dataclasses
import math
import pickle

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import max_cycles_test

import swarm_env
from swarm_env.config import EnvConfig


def test_max_cycles():
    import swarm_env.structure_forming as mod

    class Wrapped:  # max_cycles_test calls module.parallel_env(max_cycles=...) and module.env(max_cycles=...)
        @staticmethod
        def parallel_env(max_cycles):
            return mod.parallel_env(n_robots=4, episode_s=max_cycles * 0.1)

        @staticmethod
        def env(max_cycles):
            return mod.env(n_robots=4, episode_s=max_cycles * 0.1)

    max_cycles_test(Wrapped)


def test_pettingzoo_make_uses_the_registry():
    env = pettingzoo.make("parallel", swarm_env.ENV_ID, n_robots=12)
    obs, _ = env.reset(seed=0)
    assert len(obs) == 12
    aec = pettingzoo.make("aec", swarm_env.ENV_ID, n_robots=3)
    aec.reset(seed=0)
    assert aec.agent_selection == "robot_0"


def test_user_loop_from_the_issue():
    env = swarm_env.parallel_env(n_robots=12, body="square", seed=0, episode_s=5.0)
    obs, infos = env.reset(seed=0)
    steps = 0
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
    assert steps == 50
    assert all(truncations.values())
    info = infos["robot_0"]
    for key in ("angle_rad", "time_s", "max_gap_rad", "n_alive", "safe", "goal"):
        assert key in info
    assert info["time_s"] == pytest.approx(5.0)
    assert info["n_alive"] == 12


def test_spaces_are_cached_and_shared():
    env = swarm_env.parallel_env(n_robots=3)
    assert env.observation_space("robot_0") is env.observation_space("robot_0")
    assert env.action_space("robot_1") is env.action_space("robot_1")


def test_infos_match_definitions():
    env = swarm_env.parallel_env(n_robots=4, theta_rad=math.pi / 2, delta_rad=0.1)
    _, infos = env.reset(seed=0, options={"angles": [0.0, 1.0, 2.0, 3.0]})
    i = infos["robot_2"]
    assert i["angle_rad"] == pytest.approx(2.0)
    assert i["max_gap_rad"] == pytest.approx(2 * math.pi - 3.0)
    assert not i["safe"] and not i["goal"]
    _, infos = env.reset(seed=0, options={"angles": np.arange(4) * math.pi / 2})
    assert infos["robot_0"]["safe"] and infos["robot_0"]["goal"]


def rollout(env, seed, steps=220):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(steps):
        if not env.agents:
            obs, _ = env.reset()
        acts = {a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents}
        obs, rew, *_ = env.step(acts)
        out.append(np.concatenate([obs[a] for a in sorted(obs)] + [np.array([rew[a] for a in sorted(rew)])]))
    return np.array(out)


def test_multi_step_determinism():
    cfg = dict(n_robots=7, period_max_ticks=9, episode_s=30.0)
    a = rollout(swarm_env.parallel_env(**cfg), seed=3)
    b = rollout(swarm_env.parallel_env(**cfg), seed=3)
    c = rollout(swarm_env.parallel_env(**cfg), seed=4)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_constructor_seed_is_used_for_the_first_reset():
    a, _ = swarm_env.parallel_env(n_robots=3, seed=8).reset()
    b, _ = swarm_env.parallel_env(n_robots=3).reset(seed=8)
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_returned_arrays_are_fresh():
    env = swarm_env.parallel_env(n_robots=4, synchronous=True)
    obs0, _ = env.reset(seed=0)
    saved = {k: v.copy() for k, v in obs0.items()}
    obs1, *_ = env.step({a: np.ones(1, np.float32) for a in env.agents})
    assert all(np.array_equal(obs0[k], saved[k]) for k in obs0)
    assert all(not np.shares_memory(obs0[k], obs1[k]) for k in obs0)


def test_pickle_and_deepcopy_of_the_env():
    env = swarm_env.parallel_env(n_robots=5, body="triangle")
    env.reset(seed=1)
    for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        acts = {a: np.full(1, 0.5, np.float32) for a in env.agents}
        o1, *_ = clone.step(acts)
        o2, *_ = copy.deepcopy(env).step(acts)
        assert all(np.array_equal(o1[k], o2[k]) for k in o1)


def test_bad_actions():
    env = swarm_env.parallel_env(n_robots=3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="unknown agent 'robot_7x'"):
        env.step({"robot_7x": np.zeros(1)})
    with pytest.raises(ValueError, match="finite"):
        env.step({"robot_0": np.array([np.nan])})
    with pytest.raises(ValueError, match="shape"):
        env.step({"robot_0": np.zeros(3)})
    env.step({"robot_0": np.array([40.0])})  # clipped, not an error
    d = swarm_env.parallel_env(n_robots=3, action_type="discrete")
    d.reset(seed=0)
    with pytest.raises(ValueError, match="0 .*1 .*2"):
        d.step({"robot_0": 5})


def test_step_with_no_agents_returns_empty_dicts():
    env = swarm_env.parallel_env(n_robots=2, episode_s=0.2)
    env.reset(seed=0)
    while env.agents:
        env.step({a: np.zeros(1, np.float32) for a in env.agents})
    assert env.step({}) == ({}, {}, {}, {}, {})


def test_actions_for_departed_agents_are_ignored():
    env = swarm_env.parallel_env(n_robots=2, n_spare=1)
    env.reset(seed=0)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2"]
    assert env.agents == ["robot_0", "robot_1"]
    obs, *_ = env.step({"robot_0": np.zeros(1), "robot_1": np.zeros(1), "robot_2": np.ones(1)})
    assert set(obs) == {"robot_0", "robot_1"}


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"n_robots": 0}, "n_robots"),
        ({"theta_rad": 4.0}, "theta_rad"),
        ({"theta_rad": 0.0}, "theta_rad"),
        ({"delta_rad": -0.1}, "delta_rad"),
        ({"body": "hexagon"}, "unknown body"),
        ({"body": [(0, 0), (1, 0)]}, "at least 3"),
        ({"n_robot": 3}, "did you mean 'n_robots'"),
        ({"n_robots": 500, "robot_radius_m": 0.05}, "do not fit"),
        ({"period_ticks": 5, "period_max_ticks": 3}, "period_max_ticks"),
        ({"action_type": "box"}, "action_type"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_bad_config_raises_at_construction(kwargs, words):
    with pytest.raises(ValueError, match=words):
        swarm_env.parallel_env(**kwargs)


def test_config_is_frozen_and_round_trips():
    cfg = EnvConfig(n_robots=7, body=[(0, 0), (2, 0), (1, 1.5)])
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.n_robots = 3  # type: ignore[misc]
    again = EnvConfig.from_kwargs(cfg.to_dict())
    assert again == cfg
    assert cfg.replace(n_robots=9).n_robots == 9
    assert EnvConfig().tau_radps == pytest.approx(0.1)  # Table 1
    assert EnvConfig().max_ticks == 600 and EnvConfig().period_ticks == 5
