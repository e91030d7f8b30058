"""Shared-parameter PPO (stable-baselines3) on the batched core: one policy drives every robot of every env.

    python -m swarm_env.train.ppo [--config FILE] [--total-steps N] [--seed S] [--out DIR]

Reads top to bottom: the arguments, the training envs (a curriculum of cores side by side in
``swarm_env.train.vec_env``), the model, the evaluation callback, the loop, the checkpoint. A run goes to
``{out}/{run_name}/`` with ``run_name = StructureForming-v0__{exp_name}__{seed}__{unix time}``: TensorBoard logs
(``tb/``), ``final.zip`` and ``best.zip`` with their metadata sidecars (``swarm_env.agents.checkpoint``),
``args.json`` and ``eval.jsonl`` (one line per evaluation). ``--config`` is a TOML file whose top-level keys are the
arguments below, plus an ``[env]`` table (base ``EnvConfig`` fields, e.g. reward weights), ``[[curriculum]]`` tables
(one per core: ``envs`` = how many environments, and the config fields that differ from ``[env]``) and ``[[eval]]``
tables (``name`` and config fields of a fixed evaluation scenario). Command-line flags override the file. See
docs/training.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_ENV: dict[str, Any] = {
    "episode_s": 30.0,
    "reward_var": 0.0,
    "reward_unsafe": 0.5,
    "reward_goal": 0.2,
    "reward_local": 0.3,
}
"""Base config of the training envs (EnvConfig fields): shorter episodes than the task's 60 s, and reward weights
that put the robot's own term first (docs/training.md, "Rewards")."""

DEFAULT_CURRICULUM: list[dict[str, Any]] = [
    {"envs": 40, "n_robots": 5},
    {"envs": 24, "n_robots": 8, "body": "square"},
    {"envs": 20, "n_robots": 10},
    {"envs": 16, "n_robots": 12, "theta_rad": 2 * math.pi / 3, "crash_rate_hz": 0.1, "min_live_robots": 4},
    {"envs": 14, "n_robots": 14, "body": "ngon"},
    {"envs": 12, "n_robots": 16, "body": "random", "crash_rate_hz": 0.05, "min_live_robots": 8},
    {"envs": 10, "n_robots": 20},
]
"""One core per entry: n <= 20, several bodies, crash failures in two of them (about 1300 slots in all)."""

DEFAULT_EVAL: list[dict[str, Any]] = [
    {"name": "n10", "scenario": "paper-n10-v0"},
    {"name": "n20", "scenario": "paper-n20-v0"},
    {"name": "crash12", "scenario": "failures-v0"},
]
"""Evaluation scenarios (the suite's, by id: Table 1, 60 s episodes, delta 0.2 rad) on fixed seeds of their own."""


@dataclass
class Args:
    config: str | None = None
    """TOML file with any of these arguments and [env], [[curriculum]], [[eval]] tables (flags override it)"""
    total_steps: int = 12_000_000
    """agent-steps to train for (one agent-step = one robot slot for one 0.1 s tick)"""
    seed: int = 1
    """seed of the envs, the policy's initialisation and its sampling"""
    out: str = "runs"
    """folder that receives the run folder {out}/{run_name}/"""
    exp_name: str = "ppo"
    """experiment name, part of the run name"""
    threads: int = 2
    """torch threads (the speed target is for 2 cores)"""
    learning_rate: float = 1.5e-3
    """Adam step size at the start (annealed linearly to 0 with --anneal-lr)"""
    anneal_lr: bool = True
    """anneal the learning rate linearly to 0 over the run"""
    n_steps: int = 32
    """rollout length per slot, ticks"""
    batch_size: int = 2048
    """minibatch size, agent-steps"""
    n_epochs: int = 4
    """passes over each rollout"""
    gamma: float = 0.98
    """discount per 0.1 s tick (0.98: a horizon of about 5 s)"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    keep_idle: float = 0.25
    """fraction of the rows where a robot does not plan (its action is ignored) kept for the value loss"""
    clip_range: float = 0.2
    """PPO ratio clip"""
    target_kl: float = 0.03
    """stop a rollout's epochs early when the approximate KL divergence exceeds 1.5 times this (0: never)"""
    ent_coef: float = 0.0
    """entropy bonus weight"""
    vf_coef: float = 0.5
    """value loss weight"""
    max_grad_norm: float = 0.5
    """gradient norm clip"""
    log_std_init: float = -1.0
    """initial log standard deviation of the Gaussian actions"""
    policy: str = "symmetric"
    """actor-critic: 'symmetric' (agents.symmetric: SB3's MLP made mirror-equivariant), 'switching' (a choice among
    the --experts rules per robot and tick, agents.symmetric.RuleSwitchingPolicy), 'memory' (agents.memory: every
    layout padded to --memory-hops, a window of the robot's past, an exact stop or a Gaussian command)
    or 'mlp' (SB3's MlpPolicy)"""
    memory_hops: int = 2
    """memory policy only: every observation layout is padded to this many hops (k_hops up to it)"""
    memory_history: int = 2
    """memory policy only: past frames in the robot's window"""
    memory_stride: int = 5
    """memory policy only: ticks between the window's frames"""
    memory_power: int = 1
    """memory policy only: the command sent is sign(a) |a|**power of the network's action a (2: finer near 0)"""
    memory_rules: str = ""
    """memory policy only: rules the policy chooses among per robot and planning tick, separated by ';'
    (agents.rule_choice: 'stop', an adaptive rule, a registered consensus rule, each with optional
    [key=value,...] overrides, e.g. 'adaptive_heavyball;stop;faultaware'); the first is the one the untrained
    policy sends. Empty: the policy sends a command of its own (agents.memory)"""
    stop_margin: str = "0,0"
    """memory policy with rules only: two numbers added to the stop rule's logit in the deterministic choice, for a
    robot that moves and for one at rest (comma-separated; 0,0: the largest logit)"""
    stop_gate: str = ""
    """memory policy with rules only: 'reference=share' pairs (e.g. 'estimate=1,ideal=0.5'): the stop may be chosen
    only where neither of the robot's own gaps exceeds each reference gap by more than that share of the tolerance;
    references 'estimate' (its ideal-gap estimate) and 'ideal' (2 pi / n of the config, the feature 'ideal');
    agents.rule_choice.RuleChoicePolicy.stop_allowed. Empty: no gate"""
    feature_envelope: bool = False
    """memory policy with rules only: clamp each feature's ratio to the feature 'ideal' (which it needs) in the
    network's input to its range over the curriculum's configs, so that a config beyond them reads as the nearest
    one trained on (agents.rule_choice.RuleChoicePolicy.within_envelope); the stop gate reads the features as they
    are"""
    rule_prefer: float = 3.0
    """memory policy with rules only: the untrained policy's logit of the first rule over the others"""
    rest_reward: float = 0.0
    """reward added to every live robot on each tick its environment is in G with every live robot at rest"""
    distill_tolerance: float = 0.05
    """oracle DAgger: the oracle replans an environment where a sent command is further than this from its own
    (a fraction of tau)"""
    gap_scale: float = 8.0
    """symmetric policy only: factor applied to the gap features before the MLPs (see agents.symmetric)"""
    gap_norm: bool = False
    """symmetric policy only: divide the gap features by their mean over the robot's neighbourhood (scale-free)"""
    net_arch: str = "64,64"
    """hidden layer sizes of the policy and of the value MLP, comma-separated"""
    features: str = ""
    """symmetric policy only: the policy's own input features after the observation, comma-separated
    (agents.residual: 'reach', how far the robot gets in one planning period)"""
    base: dict[str, Any] | None = None
    """symmetric policy only, from the TOML [base] table: a scripted rule the policy learns a correction to
    (agents.residual: {rule = "window", gain = 0.5, weights = [...]}); needs features = reach"""
    experts: str = ""
    """symmetric policy only: registered consensus rules whose commands the policy mixes through a learned gate,
    comma-separated (agents.experts: e.g. 'tuned_realism,faultaware,midpoint'); not with a [base] rule"""
    distill_rounds: int = 0
    """with experts: DAgger rounds that fit the policy to each curriculum group's `teacher` before PPO (0: none)"""
    distill_ticks: int = 300
    """ticks of every training environment per distillation round"""
    distill_epochs: int = 3
    """passes over the labelled rows after each distillation round"""
    distill_lr: float = 1e-3
    """Adam step size of the distillation fit"""
    distill_batch_size: int = 0
    """minibatch size of the distillation fit, rows (0: batch_size)"""
    distill_set_labels: bool = True
    """rule-choice policy: every rule that sends the labelled rule's command counts as the label (False: only that
    rule, plain cross-entropy)"""
    distill_ce: float = 0.0
    """weight of the distillation's cross-entropy term on the gate (towards the teacher's rule)"""
    value_warmup_steps: int = 0
    """agent-steps at the start during which only the value net trains (the policy stays as initialised: with a
    base rule, PPO's first updates then use a critic that has seen the rule's returns)"""
    eval_every_steps: int = 1_000_000
    """agent-steps between evaluations (0: only at the end)"""
    eval_episodes: int = 64
    """episodes per evaluation scenario (seeds eval_seed .. eval_seed + eval_episodes - 1)"""
    eval_seed: int = 100_000
    """first evaluation seed (apart from the seeds the targets are measured on)"""
    env: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_ENV))
    """base EnvConfig fields of the training envs (from the TOML [env] table)"""
    curriculum: list[dict[str, Any]] = field(default_factory=lambda: [dict(g) for g in DEFAULT_CURRICULUM])
    """training cores (from the TOML [[curriculum]] tables)"""
    eval: list[dict[str, Any]] = field(default_factory=lambda: [dict(e) for e in DEFAULT_EVAL])
    """evaluation scenarios (from the TOML [[eval]] tables: a name and a scenario id, or config fields)"""


TABLE_ONLY = ("env", "curriculum", "eval")
GROUP_KEYS = ("envs", "teacher", "draw_seed")
"""Keys of a resolved [[curriculum]] group that are not config fields: how many environments, the distillation
teacher, and the seed of the group's one draw (a config with ``draw``; a table's ``draws`` sets them)."""
NO_FLAG = (*TABLE_ONLY, "base")  # set from the TOML file only


PROG = "python -m swarm_env.train.ppo"


def parse_args(argv: Sequence[str] | None = None, prog: str = PROG) -> Args:
    """Args from TOML (``--config``) and flags; flags win. ``prog``: the command shown in usage and errors."""
    from swarm_env.train.flags import add_field_flags

    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    add_field_flags(p, Args, skip=NO_FLAG, unset=True, default_text=" (default: {})", bool_default_text=True)
    ns = p.parse_args(argv)
    values: dict[str, Any] = {}
    if ns.config:
        path = Path(ns.config)
        if not path.is_file():
            raise ValueError(f"--config {path}: no such file")
        with path.open("rb") as fh:
            values.update(tomllib.load(fh))
        known = {f.name for f in dataclasses.fields(Args)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"{path}: unknown key(s) {unknown}; known: {', '.join(sorted(known))}")
    values.update({k: v for k, v in vars(ns).items() if v is not None})
    return Args(**values)


def resolve_curriculum(groups: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The curriculum's groups as config fields: a group ``{"envs": B, "scenario": id, "variant": label,
    **overrides}`` names a train-split scenario (``precision-train-v1``) and becomes one group per variant (only
    ``variant`` if given), each with ``envs`` environments of that variant's config and ``overrides`` on top
    (e.g. ``episode_s``). Groups without ``scenario`` are config fields already. Test-split ids are refused.

    A group whose config has ``draw`` (fields drawn per episode at evaluation, the hidden track's) simulates one
    draw per core; ``draws = D`` makes it D groups, with ``draw_seed`` 0 .. D - 1 (each a draw of its own), and the
    policy side of each reads the nominal values (``SwarmVecEnv``'s ``draw_seeds``)."""
    from swarm_env.train.evaluate import training_scenario

    out: list[dict[str, Any]] = []
    for g in _expand_draws(groups):
        g = dict(g)
        name = g.pop("scenario", None)
        if name is None:
            if "variant" in g:
                raise ValueError(f"curriculum group {g}: 'variant' needs a 'scenario'")
            out.append(g)
            continue
        sc = training_scenario(str(name))
        want = g.pop("variant", None)
        labels = [label for label, _ in sc.variants]
        if want is not None and want not in labels:
            raise ValueError(f"curriculum group: scenario {sc.id!r} has no variant {want!r}; it has {labels}")
        for label, cfg in sc.variants:
            if want is None or label == want:
                out.append({"envs": g.get("envs"), **sc.base, **cfg, **{k: v for k, v in g.items() if k != "envs"}})
    return out


def _expand_draws(groups: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each group with ``draws = D`` as D copies with ``draw_seed`` 0 .. D - 1 (ValueError unless D is an integer
    >= 1 and the group has a ``draw`` or names a scenario whose variants have one)."""
    out = []
    for g in groups:
        g = dict(g)
        if "draws" not in g:
            out.append(g)
            continue
        d = g.pop("draws")
        if isinstance(d, bool) or not isinstance(d, int) or d < 1:
            raise ValueError(f"curriculum group {g}: draws must be an integer >= 1 (how many draws), got {d!r}")
        if "draw_seed" in g:
            raise ValueError(f"curriculum group {g}: give draws or draw_seed, not both")
        out += [{**g, "draw_seed": j} for j in range(d)]
    return out


def training_groups(env: dict[str, Any], groups: Sequence[dict[str, Any]]) -> tuple[Any, list[dict[str, Any]]]:
    """The base config (``[env]``) and the curriculum's groups as config fields (``resolve_curriculum``). A group
    that poses the task of a test-split variant is refused, whether it names a scenario or gives raw config fields
    (``swarm_env.evaluation.scenarios.matching_test_variant``)."""
    from swarm_env.config import EnvConfig, as_config
    from swarm_env.train.evaluate import refuse_test_config

    base = EnvConfig.from_kwargs(env)
    curriculum = resolve_curriculum(groups)
    for g in curriculum:
        refuse_test_config(as_config(base, **{k: v for k, v in g.items() if k not in GROUP_KEYS}),
                           f"curriculum group {g}")
    return base, curriculum


def linear_schedule(lr0: float) -> Any:
    """``lr0 * progress_remaining``, clamped at 0 as SB3's ``get_linear_fn`` is: progress_remaining goes below 0 when
    the last rollout overshoots ``total_steps`` (30 000 steps with 1372 slots train 43 904), and a negative rate
    would step the parameters up the loss."""

    def schedule(progress_remaining: float) -> float:
        return lr0 * min(max(progress_remaining, 0.0), 1.0)

    return schedule


def expert_list(args: Args, config: Any) -> list[dict[str, Any]]:
    """The experts of ``args.experts`` (registered consensus rule names) with their parameters for ``config``."""
    from swarm_env.agents.experts import expert_from_registry

    names = [n.strip() for n in args.experts.split(",") if n.strip()]
    if len(set(names)) != len(names):
        raise ValueError(f"--experts {args.experts!r}: name each rule once")
    return [expert_from_registry(n, config) for n in names]


def memory_spec(args: Args) -> dict[str, Any] | None:
    """The memory policy's description of ``args`` (``agents.memory.validate_memory``), or None for other
    policies."""
    if args.policy != "memory":
        if args.feature_envelope:
            raise ValueError("--feature-envelope is for --policy memory with --memory-rules (a choice among rules)")
        return None
    from swarm_env.agents.memory import parse_stop_gate, validate_memory
    from swarm_env.agents.residual import validate_features

    spec: dict[str, Any] = {"max_hops": args.memory_hops, "history": args.memory_history,
                            "stride": args.memory_stride, "power": args.memory_power,
                            "features": validate_features(args.features, "--features")}
    names = [n.strip() for n in args.memory_rules.split(";") if n.strip()]
    if names:
        from swarm_env.agents.rule_choice import rule_from_registry
        from swarm_env.config import EnvConfig

        # the rules' parameters as registered for the widest layout; a bank cuts the windows to narrower ones
        cfg = EnvConfig.from_kwargs({**args.env, "k_hops": args.memory_hops})
        spec["rules"] = [rule_from_registry(n, cfg) for n in names]
        try:
            spec["stop_margin"] = [float(v) for v in args.stop_margin.split(",")]
        except ValueError:
            raise ValueError(f"--stop-margin must be two numbers, comma-separated, got {args.stop_margin!r}") from None
        gate = parse_stop_gate(args.stop_gate)
        if gate:
            spec["stop_gate"] = gate
        if args.feature_envelope:
            from swarm_env.agents.memory import feature_envelope

            spec["feature_envelope"] = feature_envelope(curriculum_views(*training_groups(args.env, args.curriculum)),
                                                        spec["features"])
    elif args.feature_envelope:
        raise ValueError("--feature-envelope needs --memory-rules (a choice among rules)")
    return validate_memory(spec, "--memory-*")


def curriculum_views(base: Any, curriculum: Sequence[Mapping[str, Any]]) -> list[Any]:
    """The config of each resolved curriculum group (``training_groups``) as its policy side reads it: the public view
    (nominal values) where fields are drawn per episode."""
    from swarm_env.config import as_config
    from swarm_env.train.vec_env import policy_view

    return [policy_view(as_config(base, **{k: v for k, v in g.items() if k not in GROUP_KEYS})) for g in curriculum]


def training_envelope(metadata: Mapping[str, Any], features: list[str]) -> dict[str, list[float]]:
    """The feature envelope (``agents.memory.feature_envelope``) of the curriculum a checkpoint's metadata records
    (its ``config`` and resolved ``curriculum``), as ``--feature-envelope`` measures it."""
    from swarm_env.agents.memory import feature_envelope
    from swarm_env.config import EnvConfig

    return feature_envelope(curriculum_views(EnvConfig.from_kwargs(metadata["config"]), metadata["curriculum"]),
                            features)


def make_model(args: Args, venv: Any, layout: Any = None, experts: list[dict[str, Any]] | None = None) -> Any:
    """The PPO model of ``args`` over ``venv``: what training runs, and what benchmarks/bench_train.py times.
    ``layout`` (the observation's ``swarm_env.task.ObsLayout``) defaults to ``venv.layout`` of a SwarmVecEnv."""
    from stable_baselines3 import PPO

    from swarm_env.agents.checkpoint import architecture, sb3_policy
    from swarm_env.train.vec_env import MaskedRolloutBuffer

    layout = getattr(venv, "net_layout", venv.layout) if layout is None else layout
    lr = linear_schedule(args.learning_rate) if args.anneal_lr else args.learning_rate
    if args.policy not in ("symmetric", "switching", "mlp", "memory"):
        raise ValueError(f"--policy must be 'symmetric', 'switching', 'memory' or 'mlp', got {args.policy!r}")
    if args.policy == "memory" and (experts or args.base is not None or args.gap_norm):
        raise ValueError("--policy memory has its own inputs (it always normalises gaps): no --experts, [base] or "
                         "--gap-norm")
    if args.gap_norm and args.policy == "mlp":
        raise ValueError("--gap-norm needs --policy symmetric or switching")
    if (args.features or args.base is not None or experts) and args.policy == "mlp":
        raise ValueError("--features, --experts and a [base] rule need --policy symmetric or switching")
    if args.policy == "switching" and not experts:
        raise ValueError("--policy switching chooses among rules: give --experts")
    arch = architecture(args.policy, args.net_arch, args.log_std_init, args.gap_scale, args.gap_norm,
                        args.features, args.base, experts, memory_spec(args))
    policy_class, policy_kwargs = sb3_policy(arch)
    if arch.get("memory", {}).get("rules"):
        policy_kwargs["prefer"] = float(args.rule_prefer)
    return PPO(
        policy_class,
        venv,
        learning_rate=lr,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        gamma=args.gamma,
        gae_lambda=args.gae_lambda,
        clip_range=args.clip_range,
        target_kl=args.target_kl or None,
        normalize_advantage=False,  # MaskedRolloutBuffer normalises over the rows whose action mattered
        ent_coef=args.ent_coef,
        vf_coef=args.vf_coef,
        max_grad_norm=args.max_grad_norm,
        rollout_buffer_class=MaskedRolloutBuffer,
        rollout_buffer_kwargs={
            "plans_index": layout.plans,
            "layout": layout,
            "keep_idle": args.keep_idle,
            "seed": args.seed,
        },
        policy_kwargs=policy_kwargs,
        seed=args.seed,
        device="cpu",
        verbose=0,
    )


def main(argv: Sequence[str] | None = None, prog: str = PROG) -> int:
    args = parse_args(argv, prog)

    # Threads are set before torch does any work: the target is a 2-core machine.
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import configure

    from swarm_env.agents.checkpoint import make_metadata, save_checkpoint
    from swarm_env.agents.residual import FeaturedPolicy, validate_features
    from swarm_env.io import atomic_write_json
    from swarm_env.task import ENV_NAME
    from swarm_env.train.evaluate import eval_configs, evaluate, evaluate_scenario, format_metrics, training_scenario
    from swarm_env.train.vec_env import SwarmVecEnv

    torch.set_num_threads(args.threads)
    memory = memory_spec(args)
    # MaskedRolloutBuffer draws minibatches from the rows that matter only, so their count varies anyway.
    warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
    base, curriculum = training_groups(args.env, args.curriculum)  # before anything is written
    run_name = f"{ENV_NAME}__{args.exp_name}__{args.seed}__{int(time.time())}"
    run_dir = Path(args.out) / run_name
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(run_dir / "args.json", dataclasses.asdict(args), indent=2)

    # ------------------------------------------------------------------ envs
    features = validate_features(args.features, "--features")
    experts = expert_list(args, base)
    teachers = [g.get("teacher") for g in curriculum]
    if args.distill_rounds and (not (experts or memory) or None in teachers):
        raise ValueError("distillation needs --experts (or --policy memory) and a `teacher` in every [[curriculum]] "
                         "table")
    groups = [{k: v for k, v in g.items() if k != "teacher"} for g in curriculum]
    if memory is not None:  # the encoding holds the features
        venv = SwarmVecEnv.from_groups(base, groups, memory=memory, rest_reward=args.rest_reward)
    else:
        venv = SwarmVecEnv.from_groups(base, groups, features=features, experts=experts,
                                       switch=args.policy == "switching", rest_reward=args.rest_reward)
    # v1 scenarios (a track's train split) are measured by their score on their own seeds, others by task metrics
    scored = [e for e in args.eval if "scenario" in e and training_scenario(e["scenario"]).track is not None]
    scenarios = eval_configs([e for e in args.eval if e not in scored])
    eval_seeds = list(range(args.eval_seed, args.eval_seed + args.eval_episodes))
    print(f"{run_name}: {venv.num_envs} slots in {len(venv.cores)} cores, obs_dim {venv.layout.dim}", flush=True)

    # ------------------------------------------------------------------ model
    model = make_model(args, venv, experts=experts)
    model.set_logger(configure(str(run_dir / "tb"), ["tensorboard", "csv"]))
    distilled: list[dict[str, float]] = []
    if args.distill_rounds and memory is not None and memory.get("rules"):
        from swarm_env.train.dagger import distill_choice

        t = time.perf_counter()
        distilled = distill_choice(model.policy, venv, teachers, rounds=args.distill_rounds, ticks=args.distill_ticks,
                                   epochs=args.distill_epochs, lr=args.distill_lr,
                                   batch_size=args.distill_batch_size or args.batch_size, seed=args.seed,
                                   set_labels=args.distill_set_labels, log=lambda msg: print(msg, flush=True))
        print(f"distilled in {time.perf_counter() - t:.0f} s", flush=True)
        venv.seed(args.seed)  # distillation's resets took the seed PPO set: PPO starts from it again
    elif args.distill_rounds and memory is not None:
        from swarm_env.train.dagger import distill_memory

        t = time.perf_counter()
        distilled = distill_memory(model.policy, venv, teachers, rounds=args.distill_rounds, ticks=args.distill_ticks,
                                   epochs=args.distill_epochs, lr=args.distill_lr,
                                   batch_size=args.distill_batch_size or args.batch_size,
                                   seed=args.seed, tolerance=args.distill_tolerance,
                                   log=lambda msg: print(msg, flush=True))
        print(f"distilled in {time.perf_counter() - t:.0f} s", flush=True)
        venv.seed(args.seed)  # distillation's resets took the seed PPO set: PPO starts from it again
    elif args.distill_rounds:
        from swarm_env.train.distill import distill

        t = time.perf_counter()
        distilled = distill(model.policy, venv, teachers, rounds=args.distill_rounds, ticks=args.distill_ticks,
                            epochs=args.distill_epochs, lr=args.distill_lr, batch_size=args.batch_size,
                            seed=args.seed, ce=args.distill_ce, log=lambda msg: print(msg, flush=True))
        print(f"distilled in {time.perf_counter() - t:.0f} s", flush=True)
        venv.seed(args.seed)  # distillation's resets took the seed PPO set: PPO starts from it again

    def save(name: str, extra: dict[str, Any] | None = None) -> Path:
        path = run_dir / f"{name}.zip"
        meta = make_metadata(
            base,
            training_steps=model.num_timesteps,
            curriculum=curriculum,
            train_args={**{k: v for k, v in dataclasses.asdict(args).items() if k not in TABLE_ONLY},
                        "experts": experts, "memory": memory},
            extra={"command": "python -m swarm_env.train.ppo " + " ".join(sys.argv[1:] if argv is None else argv),
                   **({"distillation": distilled} if distilled else {}), **(extra or {})},
        )
        return save_checkpoint(model, path, meta)  # the zip and its sidecar as one set

    # ------------------------------------------------------------------ evaluation callback
    class EvalCallback(BaseCallback):
        """Task metrics of the deterministic policy on fixed seeds, to TensorBoard (eval/...) and eval.jsonl."""

        def __init__(self) -> None:
            super().__init__()
            self.next_eval = args.eval_every_steps
            self.t0 = time.perf_counter()
            self.best: tuple[float, ...] | None = None

        def _on_training_start(self) -> None:
            # with a base rule the untrained policy is that rule: measure it, so `best` starts from its score
            if (args.base is not None or experts or (memory and (args.distill_rounds or memory.get("rules")))
                    and args.eval_every_steps):
                self.run()

        def _on_rollout_end(self) -> None:
            # value warm-up: the policy's parameters take no gradient until value_warmup_steps (train() runs next)
            frozen = self.num_timesteps < args.value_warmup_steps
            pol = self.model.policy
            gate = list(pol.gate_net.parameters()) if hasattr(pol, "gate_net") else []
            std = [pol.log_std] if isinstance(getattr(pol, "log_std", None), torch.Tensor) else []
            for p in [*pol.mlp_extractor.policy_net.parameters(), *pol.action_net.parameters(), *gate, *std]:
                p.requires_grad_(not frozen)

        def _on_step(self) -> bool:
            if args.eval_every_steps and self.num_timesteps >= self.next_eval:
                self.next_eval += args.eval_every_steps
                self.run()
            return True

        def run(self) -> dict[str, dict[str, float]]:
            t = time.perf_counter()
            # with features or experts, a factory: their values and the rules depend on each scenario's config
            net = self.model.policy
            pol = (lambda cfg: FeaturedPolicy(net, features, cfg)) if features or experts else net
            if memory is not None:
                from swarm_env.agents.memory import MemoryInputs

                pol = lambda cfg: MemoryInputs(net, cfg)  # noqa: E731
            results = {name: evaluate(pol, cfg, eval_seeds) for name, cfg in scenarios.items()}
            for e in scored:
                e = dict(e)
                name, sid = e.pop("name"), e.pop("scenario")
                results[name] = evaluate_scenario(pol, sid, **e)
            wall = time.perf_counter() - self.t0
            for name, m in results.items():
                for key, v in m.items():
                    if key != "episodes":
                        self.logger.record(f"eval/{name}/{key}", min(v, 1e3))
            self.logger.record("time/wall_s", wall)
            self.logger.record("time/agent_steps_per_s", self.num_timesteps / max(wall, 1e-9))
            line = {"steps": self.num_timesteps, "wall_s": wall, "eval_s": time.perf_counter() - t, **results}
            with (run_dir / "eval.jsonl").open("a") as fh:
                fh.write(json.dumps(line) + "\n")
            print(f"[{wall:7.1f} s, {self.num_timesteps:>11,d} steps]", flush=True)
            for name, m in results.items():
                print(f"    {name:<8} {format_metrics(m)}", flush=True)
            # Best = the highest mean v1 score over the scored (train-split) scenarios if there are any; else most
            # successes, then fastest on average (time to goal is the tightest target), then safest.
            ms = [m for m in results.values() if "score_iqm" not in m]
            score = (
                sum(m["score_iqm"] for m in results.values() if "score_iqm" in m),
                sum(m["success_rate"] for m in ms),
                -sum(m["time_to_goal_mean_s"] for m in ms),
                sum(m["safe_rate"] for m in ms),
            )
            save("latest", {"eval": results, "eval_seeds": eval_seeds})
            if self.best is None or score >= self.best:
                self.best = score
                save("best", {"eval": results, "eval_seeds": eval_seeds})
            return results

    # ------------------------------------------------------------------ loop
    callback = EvalCallback()
    t0 = time.perf_counter()
    # a progress bar (SB3's, drawn with rich) when a person watches a terminal; none in logs and CI
    model.learn(total_timesteps=args.total_steps, callback=callback, progress_bar=sys.stderr.isatty())
    train_s = time.perf_counter() - t0
    results = callback.run()
    model.logger.dump(model.num_timesteps)
    final = save("final", {"eval": results, "eval_seeds": eval_seeds, "train_wall_s": train_s})
    print(
        f"trained {model.num_timesteps:,d} agent-steps in {train_s:.0f} s "
        f"({model.num_timesteps / train_s:,.0f} agent-steps/s); checkpoints in {run_dir} ({final.name}, best.zip)",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ValueError as err:
        print(f"python -m swarm_env.train.ppo: error: {err}", file=sys.stderr)
        sys.exit(2)
