"""Shared-parameter PPO over the batched core (stable-baselines3).

This folder installs as ``swarm_env.train`` (a ``package-dir`` mapping in ``pyproject.toml``): run it as
``swarm-env train`` or ``python -m swarm_env.train.ppo``.
"""
