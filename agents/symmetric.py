"""A mirror-symmetric actor-critic for SB3: the same MLPs, with the task's reflection symmetry built in.

The task looks the same in a mirror: reflect the ring (clockwise <-> counter-clockwise) and a robot's gaps ahead and
behind swap, every neighbour's speed changes sign, and the right action is the old one negated (docs/paper.md, direction
conventions: the paper counts clockwise, we count counter-clockwise, and "move toward the larger gap" is the same rule).
A plain MLP does not know this, and the reward cannot tell it: moving every robot the same way changes no gap, so no
reward term sees the common mode, and with a clipped Gaussian policy the mean drifts there until all robots circle the
body together and nothing is learnt any more (observed in training: success fell from 0.8 to 0 within a million steps).

``SymmetricActorCriticPolicy`` makes the mean action odd and the value even under the reflection M of the
observation::

    mean(o) = (f(o) - f(M o)) / 2,        V(o) = (v(o) + v(M o)) / 2,

with f and v SB3's usual ``MlpPolicy`` networks (same ``net_arch``). So an evenly spread ring (M o = o) gets action
exactly 0, and a drift of every robot in one direction is impossible by construction. The reflection of the local
observation (``swarm_env.observations``): gaps in reverse order, speeds in reverse order and negated, neighbour
flags in reverse order, ``plans`` unchanged.

``gap_scale`` multiplies the gap features (rad / pi) before the networks: the midpoint-like response the policy
has to learn is steep (full speed once the two own gaps differ by 0.1 rad, i.e. 0.03 in observation units), and an
MLP initialised with small weights climbs to such a slope slowly. A fixed scale, saved with the policy's
constructor arguments, makes it a slope of order 1.

``gap_norm`` (off by default) divides the gap features by their mean over the robot's own neighbourhood (the 2k + 2
gaps it sees) before ``gap_scale``: the policy then sees the shape of its neighbourhood, not its size, so a ring
of 10000 robots (gaps of 6e-4 rad) looks like one of 10 (0.6 rad). Still local and of fixed size, and the mean is
mirror-invariant, so the symmetry holds. Continuous actions only; no privileged observation (the ring part
would have to be re-read backwards with a data-dependent length).

``features`` (names from ``swarm_env.agents.residual.FEATURES``) are extra input columns after the observation,
unchanged by the mirror; ``reach`` is treated as a gap (scaled with the gaps, and divided by their mean under
``gap_norm``). ``base`` (a rule of ``swarm_env.agents.residual.BASE_RULES``) makes the policy residual: the mean
is the rule's command, clipped to [-1, 1], plus the symmetric correction above, whose last layer starts at zero so
that the untrained policy acts as the rule.

``experts`` (``agents.experts``) makes the mean a gated mixture of K scripted rules' commands, which the caller
appends to the input after the features: ``mean = sum_j w_j clip(c_j) + correction`` with the gate
``w = softmax((g(o) + g(M o)) / 2)`` (g a linear head on the actor's last hidden layer; the commands change sign
under the mirror, the gate does not, so the mixture stays odd). The gate starts uniform and the correction at
zero; distillation (``swarm_env.train.ppo``, ``distill_*``) fits them before PPO.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy

from swarm_env import task


def mirror_index(k_hops: int) -> tuple[np.ndarray, np.ndarray]:
    """(perm, sign) with ``mirror(o) = o[..., perm] * sign`` for the local observation of ``k_hops``
    (``swarm_env.task.ObsLayout.mirror``)."""
    return task.ObsLayout(k_hops, 1, False, 1.0).mirror()


class SymmetricActorCriticPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` (MLP) made equivariant to the ring's reflection (see the module docstring)."""

    SWITCHING = False
    """Whether the action is the choice of an expert rule (``RuleSwitchingPolicy``) instead of a command."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *args: Any,
        gap_scale: float = 1.0,
        gap_norm: bool = False,
        features: list[str] | None = None,
        base: dict[str, Any] | None = None,
        experts: list[dict[str, Any]] | None = None,
        **kwargs: Any,
    ):
        from swarm_env.agents.experts import validate_experts
        from swarm_env.agents.residual import GAP_FEATURES, validate_base, validate_features

        if not self.SWITCHING and not isinstance(action_space, spaces.Box):
            raise ValueError("SymmetricActorCriticPolicy needs continuous actions (action_type='continuous')")
        features = validate_features(features)
        dim = int(np.prod(observation_space.shape))
        try:
            layout = task.ObsLayout.local(dim - len(features) - len(experts or []))
        except ValueError as err:
            raise ValueError(f"SymmetricActorCriticPolicy needs the local observation: {err}") from None
        super().__init__(observation_space, action_space, *args, **kwargs)
        if not self.share_features_extractor:
            raise ValueError("SymmetricActorCriticPolicy needs share_features_extractor=True (the default)")
        base = validate_base(base, layout.k_hops, features)
        if base is not None and experts:
            raise ValueError("give a base rule or experts, not both (experts mix several rules; see agents.experts)")
        experts = validate_experts(experts or None, layout.k_hops)
        perm, sign = layout.mirror()
        extra = np.arange(layout.local_dim, dim)
        # features are mirror-invariant; the experts' commands change sign with the mirror
        extra_sign = np.concatenate([np.ones(len(features), np.float32), -np.ones(len(experts), np.float32)])
        perm, sign = np.concatenate([perm, extra]), np.concatenate([sign, extra_sign])
        scale = np.ones(dim, dtype=np.float32)
        scale[layout.gaps] = gap_scale
        # columns normalised and scaled like the gaps: the gaps and the reach feature
        gap_like = list(range(layout.gaps.start, layout.gaps.stop))
        for name in GAP_FEATURES:
            if name in features:
                gap_like.append(layout.local_dim + features.index(name))
                scale[gap_like[-1]] = gap_scale
        self.gap_scale = float(gap_scale)
        self.gap_norm = bool(gap_norm)
        self.gap_slice = layout.gaps
        self.layout = layout
        self.features = features
        self.base = base
        self.experts = experts
        self.expert_slice = slice(layout.local_dim + len(features), dim)
        self.reach_index = layout.local_dim + features.index("reach") if "reach" in features else -1
        self.longest_index = layout.local_dim + features.index("reach_longest") if "reach_longest" in features else -1
        self.register_buffer("gap_like", torch.as_tensor(gap_like), persistent=False)
        if experts and not self.SWITCHING:
            # the gate: logits from the actor's last hidden layer, starting at zero (a uniform mixture)
            self.gate_net = torch.nn.Linear(self.mlp_extractor.latent_dim_pi, len(experts))
            with torch.no_grad():
                self.gate_net.weight.zero_()
                self.gate_net.bias.zero_()
            self.optimizer = self.optimizer_class(self.parameters(), lr=self.optimizer.param_groups[0]["lr"],
                                                  **self.optimizer_kwargs)
        if base is not None or experts:
            # the untrained policy is the base rule (or the rules' mixture): the correction's last layer starts at 0
            with torch.no_grad():
                self.action_net.weight.zero_()
                self.action_net.bias.zero_()
        self.register_buffer("mirror_perm", torch.as_tensor(perm), persistent=False)
        self.register_buffer("mirror_sign", torch.as_tensor(sign), persistent=False)
        self.register_buffer("input_scale", torch.as_tensor(scale), persistent=False)
        assert self.SWITCHING or isinstance(self.action_dist, DiagGaussianDistribution)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "gap_scale": self.gap_scale, "gap_norm": self.gap_norm,
                "features": list(self.features), "base": None if self.base is None else dict(self.base),
                "experts": [dict(e) for e in self.experts] or None}

    def mirror(self, obs: torch.Tensor) -> torch.Tensor:
        return obs[..., self.mirror_perm] * self.mirror_sign

    def _both(self, obs: torch.Tensor) -> torch.Tensor:
        """The scaled observations and their mirror images, stacked: (2M, obs_dim)."""
        obs = obs.float()
        if self.gap_norm:
            # an idle row (all zeros) stays zeros
            mean = obs[..., self.gap_slice].mean(dim=-1, keepdim=True).clamp_min(1e-12)
            obs = obs.clone()
            obs[..., self.gap_like] = obs[..., self.gap_like] / mean
        obs = obs * self.input_scale
        return torch.cat([obs, self.mirror(obs)], dim=0)

    def _mean_and_value(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = obs.shape[0]
        both = self._both(obs)
        features = self.extract_features(both)
        latent_pi, latent_vf = self.mlp_extractor(features)
        mean = self.action_net(latent_pi)
        value = self.value_net(latent_vf)
        return self._plus_base(obs, 0.5 * (mean[:m] - mean[m:]), latent_pi), 0.5 * (value[:m] + value[m:])

    def gate_weights(self, obs: torch.Tensor) -> torch.Tensor:
        """The experts' weights (M, K) for observation rows ``obs``."""
        return self.gate(self.mean_and_latent(obs)[1])

    def gate(self, latent_pi: torch.Tensor) -> torch.Tensor:
        """The experts' weights (M, K) from the actor's hidden layer of the rows and their mirror images (2M, h)."""
        m = latent_pi.shape[0] // 2
        logits = self.gate_net(latent_pi)
        return torch.softmax(0.5 * (logits[:m] + logits[m:]), dim=-1)

    def _plus_base(self, obs: torch.Tensor, correction: torch.Tensor, latent_pi: torch.Tensor,
                   mode: bool = False) -> torch.Tensor:
        """The correction plus the base rule's command (clipped to the action range), if there is a base rule, or
        plus the gated mixture of the experts' commands, if there are experts (``mode``: the command of the rule
        with the largest weight alone)."""
        if self.experts:
            commands = obs[..., self.expert_slice].float().clamp(-1.0, 1.0)
            w = self.gate(latent_pi)
            if mode:
                w = torch.nn.functional.one_hot(w.argmax(-1), w.shape[-1]).to(w.dtype)
            mix = (w * commands).sum(-1, keepdim=True)
            return correction + mix.reshape(correction.shape)
        if self.base is None:
            return correction
        from swarm_env.agents.residual import base_command

        command = base_command(obs.float(), self.layout, self.base, self.reach_index,
                               self.longest_index).clamp(-1.0, 1.0)
        return correction + command.reshape(correction.shape)

    def _mean(self, obs: torch.Tensor, mode: bool = False) -> torch.Tensor:
        return self.mean_and_latent(obs, mode)[0]

    def mean_and_latent(self, obs: torch.Tensor, mode: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """The mean action (M, 1) and the actor's hidden layer of the rows and their mirror images (2M, h);
        ``mode``: with the experts' mixture replaced by its largest-weight rule (``_predict``, deterministic)."""
        m = obs.shape[0]
        both = self._both(obs)
        features = self.extract_features(both)
        latent_pi = self.mlp_extractor.forward_actor(features)
        mean = self.action_net(latent_pi)
        return self._plus_base(obs, 0.5 * (mean[:m] - mean[m:]), latent_pi, mode), latent_pi

    def forward(self, obs: torch.Tensor, deterministic: bool = False):
        mean, values = self._mean_and_value(obs)
        dist = self.action_dist.proba_distribution(mean, self.log_std)
        actions = dist.get_actions(deterministic=deterministic)
        log_prob = dist.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor):
        mean, values = self._mean_and_value(obs)
        dist = self.action_dist.proba_distribution(mean, self.log_std)
        return values, dist.log_prob(actions), dist.entropy()

    def get_distribution(self, obs: torch.Tensor):
        return self.action_dist.proba_distribution(self._mean(obs), self.log_std)

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        if deterministic and self.experts:
            # The deterministic action takes the rule with the largest gate weight, not the weighted mean: the
            # rules' exact zeros (a stop inside the dead band, after which the robot plans again on the next tick)
            # survive, where a mean with weights of 1e-40 on the other rules would turn them into a slow crawl.
            return self._mean(observation, mode=True)
        return self.get_distribution(observation).get_actions(deterministic=deterministic)

    def predict_values(self, obs: torch.Tensor) -> torch.Tensor:
        m = obs.shape[0]
        both = self._both(obs)
        latent_vf = self.mlp_extractor.forward_critic(self.extract_features(both))
        value = self.value_net(latent_vf)
        return 0.5 * (value[:m] + value[m:])


class MirroredChoice:
    """The actor-critic passes of a categorical choice that is even under the mirror, for an SB3
    ``ActorCriticPolicy`` subclass with ``_both(obs)`` (the rows stacked over their mirrors) and ``logits(obs)``:
    logits and values are the means over a row and its mirror, so the choice of the mirrored state is the same rule.
    Listed before the SB3 base class, it replaces that class's Gaussian passes."""

    def _logits_and_value(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = obs.shape[0]
        latent_pi, latent_vf = self.mlp_extractor(self.extract_features(self._both(obs)))
        out, value = self.action_net(latent_pi), self.value_net(latent_vf)
        return 0.5 * (out[:m] + out[m:]), 0.5 * (value[:m] + value[m:])

    def forward(self, obs: torch.Tensor, deterministic: bool = False):
        logits, values = self._logits_and_value(obs)
        dist = self.action_dist.proba_distribution(action_logits=logits)
        actions = dist.get_actions(deterministic=deterministic)
        return actions.reshape(-1), values, dist.log_prob(actions)

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor):
        logits, values = self._logits_and_value(obs)
        dist = self.action_dist.proba_distribution(action_logits=logits)
        return values, dist.log_prob(actions.reshape(-1).long()), dist.entropy()

    def get_distribution(self, obs: torch.Tensor):
        return self.action_dist.proba_distribution(action_logits=self.logits(obs))


class RuleSwitchingPolicy(MirroredChoice, SymmetricActorCriticPolicy):
    """A categorical policy over K expert rules (``agents.experts``): at every tick each robot chooses which rule's
    command it sends, ``j ~ softmax(l(o))`` with ``l(o) = (h(o) + h(M o)) / 2``, h SB3's MLP with K outputs, and
    the env receives that rule's command exactly (``SwarmVecEnv(switch=True)``, ``LearnedPolicy``). The logits
    are even under the mirror and the rules' commands odd, so the policy stays mirror-equivariant; every fixed rule
    is one of its deterministic policies, and a rule's exact stop stays a stop. The action space is
    ``Discrete(K)``; the deterministic action is the most likely rule. The logits start at zero (uniform);
    distillation (``swarm_env.train.distill``) fits them to the teachers before PPO."""

    SWITCHING = True

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, *args: Any, **kwargs: Any):
        experts = kwargs.get("experts") or []
        if not isinstance(action_space, spaces.Discrete) or int(action_space.n) != len(experts) or not experts:
            raise ValueError(f"RuleSwitchingPolicy chooses among its experts: it needs experts and the action space "
                             f"Discrete(len(experts)), got {len(experts)} experts and {action_space}")
        super().__init__(observation_space, action_space, *args, **kwargs)

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        """The rules' logits (M, K), even under the mirror."""
        m = obs.shape[0]
        latent_pi = self.mlp_extractor.forward_actor(self.extract_features(self._both(obs)))
        out = self.action_net(latent_pi)
        return 0.5 * (out[:m] + out[m:])

    def gate_weights(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.logits(obs), dim=-1)


    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        return self.get_distribution(observation).get_actions(deterministic=deterministic)
