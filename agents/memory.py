"""A local policy with memory for every observation layout: padded hops, a window of the robot's own past, and a
command head that can stop exactly.

Three parts, each a function of one robot's own observations and commands so far (nothing else):

**One input for every layout** (``MemoryEncoder``). Observations of k = ``k_hops`` hops (``swarm_env.task``) are
padded to ``max_hops`` hops: the padded row has the layout of ``ObsLayout(max_hops)``, the hops a robot does not see
are zeros, and two masks say which gaps and which speeds are seen (a layout without speed messages passes
``speeds=False``: its speeds are zeros and masked out). So one network acts on k = 1 and k = 2 alike, and the
padding is symmetric (the same number of hops is missing on both sides), so the mirror of a padded row is the
padded row of the mirror. With a sensing range (the layout's ``seen`` flags) the masks are the robot's own, per row
and tick: a gap it does not see is masked out (and zeroed: the layout reads it as the range), and so is the speed
of a neighbour it does not see. Every gap-like column (the gaps, the past frames' gaps, the ``reach`` and ``tolerance``
features of ``agents.residual``) is divided by the mean of the gaps the robot sees now: the network sees the shape
of its neighbourhood, not its size (``gap_norm`` of ``agents.symmetric``).

**Memory: a fixed window** of the robot's past. The padded gaps and speeds it observed ``stride``, ``2 stride``,
... ``history * stride`` ticks ago, the command it holds (the one it sent at its last planning tick, a fraction of
tau) and the ticks since that planning tick. Before the window has filled (the first ticks of an episode, or of a
robot's live stretch) the missing frames are the first one seen. Past gaps are divided by today's mean gap, so their
difference to today's is the motion of the neighbourhood in gap units.

**An exact stop** (``StopOrMovePolicy``). The core reads a command of exactly 0 as "stop, plan again on the next
tick" (``replan_stopped``), and the score wants every robot at rest; a Gaussian head never sends an exact 0 (its
exploration noise turns every stop into a crawl: docs/training.md). So the action is drawn in two steps: stop
(the command is exactly 0) with probability ``sigmoid(s(o))``, else a Gaussian command ``N(mu(o), sigma)``
(clipped to [-1, 1] by the env). Its likelihood is a point mass at 0 plus a density elsewhere, the same measure for
every parameter, so PPO's probability ratio is well defined: ``log pi(0) = log sigmoid(s)``, ``log pi(a != 0) = log
sigmoid(-s) + log N(a; mu, sigma)``. The deterministic action stops where ``s > 0`` and sends ``mu`` elsewhere.
Mirror symmetry: ``s(o) = (g(o) + g(M o)) / 2`` is even and ``mu(o) = (f(o) - f(M o)) / 2`` odd (g and f the two
outputs of one MLP), so the policy is mirror-equivariant and an evenly spread ring gets ``mu = 0``. A categorical
head over fine command levels (0 among them) was tried first: fitted by cross-entropy it sent only -1, 0 or +1
(the most frequent levels win the argmax where neighbouring levels share the mass) and never reached G.

Idle rows (slots without a live robot) stay rows of zeros after encoding, masks included, so
``swarm_env.task.idle_rows`` with ``ObsLayout(max_hops)`` finds them, and so does the training buffer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

from swarm_env import task
from swarm_env.config import EnvConfig

MAX_HOPS = 4
"""The widest padded layout a memory policy may be built for."""
MAX_HISTORY = 16
"""The most past frames in the window."""
SINCE_CAP_TICKS = 50
"""The ticks-since-last-plan input is capped here (and divided by 10)."""


def validate_memory(spec: Any, source: str = "policy") -> dict[str, Any]:
    """The memory policy's description ``{"max_hops", "history", "stride", "features", "power"}`` checked and
    normalised (ValueError naming what is wrong): what a sidecar holds and the network is built from."""
    from swarm_env.agents.residual import validate_features

    if not isinstance(spec, Mapping):
        raise ValueError(f"{source}: the memory description must be an object, got {type(spec).__name__}")
    unknown = sorted(set(spec) - {"max_hops", "history", "stride", "features", "power", "rules", "stop_margin",
                                  "stop_gate", "feature_envelope"})
    if unknown:
        raise ValueError(f"{source}: unknown memory field(s) {unknown}; known: max_hops, history, stride, features, "
                         "power, rules, stop_margin, stop_gate, feature_envelope")

    def whole(name: str, lo: int, hi: int, default: int) -> int:
        v = spec.get(name, default)
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not lo <= v <= hi:
            raise ValueError(f"{source}: memory {name} must be a whole number in {lo}..{hi}, got {v!r}")
        return int(v)

    out: dict[str, Any] = {"max_hops": whole("max_hops", 1, MAX_HOPS, 2),
                           "history": whole("history", 0, MAX_HISTORY, 2), "stride": whole("stride", 1, 64, 5)}
    out["features"] = validate_features(spec.get("features", []), source)
    out["power"] = whole("power", 1, 3, 1)
    if spec.get("rules"):
        # a choice among scripted rules (agents.rule_choice): their commands are inputs, the action picks one
        from swarm_env.agents.rule_choice import validate_rules

        out["rules"] = validate_rules(spec["rules"], out["max_hops"], source)
        margin = spec.get("stop_margin", [0.0, 0.0])
        if (not isinstance(margin, list | tuple) or len(margin) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) and -20 <= v <= 20 for v in margin)):
            raise ValueError(f"{source}: memory stop_margin must be two numbers in [-20, 20] (added to the stop "
                             f"rule's logit of a moving and of a resting robot), got {margin!r}")
        out["stop_margin"] = [float(v) for v in margin]
        gate = spec.get("stop_gate")
        if gate is not None:
            out["stop_gate"] = validate_stop_gate(gate, out, source)
        envelope = spec.get("feature_envelope")
        if envelope is not None:
            out["feature_envelope"] = validate_feature_envelope(envelope, out["features"], source)
    elif "stop_margin" in spec or "stop_gate" in spec or "feature_envelope" in spec:
        raise ValueError(f"{source}: memory stop_margin, stop_gate and feature_envelope need rules (a choice among "
                         "rules)")
    return out


def validate_feature_envelope(envelope: Any, features: list[str], source: str) -> dict[str, list[float]]:
    """A feature envelope ``{feature: [low, high]}`` checked against the description's ``features``: bounds on each
    named feature's ratio to the feature ``ideal`` (``agents.rule_choice.RuleChoicePolicy`` clamps the network's
    input to them)."""
    if not isinstance(envelope, Mapping) or not envelope:
        raise ValueError(f"{source}: memory feature_envelope must map features to [low, high] bounds on their ratio "
                         f"to the feature 'ideal', e.g. {{'reach': [0.1, 0.8]}}, got {envelope!r}")
    if "ideal" not in features:
        raise ValueError(f"{source}: memory feature_envelope bounds ratios to the feature 'ideal': add it to the "
                         "features")
    out = {}
    for name, bounds in envelope.items():
        if name not in features or name == "ideal":
            raise ValueError(f"{source}: memory feature_envelope {name!r} is not one of the policy's features other "
                             f"than 'ideal' ({', '.join(f for f in features if f != 'ideal')})")
        if (not isinstance(bounds, list | tuple) or len(bounds) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in bounds)
                or not 0.0 <= bounds[0] <= bounds[1]):
            raise ValueError(f"{source}: memory feature_envelope {name!r} must be [low, high] with 0 <= low <= high, "
                             f"got {bounds!r}")
        out[name] = [float(bounds[0]), float(bounds[1])]
    return {name: out[name] for name in features if name in out}


def feature_envelope(configs: Any, features: list[str]) -> dict[str, list[float]]:
    """The envelope of ``configs`` (the configs a policy is trained on, as its side reads them): for each of
    ``features`` but ``ideal``, the least and the largest ratio of its value to the feature ``ideal`` over them
    (``validate_feature_envelope``)."""
    from swarm_env.agents.residual import feature_values

    if "ideal" not in features:
        raise ValueError("a feature envelope bounds ratios to the feature 'ideal': add it to the features")
    configs = list(configs)
    if not configs:
        raise ValueError("a feature envelope needs at least one config")
    i = features.index("ideal")
    ratios = np.stack([(v / v[i]).astype(np.float64) for v in (feature_values(c, features) for c in configs)])
    return {name: [float(ratios[:, j].min()), float(ratios[:, j].max())]
            for j, name in enumerate(features) if name != "ideal"}


STOP_GATES = {
    "estimate": "the robot's ideal-gap estimate (its first adaptive rule's average of the gaps it has seen)",
    "ideal": "the ideal gap of the config's robot count (the feature 'ideal')",
}
"""The references a stop gate compares a robot's own gaps with
(``agents.rule_choice.RuleChoicePolicy.stop_allowed``)."""


def validate_stop_gate(gate: Any, spec: Mapping[str, Any], source: str) -> dict[str, float]:
    """A stop gate ``{reference: share}`` checked against the validated memory description ``spec``: a robot may stop
    only where neither of its own gaps exceeds each reference gap of ``STOP_GATES`` by more than that share of the
    tolerance."""
    from swarm_env.agents.rule_choice import CONSENSUS, STOP

    if not isinstance(gate, Mapping) or not gate or set(gate) - set(STOP_GATES):
        raise ValueError(f"{source}: memory stop_gate must map one or more of {', '.join(STOP_GATES)} to a share of "
                         f"the tolerance, e.g. {{'estimate': 1.0, 'ideal': 0.5}}, got {gate!r}")
    out = {}
    for ref, share in gate.items():
        if isinstance(share, bool) or not isinstance(share, int | float) or not 0.0 <= share <= 10.0:
            raise ValueError(f"{source}: memory stop_gate {ref!r} must be a share of the tolerance in [0, 10], got "
                             f"{share!r}")
        out[ref] = float(share)
    names = [r["rule"] for r in spec["rules"]]
    if "tolerance" not in spec["features"] or STOP not in names:
        raise ValueError(f"{source}: memory stop_gate needs the feature 'tolerance' and a 'stop' rule")
    if "estimate" in out and all(n in (STOP, CONSENSUS) for n in names):
        raise ValueError(f"{source}: memory stop_gate 'estimate' needs an adaptive rule (whose ideal-gap estimate "
                         "it reads)")
    if "ideal" in out and "ideal" not in spec["features"]:
        raise ValueError(f"{source}: memory stop_gate 'ideal' needs the feature 'ideal'")
    return {ref: out[ref] for ref in STOP_GATES if ref in out}


def parse_stop_gate(text: str, source: str = "--stop-gate") -> dict[str, float]:
    """A stop gate written 'reference=share,...' (e.g. 'estimate=1,ideal=0.5'; '' for none) as a mapping, not yet
    checked against a memory description (``validate_stop_gate``)."""
    out: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        ref, eq, share = part.partition("=")
        try:
            if not eq or ref.strip() in out:
                raise ValueError
            out[ref.strip()] = float(share)
        except ValueError:
            raise ValueError(f"{source} {text!r}: write 'reference=share' pairs, comma-separated, each reference once "
                             f"(references: {', '.join(STOP_GATES)}), e.g. 'estimate=1,ideal=0.5'") from None
    return out


def to_command(action: np.ndarray, power: int) -> np.ndarray:
    """The command (a fraction of tau) of network actions in [-1, 1]: ``sign(a) * |a| ** power``. Odd, so the mirror
    symmetry holds, and 0 stays exactly 0 (the stop); ``power`` 2 gives the network ten times the resolution at a
    command of 0.01 tau, where the tolerances of a few hundredths of a gap are met."""
    a = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
    return a if power == 1 else (np.sign(a) * np.abs(a) ** power).astype(np.float32)


def from_command(command: np.ndarray, power: int) -> np.ndarray:
    """The network action of commands in [-1, 1] (the inverse of ``to_command``)."""
    c = np.clip(np.asarray(command, dtype=np.float32), -1.0, 1.0)
    return c if power == 1 else (np.sign(c) * np.abs(c) ** (1.0 / power)).astype(np.float32)


class MemoryLayout:
    """Column ranges of the encoded row of a memory description (``validate_memory``), and its mirror."""

    def __init__(self, spec: Mapping[str, Any]) -> None:
        self.spec = spec
        k = int(spec["max_hops"])
        self.padded = task.ObsLayout(k, 1, False, 1.0)
        self.n_gaps, self.n_speeds = 2 * k + 2, 2 * k + 1
        local = self.padded.local_dim
        self.gap_mask = slice(local, local + self.n_gaps)
        self.speed_mask = slice(self.gap_mask.stop, self.gap_mask.stop + self.n_speeds)
        n_feat = len(spec["features"])
        self.features = slice(self.speed_mask.stop, self.speed_mask.stop + n_feat)
        self.held = self.features.stop  # the command the robot holds, a fraction of tau
        self.since = self.held + 1  # ticks since its last planning tick / 10
        self.frame = self.n_gaps + self.n_speeds
        self.history = slice(self.since + 1, self.since + 1 + int(spec["history"]) * self.frame)
        self.rules = slice(self.history.stop, self.history.stop + len(spec.get("rules", [])))
        """The rules' commands (fractions of tau; ``agents.rule_choice``), if the description has rules."""
        self.estimate = self.rules.stop if spec.get("rules") else None
        """With rules: the first adaptive rule's estimate of the ideal gap (g-hat, an average over the robot's past),
        in gap units like the gaps."""
        self.dim = self.rules.stop + (1 if spec.get("rules") else 0)

    def gap_like(self) -> np.ndarray:
        """The columns divided by the neighbourhood's mean gap: the gaps, the past frames' gaps, gap-unit features."""
        cols = list(range(self.padded.gaps.start, self.padded.gaps.stop))
        feats = list(self.spec["features"])
        from swarm_env.agents.residual import GAP_FEATURES

        cols += [self.features.start + feats.index(f) for f in GAP_FEATURES if f in feats]
        if self.estimate is not None:
            cols.append(self.estimate)
        for h in range(int(self.spec["history"])):
            s = self.history.start + h * self.frame
            cols += list(range(s, s + self.n_gaps))
        return np.asarray(cols, dtype=np.int64)

    def mirror(self) -> tuple[np.ndarray, np.ndarray]:
        """(perm, sign) with ``row[..., perm] * sign`` the encoded row of the mirrored ring."""
        perm, sign = self.padded.mirror()
        parts = [perm.astype(np.int64)]
        signs = [sign]

        def rev(s: slice) -> np.ndarray:
            return np.arange(s.start, s.stop)[::-1]

        parts += [rev(self.gap_mask), rev(self.speed_mask), np.arange(self.features.start, self.features.stop),
                  np.array([self.held, self.since])]
        signs += [np.ones(self.n_gaps + self.n_speeds + (self.features.stop - self.features.start), np.float32),
                  np.array([-1.0, 1.0], np.float32)]
        for h in range(int(self.spec["history"])):
            s = self.history.start + h * self.frame
            parts += [np.arange(s, s + self.n_gaps)[::-1], np.arange(s + self.n_gaps, s + self.frame)[::-1]]
            signs += [np.ones(self.n_gaps, np.float32), -np.ones(self.n_speeds, np.float32)]
        # the rules' commands change sign with the mirror
        parts.append(np.arange(self.rules.start, self.rules.stop))
        signs.append(-np.ones(self.rules.stop - self.rules.start, np.float32))
        if self.estimate is not None:  # the estimate of the ideal gap is the same in the mirror
            parts.append(np.array([self.estimate]))
            signs.append(np.ones(1, np.float32))
        return np.concatenate(parts), np.concatenate(signs)


class MemoryEncoder:
    """The encoded rows (``MemoryLayout``) of one ``config``'s observations, with each row's window kept between
    calls. ``encode(rows, episode_start)`` is one tick: call it once per tick, then ``record(commands)`` with the
    commands sent on that tick (the held command is taken from them where the robot planned).

    Parameters
    ----------
    spec : mapping
        The memory description (``validate_memory``).
    config : EnvConfig
        The env whose observations are encoded: its ``k_hops`` (at most ``max_hops``) and its feature values.
    speeds : bool
        Whether the layout carries the neighbours' speed messages; False masks the speed columns out.
    """

    def __init__(self, spec: Mapping[str, Any], config: EnvConfig, speeds: bool = True) -> None:
        from swarm_env.agents.residual import feature_values

        self.spec = validate_memory(spec, "MemoryEncoder")
        if config.privileged_obs:
            raise ValueError("a memory policy acts on the local observation: build the env with privileged_obs=False")
        if config.action_type != "continuous":
            raise ValueError("a memory policy sends commands: build the env with action_type='continuous'")
        k, kmax = config.k_hops, self.spec["max_hops"]
        if k > kmax:
            raise ValueError(f"the env observes k_hops={k}, more than the policy's max_hops={kmax}: build the env with "
                             f"k_hops <= {kmax}, or train a policy with max_hops >= {k}")
        self.config = config
        self.layout = task.layout_for(config)
        self.out = MemoryLayout(self.spec)
        self.k, self.pad = k, kmax - k
        self.feature_values = feature_values(config, self.spec["features"])
        self.gap_mask = np.zeros(self.out.n_gaps, np.float32)
        self.gap_mask[self.pad: self.pad + 2 * k + 2] = 1.0
        self.speed_mask = np.zeros(self.out.n_speeds, np.float32)
        if speeds:
            self.speed_mask[self.pad: self.pad + 2 * k + 1] = 1.0
        self.speeds = bool(speeds)
        self.gap_like = self.out.gap_like()
        self.depth = int(self.spec["history"]) * int(self.spec["stride"])
        self.ring: np.ndarray | None = None  # (depth, M, frame): past padded frames, newest at self.head - 1
        self.head = 0
        self.filled: np.ndarray | None = None  # (M,) frames seen in the current live stretch
        self.held: np.ndarray | None = None
        self.since: np.ndarray | None = None
        self.last: np.ndarray | None = None  # the last encoded rows (record() reads their plans flag)
        self.bank = None
        if self.spec.get("rules"):
            from swarm_env.agents.rule_choice import RuleBank

            self.bank = RuleBank(self.spec["rules"], config)

    @property
    def dim(self) -> int:
        return self.out.dim

    def _masks(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gap mask (M, 2 max_hops + 2) and the speed mask (M, 2 max_hops + 1) of each row: the layout's, and
        with a sensing range the robot's ``seen`` flags (neighbour r_m's speed is seen with the gap whose far end it
        is)."""
        m = rows.shape[0]
        gap_mask = np.broadcast_to(self.gap_mask, (m, self.out.n_gaps))
        speed_mask = np.broadcast_to(self.speed_mask, (m, self.out.n_speeds))
        if not getattr(self.layout, "sensing", False):
            return gap_mask, speed_mask
        k, p = self.k, self.pad
        seen = rows[:, self.layout.seen] > 0.5  # (M, 2k + 2), aligned with the gaps
        g = np.zeros((m, self.out.n_gaps), np.float32)
        g[:, p: p + 2 * k + 2] = seen
        # speeds s = 0 .. 2k are of r_{s-k}: r_m (m > 0) ends gap k + m, r_m (m < 0) ends gap k + 1 + m; own: seen
        sp = np.ones((m, 2 * k + 1), bool)
        sp[:, k + 1:] = seen[:, k + 1: 2 * k + 1]
        sp[:, :k] = seen[:, 1: k + 1]
        v = np.zeros((m, self.out.n_speeds), np.float32)
        v[:, p: p + 2 * k + 1] = sp & (self.speed_mask[p: p + 2 * k + 1] > 0)
        return g, v

    def _pad(self, rows: np.ndarray, gap_mask: np.ndarray | None = None) -> np.ndarray:
        """(M, 6 max_hops + 4) padded local rows (gaps outside ``gap_mask`` zeroed)."""
        lay, p, k = self.layout, self.pad, self.k
        out = np.zeros((rows.shape[0], self.out.padded.local_dim), np.float32)
        out[:, p: p + 2 * k + 2] = rows[:, lay.gaps]
        if gap_mask is not None:
            out[:, : self.out.n_gaps] *= gap_mask
        s = self.out.padded.speeds.start
        if self.speeds:
            out[:, s + p: s + p + 2 * k + 1] = rows[:, lay.speeds]
        s = self.out.padded.neighbour_live.start
        out[:, s + p: s + p + 2 * k] = rows[:, lay.neighbour_live]
        out[:, self.out.padded.plans] = rows[:, lay.plans]
        return out

    def _restart(self, m: int) -> None:
        self.ring = np.zeros((max(self.depth, 1), m, self.out.frame), np.float32)
        self.head = 0
        self.filled = np.zeros(m, np.int64)
        self.held = np.zeros(m, np.float32)
        self.since = np.zeros(m, np.float32)

    def encode(self, rows: np.ndarray, episode_start: Any = None, select: np.ndarray | None = None) -> np.ndarray:
        """(M, dim) float32 encoded rows of observation rows ``rows`` (M, obs_dim), one tick of every row's window
        (``episode_start``: rows whose episode starts, their window restarts; ``select``: only these rows take the
        tick, the others' windows are left as they are and their rows are encoded from them unchanged)."""
        rows = np.asarray(rows, dtype=np.float32)
        if rows.ndim != 2 or rows.shape[1] != self.layout.dim:
            raise ValueError(f"MemoryEncoder: observation rows must be (M, {self.layout.dim}), got {rows.shape}")
        m = rows.shape[0]
        if self.ring is None or self.ring.shape[1] != m:
            if select is not None:
                raise ValueError(f"MemoryEncoder.encode: select needs the encoder's {m} rows from an earlier call")
            self._restart(m)
        idle = task.idle_rows(rows, self.layout)
        start = np.zeros(m, bool) if episode_start is None else np.broadcast_to(np.asarray(episode_start, bool), (m,))
        take = np.ones(m, bool) if select is None else np.asarray(select, bool)
        gap_mask, speed_mask = self._masks(rows)
        padded = self._pad(rows, gap_mask)
        frame = np.concatenate([padded[:, self.out.padded.gaps], padded[:, self.out.padded.speeds]], axis=1)
        # a new episode, or a robot that is not live (its next live stretch starts afresh), forgets its window
        fresh = take & (start | idle)
        self.filled[fresh] = 0
        self.held[fresh] = 0.0
        self.since[fresh] = 0.0
        out = np.zeros((m, self.out.dim), np.float32)
        out[:, : self.out.padded.local_dim] = padded
        out[:, self.out.gap_mask] = gap_mask
        out[:, self.out.speed_mask] = speed_mask
        out[:, self.out.features] = self.feature_values
        live_take = take & ~idle
        self.since[live_take] = np.minimum(self.since[live_take] + 1.0, SINCE_CAP_TICKS)
        out[:, self.out.held] = self.held
        out[:, self.out.since] = self.since / 10.0
        stride, hist = int(self.spec["stride"]), int(self.spec["history"])
        for h in range(1, hist + 1):
            back = h * stride  # this many ticks ago: ring[head - back] if the stretch has that many frames
            have = self.filled >= back
            past = self.ring[(self.head - back) % self.depth]
            # frames before the stretch began: the first frame of the stretch (or this one, on its first tick)
            first = self.ring[(self.head - np.maximum(self.filled, 1)) % self.depth, np.arange(m)]
            first = np.where((self.filled > 0)[:, None], first, frame)
            s = self.out.history.start + (h - 1) * self.out.frame
            out[:, s: s + self.out.frame] = np.where(have[:, None], past, first)
        # gap-like columns over the mean of the gaps seen now: the neighbourhood's shape, not its size
        mean = (padded[:, self.out.padded.gaps] * gap_mask).sum(1) / np.maximum(gap_mask.sum(1), 1.0)
        scale = np.where(mean > 0, 1.0 / np.maximum(mean, 1e-12), 0.0).astype(np.float32)
        out[:, self.gap_like] *= scale[:, None]
        if self.bank is not None:  # one tick of every rule, on the rows that take it
            out[:, self.out.rules] = self.bank.commands(rows, start, None if select is None else take)
            out[:, self.out.estimate] = self.bank.ideal_gap_rad() / task.GAP_SCALE_RAD * scale
        out[idle] = 0.0
        # the tick enters the window of the rows that take it
        if self.depth:
            if select is None:
                self.ring[self.head % self.depth] = frame
                self.head = (self.head + 1) % self.depth
            else:
                # rows outside select keep their window: their slot at head is rewritten with their newest frame
                # only where they take the tick; a partial tick is a restart (the caller's reset rows), whose
                # window is empty, so their single frame is placed as the newest one
                newest = (self.head - 1) % self.depth
                self.ring[newest, take] = frame[take]
        self.filled[live_take] += 1 if select is None else 0
        self.filled[take & ~idle & (self.filled == 0)] = 1
        self.last = out
        return out

    def record(self, commands: np.ndarray) -> None:
        """The commands (M,) (fractions of tau) sent on the tick of the last ``encode``: robots that planned on it
        now hold theirs, and their ticks-since-plan restart."""
        if self.last is None:
            raise ValueError("MemoryEncoder.record: encode() the tick's rows first")
        cmd = np.asarray(commands, dtype=np.float32).reshape(-1)
        plans = self.last[:, self.out.padded.plans] > 0.5
        self.held[plans] = np.clip(cmd[plans], -1.0, 1.0)
        self.since[plans] = 0.0
        if self.bank is not None:  # the rules hold what was sent
            self.bank.record(cmd, plans)


def register_mirror(module: torch.nn.Module, lay: MemoryLayout, gap_scale: float) -> None:
    """Give a policy over encoded rows its mirror (``mirror_perm``, ``mirror_sign``: the mirrored row is
    ``row[perm] * sign``) and its input scale (``gap_scale`` on the gap-like columns, 1 elsewhere), as buffers that
    follow the module's device and are not saved (they are functions of the memory description)."""
    perm, sign = lay.mirror()
    scale = np.ones(lay.dim, np.float32)
    scale[lay.gap_like()] = gap_scale
    module.register_buffer("mirror_perm", torch.as_tensor(perm), persistent=False)
    module.register_buffer("mirror_sign", torch.as_tensor(sign), persistent=False)
    module.register_buffer("input_scale", torch.as_tensor(scale), persistent=False)


class StopOrMovePolicy(ActorCriticPolicy):
    """SB3's MLP actor-critic over encoded rows (``MemoryLayout``) whose action is a stop or a Gaussian command,
    mirror-equivariant (module docstring). The action space is ``Box(-1, 1, (1,))``; an action of exactly 0 is the
    stop."""

    SWITCHING = False
    MEMORY = True

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, *args: Any,
                 memory: Mapping[str, Any] | None = None, gap_scale: float = 1.0, **kwargs: Any) -> None:
        memory = validate_memory(memory or {}, "StopOrMovePolicy")
        lay = MemoryLayout(memory)
        if int(np.prod(observation_space.shape)) != lay.dim:
            raise ValueError(f"StopOrMovePolicy: the encoded rows of this memory description have {lay.dim} "
                             f"columns, the observation space {observation_space.shape}")
        if not isinstance(action_space, spaces.Box) or action_space.shape != (1,):
            raise ValueError(f"StopOrMovePolicy sends one command: it needs the action space Box(-1, 1, (1,)), got "
                             f"{action_space}")
        super().__init__(observation_space, action_space, *args, **kwargs)
        if not self.share_features_extractor:
            raise ValueError("StopOrMovePolicy needs share_features_extractor=True (the default)")
        self.memory = memory
        self.gap_scale = float(gap_scale)
        # two outputs: the stop logit g and the command f (SB3 built a one-output head for its Gaussian)
        self.action_net = torch.nn.Linear(self.mlp_extractor.latent_dim_pi, 2)
        with torch.no_grad():
            self.action_net.weight.mul_(0.01)
            self.action_net.bias.zero_()
        self.optimizer = self.optimizer_class(self.parameters(), lr=self.optimizer.param_groups[0]["lr"],
                                              **self.optimizer_kwargs)
        register_mirror(self, lay, gap_scale)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "memory": dict(self.memory), "gap_scale": self.gap_scale}

    def _both(self, obs: torch.Tensor) -> torch.Tensor:
        obs = obs.float() * self.input_scale
        return torch.cat([obs, obs[..., self.mirror_perm] * self.mirror_sign], dim=0)

    def _heads(self, latent_pi: torch.Tensor, m: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(stop logit (M,), even; command mean (M,), odd) from the hidden layer of the rows and their mirrors."""
        out = self.action_net(latent_pi)
        return 0.5 * (out[:m, 0] + out[m:, 0]), 0.5 * (out[:m, 1] - out[m:, 1])

    def stop_and_mean(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The stop logit (M,) and the command mean (M,) of observation rows ``obs`` (M, dim)."""
        latent_pi = self.mlp_extractor.forward_actor(self.extract_features(self._both(obs)))
        return self._heads(latent_pi, obs.shape[0])

    def _all(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        m = obs.shape[0]
        latent_pi, latent_vf = self.mlp_extractor(self.extract_features(self._both(obs)))
        value = self.value_net(latent_vf)
        stop, mean = self._heads(latent_pi, m)
        return stop, mean, 0.5 * (value[:m] + value[m:])

    def _log_prob(self, stop: torch.Tensor, mean: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        a = actions.reshape(-1).float()
        std = self.log_std.exp().reshape(())
        gauss = -0.5 * ((a - mean) / std) ** 2 - torch.log(std) - 0.5 * math.log(2 * math.pi)
        move = torch.nn.functional.logsigmoid(-stop) + gauss
        return torch.where(a == 0.0, torch.nn.functional.logsigmoid(stop), move)

    def _sample(self, stop: torch.Tensor, mean: torch.Tensor, deterministic: bool) -> torch.Tensor:
        if deterministic:
            return torch.where(stop > 0, torch.zeros_like(mean), mean)
        stops = torch.rand_like(mean) < torch.sigmoid(stop)
        move = mean + self.log_std.exp().reshape(()) * torch.randn_like(mean)
        # a drawn move of exactly 0 would read as a stop: it has probability 0, but keep it a move
        move = torch.where(move == 0.0, torch.full_like(move, 1e-12), move)
        return torch.where(stops, torch.zeros_like(mean), move)

    def forward(self, obs: torch.Tensor, deterministic: bool = False):
        stop, mean, values = self._all(obs)
        actions = self._sample(stop, mean, deterministic)
        return actions.reshape(-1, 1), values, self._log_prob(stop, mean, actions)

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor):
        stop, mean, values = self._all(obs)
        p = torch.sigmoid(stop)
        std = self.log_std.exp().reshape(())
        bernoulli = -(p * torch.nn.functional.logsigmoid(stop) + (1 - p) * torch.nn.functional.logsigmoid(-stop))
        gauss = 0.5 * math.log(2 * math.pi * math.e) + torch.log(std)
        return values, self._log_prob(stop, mean, actions), bernoulli + (1 - p) * gauss

    def get_distribution(self, obs: torch.Tensor):
        raise NotImplementedError("StopOrMovePolicy has no SB3 distribution object: use forward, evaluate_actions or "
                                  "predict")

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        stop, mean = self.stop_and_mean(observation)
        return self._sample(stop, mean, deterministic).reshape(-1, 1)

    def predict_values(self, obs: torch.Tensor) -> torch.Tensor:
        m = obs.shape[0]
        value = self.value_net(self.mlp_extractor.forward_critic(self.extract_features(self._both(obs))))
        return 0.5 * (value[:m] + value[m:])


class MemoryInputs:
    """A memory policy network behind ``predict`` for one ``config``: encodes each tick's observation rows with
    the robot's window, and sends the command (training evaluates its network this way,
    ``LearnedPolicy`` acts with a checkpoint this way). ``net_input`` then ``sent`` once per tick, in that order."""

    def __init__(self, policy: Any, config: EnvConfig, speeds: bool = True) -> None:
        self.policy = policy
        self.encoder = MemoryEncoder(policy.memory, config, speeds)
        self.layout = task.layout_for(config)
        self.choice_counts: np.ndarray | None = None
        """With a rule choice: set it to zeros (K,) to count, per rule, the live robot-ticks that chose it."""

    def net_input(self, rows: np.ndarray, episode_start: Any = None) -> np.ndarray:
        start = None if episode_start is None else np.asarray(episode_start).reshape(-1)
        return self.encoder.encode(rows, start)

    def sent(self, net_in: np.ndarray, act: np.ndarray) -> np.ndarray:
        """The commands (M,) sent (``to_command`` of the actions, or the chosen rule's command), 0 on idle rows (the
        window records them)."""
        if getattr(self.policy, "CHOICE", False):
            from swarm_env.agents.rule_choice import chosen

            cmd = chosen(net_in, act, self.encoder.out.rules)
            if self.choice_counts is not None:
                live = ~task.idle_rows(net_in, self.encoder.out.padded)
                np.add.at(self.choice_counts, np.asarray(act, dtype=np.int64).reshape(-1)[live], 1)
        else:
            cmd = to_command(np.asarray(act, dtype=np.float32).reshape(-1), int(self.encoder.spec["power"]))
        cmd = np.where(task.idle_rows(net_in, self.encoder.out.padded), np.float32(0.0), cmd)
        self.encoder.record(cmd)
        return cmd

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        lead = obs.shape[:-1]
        rows = self.net_input(obs.reshape(-1, obs.shape[-1]), episode_start)
        with torch.no_grad():
            act = self.policy._predict(torch.as_tensor(rows), deterministic=deterministic).numpy()
        return self.sent(rows, act).reshape(*lead, 1), state
