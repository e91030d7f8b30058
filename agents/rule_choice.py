"""A learned choice among adaptive local rules, with memory, for every observation layout.

The policy is built on the strongest adaptive rule so that its starting point *is* that rule, and learns only
where another command does better:

**The rules** (``RuleBank``). K rules of ``swarm_env.baselines.adaptive`` (``adaptive_heavyball``, ``wmsr``,
``bias_filter``, each with its own parameters, e.g. another gain or dead band) and ``stop`` (command exactly 0),
run beside the network on the robot's own observations. Each keeps its own state per row (its ideal-gap estimate,
its measured period, its momentum, its bias estimate: a function of the robot's own observations so far), so the
rules' commands are the policy's memory of the robot's past as much as the window of ``agents.memory`` is. A rule
that reads the robot's own speed (momentum) reads the speed the robot actually has, whichever rule was sent.

**The input** is the memory encoding of ``agents.memory`` (every layout padded to ``max_hops``, masks, a window of
past frames, the held command) with the K rules' commands (fractions of tau) appended, and the first adaptive
rule's estimate of the ideal gap (g-hat, an average over the robot's past, divided by the mean of the gaps it sees
now like every gap-like column): a ring whose largest gap leaves G shows as a seen gap larger than g-hat plus the
tolerance. The commands change sign under the ring's mirror, the estimate does not.

**The action** (``RuleChoicePolicy``) is the choice j of a rule per robot and planning tick, drawn from
``softmax(l(o))`` with ``l(o) = (h(o) + h(M o)) / 2`` even under the mirror; the env receives rule j's command
exactly, so a stop stays an exact 0 and the policy is mirror-equivariant (the rules' commands are odd). The last
layer starts with zero weights and a bias of ``prefer`` on rule 0: the deterministic policy (the most likely rule) is
rule 0 exactly until training moves it, and the sampled one picks rule 0 with probability
``1 / (1 + (K - 1) exp(-prefer))``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

from swarm_env.agents.symmetric import MirroredChoice
from swarm_env.config import EnvConfig

STOP = "stop"
"""The rule that always sends exactly 0."""
MAX_RULES = 8
"""At most this many rules in a bank."""
CONSENSUS = "consensus"
"""The kind of a local consensus rule (``swarm_env.baselines.consensus``: ``faultaware``, ``tuned_realism``, ...)."""
BLOCKED = -1e4
"""The stop's logit where the policy's stop gate forbids it (``RuleChoicePolicy.stop_allowed``): probability 0."""
RULE_KINDS = ("adaptive_heavyball", "wmsr", "bias_filter", "heavyball_rest", CONSENSUS, STOP)
"""The kinds of rule a bank runs."""


def _rule_classes() -> dict[str, Any]:
    from swarm_env.baselines.adaptive import RULES

    return RULES


def _params_class(kind: str) -> Any:
    if kind == CONSENSUS:
        from swarm_env.baselines.consensus import ConsensusParams

        return ConsensusParams
    return _rule_classes()[kind].PARAMS


def rule_from_registry(spec: str, config: EnvConfig) -> dict[str, Any]:
    """The rule ``{"name", "rule", "params"}`` of ``spec``: a registered adaptive rule's name (or a registered rule
    built on one, e.g. ``adaptive_tuned_hidden``) with its registered parameters for ``config``, optionally with
    overrides ``name[key=value,...]`` (e.g.
    ``adaptive_heavyball[deadband=0.03]``), or ``stop``. ValueError for anything else."""
    spec = spec.strip()
    if spec == STOP:
        return {"name": STOP, "rule": STOP, "params": {}}
    name, _, rest = spec.partition("[")
    overrides: dict[str, Any] = {}
    if rest:
        if not rest.endswith("]"):
            raise ValueError(f"rule {spec!r}: write overrides as name[key=value,...]")
        for item in rest[:-1].split(","):
            key, eq, value = item.partition("=")
            if not eq:
                raise ValueError(f"rule {spec!r}: override {item!r} is not key=value")
            try:
                overrides[key.strip()] = float(value) if "." in value or "e" in value else int(value)
            except ValueError:
                raise ValueError(f"rule {spec!r}: override {item!r} is not a number") from None
    if name in _rule_classes():
        from swarm_env.baselines.adaptive import FACTORIES

        policy = FACTORIES[name](config, **overrides)
        return {"name": spec, "rule": name, "params": policy.params.to_dict()}
    import swarm_env
    from swarm_env.baselines.consensus import ConsensusParams, ConsensusPolicy

    try:
        policy = swarm_env.make_policy(name, config)
    except ValueError as err:
        raise ValueError(f"rule {spec!r}: {str(err).splitlines()[0]}") from None
    if isinstance(policy, tuple(_rule_classes().values())):  # a registered adaptive rule (adaptive_tuned_<track>)
        kind = policy.params.RULE
        params = _params_class(kind).from_dict({**policy.params.to_dict(), **overrides}, f"rule {spec!r}")
        return {"name": spec, "rule": kind, "params": params.validate(config.k_hops).to_dict()}
    if not isinstance(policy, ConsensusPolicy):
        raise ValueError(f"rule {spec!r}: the rules are stop, the adaptive rules (adaptive_heavyball, wmsr, "
                         "bias_filter, heavyball_rest), the registered rules built on them (adaptive_tuned_<track>) "
                         "and the registered consensus rules (faultaware, tuned_realism, ...), with optional "
                         "[key=value] overrides")
    params = ConsensusParams.from_dict({**policy.params.to_dict(), **overrides}, f"rule {spec!r}")
    return {"name": spec, "rule": CONSENSUS, "params": params.validate(config.k_hops).to_dict()}


def validate_rules(rules: Any, k_hops: int | None = None, source: str = "policy") -> list[dict[str, Any]]:
    """A list of rules ``[{"name", "rule", "params"}, ...]`` checked and normalised (ValueError naming what is
    wrong): 1 .. ``MAX_RULES`` rules, names unique, every adaptive rule's parameters complete and in range."""
    if not isinstance(rules, list | tuple) or not 1 <= len(rules) <= MAX_RULES:
        raise ValueError(f"{source}: rules must be a list of 1..{MAX_RULES} rules, got {rules!r}")
    out, names = [], set()
    classes = _rule_classes()
    for r in rules:
        if not isinstance(r, Mapping) or set(r) != {"name", "rule", "params"} or not isinstance(r["name"], str):
            raise ValueError(f"{source}: a rule is {{'name': str, 'rule': kind, 'params': {{...}}}}, got {r!r}")
        if r["name"] in names:
            raise ValueError(f"{source}: rule {r['name']!r} is listed twice")
        names.add(r["name"])
        if r["rule"] == STOP:
            if r["params"]:
                raise ValueError(f"{source}: the stop rule takes no parameters, got {r['params']!r}")
            out.append({"name": r["name"], "rule": STOP, "params": {}})
            continue
        if r["rule"] not in classes and r["rule"] != CONSENSUS:
            raise ValueError(f"{source}: rule {r['name']!r} has unknown kind {r['rule']!r}; kinds: "
                             f"{', '.join(RULE_KINDS)}")
        if not isinstance(r["params"], Mapping):
            raise ValueError(f"{source}: rule {r['name']!r}: params must be an object")
        params = _params_class(r["rule"]).from_dict(dict(r["params"]), f"{source}: rule {r['name']!r}")
        if k_hops is not None:
            try:
                params.validate(k_hops)
            except ValueError as err:
                raise ValueError(f"{source}: rule {r['name']!r}: {err}") from None
        out.append({"name": r["name"], "rule": r["rule"], "params": params.to_dict()})
    return out


def fit_window(rules: Sequence[Mapping[str, Any]], k_hops: int) -> list[dict[str, Any]]:
    """The rules with every adaptive rule's window cut to ``k_hops + 1`` (what a layout of ``k_hops`` holds): a
    bank built for two hops runs on a one-hop layout with the widest window that layout allows."""
    out = []
    for r in rules:
        r = {"name": r["name"], "rule": r["rule"], "params": dict(r["params"])}
        if r["rule"] != STOP:
            r["params"]["window"] = min(int(r["params"]["window"]), k_hops + 1)
            if r["rule"] == "wmsr":
                r["params"]["trim"] = min(int(r["params"]["trim"]), r["params"]["window"])
            if r["rule"] == CONSENSUS:
                r["params"]["window"] = float(r["params"]["window"])
        out.append(r)
    return out


class RuleBank:
    """The rules of ``rules`` for robots of ``config``: ``commands(rows, episode_start, select)`` -> (M, K) float32,
    each rule's command as a fraction of tau in [-1, 1] (0 on idle rows). Every call is one tick of every rule (its
    state is kept per row between calls, restarted where ``episode_start`` is True); ``select`` runs the tick for
    those rows only, the others keep their state. Windows wider than the layout are cut to it (``fit_window``)."""

    def __init__(self, rules: Sequence[Mapping[str, Any]], config: EnvConfig) -> None:
        self.rules = validate_rules(fit_window(validate_rules(list(rules), None, "RuleBank"), config.k_hops),
                                    config.k_hops, "RuleBank")
        self.config = config
        from swarm_env import task
        from swarm_env.baselines.consensus import ConsensusParams

        classes = _rule_classes()
        self.layout = task.layout_for(config)
        self.policies: list[Any] = []
        for r in self.rules:
            if r["rule"] == STOP:
                self.policies.append(None)
            elif r["rule"] == CONSENSUS:
                self.policies.append(ConsensusParams.from_dict(r["params"]).validate(config.k_hops))
            else:
                self.policies.append(classes[r["rule"]](config, params=r["params"]))
        self.states: list[Any] = [None] * len(self.rules)  # the consensus rules' states
        self.rows = -1

    def __len__(self) -> int:
        return len(self.rules)

    def commands(self, rows: np.ndarray, episode_start: np.ndarray | None = None,
                 select: np.ndarray | None = None) -> np.ndarray:
        from swarm_env.baselines.adaptive import AdaptiveState

        rows = np.asarray(rows, dtype=np.float32)
        m = rows.shape[0]
        if select is not None and self.rows != m:
            raise ValueError(f"RuleBank.commands: select needs the bank's {m} rows from an earlier call")
        self.rows = m
        start = None if episode_start is None else np.broadcast_to(np.asarray(episode_start, bool).reshape(-1), (m,))
        out = np.zeros((m, len(self.rules)), np.float32)
        tau = self.config.tau_radps
        for j, pol in enumerate(self.policies):
            if pol is None:
                continue
            if self.rules[j]["rule"] == CONSENSUS:
                out[:, j] = self._consensus(j, rows, start, select)
                continue
            if select is None:
                out[:, j] = np.clip(pol.step(rows, start) / tau, -1.0, 1.0)
                continue
            idx = np.flatnonzero(select)
            full = pol.state
            if full is None or full.fresh.shape[0] != m:
                full = AdaptiveState(m)
            sub = AdaptiveState(len(idx))
            for name in vars(sub):
                setattr(sub, name, getattr(full, name)[idx].copy())
            pol.state = sub
            cmd = pol.step(rows[idx], None if start is None else start[idx])
            for name in vars(sub):
                getattr(full, name)[idx] = getattr(sub, name)
            pol.state = full
            out[idx, j] = np.clip(cmd / tau, -1.0, 1.0)
        return out

    def record(self, sent: np.ndarray, plans: np.ndarray) -> None:
        """The commands (M,) (fractions of tau) sent on the last tick and the rows that planned on it: each rule
        whose own command differs from the one sent takes the sent one as its held command, so it measures its
        planning period from the robot's real commands (after a stop, the robot replans every tick: a rule that
        thought it moved would take that tick for its period)."""
        sent = np.asarray(sent, np.float32).reshape(-1)
        for j, (r, pol) in enumerate(zip(self.rules, self.policies, strict=True)):
            if pol is None:
                continue
            state = self.states[j] if r["rule"] == CONSENSUS else pol.state
            if state is None or state.last_cmd_radps.shape[0] != sent.shape[0]:
                continue
            own = np.clip(state.last_cmd_radps / self.config.tau_radps, -1.0, 1.0).astype(np.float32)
            differ = plans & (own != sent)
            state.last_cmd_radps[differ] = sent[differ].astype(np.float64) * self.config.tau_radps

    def ideal_gap_rad(self) -> np.ndarray:
        """(M,) the first adaptive rule's estimate of the ideal gap of each row after the last tick, radians (0 for a
        bank without an adaptive rule, or before its first tick)."""
        for r, pol in zip(self.rules, self.policies, strict=True):
            if r["rule"] not in (STOP, CONSENSUS) and pol.state is not None:
                return pol.state.ideal_gap_rad.copy()
        return np.zeros(max(self.rows, 0))

    def _consensus(self, j: int, rows: np.ndarray, start: np.ndarray | None, select: np.ndarray | None) -> np.ndarray:
        """Rule j's commands (M,) (a consensus rule: ``swarm_env.baselines.consensus.consensus_step``)."""
        from swarm_env.baselines.consensus import ConsensusState, consensus_step

        m, n_gaps = rows.shape[0], 2 * self.layout.k_hops + 2
        local = np.ascontiguousarray(rows[:, : self.layout.local_dim])
        if self.states[j] is None or self.states[j].gaps_rad.shape[0] != m:
            self.states[j] = ConsensusState(m, n_gaps)
        st, params, tau = self.states[j], self.policies[j], self.config.tau_radps
        if select is None:
            return np.clip(consensus_step(local, self.layout, params, self.config, st, start) / tau, -1.0, 1.0)
        idx = np.flatnonzero(select)
        sub = ConsensusState(len(idx), n_gaps)
        for name in vars(sub):
            setattr(sub, name, getattr(st, name)[idx].copy())
        cmd = consensus_step(local[idx], self.layout, params, self.config, sub, None if start is None else start[idx])
        for name in vars(sub):
            getattr(st, name)[idx] = getattr(sub, name)
        out = np.zeros(m)
        out[idx] = np.clip(cmd / tau, -1.0, 1.0)
        return out


class RuleChoicePolicy(MirroredChoice, ActorCriticPolicy):
    """SB3's MLP actor-critic over memory-encoded rows with the rules' commands appended (``agents.memory``'s
    ``MemoryLayout`` with ``rules``), whose action is the choice of a rule (module docstring). The action space is
    ``Discrete(K)``."""

    SWITCHING = False
    MEMORY = True
    CHOICE = True

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, *args: Any,
                 memory: Mapping[str, Any] | None = None, gap_scale: float = 1.0, prefer: float = 3.0,
                 **kwargs: Any) -> None:
        from swarm_env.agents.memory import MemoryLayout, register_mirror, validate_memory

        memory = validate_memory(memory or {}, "RuleChoicePolicy")
        lay = MemoryLayout(memory)
        k = len(memory.get("rules", []))
        if not k:
            raise ValueError("RuleChoicePolicy chooses among rules: the memory description needs 'rules'")
        if int(np.prod(observation_space.shape)) != lay.dim:
            raise ValueError(f"RuleChoicePolicy: the encoded rows of this memory description have {lay.dim} "
                             f"columns, the observation space {observation_space.shape}")
        if not isinstance(action_space, spaces.Discrete) or int(action_space.n) != k:
            raise ValueError(f"RuleChoicePolicy chooses one of its {k} rules: it needs Discrete({k}), got "
                             f"{action_space}")
        if not (isinstance(prefer, int | float) and np.isfinite(prefer) and 0.0 <= prefer <= 20.0):
            raise ValueError(f"RuleChoicePolicy: prefer must be a number in [0, 20], got {prefer!r}")
        super().__init__(observation_space, action_space, *args, **kwargs)
        if not self.share_features_extractor:
            raise ValueError("RuleChoicePolicy needs share_features_extractor=True (the default)")
        self.memory = memory
        self.gap_scale = float(gap_scale)
        self.prefer = float(prefer)
        with torch.no_grad():
            self.action_net.weight.zero_()
            self.action_net.bias.zero_()
            self.action_net.bias[0] = self.prefer
        register_mirror(self, lay, gap_scale)
        self.rules_slice = lay.rules
        names = [r["rule"] for r in memory["rules"]]
        self.stop_index = names.index(STOP) if STOP in names else None
        self.stop_margin = tuple(memory.get("stop_margin", (0.0, 0.0)))
        self.stop_gate = dict(memory.get("stop_gate") or {})
        self.held_index = lay.held
        hops = int(memory["max_hops"])
        self.speed_index = lay.padded.speeds.start + hops  # the robot's own speed
        self.own_gaps = [lay.padded.own_gap_behind, lay.padded.own_gap_ahead]
        self.own_gap_masks = [lay.gap_mask.start + i for i in self.own_gaps]
        self.estimate_index = lay.estimate
        feats = list(memory["features"])
        self.tolerance_index = lay.features.start + feats.index("tolerance") if "tolerance" in feats else None
        self.ideal_index = lay.features.start + feats.index("ideal") if "ideal" in feats else None
        self.features_start = lay.features.start
        self.set_feature_envelope(memory.get("feature_envelope"))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "memory": dict(self.memory), "gap_scale": self.gap_scale,
                "prefer": self.prefer}

    def _both(self, obs: torch.Tensor) -> torch.Tensor:
        obs = self.within_envelope(obs.float()) * self.input_scale
        return torch.cat([obs, obs[..., self.mirror_perm] * self.mirror_sign], dim=0)

    def set_feature_envelope(self, envelope: Mapping[str, Any] | None) -> None:
        """Clamp the network's input to ``envelope`` (``agents.memory.validate_feature_envelope``; None: no clamp)
        from now on; the memory description (saved with the policy) records it."""
        from swarm_env.agents.memory import validate_feature_envelope

        feats = list(self.memory["features"])
        memory = {k: v for k, v in self.memory.items() if k != "feature_envelope"}
        envelope = validate_feature_envelope(envelope, feats, "feature_envelope") if envelope is not None else {}
        if envelope:
            memory["feature_envelope"] = envelope
        self.memory = memory
        self.envelope_index = [self.features_start + feats.index(name) for name in envelope]
        self.envelope_bounds = torch.tensor([envelope[name] for name in envelope], dtype=torch.float32).reshape(-1, 2)

    ENVELOPE_SLACK = 1e-4
    """Relative slack of the envelope's bounds: a row of a config the envelope was measured on passes unchanged."""

    def within_envelope(self, obs: torch.Tensor) -> torch.Tensor:
        """The network's input: ``obs`` with each feature of the memory description's ``feature_envelope`` moved into
        its bounds (a ratio to the feature ``ideal``, the same in every row's units), where the config lies outside
        the configs it was trained on; rows inside them, idle rows and everything else unchanged. The stop gate
        reads the row as observed."""
        if not self.envelope_index:
            return obs
        ideal = obs[..., self.ideal_index : self.ideal_index + 1]
        cols = obs[..., self.envelope_index]
        lo, hi = self.envelope_bounds[:, 0], self.envelope_bounds[:, 1]
        ratio = cols / ideal.clamp_min(1e-12)
        outside = (ideal > 0) & ((ratio < lo * (1 - self.ENVELOPE_SLACK)) | (ratio > hi * (1 + self.ENVELOPE_SLACK)))
        if not bool(outside.any()):
            return obs
        obs = obs.clone()
        obs[..., self.envelope_index] = torch.where(outside, torch.minimum(torch.maximum(ratio, lo), hi) * ideal, cols)
        return obs

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        """The rules' logits (M, K), even under the mirror; the stop's is ``BLOCKED`` where ``stop_allowed`` is
        False."""
        m = obs.shape[0]
        out = self.action_net(self.mlp_extractor.forward_actor(self.extract_features(self._both(obs))))
        return self._gate(obs, 0.5 * (out[:m] + out[m:]))

    def _logits_and_value(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, value = super()._logits_and_value(obs)
        return self._gate(obs, logits), value

    def stop_allowed(self, obs: torch.Tensor) -> torch.Tensor:
        """(M,) bool: where the stop may be chosen. Everywhere without a ``stop_gate``; with one
        (``{reference: share}``, ``agents.memory.STOP_GATES``), ``baselines.adaptive.rest_allowed`` of the robot's own
        gaps against each reference gap plus its share of the tolerance delta (why each is there: its docstring):
        ``estimate``, the robot's ideal-gap estimate, and ``ideal``, the ideal gap of the config's robot count. Where
        the count is drawn per episode that is the nominal count's, so a share below 1 leaves room for the draw; a
        ring of fewer robots than the nominal count then cannot stop at all, and the policy sends its rules. The
        encoded row's gaps, references and tolerance are divided by the same mean gap, which the test does not
        change."""
        from swarm_env.baselines.adaptive import rest_allowed

        obs = obs.float()
        if not self.stop_gate or self.stop_index is None:
            return torch.ones(obs.shape[:-1], dtype=torch.bool, device=obs.device)
        refs = [(obs[..., self.estimate_index if ref == "estimate" else self.ideal_index], share)
                for ref, share in self.stop_gate.items()]
        return rest_allowed(obs[..., self.own_gaps], obs[..., self.own_gap_masks] > 0.5,
                            obs[..., self.tolerance_index], refs)

    def _gate(self, obs: torch.Tensor, logits: torch.Tensor) -> torch.Tensor:
        if not self.stop_gate or self.stop_index is None:
            return logits
        blocked = ~self.stop_allowed(obs)
        logits = logits.clone()
        logits[..., self.stop_index] = torch.where(blocked, torch.full_like(logits[..., self.stop_index], BLOCKED),
                                                   logits[..., self.stop_index])
        return logits

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        if deterministic:
            return self.decide(observation)
        return self.get_distribution(observation).get_actions(deterministic=False)

    def decide(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic choice (M,): the largest of the logits with the stop rule's raised by ``stop_margin``
        (the memory description's: one number for a robot that moves, one for a robot at rest, i.e. holding a
        command of 0 at speed 0). A margin above 0 keeps a resting robot at rest unless the network is surer."""
        logits = self.logits(obs)
        if self.stop_index is not None and any(self.stop_margin):
            obs = obs.float()
            rest = (obs[..., self.held_index] == 0) & (obs[..., self.speed_index].abs() < 1e-6)
            margin = torch.where(rest, self.stop_margin[1], self.stop_margin[0]).to(logits.dtype)
            logits = logits.clone()
            logits[..., self.stop_index] += margin
        return logits.argmax(-1)

    def predict_values(self, obs: torch.Tensor) -> torch.Tensor:
        m = obs.shape[0]
        value = self.value_net(self.mlp_extractor.forward_critic(self.extract_features(self._both(obs))))
        return 0.5 * (value[:m] + value[m:])


def chosen(rows: np.ndarray, choice: np.ndarray, rules: slice) -> np.ndarray:
    """The command (M,) float32 of the rule each encoded row chose (``choice`` (M,) in 0 .. K - 1)."""
    rows = np.asarray(rows)
    k = rules.stop - rules.start
    idx = np.asarray(choice, dtype=np.int64).reshape(-1)
    if idx.shape[0] != rows.shape[0] or (idx.size and (idx.min() < 0 or idx.max() >= k)):
        raise ValueError(f"a rule choice per row in 0..{k - 1} is needed, got {idx.shape[0]} for {rows.shape[0]} rows")
    return rows[np.arange(rows.shape[0]), rules.start + idx].astype(np.float32)


__all__ = ["CONSENSUS", "RULE_KINDS", "STOP", "RuleBank", "RuleChoicePolicy", "chosen", "fit_window",
           "rule_from_registry",
           "validate_rules"]
