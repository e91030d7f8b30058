"""Residual control on top of a scripted local rule: the policy's own features and base rules.

A learned policy can start from a good hand-written rule instead of from nothing: the network's mean action is the
rule's command plus a learned correction,

    mean(o) = clip(base(o), -1, 1) + (f(o) - f(M o)) / 2,

and the correction's last layer starts at zero, so the untrained policy *is* the rule (``agents.symmetric``). PPO
then only has to learn what improves on it. The rule is computed inside the network from the same local
observation, so the policy still acts on its own observation only, with one network for every robot and every n.

**The robot's reach.** A local rule that turns a gap difference (radians) into a speed command (a fraction of the
top speed tau) needs to know how far the robot gets in one planning period: the midpoint rule commands
``(ahead - behind) / 2 / (period * tau)``. The observation has gaps and speeds but not that scale (its speeds are
already divided by tau). ``FEATURES["reach"]`` is that number, ``tau * period_ticks * tick_s / pi`` (in the units
of the observation's gaps): a fact about the robot itself (its top speed and its planning period, from its own
config, what every scripted rule reads too), not about its neighbours. It is appended to the observation as one
more column (0 on idle rows, like the rest of an idle row), by ``SwarmVecEnv(features=...)`` in training and by
``LearnedPolicy`` when acting. Divided by the neighbourhood's mean gap (``gap_norm``) it is the fraction of a gap
the robot covers per period: 0.08 at n = 10 with the paper's Table 1 values, 0.5 on the scale track. Without it a
scale-free policy cannot tell these apart.

**Base rules** (``BASE_RULES``; the sidecar's ``policy.base`` names one with its parameters, all plain numbers):

- ``midpoint``, ``{"gain": g}``: ``g * (ahead - behind) / 2 / reach``, the midpoint rule of
  ``swarm_env.baselines.paper.MidpointPolicy`` (same command when ``reach`` is its ``period_s * tau``);
- ``window``, ``{"gain": g, "weights": [w_1, ..., w_{k+1}]}``: the weighted mean of the midpoints of the
  symmetric pairs (r_-m, r_m), m = 1 .. k + 1 (the neighbours' positions from the observed gaps), i.e. where the
  robot would sit if the neighbourhood were evenly spaced; ``weights`` [1, 0, ...] is ``midpoint``;
- ``consensus``, ``{"gain", "window", "momentum", "feedforward", "deadband", "skip_stuck", "period_mix"}``: the
  stateless part of the local consensus rule of ``swarm_env.baselines.consensus`` (same parameters and meaning;
  its gap filter, measured period and fault alarm keep state between ticks, which a feed-forward network has
  not). ``period_mix`` > 0 needs the ``reach_longest`` feature.

Both are odd under the ring's reflection (swap ahead and behind and the command changes sign), as the symmetric
network's correction is, so the whole policy stays mirror-equivariant.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarm_env import task
from swarm_env.config import EnvConfig

FEATURES: dict[str, str] = {
    "reach": "tau * period_ticks * tick_s / pi: how far the robot gets in one planning period, in gap units",
    "reach_longest": "the same over the longest planning period of the config (jittered periods)",
    "tolerance": "delta_rad / pi: the goal's tolerance on a gap, in gap units (the task the robot is given)",
    "ideal": "2 pi / n_robots / pi: the ideal gap of the config's robot count, in gap units (where the count is "
             "drawn per episode, of its nominal count)",
}
"""Policy-side input features appended to the observation, by name."""
GAP_FEATURES = ("reach", "reach_longest", "tolerance", "ideal")
"""The features in gap units: a policy that normalises its gaps normalises these like them."""

BASE_RULES: dict[str, tuple[str, ...]] = {
    "midpoint": ("gain",),
    "window": ("gain", "weights"),
    "consensus": ("gain", "window", "momentum", "feedforward", "deadband", "skip_stuck", "period_mix"),
}
"""Base rules and their parameters."""


def feature_values(config: EnvConfig, features: Sequence[str]) -> np.ndarray:
    """The value of each named feature for a robot of ``config`` (float32, one per feature)."""
    out = []
    for name in features:
        if name in ("reach", "reach_longest"):
            ticks = config.period_range_ticks[0 if name == "reach" else 1]
            out.append(config.tau_radps * ticks * config.tick_s / task.GAP_SCALE_RAD)
        elif name == "tolerance":
            out.append(config.delta_rad / task.GAP_SCALE_RAD)
        elif name == "ideal":
            out.append(2.0 * math.pi / config.n_robots / task.GAP_SCALE_RAD)
        else:
            raise ValueError(f"unknown policy feature {name!r}; known: {', '.join(FEATURES)}")
    return np.asarray(out, dtype=np.float32)


def append_features(obs: np.ndarray, values: np.ndarray, layout: task.ObsLayout) -> np.ndarray:
    """``obs`` (..., dim) with the feature ``values`` appended to every row (zeros on idle rows)."""
    obs = np.asarray(obs, dtype=np.float32)
    if values.size == 0:
        return obs
    live = ~task.idle_rows(obs, layout)
    extra = np.where(live[..., None], values.astype(np.float32), np.float32(0.0))
    return np.concatenate([obs, extra], axis=-1)


def validate_features(features: Any, source: str = "policy") -> list[str]:
    """The feature list of a sidecar or of training arguments, checked (ValueError naming what is wrong)."""
    if features is None:
        return []
    if isinstance(features, str):
        features = [f for f in features.split(",") if f.strip()]
    if not isinstance(features, list | tuple) or not all(isinstance(f, str) for f in features):
        raise ValueError(f"{source}: features must be a list of names, got {features!r}")
    feats = [f.strip() for f in features]
    unknown = [f for f in feats if f not in FEATURES]
    if unknown or len(set(feats)) != len(feats):
        raise ValueError(f"{source}: features {feats!r}: each at most once, from {', '.join(FEATURES)}")
    return feats


def validate_base(base: Any, k_hops: int | None, features: Sequence[str], source: str = "policy") -> dict | None:
    """A base-rule description ``{"rule": name, **params}`` checked and normalised (None: no base rule)."""
    if base is None:
        return None
    if not isinstance(base, Mapping):
        raise ValueError(f"{source}: base must be an object like {{'rule': 'midpoint', 'gain': 0.5}}, got {base!r}")
    rule = base.get("rule")
    if rule not in BASE_RULES:
        raise ValueError(f"{source}: unknown base rule {rule!r}; known: {', '.join(BASE_RULES)}")
    extra = sorted(set(base) - {"rule", *BASE_RULES[rule]})
    if extra:
        raise ValueError(f"{source}: base rule {rule!r} takes {list(BASE_RULES[rule])}, got also {extra}")
    if "reach" not in features:
        raise ValueError(f"{source}: a base rule needs the 'reach' feature (features = ['reach'])")
    gain = base.get("gain")
    if isinstance(gain, bool) or not isinstance(gain, int | float) or not (math.isfinite(gain) and 0 < gain <= 100):
        raise ValueError(f"{source}: base gain must be a number in (0, 100], got {gain!r}")
    out: dict[str, Any] = {"rule": rule, "gain": float(gain)}
    if rule == "consensus":
        missing = sorted(set(BASE_RULES[rule]) - set(base))
        if missing:
            raise ValueError(f"{source}: base rule 'consensus' needs {missing}")
        w = base["window"]
        if isinstance(w, bool) or not isinstance(w, int | float) or w != int(w) or not 1 <= w <= 64:
            raise ValueError(f"{source}: consensus window must be a whole number of hops in 1..64, got {w!r}")
        if k_hops is not None and w > k_hops + 1:
            raise ValueError(f"{source}: consensus window {w} but k_hops = {k_hops} sees {k_hops + 1} hops")
        out["window"] = int(w)
        for key, lo, hi in (("momentum", 0.0, 0.999), ("feedforward", 0.0, 2.0), ("deadband", 0.0, 10.0),
                            ("period_mix", 0.0, 1.0)):
            v = base[key]
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{source}: consensus {key} must be a number in [{lo:g}, {hi:g}], got {v!r}")
            out[key] = float(v)
        if not isinstance(base["skip_stuck"], bool):
            raise ValueError(f"{source}: consensus skip_stuck must be true or false, got {base['skip_stuck']!r}")
        out["skip_stuck"] = base["skip_stuck"]
        if out["period_mix"] > 0 and "reach_longest" not in features:
            raise ValueError(f"{source}: consensus period_mix > 0 needs the 'reach_longest' feature")
    if rule == "window":
        w = base.get("weights")
        if (not isinstance(w, list) or not 1 <= len(w) <= 64
                or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x >= 0
                           for x in w) or sum(w) <= 0):
            raise ValueError(f"{source}: window weights must be 1..64 numbers >= 0, not all 0, got {w!r}")
        if k_hops is not None and len(w) > k_hops + 1:
            raise ValueError(f"{source}: {len(w)} window weights but k_hops = {k_hops} sees {k_hops + 1} pairs")
        out["weights"] = [float(x) for x in w]
    return out


def base_command(obs: Any, layout: task.ObsLayout, base: Mapping[str, Any], reach_index: int,
                 longest_index: int = -1) -> Any:
    """The base rule's command (fraction of tau, not clipped) for rows ``obs`` (torch, (M, dim + features))."""
    import torch

    k = layout.k_hops
    gaps = obs[..., layout.gaps]
    reach = obs[..., reach_index]
    if base.get("period_mix", 0.0) > 0.0:
        reach = reach + base["period_mix"] * (obs[..., longest_index] - reach)
    reach = reach.clamp_min(1e-12)
    ahead = gaps[..., k + 1 :]  # gaps (r_0, r_1), (r_1, r_2), ...
    behind = torch.flip(gaps[..., : k + 1], dims=(-1,))  # gaps (r_-1, r_0), (r_-2, r_-1), ...
    if base["rule"] == "consensus":
        return _consensus(obs, layout, base, reach, ahead, behind)
    if base["rule"] == "midpoint":
        offset = (ahead[..., 0] - behind[..., 0]) / 2.0
    else:
        w = torch.as_tensor(base["weights"], dtype=obs.dtype)
        m = len(base["weights"])
        # midpoint of the pair (r_-m, r_m) relative to the robot: (sum of m gaps ahead - sum of m behind) / 2
        mids = (torch.cumsum(ahead, -1)[..., :m] - torch.cumsum(behind, -1)[..., :m]) / 2.0
        offset = (mids * w).sum(-1) / w.sum()
    return float(base["gain"]) * offset / reach


def _consensus(obs: Any, layout: task.ObsLayout, base: Mapping[str, Any], reach: Any, ahead: Any, behind: Any):
    """The stateless part of the local consensus rule (``swarm_env.baselines.consensus``, without its gap filter,
    measured period and fault alarm): the target is the mean position of the first ``window`` neighbours on each
    side (live ones only with ``skip_stuck``), plus feed-forward of their mean broadcast speed and momentum on the
    robot's own; 0 within ``deadband`` mean gaps of the target. Units: gaps / pi, speeds / tau, reach / pi."""
    import torch

    k = layout.k_hops
    pos_a, pos_b = torch.cumsum(ahead, -1), -torch.cumsum(behind, -1)  # r_1 .. r_(k+1), r_-1 .. r_-(k+1)
    sp = obs[..., layout.speeds]  # r_-k .. r_k
    v_a = torch.cat([sp[..., k + 1 :], sp[..., -1:]], -1)  # r_(k+1) takes r_k's speed
    v_b = torch.cat([torch.flip(sp[..., :k], (-1,)), sp[..., :1]], -1)
    live = obs[..., layout.neighbour_live] > 0.5  # r_-k .. r_-1, r_1 .. r_k
    one = torch.ones_like(live[..., :1])
    l_a = torch.cat([live[..., k:], one], -1) if base["skip_stuck"] else torch.ones_like(pos_a, dtype=torch.bool)
    l_b = torch.cat([torch.flip(live[..., :k], (-1,)), one], -1) if base["skip_stuck"] else torch.ones_like(l_a)
    n = torch.minimum(torch.full_like(pos_a[..., 0], float(base["window"])),
                      torch.minimum(l_a.sum(-1), l_b.sum(-1)).to(pos_a.dtype))  # pairs in the window
    sel_a = l_a & (torch.cumsum(l_a.to(pos_a.dtype), -1) <= n[..., None])
    sel_b = l_b & (torch.cumsum(l_b.to(pos_a.dtype), -1) <= n[..., None])
    none = n < 0.5  # no live neighbour in view on one side: the two nearest robots
    sel_a = torch.where(none[..., None], torch.arange(k + 1) == 0, sel_a)
    sel_b = torch.where(none[..., None], torch.arange(k + 1) == 0, sel_b)
    n = n.clamp_min(1.0)
    x = ((pos_a * sel_a).sum(-1) + (pos_b * sel_b).sum(-1)) / (2.0 * n)
    vbar = ((v_a * sel_a).sum(-1) + (v_b * sel_b).sum(-1)) / (2.0 * n)
    u = base["gain"] * x / reach + base["feedforward"] * vbar + base["momentum"] * sp[..., k]
    if base["deadband"] > 0.0:
        mean_gap = (ahead.sum(-1) + behind.sum(-1)) / (2 * k + 2)
        u = torch.where(x.abs() < base["deadband"] * mean_gap, torch.zeros_like(u), u)
    return u


class FeaturedPolicy:
    """An SB3 policy network whose input has policy features (and the commands of its expert rules,
    ``agents.experts``) appended, behind ``predict`` for one ``config`` (training evaluates the network it trains
    this way; ``LearnedPolicy`` does the same for a checkpoint)."""

    def __init__(self, policy: Any, features: Sequence[str], config: EnvConfig) -> None:
        from swarm_env.agents.experts import ExpertBank

        self.policy, self.features = policy, list(features)
        self.layout = task.layout_for(config)
        self.values = feature_values(config, self.features)
        experts = list(getattr(policy, "experts", []) or [])
        self.experts = ExpertBank(experts, config) if experts else None

    def net_input(self, rows: np.ndarray, episode_start: Any = None) -> np.ndarray:
        """The network's input for observation rows (M, dim): the features, then the experts' commands (one tick of
        their rules: call it once per tick)."""
        from swarm_env.agents.experts import append_experts

        start = None if episode_start is None else np.asarray(episode_start).reshape(-1)
        return append_experts(append_features(rows, self.values, self.layout), self.experts, start)

    def sent(self, net_in: np.ndarray, act: np.ndarray) -> np.ndarray:
        """The env action (M,) of the network's output ``act``: a rule-switching network chose a rule, and that
        rule's command is sent; any other network's output is its action."""
        if getattr(self.policy, "SWITCHING", False):
            from swarm_env.agents.experts import chosen_commands

            return chosen_commands(net_in, act, len(self.experts))
        return np.asarray(act).reshape(-1)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        lead = obs.shape[:-1]
        rows = self.net_input(obs.reshape(-1, obs.shape[-1]), episode_start)
        act, state = self.policy.predict(rows, state=state, episode_start=episode_start, deterministic=deterministic)
        return self.sent(rows, act).reshape(*lead, -1), state
