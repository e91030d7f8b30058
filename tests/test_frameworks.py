"""The env in the frameworks researchers bring, through crashes and joins: the fixed roster, framework-readable
infos, TorchRL's PettingZooWrapper, SuperSuit's vectorisation, swarm_env.make and max_cycles.

RLlib and BenchMARL train for real and take minutes: they are in tests/test_rllib.py and tests/test_benchmarl.py
(marked expensive).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarm_env
from swarm_env.structure_forming import NOT_YET

N = 4
# robot 1 crashes at 1 s (tick 10), robot 2 gets stuck at 1.5 s, the spare slot 4 joins at 2 s (tick 20)
FAULTS = ((1.0, "crash", 1), (1.5, "stuck", 2), (2.0, "join", 4))


def faulty_env(**kw):
    return swarm_env.make(swarm_env.ENV_ID, n_robots=N, n_spare=1, fault_events=FAULTS, seed=0, **kw)


# ------------------------------------------------------------------ infos and the episode record
def _flat_values(infos):
    return [v for info in infos.values() for v in info.values()]


def test_infos_hold_numbers_and_booleans_only_with_the_same_keys_every_step():
    env = faulty_env(max_cycles=30)
    _, infos = env.reset(seed=0)
    keys = set(infos["robot_0"])
    assert {"active", "time_to_goal_s", "settle_time_s", "lower_bound_s", "n_events"} <= keys
    seen_not_yet = False
    while env.agents:
        _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        for info in infos.values():
            assert set(info) == keys
        for v in _flat_values(infos):
            assert type(v) in (bool, int, float) and math.isfinite(v), v
        seen_not_yet |= any(info["time_to_goal_s"] == NOT_YET for info in infos.values())
    assert seen_not_yet, "time_to_goal_s is NOT_YET before the goal (random actions do not reach it in 3 s)"
    assert infos["robot_0"]["n_events"] == 3
    if infos["robot_0"]["time_to_goal_s"] == NOT_YET:
        assert env.episode_record()["time_to_goal_s"] is None  # the record keeps None where infos carry NOT_YET


def test_episode_record_keeps_the_structured_data_the_harness_reports():
    env = faulty_env(max_cycles=30)
    env.reset(seed=5)
    while env.agents:
        env.step({a: np.zeros(1, np.float32) for a in env.agents})
    rec = env.episode_record()
    assert rec["seed"] == 5
    assert [e["kind"] for e in rec["events"]] == ["crash", "stuck", "join"]
    assert rec["failures"] == 2 and len(rec["recovery_times_s"]) == 2
    assert rec["n_alive_final"] == 3  # 4 - crash - stuck + join
    info = env.episode_record()
    assert rec["reached_goal"] == (rec["time_to_goal_s"] is not None) == info["reached_goal"]
    with pytest.raises(ValueError, match="reset"):
        swarm_env.make(swarm_env.ENV_ID, n_robots=3).episode_record()


# ------------------------------------------------------------------ the fixed roster
def test_fixed_roster_keeps_every_agent_with_active_flag_zero_obs_zero_reward():
    env = faulty_env(max_cycles=30, fixed_roster=True)
    obs, infos = env.reset(seed=0)
    assert env.agents == env.possible_agents == [f"robot_{i}" for i in range(N + 1)]
    space = env.observation_space("robot_0")
    assert space.shape == (swarm_env.parallel_env(n_robots=N, n_spare=1).observation_space("robot_0").shape[0] + 1,)
    assert all(space.contains(o) for o in obs.values())
    np.testing.assert_array_equal(obs["robot_4"], 0.0)  # the spare slot, not joined yet
    assert [obs[a][-1] for a in env.agents] == [1, 1, 1, 1, 0]
    assert infos["robot_4"]["active"] is False and infos["robot_0"]["active"] is True
    angle_before = None
    for t in range(1, 31):
        # a huge action for every robot: absent robots' actions must be ignored
        obs, rew, term, trunc, infos = env.step({a: np.ones(1, np.float32) for a in env.possible_agents})
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(env.possible_agents)
        assert not any(term.values())
        assert all(trunc.values()) == (t == 30)
        if t == 12:  # robot 1 crashed at tick 10
            np.testing.assert_array_equal(obs["robot_1"], 0.0)
            assert rew["robot_1"] == 0.0 and infos["robot_1"]["active"] is False
            angle_before = infos["robot_1"]["angle_rad"]
        if t == 14:
            assert infos["robot_1"]["angle_rad"] == angle_before, "a crashed robot's action moved it"
        if t == 22:  # robot 4 joined at tick 20, robot 2 stuck at 15
            assert obs["robot_4"][-1] == 1 and infos["robot_4"]["active"] is True
            np.testing.assert_array_equal(obs["robot_2"], 0.0)
    assert env.agents == []


def test_dynamic_roster_is_the_default_and_terminates_leavers():
    env = faulty_env(max_cycles=30)
    env.reset(seed=0)
    assert env.agents == [f"robot_{i}" for i in range(N)]
    for _ in range(21):
        _, _, term, _, _ = env.step({a: np.zeros(1, np.float32) for a in env.agents})
    assert "robot_1" not in env.agents and "robot_2" not in env.agents and "robot_4" in env.agents


def test_render_follows_gymnasium_and_accepts_the_mode_wrappers_pass():
    env = swarm_env.make(swarm_env.ENV_ID, n_robots=3, render_mode="rgb_array")
    env.reset(seed=0)
    a = env.render()
    b = env.render("rgb_array")  # RLlib's ParallelPettingZooEnv.render() calls render(self.render_mode)
    assert a.ndim == 3 and a.shape == b.shape
    with pytest.raises(ValueError, match="render_mode"):
        env.render("human")


# ------------------------------------------------------------------ make and max_cycles
def test_make_builds_by_versioned_id_and_suggests_on_a_typo():
    env = swarm_env.make("swarm_env/StructureForming-v0", n_robots=5, max_cycles=17)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        env.step({a: np.zeros(1, np.float32) for a in env.agents})
        steps += 1
    assert steps == 17
    with pytest.raises(ValueError, match="did you mean 'swarm_env/StructureForming-v0'"):
        swarm_env.make("swarm_env/StructureForming-v1")
    with pytest.raises(ValueError, match="not both"):
        swarm_env.make(swarm_env.ENV_ID, max_cycles=5, episode_s=2.0)
    with pytest.raises(ValueError, match="max_cycles"):
        swarm_env.make(swarm_env.ENV_ID, max_cycles=0)


def test_pettingzoo_max_cycles_test_with_the_real_argument():
    from pettingzoo.test import max_cycles_test

    import swarm_env.structure_forming as mod

    max_cycles_test(mod)  # calls mod.parallel_env(max_cycles=...) and mod.env(max_cycles=...)


# ------------------------------------------------------------------ TorchRL
def test_torchrl_pettingzoo_wrapper_passes_check_env_specs_and_rolls_out_through_crashes_and_joins():
    pytest.importorskip("torchrl")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(env=faulty_env(max_cycles=300, fixed_roster=True), return_state=True)
    check_env_specs(env)
    td = env.rollout(200, break_when_any_done=False)
    assert td.batch_size == (200,)
    group = td["robot"]
    obs = td["next", "robot", "observation"]
    assert obs.shape == (200, N + 1, env.observation_spec["robot", "observation"].shape[-1])
    active = obs[..., -1]
    # slot 1 active until its crash (tick 10), slot 4 only after its join (tick 20)
    assert active[5, 1] == 1 and active[15, 1] == 0
    assert active[15, 4] == 0 and active[25, 4] == 1
    info = td["next", "robot", "info"]
    assert info["active"].shape == (200, N + 1)
    assert not info["time_to_goal_s"].isnan().any()
    assert bool(((info["time_to_goal_s"] == NOT_YET) | (info["time_to_goal_s"] >= 0)).all())
    assert group["action"].shape == (200, N + 1, 1)
    assert not td["next", "done"].any()  # 200 of 300 ticks: no time limit yet


@pytest.mark.parametrize("config", [{}, {"action_type": "discrete", "body": "square"}, {"privileged_obs": True}])
def test_torchrl_wraps_the_default_env_as_users_call_it(config):
    pytest.importorskip("torchrl")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(env=swarm_env.parallel_env(**config))  # the dynamic roster: fine without joins
    check_env_specs(env)
    assert env.rollout(20)["next", "robot", "info", "time_to_goal_s"].shape == (20, 10)


# ------------------------------------------------------------------ SuperSuit
def test_supersuit_vectorises_the_fixed_roster_through_crashes_and_joins():
    ss = pytest.importorskip("supersuit")
    venv = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(faulty_env(max_cycles=30, fixed_roster=True)), 2, num_cpus=0,
        base_class="stable_baselines3",
    )
    venv.venv.reset(seed=0)
    assert venv.num_envs == 2 * (N + 1)
    ones = np.ones((venv.num_envs, 1), dtype=np.float32)
    for t in range(1, 31):
        obs, rewards, dones, infos = venv.step(ones)
        if t == 25:
            assert obs[1, -1] == 0 and obs[4, -1] == 1  # copy 0: robot 1 gone, robot 4 joined
            assert rewards[1] == 0.0 and rewards[4] != 0.0
            assert not dones.any()
    assert dones.all(), "the time limit ends every slot at tick 30, not one step late"
    # the real last observation (SuperSuit's SB3 wrapper sets no TimeLimit.truncated: a truncation reads as a done)
    assert infos[0]["terminal_observation"][-1] == 1 and infos[0]["terminal_observation"].any()
    assert infos[1]["terminal_observation"][-1] == 0


def test_supersuit_dynamic_roster_fails_on_a_join_so_the_docs_send_users_to_the_fixed_roster():
    ss = pytest.importorskip("supersuit")
    # black_death_v3 pads agents that left, not agents that have not arrived: a spare slot breaks it at reset.
    venv = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(faulty_env(max_cycles=30)))
    with pytest.raises(AssertionError, match="agent death"):
        venv.reset(seed=0)
    venv = ss.pettingzoo_env_to_vec_env_v1(faulty_env(max_cycles=30, fixed_roster=True))
    venv.reset(seed=0)  # the same env with the fixed roster
