"""DAgger from the privileged oracle (or a scripted rule) onto a local memory policy, before PPO fine-tunes it.

The teacher of a curriculum group is ``"oracle"`` (the centralised minimax-time controller of
``swarm_env.baselines.oracle`` with ``hold``: every leg ends on a planning tick, where the robot stops, so it reaches
G and stays at rest, which is what the formation score rewards) or a registered consensus rule (its command from
the robot's own observations: ``agents.experts.ExpertBank``). Round 0 drives every environment with its teacher
(the command rounded to the policy's nearest level: what the student can send); later rounds drive with the
student's deterministic action and label the states the student visits (Ross, Gordon and Bagnell, 2011). Every
label is the teacher's command at a planning tick of a live robot, as its nearest level; after each round the
logits are fitted by cross-entropy (Adam, seeded minibatches) to every round's labels.

**What the oracle commands from the visited state.** The oracle plans targets and an arrival tick from a snapshot of
the full state, then at every planning tick commands what covers the rest of the trip from where the robot *is*
(its remaining distance to its target over the ticks left): closed-loop on its targets. When the student drives,
the oracle watches the same snapshots (``swarm_env.snapshot.StateSource`` of the training cores, as the rollout
hands a privileged policy). Where the student's sent command differs from the oracle's by more than ``tolerance``
(a fraction of tau) on some robot, the oracle's plan no longer describes the state, and ``TeacherOracle`` replans
that environment on the next tick from the state the student reached. Replanning on *every* tick instead is not
the oracle any more: its clock treats moving robots as free to change their command now, which they are not until
their next planning tick, and driven that way it scores 0.73 against oracle_hold's 0.92 on precision-train-v2 (16
episodes per variant; ``studies/memory_candidates.py --teachers``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from swarm_env import task
from swarm_env.baselines.oracle import OraclePolicy
from swarm_env.config import EnvConfig

ORACLE = "oracle"
"""The teacher name of the privileged oracle (with hold)."""


class TeacherOracle(OraclePolicy):
    """The oracle with hold that replans an environment once the commands sent there left its plan (module
    docstring). As a policy (``levels`` given) it drives with its commands rounded to the nearest level, which is
    the best a student with those levels can copy. A privileged policy: the rollout hands it snapshots."""

    privileged = True

    def __init__(self, config: EnvConfig, tolerance: float = 0.05, levels: Sequence[float] | None = None,
                 slack: float = 0.5) -> None:
        super().__init__(config, hold=True)
        if not (isinstance(tolerance, int | float) and tolerance > 0):
            raise ValueError(f"tolerance must be a number > 0 (a fraction of tau), got {tolerance!r}")
        if not (isinstance(slack, int | float) and 0 < slack <= 1):
            raise ValueError(f"slack must lie in (0, 1] (the share of delta the oracle plans for), got {slack!r}")
        self.tolerance = float(tolerance)
        self.slack = float(slack)
        self.levels = None if levels is None else np.asarray(levels, dtype=np.float64)
        self.commanded: np.ndarray | None = None

    def observe_state(self, state: Any) -> None:
        """The snapshot, with the goal's tolerance cut to ``slack * delta`` for planning: the oracle's targets sit on
        the boundary of G, and a command rounded to a level (or a student's small error) would leave them just
        outside it; with slack they land inside."""
        import dataclasses

        cfg = state.config
        super().observe_state(dataclasses.replace(state, config=cfg.replace(delta_rad=cfg.delta_rad * self.slack)))

    def label(self, observation: np.ndarray) -> np.ndarray:
        """The oracle's commands (B * N,) (fractions of tau) for the snapshot it was last given."""
        cmd, _ = OraclePolicy.predict(self, observation)
        self.commanded = np.asarray(cmd, dtype=np.float64).reshape(-1)
        return self.commanded

    def sent(self, commands: np.ndarray) -> None:
        """The commands (B * N,) that were sent on the last labelled tick: an environment where a planning robot's
        command is more than ``tolerance`` from the oracle's is replanned on the next tick."""
        if self.commanded is None or self.snapshot is None:
            raise ValueError("TeacherOracle.sent: label() the tick first")
        plans = self.snapshot.plans
        off = (np.abs(np.asarray(commands, np.float64).reshape(plans.shape) - self.commanded.reshape(plans.shape))
               > self.tolerance) & plans
        self.planned_tick[off.any(axis=1)] = -1  # stale: _plan runs for those environments on the next call

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        cmd = self.label(observation)
        if self.levels is not None:
            from swarm_env.agents.memory import level_index

            cmd = self.levels[level_index(cmd, self.levels)]
        self.sent(cmd)
        return cmd, state


def _teacher(name: str, config: EnvConfig, levels: Sequence[float], tolerance: float) -> Any:
    if name == ORACLE:
        return TeacherOracle(config, tolerance)
    from swarm_env.agents.experts import ExpertBank, expert_from_registry

    try:
        return ExpertBank([expert_from_registry(name, config)], config)
    except ValueError as err:
        raise ValueError(f"teacher {name!r}: {err} (the teacher is 'oracle' or a registered consensus rule that "
                         f"accepts this layout, k_hops={config.k_hops})") from None


def distill_memory(
    policy: Any, venv: Any, teachers: Sequence[str], *, rounds: int, ticks: int, epochs: int, lr: float,
    batch_size: int, seed: int, tolerance: float = 0.05, log: Callable[[str], None] = print,
) -> list[dict[str, float]]:
    """Fit the memory ``policy`` (``agents.memory.CommandLevelPolicy``) on ``venv`` (``SwarmVecEnv(memory=...)``)
    to each group's teacher (``"oracle"`` or a rule); returns one summary per round (rows, the cross-entropy before
    and after the fit, how often the student's level is the teacher's, the student's mean absolute command error
    on its own states in fractions of tau)."""
    import torch

    from swarm_env.agents.memory import level_index
    from swarm_env.snapshot import StateSource

    if rounds < 1 or ticks < 1 or epochs < 1:
        raise ValueError(f"distillation needs rounds, ticks and epochs >= 1, got {rounds}, {ticks}, {epochs}")
    if getattr(venv, "memory", None) is None or not getattr(policy, "MEMORY", False):
        raise ValueError("distill_memory needs a memory policy and SwarmVecEnv(memory=...)")
    if len(teachers) != len(venv.cores):
        raise ValueError(f"{len(teachers)} teachers for {len(venv.cores)} curriculum groups: name one per group")
    levels = np.asarray(venv.memory["levels"], dtype=np.float32)
    lay = venv.net_layout
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    opt = torch.optim.Adam([*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()], lr=lr)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    summaries = []
    for r in range(rounds):
        venv.seed(seed + 1000 * r)
        obs = venv.reset()
        sources = [StateSource(core) for core in venv.cores]
        bank = [_teacher(t, c, levels, tolerance) for t, c in zip(teachers, venv.configs, strict=True)]
        start = [np.ones(core.B * core.N, bool) for core in venv.cores]
        err, count = 0.0, 0
        for _ in range(ticks):
            label = np.zeros(venv.num_envs, np.float64)
            for g, core in enumerate(venv.cores):
                lo, hi = venv.offsets[g], venv.offsets[g + 1]
                raw = core.observe().reshape(core.B * core.N, -1)
                t = bank[g]
                if isinstance(t, TeacherOracle):
                    t.observe_state(sources[g].snapshot(core))
                    label[lo:hi] = t.label(raw)
                else:
                    label[lo:hi] = t.commands(raw, start[g])[:, 0]
                start[g] = np.zeros_like(start[g])
            keep = (obs[:, lay.plans] > 0.5) & ~task.idle_rows(obs, lay)
            target = level_index(label, levels)
            if r == 0:
                act = target
            else:
                with torch.no_grad():
                    act = policy._predict(torch.as_tensor(obs), deterministic=True).numpy().reshape(-1)
                err += float(np.abs(levels[act] - np.clip(label, -1, 1))[keep].sum())
                count += int(keep.sum())
            xs.append(obs[keep].copy())
            ys.append(target[keep])
            sent = np.where(task.idle_rows(obs, lay), 0.0, levels[act])
            for g, t in enumerate(bank):
                if isinstance(t, TeacherOracle):
                    t.sent(sent[venv.offsets[g] : venv.offsets[g + 1]])
            obs, _, _, _ = venv.step(act)
            # a reset environment's rules start again (the oracle replans it: its tick went back)
            start = [np.repeat(core.tick == 0, core.N) for core in venv.cores]
        x = torch.as_tensor(np.concatenate(xs))
        y = torch.as_tensor(np.concatenate(ys))
        before = _cross_entropy(policy, x, y)
        for _ in range(epochs):
            order = rng.permutation(len(x))
            for i in range(0, len(x), batch_size):
                idx = torch.as_tensor(order[i : i + batch_size])
                loss = torch.nn.functional.cross_entropy(policy.logits(x[idx]), y[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
        after = _cross_entropy(policy, x, y)
        with torch.no_grad():
            pick = torch.cat([policy.logits(x[i : i + 65536]).argmax(-1) for i in range(0, len(x), 65536)])
        summary = {"round": r, "rows": int(len(x)), "ce_before": before, "ce_after": after,
                   "student_picks_teacher_level": float((pick == y).float().mean()),
                   "student_abs_error_on_its_states": err / count if count else float("nan")}
        summaries.append(summary)
        log(f"oracle DAgger round {r}: {len(x):,d} rows, cross-entropy {before:.3f} -> {after:.3f}, the student's "
            f"level is the teacher's in {summary['student_picks_teacher_level']:.1%} of the rows"
            + (f", |student - teacher| on its own states {summary['student_abs_error_on_its_states']:.4f} tau"
               if count else ""))
    return summaries


def _cross_entropy(policy: Any, x: Any, y: Any, chunk: int = 65536) -> float:
    import torch

    total = 0.0
    with torch.no_grad():
        for i in range(0, len(x), chunk):
            total += float(torch.nn.functional.cross_entropy(policy.logits(x[i : i + chunk]), y[i : i + chunk],
                                                             reduction="sum"))
    return total / max(len(x), 1)
