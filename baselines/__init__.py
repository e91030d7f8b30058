"""Scripted policies: the paper's algorithms and reference controllers, batched, with SB3's predict().

This folder installs as ``swarm_env.baselines`` (a ``package-dir`` mapping in ``pyproject.toml``): import it as
``from swarm_env.baselines import paper``. The studies that use these policies live in ``studies/`` (not installed).
"""
