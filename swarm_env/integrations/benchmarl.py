"""The environment as a BenchMARL task: ``SwarmTask.STRUCTURE_FORMING``.

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from swarm_env.integrations.benchmarl import SwarmTask

    task = SwarmTask.STRUCTURE_FORMING.get_task({"n_robots": 8, "max_cycles": 200})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               seed=0, config=ExperimentConfig.get_from_yaml()).run()

The task's config holds ``EnvConfig`` fields plus ``max_cycles`` (episode length in steps; default 300, 30 s);
``get_task()`` without a config uses ``DEFAULT_CONFIG``. Each BenchMARL env is TorchRL's ``PettingZooWrapper``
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

from benchmarl.environments.common import Task
from benchmarl.environments.pettingzoo.common import PettingZooClass

import swarm_env
from swarm_env.config import as_config

DEFAULT_CONFIG: dict[str, Any] = {"n_robots": 8, "max_cycles": 300}


class SwarmTaskClass(PettingZooClass):
    """BenchMARL's ``TaskClass`` for the env; the spec methods (groups, observation, state, info, action specs)
    are BenchMARL's own PettingZoo ones, since the env reaches BenchMARL through TorchRL's PettingZoo wrapper."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any) -> Callable:
        from torchrl.envs.libs.pettingzoo import PettingZooWrapper

        config = dict(self.config)
        config["action_type"] = "continuous" if continuous_actions else "discrete"
        config.setdefault("infos", "lean")  # TorchRL makes a tensor of every info at every step: keep `active` only

        def make():
            env = swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, seed=seed, **config)
            return PettingZooWrapper(env=env, return_state=True, categorical_actions=True, device=device, seed=seed)

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return True

    def has_state(self) -> bool:
        return True

    def has_render(self, env: Any) -> bool:
        return False  # frames come from `swarm-env render`, not from BenchMARL's video logger

    def max_steps(self, env: Any) -> int:
        config = dict(self.config)
        cycles = config.pop("max_cycles", None)
        return int(cycles) if cycles is not None else as_config(None, **config).max_ticks

    @staticmethod
    def env_name() -> str:
        return "swarm_env"


class SwarmTask(Task):
    """BenchMARL's enum of this environment's tasks."""

    STRUCTURE_FORMING = None

    @staticmethod
    def associated_class():
        return SwarmTaskClass

    def get_from_yaml(self, path: str | None = None):
        """``DEFAULT_CONFIG`` (BenchMARL's packaged YAML folder has no entry for this env), or a YAML file."""
        if path is None:
            return self.get_task(config=dict(DEFAULT_CONFIG))
        return super().get_from_yaml(path)
