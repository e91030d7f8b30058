"""Adapters for third-party training frameworks, each imported only when used (its framework is an extra).

- ``swarm_env.integrations.torchrl``: ``SwarmTorchEnv``, a batched TorchRL env over the core, and ``torchrl_env``,
  TorchRL's ``PettingZooWrapper`` over the fixed-roster env; extra ``torchrl``.
- ``swarm_env.integrations.benchmarl``: BenchMARL tasks (``SwarmTorchTask.STRUCTURE_FORMING`` over ``SwarmTorchEnv``,
  ``SwarmTask.STRUCTURE_FORMING`` over the PettingZoo env), extra ``benchmarl``.

SuperSuit and RLlib need no adapter: they wrap ``swarm_env.make(ENV_ID, fixed_roster=True)`` directly
(docs/frameworks.md); the training scripts are ``swarm_env.train.torchrl_mappo`` (TorchRL MAPPO) and
``swarm_env.train.rllib``.
"""
