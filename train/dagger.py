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
from swarm_env.train.distill import check_rounds, check_teachers, seeded_rounds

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

    check_rounds(rounds, ticks, epochs)
    if getattr(venv, "memory", None) is None or not getattr(policy, "MEMORY", False):
        raise ValueError("distill_memory needs a memory policy and SwarmVecEnv(memory=...)")
    check_teachers(teachers, venv)
    lay = venv.net_layout
    power = int(venv.memory["power"])
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    opt = torch.optim.Adam([*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()], lr=lr)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    summaries = []
    for r, obs in seeded_rounds(venv, seed, rounds):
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


GOAL_STOP = "goal_stop:"
"""Prefix of the privileged stop teacher of a rule-choice policy: ``goal_stop:<rule>`` labels the stop rule where the
environment is in G(delta) (every gap within tolerance, as the core's metrics say) and ``<rule>`` elsewhere."""


def choice_teachers(teachers: Sequence[str], rules: Sequence[str]) -> list[tuple[int, int]]:
    """Per group, (the rule index labelled out of G, the index labelled in G) of each teacher: a rule's name (the
    same rule everywhere) or ``goal_stop:<rule>`` (the stop rule in G). ValueError for a name that is neither."""
    from swarm_env.agents.rule_choice import STOP

    out = []
    for t in teachers:
        name = t[len(GOAL_STOP):] if t.startswith(GOAL_STOP) else t
        if name not in rules:
            raise ValueError(f"teacher {t!r}: a rule-choice policy is taught by one of its rules {list(rules)} or by "
                             f"'{GOAL_STOP}<rule>' (the stop rule where the ring is in G)")
        if t.startswith(GOAL_STOP) and STOP not in rules:
            raise ValueError(f"teacher {t!r} needs the rule {STOP!r} among the policy's rules")
        out.append((list(rules).index(name), list(rules).index(STOP) if t.startswith(GOAL_STOP) else
                    list(rules).index(name)))
    return out


def distill_choice(
    policy: Any, venv: Any, teachers: Sequence[str], *, rounds: int, ticks: int, epochs: int, lr: float,
    batch_size: int, seed: int, set_labels: bool = True, log: Callable[[str], None] = print,
) -> list[dict[str, float]]:
    """DAgger onto a rule-choice policy (``agents.rule_choice.RuleChoicePolicy``) on ``venv``
    (``SwarmVecEnv(memory=...)`` with rules): each group's teacher (``choice_teachers``) labels, at the planning ticks
    of live robots, the rule to send on the state the student reached (the stop only for a robot that sees both of
    its own gaps, and only where the policy's stop gate allows it: ``RuleChoicePolicy.stop_allowed``); round 0 drives
    with the labels, later rounds with the student's deterministic choice. After each round the logits are fitted
    to every round's labels (Adam, seeded minibatches) by -log P(the student sends the labelled rule's command):
    every rule whose command on that row equals the labelled one counts as the label (where the heavy-ball rule
    stops in its dead band, it and the stop rule are the same choice). Returns one summary per round (rows, the loss
    before and after the fit, how often the student's choice sends the label's command on the rows of all rounds and
    on its own states, and per rule the share of rows where it sends the label's command). ``set_labels`` False:
    only the labelled rule itself counts (plain cross-entropy)."""
    import torch

    from swarm_env.agents.rule_choice import STOP

    check_rounds(rounds, ticks, epochs)
    if getattr(venv, "rules", None) is None or not getattr(policy, "CHOICE", False):
        raise ValueError("distill_choice needs a rule-choice policy and SwarmVecEnv(memory=...) with rules")
    check_teachers(teachers, venv)
    names = [r["name"] for r in venv.memory["rules"]]
    pairs = choice_teachers(teachers, names)
    lay = venv.net_layout
    hops = int(venv.memory["max_hops"])
    own_gaps = np.array([hops, hops + 1]) + venv.encoders[0].out.gap_mask.start  # the masks of its own two gaps
    stop = names.index(STOP) if STOP in names else None
    rng = np.random.default_rng(np.random.SeedSequence([seed, 13]))
    opt = torch.optim.Adam([*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()], lr=lr)
    out_g = np.concatenate([np.full(core.B * core.N, pairs[g][0]) for g, core in enumerate(venv.cores)])
    in_g = np.concatenate([np.full(core.B * core.N, pairs[g][1]) for g, core in enumerate(venv.cores)])
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    summaries = []

    def set_loss(logits: Any, ok: Any) -> Any:
        """-log P(the student sends the teacher's command): every rule whose command is the labelled rule's counts."""
        return torch.logsumexp(logits, -1) - torch.logsumexp(logits.masked_fill(~ok, -torch.inf), -1)

    def fit_loss(x: Any, y: Any) -> float:
        with torch.no_grad():
            return float(sum(set_loss(policy.logits(x[i:i + 65536]), y[i:i + 65536]).sum()
                             for i in range(0, len(x), 65536)) / max(len(x), 1))

    def same(rows: np.ndarray, label: np.ndarray) -> np.ndarray:
        """(M, K) the rules whose command on each row is the labelled rule's (a stop and a rule that stops agree)."""
        if not set_labels:
            return np.arange(len(names))[None, :] == label[:, None]
        cmds = rows[:, venv.rules]
        return np.abs(cmds - cmds[np.arange(len(rows)), label][:, None]) <= 1e-6

    for r, obs in seeded_rounds(venv, seed, rounds):
        agree, count = 0, 0
        for _ in range(ticks):
            goal = np.concatenate([np.repeat(core.metrics.goal, core.N) for core in venv.cores])
            # a robot that does not see both of its own gaps (a sensing range) is not told to stop: nothing it sees
            # can say that the ring is in G
            label = np.where(goal & (obs[:, own_gaps] > 0.5).all(axis=1), in_g, out_g)
            if stop is not None:  # where the policy's stop gate forbids the stop, the label is the group's rule
                with torch.no_grad():
                    allowed = policy.stop_allowed(torch.as_tensor(obs)).numpy().reshape(-1)
                label = np.where((label == stop) & ~allowed, out_g, label)
            keep = (obs[:, lay.plans] > 0.5) & ~task.idle_rows(obs, lay)
            if r == 0:
                act = label
            else:
                with torch.no_grad():
                    act = policy._predict(torch.as_tensor(obs), deterministic=True).numpy().reshape(-1)
                agree += int(same(obs, label)[np.arange(len(obs)), act][keep].sum())
                count += int(keep.sum())
            xs.append(obs[keep].copy())
            ys.append(same(obs[keep], label[keep]))
            obs, _, _, _ = venv.step(act.astype(np.int64))
        x = torch.as_tensor(np.concatenate(xs))
        y = torch.as_tensor(np.concatenate(ys))
        before = fit_loss(x, y)
        for _ in range(epochs):
            order = rng.permutation(len(x))
            for i in range(0, len(x), batch_size):
                idx = torch.as_tensor(order[i: i + batch_size])
                loss = set_loss(policy.logits(x[idx]), y[idx]).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        after = fit_loss(x, y)
        with torch.no_grad():
            pick = torch.cat([policy.logits(x[i:i + 65536]).argmax(-1) for i in range(0, len(x), 65536)])
        summary = {"round": r, "rows": int(len(x)), "loss_before": before, "loss_after": after,
                   "choice_agrees": float(y[torch.arange(len(y)), pick].float().mean()),
                   "label_shares": [float(y[:, j].float().mean()) for j in range(len(names))],
                   "agrees_on_its_states": agree / count if count else float("nan")}
        summaries.append(summary)
        log(f"DAgger round {r}: {len(x):,d} rows (rows each rule would get right: "
            f"{[round(v, 3) for v in summary['label_shares']]} of {names}), loss {before:.4f} -> {after:.4f}, the "
            f"student's choice sends the label's command in {summary['choice_agrees']:.1%} of the rows"
            + (f", {summary['agrees_on_its_states']:.1%} on its own states" if count else ""))
    return summaries
