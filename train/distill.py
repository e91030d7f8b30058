"""Distillation of scripted teachers into a gated-mixture policy (DAgger), before PPO fine-tunes it.

Each curriculum group names a ``teacher``: one of the policy's expert rules (``swarm_env.agents.experts``), the one
with the best train-split score on that group's track. Its command is a column of the network's input already, so
labelling a state costs nothing. Round 0 drives every environment with its group's teacher and records, on every
planning tick of every live robot, the input row and the teacher's command; later rounds drive with the student
(the policy's deterministic mean) and label the states the student visits with the teacher's command (DAgger: Ross,
Gordon and Bagnell, 2011, "A reduction of imitation learning and structured prediction to no-regret online
learning"). After each round the policy's mean action is fitted to the labels of all rounds so far by mean squared
error (Adam, minibatches drawn with a seeded generator), so the same seed gives the same network. Only the gate
and the actor's hidden layers it reads are fitted: the correction's last layer stays at zero, so the distilled
policy's command is a convex combination of the rules' commands (a correction fitted to labels it cannot quite
match leaves a small residual everywhere, which at tolerances of a few hundredths of a gap keeps the ring from
settling); PPO may move it afterwards. A cross-entropy term (weight ``ce``) pulls the gate towards the teacher's
rule itself, also where the rules' commands agree, so that it is sharp where the groups can be told apart.

The student sees the robot's own observation, its features and the rules' commands; it cannot see which group it is
in. Where two groups look alike locally but have different teachers, it learns a compromise, and PPO (or nothing)
has to do better from there.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from swarm_env import task


def check_rounds(rounds: int, ticks: int, epochs: int) -> None:
    """ValueError unless a distillation has at least one round, one tick per round and one epoch per fit."""
    if rounds < 1 or ticks < 1 or epochs < 1:
        raise ValueError(f"distillation needs rounds, ticks and epochs >= 1, got {rounds}, {ticks}, {epochs}")


def check_teachers(teachers: Sequence[str], venv: Any) -> None:
    """ValueError unless ``teachers`` names one teacher per curriculum group (core) of ``venv``."""
    if len(teachers) != len(venv.cores):
        raise ValueError(f"{len(teachers)} teachers for {len(venv.cores)} curriculum groups: name one per group")


def seeded_rounds(venv: Any, seed: int, rounds: int) -> Iterator[tuple[int, Any]]:
    """Each round ``r`` of a distillation, with ``venv`` reseeded (``seed + 1000 r``) and reset: yields ``r`` and the
    first observation."""
    for r in range(rounds):
        venv.seed(seed + 1000 * r)
        yield r, venv.reset()


def teacher_columns(venv: Any, teachers: Sequence[str], experts: Sequence[str]) -> np.ndarray:
    """The input column of each slot's teacher command (one teacher name per group of ``venv``)."""
    check_teachers(teachers, venv)
    first = venv.layout.dim + len(venv.features)
    cols = np.empty(venv.num_envs, dtype=np.int64)
    for g, name in enumerate(teachers):
        if name not in experts:
            raise ValueError(f"curriculum group {g}: teacher {name!r} is not one of the experts {list(experts)}")
        cols[venv.offsets[g] : venv.offsets[g + 1]] = first + list(experts).index(name)
    return cols


def distill(
    policy: Any, venv: Any, teachers: Sequence[str], *, rounds: int, ticks: int, epochs: int, lr: float,
    batch_size: int, seed: int, ce: float = 0.0, log: Callable[[str], None] = print,
) -> list[dict[str, float]]:
    """Fit ``policy`` (a ``SymmetricActorCriticPolicy`` with experts, or a ``RuleSwitchingPolicy``) to the groups'
    teachers on ``venv``; returns one summary per round (rows, the squared error of the student's deterministic
    command before and after the fit, how often its gate favours the teacher, its error on its own states)."""
    import torch

    check_rounds(rounds, ticks, epochs)
    from swarm_env.agents.experts import chosen_commands

    names = [e["name"] for e in policy.experts]
    switching = bool(getattr(policy, "SWITCHING", False))
    if switching != bool(getattr(venv, "switch", False)):
        raise ValueError("a rule-switching policy needs SwarmVecEnv(switch=True), and only it does")
    cols = teacher_columns(venv, teachers, names)
    layout: task.ObsLayout = venv.layout
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    head = policy.action_net if switching else policy.gate_net  # the logits over the rules
    fitted = [*policy.mlp_extractor.policy_net.parameters(), *head.parameters()]
    opt = torch.optim.Adam(fitted, lr=lr)
    first = venv.layout.dim + len(venv.features)
    slots = np.arange(venv.num_envs)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    ks: list[np.ndarray] = []
    summaries = []
    for r, obs in seeded_rounds(venv, seed, rounds):
        err = 0.0
        count = 0
        for _ in range(ticks):
            label = np.clip(obs[slots, cols], -1.0, 1.0)
            keep = (obs[:, layout.plans] > 0.5) & ~task.idle_rows(obs[:, : layout.dim], layout)
            if r == 0:
                act = (cols - first) if switching else label
            else:
                with torch.no_grad():  # the student's deterministic action, as it is evaluated
                    act = policy._predict(torch.as_tensor(obs), deterministic=True).numpy().reshape(-1)
                sent = chosen_commands(obs, act, len(names)) if switching else np.clip(act, -1, 1)
                err += float(np.square(sent - label)[keep].sum())
                count += int(keep.sum())
            xs.append(obs[keep].copy())
            ys.append(label[keep].astype(np.float32))
            ks.append(cols[keep] - first)
            obs, _, _, _ = venv.step(act if switching else np.clip(act, -1.0, 1.0).reshape(-1, 1).astype(np.float32))
        x = torch.as_tensor(np.concatenate(xs))
        y = torch.as_tensor(np.concatenate(ys))
        k = torch.as_tensor(np.concatenate(ks))
        before = _loss(policy, x, y)
        for _ in range(epochs):
            order = rng.permutation(len(x))
            for i in range(0, len(x), batch_size):
                idx = torch.as_tensor(order[i : i + batch_size])
                if switching:  # the choice itself is the action: cross-entropy towards the teacher's rule
                    loss = torch.nn.functional.cross_entropy(policy.logits(x[idx]), k[idx])
                else:
                    mean, latent = policy.mean_and_latent(x[idx])
                    loss = torch.mean(torch.square(mean.reshape(-1) - y[idx]))
                    if ce:
                        w = policy.gate(latent)
                        loss = loss - ce * torch.mean(torch.log(w[torch.arange(len(idx)), k[idx]].clamp_min(1e-12)))
                opt.zero_grad()
                loss.backward()
                opt.step()
        after = _loss(policy, x, y)
        with torch.no_grad():
            pick = torch.cat([policy.gate_weights(x[i : i + 65536]).argmax(-1) for i in range(0, len(x), 65536)])
        summary = {"round": r, "rows": int(len(x)), "loss_before": before, "loss_after": after,
                   "gate_picks_teacher": float((pick == k).float().mean()),
                   "student_mse_on_its_states": err / count if count else float("nan")}
        summaries.append(summary)
        log(f"distill round {r}: {len(x):,d} rows, mse {before:.5f} -> {after:.5f}, the gate's largest weight on "
            f"the teacher in {summary['gate_picks_teacher']:.1%} of the rows"
            + (f", student vs teacher on its own states {summary['student_mse_on_its_states']:.5f}" if count else ""))
    return summaries


def _loss(policy: Any, x: Any, y: Any, chunk: int = 65536) -> float:
    """Mean squared difference between the student's deterministic command and the labels."""
    import torch

    from swarm_env.agents.experts import chosen_commands

    total = 0.0
    with torch.no_grad():
        for i in range(0, len(x), chunk):
            act = policy._predict(x[i : i + chunk], deterministic=True).numpy().reshape(-1)
            if getattr(policy, "SWITCHING", False):
                act = chosen_commands(x[i : i + chunk].numpy(), act, len(policy.experts))
            total += float(np.sum(np.square(np.clip(act, -1.0, 1.0) - y[i : i + chunk].numpy())))
    return total / max(len(x), 1)
