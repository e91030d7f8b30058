"""Learned policies: checkpoints with their metadata, exposed through the Policy protocol.

This folder installs as ``swarm_env.agents`` (a ``package-dir`` mapping in ``pyproject.toml``): import it as
``from swarm_env.agents import learned``. The shipped checkpoints are in ``checkpoints/``.
"""
