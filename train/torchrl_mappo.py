"""MAPPO with TorchRL on ``SwarmTorchEnv``: a shared actor for every robot, a centralised critic, a train split.

    python -m swarm_env.train.torchrl_mappo [--scenario precision-train-v2] [--envs 128] [--iterations 20]
        [--records] [--out DIR] [--plot PNG]

Reads top to bottom: the arguments, the envs (one ``SwarmTorchEnv`` of ``--envs`` environments per variant of the
scenario, since a variant fixes the number of robot slots), the actor and the critic, the loss, the batch, the loop.
Every piece is TorchRL's: a ``Collector`` per env, ``ClipPPOLoss`` with ``loss_mask_key`` (slots without a live
robot leave every loss term), TorchRL's vectorised GAE (``torchrl.objectives.value.GAE``) after
``terminate_departures`` (a robot that crashes ends its own trajectory there).

- **Actor**: an MLP applied to each robot's own observation (decentralised, parameters shared by all robots and
  all variants), a ``TanhNormal`` over [-1, 1] (continuous actions) or a categorical over {0, 1, 2} (discrete).
- **Critic** (the "centralised" of MAPPO): an MLP of the robot's observation and the mean observation of the live
  robots of its environment (a team state computed once per environment-step). The mean does not depend on the
  number of slots, so one critic serves every variant.
- **Rows whose action has no effect.** A robot only takes a new command on ticks where it plans (observation
  ``plans`` = 1); elsewhere the core ignores its action, so its true advantage is 0: those advantages are set to 0
  and the others normalised over the batch, and a ``--keep-idle`` fraction of those rows is kept for the value
  loss, as ``swarm_env.train.vec_env.MaskedRolloutBuffer`` does for SB3. The policy term (``ClipPPOLoss`` without
  a critic) runs on the planning rows of each minibatch, the critic term (``ClipPPOLoss.loss_critic``) on all.
- **Throughput**: each iteration collects ``--steps`` steps of every env, then trains ``--epochs`` epochs over
  minibatches of ``--minibatch`` agent-steps. Agent-steps are robot slots x steps (one slot for one tick, live or
  not, the unit of ``benchmarks/bench_train.py``); the script prints agent-steps/s of collection, of the update
  and of both (wall clock, and per CPU-second of the process), and ``--out`` writes them to ``summary.json`` with
  the actor's weights (``actor.pt``). What keeps it fast on a CPU: thousands of robots per collector step, ReLU,
  GAE's values in cache-sized chunks and reused between consecutive steps (``next_values``), minibatches built once
  per iteration and read as slices (``minibatches``), one torch thread.
- **Learning**: each variant's mean reward per live robot-step of every episode (``episode_reward/``) and, with
  ``--records``, its normalised score (``score/``); ``--plot`` draws them against agent-steps.

The reward weights and episode length are the SB3 route's (``swarm_env.train.ppo.DEFAULT_ENV``); episodes of all
environments of a variant start together (no staggering). See docs/frameworks.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass
class Args:
    scenario: str = "precision-train-v2"
    """a track's train split (scenario id, ``swarm-env scenarios``): one env per variant"""
    envs: int = 128
    """environments per variant (the batch size of each SwarmTorchEnv)"""
    steps: int = 16
    """steps of every env per iteration (the rollout length)"""
    iterations: int = 20
    """collection + update rounds"""
    epochs: int = 2
    """passes over each iteration's data"""
    minibatch: int = 8192
    """robot-steps (training rows) per minibatch"""
    keep_idle: float = 0.25
    """fraction of the rows where a live robot does not plan (its action is ignored) kept for the value loss"""
    lr: float = 1.5e-3
    """Adam step size"""
    gamma: float = 0.98
    """discount per 0.1 s tick"""
    lmbda: float = 0.95
    """GAE lambda"""
    clip: float = 0.2
    """PPO clip range"""
    entropy: float = 0.0
    """entropy bonus coefficient"""
    hidden: int = 64
    """width of the two hidden layers of the actor and of the critic"""
    activation: str = "relu"
    """activation of the hidden layers: relu (MAPPO's default, and cheap on a CPU) or tanh"""
    seed: int = 0
    """seed of the envs (environment b of variant g: seed + 1000 g + b) and of torch"""
    threads: int = 1
    """torch threads (the envs' core is single-threaded; on a shared, busy machine more threads wait on each other)"""
    episode_s: float | None = None
    """episode length in seconds (default: the SB3 route's training length)"""
    out: str | None = None
    """folder for summary.json and actor.pt (written atomically); none: print only"""
    records: bool = False
    """keep every episode's record (``SwarmTorchEnv(records=True)``) for the ``score/`` and ``goal_rate/`` columns;
    a record costs several milliseconds per environment at an episode's end"""
    plot: str | None = None
    """a PNG of the learning curve: each variant's episode reward and score against agent-steps"""


def parse_args(argv: list[str] | None = None) -> Args:
    from swarm_env.train.flags import add_field_flags

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_field_flags(p, Args)
    args = Args(**vars(p.parse_args(argv)))
    for name in ("envs", "steps", "iterations", "epochs", "minibatch", "hidden", "threads"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.activation not in ACTIVATIONS:
        raise ValueError(f"--activation must be one of {', '.join(ACTIVATIONS)}, got {args.activation!r}")
    if not 0.0 < args.keep_idle <= 1.0:
        raise ValueError(f"--keep-idle must lie in (0, 1], got {args.keep_idle}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    return args


# ---------------------------------------------------------------------------------------------------------- envs
def make_envs(args: Args) -> list[tuple[str, Any]]:
    """(variant label, SwarmTorchEnv) for every variant of the train split ``args.scenario``."""
    from swarm_env.integrations.torchrl import SwarmTorchEnv
    from swarm_env.train.evaluate import training_scenario
    from swarm_env.train.ppo import DEFAULT_ENV

    sc = training_scenario(args.scenario)
    overrides = dict(DEFAULT_ENV)
    if args.episode_s is not None:
        overrides["episode_s"] = args.episode_s
    configs = sc.configs(**overrides)
    if len({(c.k_hops, c.action_type, c.privileged_obs) for _, c in configs}) != 1:
        raise ValueError(f"the variants of {sc.id!r} differ in k_hops, action_type or privileged_obs: one actor "
                         "cannot drive them all")
    if configs[0][1].privileged_obs:
        raise ValueError("privileged_obs grows with the number of slots: the shared actor needs local observations")
    return [(label, SwarmTorchEnv(batch_size=args.envs, config=cfg, seed=args.seed + 1000 * g, records=args.records))
            for g, (label, cfg) in enumerate(configs)]


# ---------------------------------------------------------------------------------------------------------- model
ACTIVATIONS = ("relu", "tanh")


def mlp(n_in: int, n_out: int, hidden: int, activation: str = "relu") -> Any:
    from torch import nn

    act = {"relu": nn.ReLU, "tanh": nn.Tanh}[activation]
    return nn.Sequential(nn.Linear(n_in, hidden), act(), nn.Linear(hidden, hidden), act(), nn.Linear(hidden, n_out))


def team_mean(obs: Any, mask: Any) -> Any:
    """(..., N, D) observations and the (..., N) live mask -> (..., 1, D): the mean observation of the live robots
    of each environment (0 where none is live). The critic's view of the whole team; it broadcasts over the slots."""
    live = mask.unsqueeze(-1).to(obs.dtype)
    return (obs * live).sum(-2, keepdim=True) / live.sum(-2, keepdim=True).clamp(min=1.0)


def critic_class() -> type:
    """The critic network: V(own observation, ``team_mean``), one value per robot."""
    import torch
    from torch import nn

    class TeamCritic(nn.Module):
        def __init__(self, obs_dim: int, hidden: int, activation: str = "relu") -> None:
            super().__init__()
            self.net = mlp(2 * obs_dim, 1, hidden, activation)

        def forward(self, obs: torch.Tensor, team: torch.Tensor) -> torch.Tensor:
            return self.net(torch.cat([obs, team.expand_as(obs)], dim=-1))

    return TeamCritic


def make_modules(env: Any, hidden: int, activation: str = "relu") -> tuple[Any, Any]:
    """The actor (a ``ProbabilisticActor`` writing ``("robot", "action")`` and its log-probability) and the critic
    (writing ``("robot", "state_value")``) for the observation and action specs of ``env``."""
    import torch
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.modules import ProbabilisticActor, TanhNormal

    obs_dim = env.observation_spec["robot", "observation"].shape[-1]
    spec = env.full_action_spec["robot", "action"]
    if env.config.action_type == "continuous":
        net = nn.Sequential(mlp(obs_dim, 2, hidden, activation), NormalParamExtractor())
        module = TensorDictModule(net, in_keys=[("robot", "observation")],
                                  out_keys=[("robot", "loc"), ("robot", "scale")])
        actor = ProbabilisticActor(module, spec=spec, in_keys=[("robot", "loc"), ("robot", "scale")],
                                   out_keys=[("robot", "action")], distribution_class=TanhNormal,
                                   distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
                                   log_prob_key=("robot", "action_log_prob"))
    else:
        module = TensorDictModule(mlp(obs_dim, 3, hidden, activation), in_keys=[("robot", "observation")],
                                  out_keys=[("robot", "logits")])
        actor = ProbabilisticActor(module, spec=spec, in_keys={"logits": ("robot", "logits")},
                                   out_keys=[("robot", "action")], distribution_class=torch.distributions.Categorical,
                                   return_log_prob=True, log_prob_key=("robot", "action_log_prob"))
    critic = TensorDictModule(critic_class()(obs_dim, hidden, activation),
                              in_keys=[("robot", "observation"), ("robot", "team")],
                              out_keys=[("robot", "state_value")])
    return actor, critic


KEYS = {"action": ("robot", "action"), "sample_log_prob": ("robot", "action_log_prob"),
        "advantage": ("robot", "advantage"), "value": ("robot", "state_value"),
        "value_target": ("robot", "value_target")}
"""The loss's and GAE's entries in the robot group."""
TRAIN_KEYS = ("observation", "team", "action", "action_log_prob", "advantage", "value_target", "mask", "acting")
"""The entries of a training row (what the two loss terms read)."""


def make_loss(actor: Any, critic: Any, args: Args) -> tuple[Any, Any, Any]:
    """``ClipPPOLoss`` over the robot group with the live-robot mask (its critic term), the same loss without a
    critic (the policy term, computed on the planning rows only: the others have advantage 0 and add nothing to it),
    and TorchRL's GAE (vectorised over batch, time and slots) reading the values that ``prepare_batch`` writes."""
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE

    from swarm_env.integrations.torchrl import MASK_KEY

    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=args.clip,
                       entropy_bonus=args.entropy > 0, entropy_coeff=args.entropy, normalize_advantage=False)
    loss.set_keys(reward=("robot", "reward"), done=("robot", "done"), terminated=("robot", "terminated"), **KEYS)
    loss.loss_mask_key = MASK_KEY
    policy_loss = ClipPPOLoss(actor_network=actor, critic_network=None, clip_epsilon=args.clip,
                              entropy_bonus=args.entropy > 0, entropy_coeff=args.entropy, normalize_advantage=False)
    policy_loss.set_keys(**{k: KEYS[k] for k in ("action", "sample_log_prob", "advantage")})
    policy_loss.loss_mask_key = MASK_KEY
    gae = GAE(gamma=args.gamma, lmbda=args.lmbda, value_network=None, vectorized=True)
    gae.set_keys(reward=("robot", "reward"), done=("robot", "done"), terminated=("robot", "terminated"),
                 **{k: KEYS[k] for k in ("advantage", "value", "value_target")})
    return loss, policy_loss, gae


def values(net: Any, obs: Any, team: Any, rows: int = 8192) -> Any:
    """V of (..., N, D) observations with their (..., 1, D) team means, (..., N, 1), without gradients, in chunks of
    about ``rows`` robot-steps (a whole batch at once runs out of cache and costs several times as much)."""
    import torch

    lead, (n, d) = obs.shape[:-2], obs.shape[-2:]
    o, t = obs.reshape(-1, n, d), team.reshape(-1, 1, d)
    out = torch.empty((o.shape[0], n, 1), dtype=obs.dtype)
    step = max(1, rows // n)
    with torch.no_grad():
        for i in range(0, o.shape[0], step):
            out[i : i + step] = net(o[i : i + step], t[i : i + step])
    return out.reshape(*lead, n, 1)


def next_values(batch: Any, critic_net: Any, value: Any) -> Any:
    """V of the ``"next"`` observations of a collected batch (B, T), (B, T, N, 1), from ``value``, V of its root
    observations: step t's next observation is step t + 1's root observation except at the last step and where an
    episode ended (the collector then reset that environment), and only those are computed again."""
    import torch

    nxt = batch.get(("next", "robot"))
    out = torch.empty_like(value)
    out[:, :-1] = value[:, 1:]
    redo = batch.get(("next", "done")).reshape(batch.shape).clone()
    redo[:, -1] = True
    b, t = redo.nonzero(as_tuple=True)
    obs = nxt.get("observation")[b, t]
    out[b, t] = values(critic_net, obs, team_mean(obs, nxt.get("mask")[b, t]))
    return out


def prepare_batch(batch: Any, critic_net: Any, gae: Any, plans_index: int, keep_idle: float, gen: Any) -> Any:
    """The training rows of a collected batch (B, T): values, GAE (departures terminal), then one row per
    robot-step, flat.

    Rows of slots that were not live are dropped; a live robot that did not plan keeps its value target but gets
    advantage 0 (its action was ignored), and only a ``keep_idle`` fraction of those rows is kept, drawn with
    ``gen``; the advantages of the planning rows are normalised. Returns a TensorDict of (M,) rows under "robot"
    with the entries ``TRAIN_KEYS``."""
    import torch
    from tensordict import TensorDict

    from swarm_env.integrations.torchrl import MASK_KEY, terminate_departures

    obs = batch.get(("robot", "observation"))
    team = team_mean(obs, batch.get(MASK_KEY))
    value = values(critic_net, obs, team)
    batch.set(("robot", "state_value"), value)
    batch.set(("next", "robot", "state_value"), next_values(batch, critic_net, value))
    teams = team.reshape(-1, team.shape[-1])  # one row per environment-step
    terminate_departures(batch)
    gae(batch)
    n, d = batch.get(("robot", "observation")).shape[-2:]
    live = batch.get(MASK_KEY).reshape(-1)
    acting = live & (batch.get(("robot", "observation")).reshape(-1, d)[:, plans_index] > 0.5)
    idle = live & ~acting
    if keep_idle < 1.0:
        idle &= torch.rand(idle.shape, generator=gen) < keep_idle
    kept = torch.nonzero(acting | idle).squeeze(-1)
    robot = batch.get("robot")
    rows = {k: robot.get(k).reshape(-1, *robot.get(k).shape[3:])[kept] for k in TRAIN_KEYS if k not in ("team",
                                                                                                    "acting")}
    rows["team"] = teams[kept // n]
    rows["acting"] = acting[kept]
    adv = rows["advantage"].squeeze(-1)
    norm = torch.zeros_like(adv)
    a = adv[rows["acting"]]
    if a.numel() > 1:
        norm[rows["acting"]] = (a - a.mean()) / (a.std() + 1e-8)
    rows["advantage"] = norm.unsqueeze(-1)
    m = torch.Size([kept.numel()])
    return TensorDict({"robot": TensorDict(rows, batch_size=m)}, batch_size=m)


def minibatches(flat: Any, size: int, gen: Any) -> tuple[Any, list[tuple[int, int, int]]]:
    """The rows ``flat`` (``prepare_batch``) shuffled into minibatches of about ``size`` rows, each with its planning
    rows first: the reordered rows and each minibatch's (start, planning rows, end). The value term of a minibatch
    reads ``flat[start:end]``, the policy term ``flat[start:start + planning rows]``: slices, so the epochs gather
    nothing (every epoch takes the same minibatches, in a new order). The planning and the other rows are shuffled
    apart and spread evenly over the minibatches."""
    import torch

    acting = flat.get(("robot", "acting"))
    parts = []
    for rows in (acting.nonzero().squeeze(-1), (~acting).nonzero().squeeze(-1)):
        parts.append(rows[torch.randperm(rows.numel(), generator=gen)].tensor_split(max(1, -(-acting.numel() // size))))
    order, bounds, start = [], [], 0
    for a, i in zip(*parts):
        order += [a, i]
        bounds.append((start, a.numel(), start + a.numel() + i.numel()))
        start = bounds[-1][2]
    return flat[torch.cat(order)], [b for b in bounds if b[2] > b[0]]


def collector_class() -> type:
    """TorchRL's single-process collector (``Collector``; ``SyncDataCollector`` in the TorchRL of older pins)."""
    import torchrl.collectors as c

    return getattr(c, "Collector", None) or c.SyncDataCollector


class Trainer:
    """The envs, the modules, the loss, the optimiser and one collector per env: ``iteration()`` runs one round of
    collection and update over every env (what ``train`` loops over and ``benchmarks/bench_frameworks.py`` times)."""

    def __init__(self, args: Args) -> None:
        import torch

        self.args = args
        torch.manual_seed(args.seed)
        torch.set_num_threads(args.threads)
        self.envs = make_envs(args)
        self.actor, self.critic = make_modules(self.envs[0][1], args.hidden, args.activation)
        self.loss, self.policy_loss, self.gae = make_loss(self.actor, self.critic, args)
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=args.lr, foreach=True)
        Collector = collector_class()
        self.collectors = [Collector(env, self.actor, frames_per_batch=args.envs * args.steps, total_frames=-1)
                           for _, env in self.envs]
        self._batches = [iter(c) for c in self.collectors]
        self.plans = self.envs[0][1].core.layout.plans
        self.gen = torch.Generator().manual_seed(args.seed)
        self.n_iterations = 0
        from swarm_env.train.evaluate import training_scenario

        self.score_kind = training_scenario(args.scenario).score_kind
        self._episode = {label: [0.0, 0] for label, _ in self.envs}  # reward sum and live robot-steps so far

    def update(self, flat: Any) -> None:
        """``epochs`` passes of minibatch PPO steps over the training rows ``flat`` (``minibatches``)."""
        import torch

        args, loss = self.args, self.loss
        flat, bounds = minibatches(flat, args.minibatch, self.gen)
        for _ in range(args.epochs):
            for k in torch.randperm(len(bounds), generator=self.gen).tolist():
                start, n_acting, end = bounds[k]
                total = loss.loss_critic(flat[start:end])[0].mean()
                if n_acting:
                    out = self.policy_loss(flat[start : start + n_acting])
                    total = total + out["loss_objective"] + out.get("loss_entropy", 0.0)
                self.optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 0.5)
                self.optim.step()

    def iteration(self) -> dict[str, Any]:
        """Collect ``steps`` steps of every env and train on them; returns the iteration's row: agent-steps, seconds
        (wall and CPU) of collection and update, rates, and each variant's ``_stats``."""
        t_collect = t_update = c_collect = c_update = 0.0
        agent_steps = 0
        stats: dict[str, float] = {}
        for (label, env), batches in zip(self.envs, self._batches):
            t0, c0 = time.perf_counter(), time.process_time()
            batch = next(batches)
            t1, c1 = time.perf_counter(), time.process_time()
            self.update(prepare_batch(batch, self.critic.module, self.gae, self.plans, self.args.keep_idle, self.gen))
            t2, c2 = time.perf_counter(), time.process_time()
            t_collect += t1 - t0
            t_update += t2 - t1
            c_collect += c1 - c0
            c_update += c2 - c1
            agent_steps += batch.numel() * env.n_slots
            stats.update(self._stats(label, env, batch))
        row = {"iteration": self.n_iterations, "agent_steps": agent_steps, "collect_s": t_collect,
               "update_s": t_update, "collect_cpu_s": c_collect, "update_cpu_s": c_update,
               "collect_per_s": agent_steps / t_collect, "update_per_s": agent_steps / t_update,
               "total_per_s": agent_steps / (t_collect + t_update),
               "total_per_cpu_s": agent_steps / max(c_collect + c_update, 1e-9), **stats}
        self.n_iterations += 1
        return row

    def _stats(self, label: str, env: Any, batch: Any) -> dict[str, float]:
        """A variant's learning statistics of a collected batch: ``reward/`` (mean reward per live robot-step of the
        batch) and, when its episodes ended in the batch (those of one variant end together), ``episode_reward/``
        (mean reward per live robot-step over each of those episodes, averaged), ``score/`` (their mean normalised
        score, ``swarm_env.evaluation.scores.episode_score`` of the scenario's kind) and ``goal_rate/``."""
        from swarm_env.evaluation.scores import episode_score

        mask = batch.get(("robot", "mask"))
        reward = batch.get(("next", "robot", "reward")).squeeze(-1) * mask
        per_t, live_t = reward.sum((0, 2)), mask.sum((0, 2))  # (T,): over environments and slots
        out = {"reward/" + label: float(per_t.sum() / live_t.sum().clamp(min=1))}
        acc, start = self._episode[label], 0
        ends = batch.get(("next", "done")).reshape(batch.shape).any(0).nonzero().flatten().tolist()
        episodes = []
        for end in ends:
            acc[0] += float(per_t[start : end + 1].sum())
            acc[1] += int(live_t[start : end + 1].sum())
            episodes.append(acc[0] / max(acc[1], 1))
            acc[:], start = [0.0, 0], end + 1
        if episodes:
            out["episode_reward/" + label] = statistics.fmean(episodes)
        acc[0] += float(per_t[start:].sum())
        acc[1] += int(live_t[start:].sum())
        recs = env.pop_records()
        if recs:
            out["score/" + label] = statistics.fmean(episode_score(r, self.score_kind) for r in recs)
            out["goal_rate/" + label] = statistics.fmean(r["goal_rate"] for r in recs)
        return out

    def close(self) -> None:
        for c in self.collectors:
            c.shutdown()


def train(args: Args, log: Any = print) -> dict[str, Any]:
    """Run ``args``; returns the summary (throughput medians over the iterations after the first, and every
    iteration's row). With ``args.out``, writes ``summary.json`` and the actor's weights ``actor.pt`` there."""
    import torch

    trainer = Trainer(args)
    rows = []
    try:
        for _ in range(args.iterations):
            row = trainer.iteration()
            rows.append(row)
            stats = {k: v for k, v in row.items() if "/" in k}
            log(f"iter {row['iteration']:3d}  collect {row['collect_per_s'] / 1e3:7.1f} k agent-steps/s  update "
                f"{row['update_per_s'] / 1e3:7.1f} k/s  both {row['total_per_s'] / 1e3:7.1f} k/s "
                f"({row['total_per_cpu_s'] / 1e3:.1f} k per CPU-s)  "
                + "  ".join(f"{k} {v:.3f}" for k, v in stats.items()))
    finally:
        trainer.close()
    timed = rows[1:] or rows  # the first iteration pays numba's and torch's warm-up
    summary = {
        "args": dataclasses.asdict(args),
        "variants": [label for label, _ in trainer.envs],
        "slots": {label: env.n_slots for label, env in trainer.envs},
        "score_kind": trainer.score_kind,
        **{k: statistics.median(r[k] for r in timed)
           for k in ("collect_per_s", "update_per_s", "total_per_s", "total_per_cpu_s")},
        "iterations": rows,
    }
    if args.out is not None:
        import io as _io

        from swarm_env.io import atomic_write_bytes, atomic_write_json

        buf = _io.BytesIO()
        torch.save(trainer.actor.state_dict(), buf)
        atomic_write_bytes(Path(args.out) / "actor.pt", buf.getvalue())
        atomic_write_json(Path(args.out) / "summary.json", summary)
    if args.plot is not None:
        plot_curve(summary, args.plot)
    return summary


def plot_curve(summary: dict[str, Any], path: str | Path) -> Path:
    """Write the learning curve of a ``train`` summary to the PNG ``path`` (atomically): every variant's
    ``episode_reward`` and ``score`` at the end of each of its episodes, against the agent-steps trained so far."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarm_env.io import atomic_savefig

    rows = summary["iterations"]
    done = [0]
    for r in rows:
        done.append(done[-1] + r["agent_steps"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, title in ((axes[0], "episode_reward", "mean reward per live robot-step of an episode"),
                           (axes[1], "score", f"normalised score ({summary.get('score_kind', 'formation')})")):
        for label in summary["variants"]:
            pts = [(done[i + 1] / 1e6, r[f"{key}/{label}"]) for i, r in enumerate(rows) if f"{key}/{label}" in r]
            if pts:
                ax.plot(*zip(*pts), marker="o", ms=3, label=f"{label} ({summary['slots'][label]} slots)")
        ax.set_xlabel("agent-steps trained (millions)")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    a = summary["args"]
    fig.suptitle(f"TorchRL MAPPO on {a['scenario']} ({a['envs']} envs per variant, {a['steps']} steps, "
                 f"{a['epochs']} epochs, seed {a['seed']})", fontsize=10)
    fig.tight_layout()
    out = atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    s = train(args)
    print(json.dumps({k: s[k] for k in ("collect_per_s", "update_per_s", "total_per_s", "total_per_cpu_s")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
