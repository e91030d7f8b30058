"""The environment in TorchRL: ``SwarmTorchEnv``, a batched env over the core, and ``torchrl_env``, TorchRL's
``PettingZooWrapper`` over the fixed-roster env. Both put every robot slot in one group, ``"robot"``, with the
boolean mask ``MASK_KEY`` of live robots that TorchRL's losses take.

    from swarm_env.integrations.torchrl import MASK_KEY, SwarmTorchEnv

    env = SwarmTorchEnv(batch_size=256, n_robots=8, n_spare=2, join_rate_hz=0.05, max_cycles=300)
    ...                                   # a collector, GAE, ClipPPOLoss (docs/frameworks.md has the whole recipe)
    loss.loss_mask_key = MASK_KEY         # ("robot", "mask"): absent robots' rows leave the loss

``SwarmTorchEnv(batch_size=B, **config)`` steps B environments of one config as tensors, (B, N, ...) with N robot
slots, through one ``Core.step`` and one ``Core.observe`` per step: the way to train at the core's speed (its class
docstring is its documentation; ``terminate_departures`` marks the steps where a robot left as terminal for GAE).
It is imported on first use (it needs torch and torchrl).

``torchrl_env`` is TorchRL's ``PettingZooWrapper`` over one fixed-roster env (every slot in the group ``"robot"`` for
the whole episode; a spare slot not joined yet, a crashed or a stuck robot observes zeros, gets reward 0 and has its
action ignored), with lean infos (``active`` only) and TorchRL's ``DTypeCastTransform`` turning the ``active`` info,
which TorchRL stores as a float, into the boolean ``("robot", "mask")``. At the root of a collected step the mask
says which robots were live when they took that step's action, which is what a loss must average over. It steps one
environment at a time through per-agent dicts, so it costs far more per robot-step than ``SwarmTorchEnv``
(``benchmarks/bench_frameworks.py``).

Why not ``PettingZooWrapper(..., use_mask=True)`` on the dynamic roster: TorchRL's wrapper reads every possible
agent's observation and info at reset, so a spare slot (an agent that appears later) fails with a ``KeyError``; and
without spare slots its default ``done_on_any`` ends the episode at the first crash.

Needs the ``torchrl`` extra (``pip install -c constraints.txt -e ".[torchrl]"``).
"""

from __future__ import annotations

from typing import Any

import swarm_env
from swarm_env.integrations.keys import GROUP, MASK_KEY

__all__ = ["GROUP", "MASK_KEY", "torchrl_env"]  # and, imported on first use, SwarmTorchEnv, terminate_departures

_BATCHED = ("SwarmTorchEnv", "terminate_departures", "INFO_KEYS")


def __getattr__(name: str) -> Any:
    """``SwarmTorchEnv`` and its helpers, imported on first use (they need torch and torchrl)."""
    if name in _BATCHED:
        from swarm_env.integrations import torchrl_batched

        return getattr(torchrl_batched, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def torchrl_env(*, return_state: bool = True, infos: str = "lean", device: Any = None, **config: Any):
    """TorchRL's ``PettingZooWrapper`` over the fixed-roster env, with ``MASK_KEY``.

    ``config`` holds ``EnvConfig`` fields and the env's own arguments (``seed``, ``max_cycles``, ...;
    ``fixed_roster`` is always True here). ``return_state`` adds the global ``"state"`` for a centralised critic;
    ``infos="full"`` keeps every metric under ``("robot", "info")`` (slower: TorchRL makes a tensor of each).
    """
    import torch
    from torchrl.envs import DTypeCastTransform, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    if config.pop("fixed_roster", True) is not True:
        raise ValueError("torchrl_env needs fixed_roster=True (TorchRL's wrapper holds one set of agents per episode)")
    env = swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, infos=infos, **config)
    wrapped = PettingZooWrapper(env=env, return_state=return_state, device=device)
    cast = DTypeCastTransform(torch.float32, torch.bool, in_keys=[(GROUP, "info", "active")], out_keys=[MASK_KEY])
    return TransformedEnv(wrapped, cast)
