"""The task's contract (swarm_env.task) is the one every view, policy and checkpoint uses."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from swarm_env import task
from swarm_env.config import EnvConfig
from swarm_env.core import Core


def test_idle_rows_are_exactly_the_rows_of_slots_without_a_live_robot():
    cfg = EnvConfig(n_robots=6, n_spare=3, fault_events=((0.1, "crash", 1), (0.1, "stuck", 4)))
    core = Core(cfg, batch_size=2)
    core.reset(seed=0)
    core.step(np.zeros((2, cfg.n_slots)))
    obs = core.observe()
    np.testing.assert_array_equal(task.idle_rows(obs, core.layout), ~core.live)
    np.testing.assert_array_equal(task.idle_rows(obs), ~core.live)
    # A live robot whose own two gaps read 0 (sensor noise clipped them) is still live: the cheap test is confirmed
    # by the full one.
    row = obs[0, 0].copy()
    row[core.layout.own_gap_ahead] = row[core.layout.own_gap_behind] = 0.0
    assert not task.idle_rows(row[None], core.layout)[0]
    assert task.idle_rows(np.zeros((3, core.layout.dim), dtype=np.float32), core.layout).all()


@pytest.mark.parametrize("kw", [{}, {"action_type": "discrete"}, {"privileged_obs": True, "k_hops": 3}])
def test_every_view_shows_the_task_spaces(kw):
    pytest.importorskip("stable_baselines3")
    from swarm_env.agents.checkpoint import spec_of
    from swarm_env.train.vec_env import SwarmVecEnv

    cfg = EnvConfig(n_robots=5, **kw)
    env = swarm_env.parallel_env(cfg)
    venv = SwarmVecEnv([cfg], [2])
    obs_space, act_space = task.observation_space(cfg), task.action_space(cfg)
    for space in (env.observation_space("robot_0"), venv.observation_space):
        assert space == obs_space
    for space in (env.action_space("robot_0"), venv.action_space):
        assert space == act_space
    assert env.state_space == task.state_space(cfg) and env.state_space.contains(env.core.state()[0])
    assert spec_of(cfg)["observation"]["obs_dim"] == obs_space.shape[0] == task.layout_for(cfg).dim
    assert env.metadata["name"] == task.METADATA_NAME and swarm_env.ENV_ID == task.ENV_ID


def test_the_local_layout_is_found_from_its_size_and_nothing_else_passes():
    assert task.ObsLayout.local(16).k_hops == 2
    for bad in (4, 15, 17, 16 + 2 * 5):
        with pytest.raises(ValueError, match="6 k \\+ 4"):
            task.ObsLayout.local(bad)
    with pytest.raises(ValueError, match="local observation"):
        task.layout_for(EnvConfig(n_robots=4, privileged_obs=True)).mirror()


def test_the_mirror_reverses_each_block_and_negates_only_the_speeds():
    lay = task.ObsLayout(3, 1, False, 0.1)
    perm, sign = lay.mirror()
    assert sorted(perm.tolist()) == list(range(lay.local_dim))
    for block in (lay.gaps, lay.speeds, lay.neighbour_live):
        np.testing.assert_array_equal(perm[block], np.arange(block.start, block.stop)[::-1])
    assert perm[lay.plans] == lay.plans
    assert (sign[lay.speeds] == -1).all() and (np.delete(sign, np.arange(lay.speeds.start, lay.speeds.stop)) == 1).all()


class _TwoGaps:
    """A toy layout: a robot's own two gaps (behind, ahead), rad / pi."""

    def __init__(self, n_slots: int) -> None:
        self.dim, self.floats = 2, 2 * n_slots

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(2, dtype=np.float32), np.full(2, 2.0, dtype=np.float32)


class _OwnGapsTask(task.Task):
    """A new task in this file alone: k = 1 with a sensing range (a robot sees its own two gaps, capped at the
    range) and a reward of minus the largest gap."""

    RANGE_RAD = 0.5

    def __init__(self, config: EnvConfig) -> None:
        super().__init__(config)
        self.layout = _TwoGaps(config.n_slots)

    def observe(self, state, gap_noise_rad=None):
        a = state.angle_rad
        ahead = np.mod(np.take_along_axis(a, np.maximum(state.nxt, 0), axis=1) - a, 2 * np.pi)
        behind = np.mod(a - np.take_along_axis(a, np.maximum(state.prv, 0), axis=1), 2 * np.pi)
        obs = np.minimum(np.stack([behind, ahead], axis=2), self.RANGE_RAD) / np.pi
        return np.where(state.live[..., None], obs, 0.0).astype(np.float32)

    def rewards(self, state, metrics):
        return np.where(state.live, -metrics.max_gap_rad[:, None], 0.0).astype(np.float32)


def test_a_task_class_in_another_file_changes_observations_and_rewards_and_nothing_else():
    cfg = EnvConfig(n_robots=6, k_hops=2)
    toy, ref = Core(cfg, 2, task=_OwnGapsTask), Core(cfg, 2)
    rng = np.random.default_rng(0)
    for core in (toy, ref):
        core.reset(seed=3)
    for _ in range(20):
        actions = rng.uniform(-1, 1, (2, cfg.n_slots))
        toy.step(actions)
        ref.step(actions)
        np.testing.assert_array_equal(toy.angle_rad, ref.angle_rad)  # the task changes no dynamics
        obs = toy.observe()
        assert obs.shape == (2, 6, 2) and ref.observe().shape == (2, 6, ref.layout.dim)
        np.testing.assert_allclose(obs[..., 1], np.minimum(ref.observe()[..., ref.layout.own_gap_ahead],
                                                           _OwnGapsTask.RANGE_RAD / np.pi), rtol=1e-6)
        np.testing.assert_array_equal(toy.rewards(), np.float32(-toy.metrics.max_gap_rad[:, None]) * np.ones((1, 6)))
        assert not np.array_equal(toy.rewards(), ref.rewards())
    # The PettingZoo env takes the task too, and its spaces follow the task's layout.
    env = swarm_env.parallel_env(cfg, task=_OwnGapsTask)
    obs, _ = env.reset(seed=1)
    assert env.observation_space("robot_0").shape == (2,) and all(o.shape == (2,) for o in obs.values())
    _, rewards, *_ = env.step({a: np.zeros(1, dtype=np.float32) for a in env.agents})
    assert set(rewards.values()) == {-float(np.float32(env.core.metrics.max_gap_rad[0]))}


def test_a_task_must_be_a_task_class():
    with pytest.raises(ValueError, match="swarm_env.task.Task"):
        Core(EnvConfig(n_robots=3), task=lambda config: object())
