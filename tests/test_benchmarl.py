"""BenchMARL: MAPPO and IPPO on ``SwarmTask.STRUCTURE_FORMING`` (PettingZooWrapper) and
``SwarmTorchTask.STRUCTURE_FORMING`` (SwarmTorchEnv, batched) for a few iterations, through crashes and joins.

BenchMARL pins torchrl < 0.12, so it lives in its own venv (constraints-benchmarl.txt): ``make test-benchmarl``
installs it and runs this file; CI runs that target. In the main venv (no benchmarl) the module is skipped.
"""

from __future__ import annotations

import pytest

pytest.importorskip("benchmarl")

from benchmarl.algorithms import IppoConfig, MappoConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models.mlp import MlpConfig  # noqa: E402

from swarm_env.integrations.benchmarl import SwarmTask, SwarmTorchTask  # noqa: E402

TASK_CONFIG = {
    "n_robots": 4,
    "n_spare": 1,
    "max_cycles": 40,
    # robot 1 crashes at 1 s, the spare slot joins at 2 s: every episode has both
    "fault_events": [[1.0, "crash", 1], [2.0, "join", 4]],
}


def experiment_config(tmp_path) -> ExperimentConfig:
    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.max_n_iters = 3
    cfg.max_n_frames = None
    cfg.on_policy_collected_frames_per_batch = 160
    cfg.on_policy_n_envs_per_worker = 2
    cfg.on_policy_n_minibatch_iters = 2
    cfg.on_policy_minibatch_size = 80
    cfg.evaluation = False
    cfg.render = False
    cfg.loggers = ["csv"]
    cfg.create_json = True
    cfg.save_folder = str(tmp_path)
    cfg.checkpoint_interval = 0
    cfg.checkpoint_at_end = False
    return cfg


def test_task_builds_a_torchrl_env_with_one_robot_group_and_state():
    task = SwarmTask.STRUCTURE_FORMING.get_task(dict(TASK_CONFIG))
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    assert task.group_map(env) == {"robot": [f"robot_{i}" for i in range(5)]}
    assert task.max_steps(env) == 40
    assert task.state_spec(env)["state"].shape == (4 * 5,)
    td = env.rollout(30, break_when_any_done=False)
    active = td["next", "robot", "observation"][..., -1]
    assert active[5, 1] == 1 and active[15, 1] == 0 and active[15, 4] == 0 and active[25, 4] == 1
    assert set(td["next", "robot", "info"].keys()) == {"active"}  # lean infos by default
    full = SwarmTask.STRUCTURE_FORMING.get_task({**TASK_CONFIG, "infos": "full"})
    td = full.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")().rollout(3)
    assert "time_to_goal_s" in td["next", "robot", "info"].keys()
    assert SwarmTask.STRUCTURE_FORMING.get_from_yaml().config["n_robots"] == 8  # the packaged default


def test_batched_task_builds_a_swarm_torch_env_with_its_specs():
    from torchrl.envs.utils import check_env_specs

    from swarm_env.integrations.torchrl import SwarmTorchEnv

    task = SwarmTorchTask.STRUCTURE_FORMING.get_task(dict(TASK_CONFIG))
    env = task.get_env_fun(num_envs=3, continuous_actions=True, seed=0, device="cpu")()
    assert isinstance(env, SwarmTorchEnv) and env.batch_size == (3,)
    check_env_specs(env)
    assert task.group_map(env) == {"robot": [f"robot_{i}" for i in range(5)]}
    assert task.max_steps(env) == 40
    assert task.state_spec(env)["state"].shape == (4 * 5,)
    assert set(task.observation_spec(env)["robot"].keys()) == {"observation"}  # the mask is not a model input
    assert task.action_spec(env)["robot", "action"].shape == (5, 1)
    td = env.rollout(30, break_when_any_done=False)
    live = td["next", "robot", "mask"]
    assert live[:, 5, 1].all() and not live[:, 15, 1].any() and live[:, 25, 4].all()
    discrete = task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu")()
    assert discrete.config.action_type == "discrete" and task.action_spec(discrete)["robot", "action"].shape == (5,)
    assert SwarmTorchTask.STRUCTURE_FORMING.get_from_yaml().config["n_robots"] == 8


@pytest.mark.expensive
@pytest.mark.parametrize("task", [SwarmTask, SwarmTorchTask], ids=["pettingzoo", "batched"])
@pytest.mark.parametrize("algorithm", [MappoConfig, IppoConfig], ids=["mappo", "ippo"])
@pytest.mark.parametrize("continuous", [True, False], ids=["continuous", "discrete"])
def test_benchmarl_trains_for_a_few_iterations(task, algorithm, continuous, tmp_path):
    cfg = experiment_config(tmp_path)
    cfg.prefer_continuous_actions = continuous
    experiment = Experiment(
        task=task.STRUCTURE_FORMING.get_task(dict(TASK_CONFIG)),
        algorithm_config=algorithm.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=cfg,
    )
    policy = experiment.policy
    before = [p.detach().clone() for p in policy.parameters()]
    experiment.run()
    assert experiment.n_iters_performed == 3
    assert experiment.total_frames == 3 * 160
    after = list(policy.parameters())
    assert any((a - b).abs().max() > 0 for a, b in zip(after, before)), "training did not change the policy"
