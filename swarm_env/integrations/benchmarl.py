"""The environment as BenchMARL tasks: ``SwarmTorchTask.STRUCTURE_FORMING`` (batched), ``SwarmTask.STRUCTURE_FORMING``.

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from swarm_env.integrations.benchmarl import SwarmTask

    task = SwarmTask.STRUCTURE_FORMING.get_task({"n_robots": 8, "max_cycles": 200})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               seed=0, config=ExperimentConfig.get_from_yaml()).run()

``SwarmTorchTask.STRUCTURE_FORMING`` is the same, batched: its env is ``swarm_env.integrations.torchrl.SwarmTorchEnv``
with BenchMARL's ``n_envs_per_worker`` environments in one batch (``num_envs``), all robot slots in the group
``"robot"``, the global ``"state"`` for MAPPO's centralised critic; it steps every environment at once at close to the
core's speed. Use it to train at scale; ``SwarmTask`` to compare with other PettingZoo tasks through the same wrapper.

The tasks' config holds ``EnvConfig`` fields plus ``max_cycles`` (episode length in steps; default 300, 30 s);
``get_task()`` without a config uses ``DEFAULT_CONFIG``. Each ``SwarmTask`` env is TorchRL's ``PettingZooWrapper``
over the fixed-roster env (all robots in one group ``"robot"``, absent robots inactive with zero observations),
with the global state (``return_state``) for MAPPO's centralised critic, and lean infos (``active`` only; give
``"infos": "full"`` in the task config for every metric). Continuous and discrete actions both work
(BenchMARL's ``prefer_continuous_actions`` picks ``action_type``).

Needs the ``benchmarl`` extra, which pins torchrl < 0.12: install it with its own constraints file
(``pip install -c constraints-benchmarl.txt -e ".[dev,benchmarl]"``, or ``make test-benchmarl``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from benchmarl.environments.common import Task, TaskClass
from benchmarl.environments.pettingzoo.common import PettingZooClass

import swarm_env
from swarm_env.config import as_config

DEFAULT_CONFIG: dict[str, Any] = {"n_robots": 8, "max_cycles": 300}
GROUP = "robot"


class _SwarmTasks:
    """What both task classes share: either action type, no BenchMARL video, the env's name, the config of a run."""

    def _env_config(self, continuous_actions: bool) -> dict[str, Any]:
        config = dict(self.config)  # type: ignore[attr-defined]
        config["action_type"] = "continuous" if continuous_actions else "discrete"
        return config

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: Any) -> bool:
        return False  # frames come from `swarm-env render`, not from BenchMARL's video logger

    @staticmethod
    def env_name() -> str:
        return "swarm_env"


class _DefaultYaml(Task):
    """A task enum whose default YAML is ``DEFAULT_CONFIG``."""

    def get_from_yaml(self, path: str | None = None):
        """``DEFAULT_CONFIG`` (BenchMARL's packaged YAML folder has no entry for this env), or a YAML file."""
        if path is None:
            return self.get_task(config=dict(DEFAULT_CONFIG))
        return super().get_from_yaml(path)


class SwarmTaskClass(_SwarmTasks, PettingZooClass):
    """BenchMARL's ``TaskClass`` for the env; the spec methods (groups, observation, state, info, action specs)
    are BenchMARL's own PettingZoo ones, since the env reaches BenchMARL through TorchRL's PettingZoo wrapper."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any) -> Callable:
        from torchrl.envs.libs.pettingzoo import PettingZooWrapper

        config = self._env_config(continuous_actions)
        config.setdefault("infos", "lean")  # TorchRL makes a tensor of every info at every step: keep `active` only

        def make():
            env = swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, seed=seed, **config)
            return PettingZooWrapper(env=env, return_state=True, categorical_actions=True, device=device, seed=seed)

        return make

    def has_state(self) -> bool:
        return True

    def max_steps(self, env: Any) -> int:
        config = dict(self.config)
        cycles = config.pop("max_cycles", None)
        return int(cycles) if cycles is not None else as_config(None, **config).max_ticks


class SwarmTask(_DefaultYaml):
    """BenchMARL's enum of this environment's tasks."""

    STRUCTURE_FORMING = None

    @staticmethod
    def associated_class():
        return SwarmTaskClass


class SwarmTorchTaskClass(_SwarmTasks, TaskClass):
    """BenchMARL's ``TaskClass`` for ``SwarmTorchEnv``: a vectorised env (``num_envs`` environments in its batch, as
    BenchMARL's VMAS tasks), whose spec methods read the env's unbatched specs."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any) -> Callable:
        from swarm_env.integrations.torchrl import SwarmTorchEnv

        config = self._env_config(continuous_actions)

        def make():
            return SwarmTorchEnv(batch_size=num_envs, seed=seed, device=device, return_state=True, **config)

        return make

    def max_steps(self, env: Any) -> int:
        return int(env.config.max_ticks)

    def group_map(self, env: Any) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env: Any):
        """The group's ``observation`` only (the mask and the root info are not model inputs)."""
        from torchrl.data import Composite

        spec = env.full_observation_spec_unbatched
        return Composite({GROUP: Composite(observation=spec[GROUP, "observation"].clone(),
                                           shape=spec[GROUP].shape)})

    def info_spec(self, env: Any):
        return None

    def state_spec(self, env: Any):
        from torchrl.data import Composite

        spec = env.full_observation_spec_unbatched
        return Composite({"state": spec["state"].clone()}) if "state" in spec.keys() else None

    def action_spec(self, env: Any):
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: Any):
        return None


class SwarmTorchTask(_DefaultYaml):
    """BenchMARL's enum of this environment's batched tasks (env: ``SwarmTorchEnv``)."""

    STRUCTURE_FORMING = None

    @staticmethod
    def associated_class():
        return SwarmTorchTaskClass
