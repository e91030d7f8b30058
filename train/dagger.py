"""DAgger from the privileged oracle (or a scripted rule) onto a local memory policy, before PPO fine-tunes it.

The teacher of a curriculum group is ``"oracle"`` (the centralised minimax-time controller of
``swarm_env.baselines.oracle`` with ``hold``: every leg ends on a planning tick, where the robot stops, so it reaches
G and stays at rest, which is what the formation score rewards) or a registered consensus rule (its command from
the robot's own observations: ``agents.experts.ExpertBank``). Round 0 drives every environment with its teacher;
later rounds drive with the student's deterministic action and label the states the student visits (Ross, Gordon
and Bagnell, 2011). Every label is the teacher's command at a planning tick of a live robot; after each round the
policy (``agents.memory.StopOrMovePolicy``) is fitted to every round's labels (Adam, seeded minibatches): its stop
logit by binary cross-entropy towards "the teacher sent exactly 0", its command by squared error towards the
teacher's command where the teacher moved.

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
    docstring). A privileged policy: the rollout hands it snapshots."""

    privileged = True

    def __init__(self, config: EnvConfig, tolerance: float = 0.05, slack: float = 0.5) -> None:
        super().__init__(config, hold=True)
        if not (isinstance(tolerance, int | float) and tolerance > 0):
            raise ValueError(f"tolerance must be a number > 0 (a fraction of tau), got {tolerance!r}")
        if not (isinstance(slack, int | float) and 0 < slack <= 1):
            raise ValueError(f"slack must lie in (0, 1] (the share of delta the oracle plans for), got {slack!r}")
        self.tolerance = float(tolerance)
        self.slack = float(slack)
        self.commanded: np.ndarray | None = None

    def observe_state(self, state: Any) -> None:
        """The snapshot, with the goal's tolerance cut to ``slack * delta`` for planning: the oracle's targets sit on
        the boundary of G, and a student's small error would leave them just outside it; with slack they land
        inside."""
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
        self.sent(cmd)
        return cmd, state


def _teacher(name: str, config: EnvConfig, tolerance: float) -> Any:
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
    batch_size: int, seed: int, tolerance: float = 0.05, command_weight: float = 10.0,
    log: Callable[[str], None] = print,
) -> list[dict[str, float]]:
    """Fit the memory ``policy`` (``agents.memory.StopOrMovePolicy``) on ``venv`` (``SwarmVecEnv(memory=...)``) to
    each group's teacher (``"oracle"`` or a rule); the loss is the stop's cross-entropy plus ``command_weight``
    times the command's squared error. Returns one summary per round (rows, the loss before and after the fit,
    how often the student's stop decision is the teacher's, the student's mean absolute command error on its own
    states in fractions of tau, overall and per group)."""
    import torch

    from swarm_env.agents.memory import from_command, to_command
    from swarm_env.snapshot import StateSource

    if rounds < 1 or ticks < 1 or epochs < 1:
        raise ValueError(f"distillation needs rounds, ticks and epochs >= 1, got {rounds}, {ticks}, {epochs}")
    if getattr(venv, "memory", None) is None or not getattr(policy, "MEMORY", False):
        raise ValueError("distill_memory needs a memory policy and SwarmVecEnv(memory=...)")
    if len(teachers) != len(venv.cores):
        raise ValueError(f"{len(teachers)} teachers for {len(venv.cores)} curriculum groups: name one per group")
    lay = venv.net_layout
    power = int(venv.memory["power"])
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    opt = torch.optim.Adam([*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()], lr=lr)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    summaries = []
    for r in range(rounds):
        venv.seed(seed + 1000 * r)
        obs = venv.reset()
        sources = [StateSource(core) for core in venv.cores]
        bank = [_teacher(t, c, tolerance) for t, c in zip(teachers, venv.configs, strict=True)]
        start = [np.ones(core.B * core.N, bool) for core in venv.cores]
        err, count = 0.0, 0
        group_err = np.zeros(len(venv.cores))
        group_count = np.zeros(len(venv.cores))
        group_of = np.repeat(np.arange(len(venv.cores)), np.diff(venv.offsets))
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
            idle = task.idle_rows(obs, lay)
            keep = (obs[:, lay.plans] > 0.5) & ~idle
            target = from_command(label, power)  # in the network's action units
            if r == 0:
                act = target
            else:
                with torch.no_grad():
                    act = policy._predict(torch.as_tensor(obs), deterministic=True).numpy().reshape(-1)
                act = np.clip(act, -1.0, 1.0)
                gap = np.abs(to_command(act, power) - np.clip(label, -1.0, 1.0))
                err += float(gap[keep].sum())
                count += int(keep.sum())
                group_err += np.bincount(group_of[keep], gap[keep], len(venv.cores))
                group_count += np.bincount(group_of[keep], minlength=len(venv.cores))
            xs.append(obs[keep].copy())
            ys.append(target[keep])
            sent = np.where(idle, 0.0, to_command(act, power))
            for g, t in enumerate(bank):
                if isinstance(t, TeacherOracle):
                    t.sent(sent[venv.offsets[g] : venv.offsets[g + 1]])
            obs, _, _, _ = venv.step(act.reshape(-1, 1).astype(np.float32))
            # a reset environment's rules start again (the oracle replans it: its tick went back)
            start = [np.repeat(core.tick == 0, core.N) for core in venv.cores]
        x = torch.as_tensor(np.concatenate(xs))
        y = torch.as_tensor(np.concatenate(ys))
        before = _loss(policy, x, y, command_weight)
        for _ in range(epochs):
            order = rng.permutation(len(x))
            for i in range(0, len(x), batch_size):
                idx = torch.as_tensor(order[i : i + batch_size])
                loss = _batch_loss(policy, x[idx], y[idx], command_weight)
                opt.zero_grad()
                loss.backward()
                opt.step()
        after = _loss(policy, x, y, command_weight)
        with torch.no_grad():
            stop = torch.cat([policy.stop_and_mean(x[i : i + 65536])[0] > 0 for i in range(0, len(x), 65536)])
        summary = {"round": r, "rows": int(len(x)), "loss_before": before, "loss_after": after,
                   "stop_decision_agrees": float((stop == (y == 0)).float().mean()),
                   "teacher_stops": float((y == 0).float().mean()),
                   "student_abs_error_on_its_states": err / count if count else float("nan"),
                   "student_abs_error_per_group": [round(float(e / c), 4) if c else None
                                                   for e, c in zip(group_err, group_count, strict=True)]}
        summaries.append(summary)
        log(f"DAgger round {r}: {len(x):,d} rows ({summary['teacher_stops']:.1%} stops), loss {before:.4f} -> "
            f"{after:.4f}, the student stops where the teacher does in {summary['stop_decision_agrees']:.1%} of "
            "the rows"
            + (f", |student - teacher| on its own states {summary['student_abs_error_on_its_states']:.4f} tau "
               f"(per group: {summary['student_abs_error_per_group']})" if count else ""))
    return summaries


def _batch_loss(policy: Any, x: Any, y: Any, command_weight: float) -> Any:
    """The stop's binary cross-entropy (the teacher sent exactly 0) plus ``command_weight`` times the squared error
    of the command where the teacher moved."""
    import torch

    stop, mean = policy.stop_and_mean(x)
    stops = (y == 0).float()
    bce = torch.nn.functional.binary_cross_entropy_with_logits(stop, stops)
    mse = torch.sum((1 - stops) * (mean - y) ** 2) / torch.clamp(torch.sum(1 - stops), min=1.0)
    return bce + command_weight * mse


def _loss(policy: Any, x: Any, y: Any, command_weight: float, chunk: int = 65536) -> float:
    import torch

    total = 0.0
    with torch.no_grad():
        for i in range(0, len(x), chunk):
            xb, yb = x[i : i + chunk], y[i : i + chunk]
            total += float(_batch_loss(policy, xb, yb, command_weight)) * len(xb)
    return total / max(len(x), 1)
