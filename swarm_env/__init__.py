"""swarm_env: robots spread around a convex body so it can be lifted safely, with local views, while robots fail.

>>> import swarm_env
>>> env = swarm_env.make("swarm_env/StructureForming-v0", n_robots=12, body="square", seed=0)

Nothing heavy happens at import: the env module (PettingZoo, Gymnasium) loads on first use, and registering the
env in PettingZoo's registry only stores a ``"module:attr"`` entry point.
"""

from __future__ import annotations

import sys as _sys


def _is_command(argv: list[str]) -> bool:
    """Whether this interpreter was started as the ``swarm-env`` command (the console script, or ``python -m
    swarm_env``), from its original command line."""
    if len(argv) > 1 and argv[1].replace("\\", "/").rsplit("/", 1)[-1] in ("swarm-env", "swarm-env.exe"):
        return True
    return any(a == "-mswarm_env" or (a == "-m" and b == "swarm_env") for a, b in zip(argv, [*argv[1:], ""]))


if _is_command(list(getattr(_sys, "orig_argv", []))):
    # Ctrl-C while the command is still importing (numpy, numba, the suites) ends it as Ctrl-C during a run does:
    # one line and exit code 130, no traceback. ``swarm_env.cli.main`` hands SIGINT back to Python once its own
    # handler is in place, and takes this one again when it returns.
    from swarm_env._interrupt import install_quiet_interrupt, release_held_interrupt

    install_quiet_interrupt()
    release_held_interrupt()

from typing import Any  # noqa: E402

from swarm_env.config import EnvConfig  # noqa: E402
from swarm_env.geometry import ConvexBody  # noqa: E402
from swarm_env.policies import Policy, make_policy, register_policy, registered_policies  # noqa: E402
from swarm_env.task import ENV_ID  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "ENV_ID",
    "ConvexBody",
    "EnvConfig",
    "Policy",
    "env",
    "make",
    "make_policy",
    "parallel_env",
    "register_policy",
    "registered_policies",
]


# Versioned env ids -> the "module:attr" of their PettingZoo parallel-env factory (resolved on first use).
ENV_IDS = {ENV_ID: "swarm_env.structure_forming:parallel_env"}


def make(env_id: str, **config: Any):
    """The parallel env registered as ``env_id``, the way ``gym.make`` / ``pettingzoo.make`` are called.

    ``config`` holds ``EnvConfig`` fields and the env's own arguments (``seed``, ``render_mode``, ``max_cycles``,
    ``fixed_roster``); see ``swarm_env.structure_forming.StructureFormingEnv``.

    >>> env = make("swarm_env/StructureForming-v0", n_robots=6, max_cycles=100, fixed_roster=True)
    >>> len(env.possible_agents), env.config.episode_s
    (6, 10.0)
    """
    if env_id not in ENV_IDS:
        import difflib

        close = difflib.get_close_matches(str(env_id), list(ENV_IDS), n=1, cutoff=0.4)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown env id {env_id!r}{hint} Known ids: {', '.join(sorted(ENV_IDS))}")
    import importlib

    module, _, attr = ENV_IDS[env_id].partition(":")
    return getattr(importlib.import_module(module), attr)(**config)


def parallel_env(*args: Any, **kwargs: Any):
    """The PettingZoo parallel env (see ``swarm_env.structure_forming.StructureFormingEnv``)."""
    from swarm_env.structure_forming import parallel_env as _parallel_env

    return _parallel_env(*args, **kwargs)


def env(*args: Any, **kwargs: Any):
    """The PettingZoo AEC env (``parallel_to_aec`` of the parallel one)."""
    from swarm_env.structure_forming import env as _env

    return _env(*args, **kwargs)


def _register_with_pettingzoo() -> None:
    try:
        from pettingzoo.env_registry.registration import aec_registry, parallel_registry, register
    except ImportError:  # an older PettingZoo without a registry: swarm_env.parallel_env still works
        return
    if ENV_ID not in parallel_registry:
        register("parallel", ENV_ID, entry_point="swarm_env.structure_forming:parallel_env")
    if ENV_ID not in aec_registry:
        register("aec", ENV_ID, entry_point="swarm_env.structure_forming:env")


_register_with_pettingzoo()
