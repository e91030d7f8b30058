"""Scripted local rules as inputs of a learned policy: a bank of consensus rules run beside the network.

A learned policy can choose among strong hand-written rules instead of rediscovering them: the network's mean
action is a mixture of K rules' commands plus a learned correction,

    mean(o) = sum_j w_j(o) * clip(c_j, -1, 1) + (f(o) - f(M o)) / 2,     w(o) = softmax((g(o) + g(M o)) / 2),

where c_j is the command of rule j (``swarm_env.baselines.consensus``, with its own parameters) for this robot on
this tick, w the gate (even under the ring's reflection M, so the mixture of the rules' odd commands stays odd) and
f the symmetric correction of ``agents.symmetric``. The rules keep state between ticks (filtered gaps, the
robot's measured period, the alarm after a lost neighbour): each rule's state is a function of the robot's own
observations so far, kept by the bank beside the network, so the policy still acts on its own observation history
only, with one network for every robot and every n. The commands are appended to the network's input after the
policy features (``agents.residual.FEATURES``); ``SwarmVecEnv(experts=...)`` appends them in training and
``LearnedPolicy`` when acting.

An expert is ``{"name": label, "params": {...}}`` with every field of
``swarm_env.baselines.consensus.ConsensusParams``: the sidecar holds the numbers, not a name to look up, so a
checkpoint acts the same after the registry's tuned parameters change. ``expert_from_registry(name, config)`` takes
them from a registered consensus rule (``midpoint`` is the consensus rule with every idea off).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarm_env import task
from swarm_env.baselines.consensus import ConsensusParams, ConsensusPolicy, ConsensusState, consensus_step
from swarm_env.config import EnvConfig

MAX_EXPERTS = 8
"""At most this many rules in a bank (each costs one rule evaluation per robot and tick)."""


def expert_from_registry(name: str, config: EnvConfig) -> dict[str, Any]:
    """The expert ``{"name", "params"}`` of the registered consensus rule ``name`` for ``config`` (its k_hops
    decides the wide window). ValueError for a name that is not a consensus rule of the registry."""
    import swarm_env

    if name == "midpoint":
        return {"name": name, "params": ConsensusParams().to_dict()}
    try:
        policy = swarm_env.make_policy(name, config)
    except (ValueError, KeyError) as err:
        raise ValueError(f"expert {name!r}: {err}") from None
    if not isinstance(policy, ConsensusPolicy):
        raise ValueError(f"expert {name!r} is not a consensus rule (swarm_env.baselines.consensus); experts are "
                         "midpoint, window, heavyball, feedforward, filtered, faultaware or tuned_<track>")
    return {"name": name, "params": policy.params.to_dict()}


def validate_experts(experts: Any, k_hops: int | None = None, source: str = "policy") -> list[dict[str, Any]]:
    """A list of experts ``[{"name", "params"}, ...]`` checked and normalised (ValueError naming what is wrong)."""
    if experts is None:
        return []
    if not isinstance(experts, list | tuple) or not 1 <= len(experts) <= MAX_EXPERTS:
        raise ValueError(f"{source}: experts must be a list of 1..{MAX_EXPERTS} rules, got {experts!r}")
    out, names = [], set()
    for e in experts:
        if not isinstance(e, Mapping) or set(e) != {"name", "params"} or not isinstance(e["name"], str):
            raise ValueError(f"{source}: an expert is {{'name': str, 'params': {{...}}}}, got {e!r}")
        if e["name"] in names:
            raise ValueError(f"{source}: expert {e['name']!r} is listed twice")
        names.add(e["name"])
        params = ConsensusParams.from_dict(dict(e["params"]), f"{source}: expert {e['name']!r}")
        if k_hops is not None:
            try:
                params.validate(k_hops)
            except ValueError as err:
                raise ValueError(f"{source}: expert {e['name']!r}: {err}") from None
        out.append({"name": e["name"], "params": params.to_dict()})
    return out


class ExpertBank:
    """The rules of ``experts`` for robots of ``config``: ``commands(rows, episode_start)`` -> (M, K) float32, each
    rule's command as a fraction of tau in [-1, 1] (0 on idle rows). Every call is one tick of every rule: its state
    (``swarm_env.baselines.consensus.ConsensusState``) is kept per row between calls, restarted where
    ``episode_start`` is True; ``select`` runs the tick for those rows only (the others keep their state)."""

    def __init__(self, experts: Sequence[Mapping[str, Any]], config: EnvConfig) -> None:
        if config.action_type != "continuous":
            raise ValueError("expert rules are inputs of a continuous-action policy (action_type='continuous')")
        self.experts = validate_experts(list(experts), config.k_hops, "ExpertBank")
        self.config = config
        self.layout = task.layout_for(config)
        self.params = [ConsensusParams.from_dict(e["params"]).validate(config.k_hops) for e in self.experts]
        self.states: list[ConsensusState] | None = None

    def __len__(self) -> int:
        return len(self.params)

    def commands(self, rows: np.ndarray, episode_start: np.ndarray | None = None,
                 select: np.ndarray | None = None) -> np.ndarray:
        # the local observation once, contiguous: every rule's kernel reads it without a copy of its own
        rows = np.ascontiguousarray(np.asarray(rows, dtype=np.float32)[:, : self.layout.local_dim])
        m = rows.shape[0]
        n_gaps = 2 * self.layout.k_hops + 2
        known = self.states is not None and self.states[0].gaps_rad.shape[0] == m
        if select is not None and not known:
            raise ValueError(f"ExpertBank.commands: select needs the bank's {m} rows from an earlier call")
        if not known:
            self.states = [ConsensusState(m, n_gaps) for _ in self.params]
        out = np.zeros((m, len(self.params)), dtype=np.float32)
        for j, (p, st) in enumerate(zip(self.params, self.states, strict=True)):
            if select is None:
                cmd = consensus_step(rows, self.layout, p, self.config, st, episode_start)
                out[:, j] = np.clip(cmd / self.config.tau_radps, -1.0, 1.0)
                continue
            idx = np.flatnonzero(select)
            sub = ConsensusState(len(idx), n_gaps)
            for name in vars(sub):
                setattr(sub, name, getattr(st, name)[idx].copy())
            start = None if episode_start is None else np.broadcast_to(np.asarray(episode_start), (m,))[idx]
            cmd = consensus_step(rows[idx], self.layout, p, self.config, sub, start)
            for name in vars(sub):
                getattr(st, name)[idx] = getattr(sub, name)
            out[idx, j] = np.clip(cmd / self.config.tau_radps, -1.0, 1.0)
        return out


def append_experts(rows: np.ndarray, bank: ExpertBank | None, episode_start: np.ndarray | None = None) -> np.ndarray:
    """``rows`` (M, dim) with the bank's commands appended (unchanged without a bank)."""
    if bank is None or len(bank) == 0:
        return rows
    return np.concatenate([rows, bank.commands(rows, episode_start)], axis=-1)


def chosen_commands(rows: np.ndarray, choice: np.ndarray, n_experts: int) -> np.ndarray:
    """The command (M,) float32 of the rule each row chose (``choice`` (M,) in 0 .. K - 1): the expert columns are
    the last ``n_experts`` of ``rows`` (M, dim + features + K)."""
    rows = np.asarray(rows)
    idx = np.asarray(choice, dtype=np.int64).reshape(-1)
    if idx.shape[0] != rows.shape[0] or (idx.size and (idx.min() < 0 or idx.max() >= n_experts)):
        raise ValueError(f"a rule choice per row in 0..{n_experts - 1} is needed, got {idx.shape[0]} for "
                         f"{rows.shape[0]} rows")
    first = rows.shape[-1] - n_experts
    return rows[np.arange(rows.shape[0]), first + idx].astype(np.float32)
