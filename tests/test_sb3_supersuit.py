"""SB3 PPO on swarm_env through SuperSuit, the route users take from the PettingZoo tutorials.

parallel_env -> black_death_v3 -> pettingzoo_env_to_vec_env_v1 -> concat_vec_envs_v1(base_class="stable_baselines3")
-> PPO("MlpPolicy"): one vec-env slot per agent of every copy, one shared policy. The route's pitfalls are in
docs/supersuit_route.md; the tests named ``test_route_*`` pin the ones we observe with the pinned SuperSuit, so that
an upgrade that changes them fails here and sends you to update that page.
"""

from __future__ import annotations

import numpy as np
import pytest

ss = pytest.importorskip("supersuit")
pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.utils import set_random_seed  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv  # noqa: E402

import swarm_env  # noqa: E402

N_ROBOTS = 4
COPIES = 2
EPISODE_S = 3.0  # 30 ticks of 0.1 s: several episodes end inside one rollout, so auto-reset is exercised
EPISODE_TICKS = 30
N_STEPS = 64  # PPO rollout length per vec-env slot


def make_vec_env(copies: int = COPIES, **config) -> VecEnv:
    """The tutorial route, unchanged."""
    env = swarm_env.parallel_env(n_robots=N_ROBOTS, episode_s=EPISODE_S, **config)
    env = ss.black_death_v3(env)
    env = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(env, copies, num_cpus=0, base_class="stable_baselines3")


def seed_route(venv: VecEnv, seed: int) -> VecEnv:
    """The seeding that works on this route: reset the inner ConcatVecEnv once (copy i gets ``seed + i``).

    ``venv.reset(seed=...)`` and ``PPO(seed=...)`` both fail (see ``test_route_ppo_seed_argument_fails``); after
    this reset each copy's generator runs on, so the resets SB3 and SuperSuit do later stay distinct and seeded.
    """
    venv.venv.reset(seed=seed)
    set_random_seed(seed)  # torch, numpy and random for the policy's side
    return venv


def make_ppo(venv: VecEnv) -> PPO:
    return PPO("MlpPolicy", venv, n_steps=N_STEPS, batch_size=128, n_epochs=2, device="cpu", verbose=0)


def policy_vector(model: PPO) -> np.ndarray:
    return np.concatenate([p.detach().cpu().numpy().ravel() for p in model.policy.parameters()])


def test_route_gives_one_vec_env_per_agent_of_every_copy():
    venv = make_vec_env()
    space = swarm_env.parallel_env(n_robots=N_ROBOTS).observation_space("robot_0")
    assert isinstance(venv, VecEnv)
    assert venv.num_envs == COPIES * N_ROBOTS
    assert venv.observation_space == space
    assert venv.action_space.shape == (1,)
    obs = venv.reset()
    assert obs.shape == (COPIES * N_ROBOTS, *space.shape)
    assert obs.dtype == np.float32
    assert all(space.contains(o) for o in obs)


def test_ppo_learns_through_the_route_and_predicts():
    venv = seed_route(make_vec_env(), 0)
    model = make_ppo(venv)
    before = policy_vector(model)
    total = 2 * N_STEPS * venv.num_envs
    model.learn(total_timesteps=total)

    assert model.num_timesteps == total
    assert not np.allclose(policy_vector(model), before), "learn() did not update the policy"
    buf = model.rollout_buffer
    assert np.all(np.isfinite(buf.rewards)) and np.all(buf.rewards <= 1.0)
    assert buf.episode_starts[1:].any(), "no episode ended inside the rollout: auto-reset was not exercised"

    obs = venv.reset()
    actions, state = model.predict(obs, deterministic=True)
    assert state is None
    assert actions.shape == (venv.num_envs, 1)
    assert np.all(np.abs(actions) <= 1.0)
    single, _ = model.predict(obs[0], deterministic=True)
    assert single.shape == (1,)
    np.testing.assert_allclose(single, actions[0], rtol=1e-5, atol=1e-6)
    next_obs, rewards, dones, infos = venv.step(actions)
    assert next_obs.shape == obs.shape and rewards.shape == dones.shape == (venv.num_envs,)
    assert len(infos) == venv.num_envs


def test_training_twice_with_one_seed_gives_the_same_policy():
    vectors = []
    for _ in range(2):
        model = make_ppo(seed_route(make_vec_env(), 7))
        model.learn(total_timesteps=N_STEPS * COPIES * N_ROBOTS)
        vectors.append(policy_vector(model))
    np.testing.assert_array_equal(vectors[0], vectors[1])


def test_a_robot_that_crashes_keeps_its_slot_with_zero_observations():
    venv = make_vec_env(copies=1, fault_events=((1.0, "crash", 1),), seed=0)
    venv.reset()
    zeros = np.zeros((venv.num_envs, 1), dtype=np.float32)
    for _ in range(12):  # past the crash at 1 s = tick 10
        obs, rewards, dones, _infos = venv.step(zeros)
    assert obs.shape[0] == N_ROBOTS
    np.testing.assert_array_equal(obs[1], 0.0)
    assert rewards[1] == 0.0
    # black_death reports an agent done only when the whole env is: the crash is not a done for SB3.
    assert not dones.any()
    assert np.any(obs[[0, 2, 3]] != 0.0)


# ------------------------------------------------------------------ the route's pitfalls (docs/supersuit_route.md)
def test_route_copies_share_one_random_stream_unless_seeded():
    obs = make_vec_env().reset()  # concat_vec_envs_v1 cloudpickles one env: its generator state is copied too
    np.testing.assert_array_equal(obs[:N_ROBOTS], obs[N_ROBOTS:])
    venv = seed_route(make_vec_env(), 3)
    obs = venv.reset()
    assert not np.array_equal(obs[:N_ROBOTS], obs[N_ROBOTS:])


def test_route_ppo_seed_argument_fails():
    # PPO(seed=...) calls VecEnv.seed(), which SB3VecEnvWrapper forwards to SuperSuit's ConcatVecEnv (no seed()).
    with pytest.raises(AttributeError, match="seed"):
        PPO("MlpPolicy", make_vec_env(), n_steps=N_STEPS, device="cpu", seed=0)
    with pytest.raises(AttributeError, match="seed"):
        make_vec_env().reset(seed=0)


def test_route_reports_the_time_limit_one_step_late_as_a_termination_with_zero_terminal_observation():
    # black_death_v3 combines terminations AND truncations (SuperSuit PR #265 changes it to OR): at the time limit
    # nothing is done; the next step, on an env with no agents left, is all zeros and ends the episode.
    venv = make_vec_env(copies=1, seed=0)
    venv.reset()
    zeros = np.zeros((venv.num_envs, 1), dtype=np.float32)
    for _ in range(EPISODE_TICKS):
        _obs, rewards, dones, _infos = venv.step(zeros)
        assert not dones.any()
        assert np.all(np.isfinite(rewards))
    _obs, rewards, dones, infos = venv.step(zeros)  # the extra step
    assert dones.all()
    np.testing.assert_array_equal(rewards, 0.0)
    for info in infos:
        np.testing.assert_array_equal(info["terminal_observation"], 0.0)
        assert "TimeLimit.truncated" not in info  # so SB3 does not bootstrap at the time limit
