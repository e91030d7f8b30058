"""Adaptive classical rules: consensus that adapts to the ring it observes, trims liars, and cancels a sensor bias.

Four local rules, batched over the (M, obs_dim) rows like :mod:`swarm_env.baselines.consensus`, each reading only
the robot's own observation (``swarm_env.task.ObsLayout``) and the public view of the config (its k_hops, tick,
nominal planning periods, nominal robot count and tau). They run on any layout, k_hops = 1 included, with or
without a sensing range and with or without lost messages:

- :class:`AdaptiveHeavyBall` (``adaptive_heavyball``): heavy-ball momentum whose coefficient follows the ring's
  spectrum, estimated online from the gaps the robot sees;
- :class:`WMSR` (``wmsr``): the weighted-mean-subsequence-reduced update, which discards the F largest and the F
  smallest of the neighbours' values relative to the robot's own before averaging, for positions and for the
  broadcast speeds, and leaves out nearest neighbours caught lying about their speed or pressed against a robot;
- :class:`BiasFilter` (``bias_filter``): an estimate of a constant sensor bias from the persistent motion it causes,
  subtracted from what the robot perceives;
- :class:`RestingHeavyBall` (``heavyball_rest``): the heavy-ball rule that comes to rest wherever its own two gaps
  are within the tolerance of the ideal gap it expects (``rest_allowed``, the test the learned rule choice's stop
  gate applies too).

Parameters tuned on each v3 track's train split (``python -m studies.tune_baselines``) are in ``tuned/v3.json``,
read with ``tuned=<track>``; ``tuned_rule`` is the one of them that scored highest on a track after tuning, registered
as ``adaptive_tuned_<track>``.

What every rule shares (one kernel, ``_kernel``), per robot and tick:

1. **Gaps, seen or not.** With a sensing range a gap whose far end is out of range reads as the range itself with
   its ``seen`` flag 0: it is not a measurement but a lower bound, so the rule replaces it by
   max(reading, g-hat), g-hat being the robot's estimate of the ideal gap (below). A speed of a neighbour not seen
   is left out of every mean.
2. **Ideal gap g-hat.** An exponential average (``estimate_rate`` per tick) of the mean of the 2k + 2 gaps in view
   (W-MSR: their mean with the F largest and F smallest left out), started from the first observation; n-hat =
   2 pi / g-hat estimates the ring's size. A drawn, hidden robot count is estimated like any other.
3. **Target.** The positions of the neighbours r_-w .. r_w (w = ``window`` hops, up to k + 1: the outermost gap on
   each side is relayed by the neighbour) from the gaps, and the offset x of the target from the robot: the mean
   of the w midpoints (``AdaptiveHeavyBall``, ``BiasFilter``), or W-MSR's trimmed mean.
4. **Period.** The robot measures its own planning period between its planning ticks while it moves (as
   ``ConsensusPolicy(learn_period=True)``), starting from kappa_min + period_mix (kappa_max - kappa_min); a drawn,
   hidden period is measured like a jittered one.
5. **Command** at a planning tick, with T the measured period, v-bar the mean broadcast speed of the seen
   neighbours within min(w, k) hops and v the robot's own speed::

       u = gain * x / T + feedforward * v-bar + beta * v      (0 if |x| < deadband * g-hat)

   clipped to [-tau, tau] and encoded as a fraction of tau; beta is the rule's momentum.

State per row slot (reset where ``episode_start`` is True and where a slot was idle on the previous call): the
measured period, the ticks since the last planning tick, the last command, g-hat, the bias estimate and the
momentum last used. A row's state depends on its own observations only, so results do not depend on how episodes
are batched.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from importlib import resources
from typing import Any, ClassVar

import numba
import numpy as np

from swarm_env import checks, task
from swarm_env.config import EnvConfig
from swarm_env.task import GAP_SCALE_RAD

__all__ = [
    "WMSR",
    "AdaptiveHeavyBall",
    "AdaptiveState",
    "BiasFilter",
    "BiasFilterParams",
    "HeavyBallParams",
    "RestingHeavyBall",
    "RestingHeavyBallParams",
    "WMSRParams",
    "REST_GATE",
    "critical_momentum",
    "load_tuned_adaptive",
    "rest_allowed",
    "tuned_rule",
]

TUNED_PACKAGE = "swarm_env.baselines.tuned"
TUNED_FILE = "v3.json"
"""The tuned-parameter file of the adaptive rules: ``{"rules": {rule: {"tracks": {track: {"params": ...}}}}}``."""


@dataclass(frozen=True)
class _Params:
    """Parameters of an adaptive rule: every field a finite number in its range (``RANGES``), whole numbers for
    ``INTS``; ``validate`` raises ValueError naming the one that is not."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {}
    INTS: ClassVar[tuple[str, ...]] = ("window",)
    RULE: ClassVar[str] = ""

    def validate(self, k_hops: int | None = None) -> _Params:
        """This, checked: every field finite and in its range, whole numbers whole, ``window`` <= k_hops + 1."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"{self.RULE} parameter {f.name} must be a number, got {v!r}")
            lo, hi = self.RANGES[f.name]
            if not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"{self.RULE} parameter {f.name} must be a finite number in [{lo:g}, {hi:g}], "
                                 f"got {v!r}")
            if f.name in self.INTS and int(v) != v:
                raise ValueError(f"{self.RULE} parameter {f.name} must be a whole number, got {v!r}")
        if k_hops is not None and self.window > k_hops + 1:
            raise ValueError(f"{self.RULE}: window = {self.window} hops, but the observation holds k_hops + 1 = "
                             f"{k_hops + 1} on each side; lower window or raise the config's k_hops")
        return self

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "parameters") -> _Params:
        """Parameters from a mapping that names every field exactly once; ValueError otherwise, naming ``where``."""
        checks.exact_keys(d, {f.name for f in fields(cls)}, where, f"{cls.RULE} parameters")
        try:
            return cls(**d).validate()
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None

    def to_dict(self) -> dict[str, Any]:
        """As plain JSON data."""
        return asdict(self)

    def kernel_args(self) -> dict[str, float]:
        """The shared kernel's switches for this rule (every idea the rule does not have: off)."""
        raise NotImplementedError


_COMMON_RANGES = {
    "window": (1, 257), "gain": (1e-6, 100.0), "feedforward": (0.0, 2.0), "estimate_rate": (1e-6, 1.0),
    "period_mix": (0.0, 1.0), "deadband": (0.0, 10.0),
}


@dataclass(frozen=True)
class HeavyBallParams(_Params):
    """Parameters of :class:`AdaptiveHeavyBall`."""

    RULE: ClassVar[str] = "adaptive_heavyball"
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {**_COMMON_RANGES, "momentum_scale": (0.0, 2.0),
                                                        "momentum_max": (0.0, 0.99)}

    window: int = 2
    """Hops on each side averaged over, 1 .. k_hops + 1."""
    gain: float = 1.0
    """Fraction of the offset to the target covered per planning period, > 0."""
    momentum_scale: float = 1.0
    """Share of the critically damped momentum (``critical_momentum``) used, in [0, 2]."""
    momentum_max: float = 0.9
    """Largest momentum used, in [0, 0.99]."""
    feedforward: float = 0.0
    """Weight of the neighbours' mean broadcast speed, in [0, 2]."""
    estimate_rate: float = 0.05
    """Weight per tick of a new local mean gap in the ideal-gap estimate g-hat, in (0, 1]."""
    period_mix: float = 0.0
    """The period assumed before one is measured: kappa_min + period_mix (kappa_max - kappa_min) ticks."""
    deadband: float = 0.01
    """Stop when the target is nearer than this many g-hat, >= 0 (a robot at rest replans every tick)."""

    def kernel_args(self) -> dict[str, float]:
        return {"beta_scale": self.momentum_scale, "beta_fixed": self.momentum_max, "trim": 0, "bias_rate": 0.0,
                "bias_gate": 0.0, "distrust": 0.0, "glue": 0.0}


REST_GATE: dict[str, float] = {"estimate": 1.0, "ideal": 0.75}
"""The shares of the tolerance delta of ``RestingHeavyBall``'s rest test: over the robot's ideal-gap estimate g-hat,
and over the ideal gap 2 pi / n of the config's (nominal) robot count."""


@dataclass(frozen=True)
class RestingHeavyBallParams(HeavyBallParams):
    """Parameters of :class:`RestingHeavyBall`: the heavy-ball rule's, and the shares of the tolerance delta of its
    rest test (``rest_allowed``)."""

    RULE: ClassVar[str] = "heavyball_rest"
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {**HeavyBallParams.RANGES, "estimate_share": (0.0, 10.0),
                                                        "ideal_share": (0.0, 10.0)}

    estimate_share: float = REST_GATE["estimate"]
    """Share of delta a robot's own gap may exceed its ideal-gap estimate g-hat by, where it rests, in [0, 10]."""
    ideal_share: float = REST_GATE["ideal"]
    """Share of delta a robot's own gap may exceed the ideal gap 2 pi / n of the nominal count by, in [0, 10]."""


@dataclass(frozen=True)
class WMSRParams(_Params):
    """Parameters of :class:`WMSR`."""

    RULE: ClassVar[str] = "wmsr"
    INTS: ClassVar[tuple[str, ...]] = ("window", "trim")
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {**_COMMON_RANGES, "trim": (0, 257),
                                                        "momentum": (0.0, 0.99), "distrust": (0.0, 2.0),
                                                        "glue": (0.0, 1.0)}

    window: int = 2
    """Hops on each side whose values are trimmed and averaged, 1 .. k_hops + 1."""
    trim: int = 1
    """F: how many of the largest values above the robot's own, and of the smallest below it, are discarded,
    0 .. window."""
    gain: float = 1.0
    """Fraction of the offset to the trimmed target covered per planning period, > 0."""
    momentum: float = 0.0
    """Heavy-ball coefficient on the robot's own speed, in [0, 0.99]."""
    feedforward: float = 0.0
    """Weight of the neighbours' trimmed mean broadcast speed, in [0, 2]."""
    distrust: float = 0.0
    """Leave out a nearest neighbour whose gap to the robot changes, on average, more than this many tau away
    from what the two broadcast speeds say, in [0, 2] (0: trust every neighbour)."""
    glue: float = 0.0
    """Count once a nearest neighbour that stays within this many g-hat of the robot or of its own next
    neighbour, in [0, 1] (0: off)."""
    estimate_rate: float = 0.05
    """Weight per tick of a new trimmed local mean gap in the ideal-gap estimate g-hat, in (0, 1]."""
    period_mix: float = 0.0
    """The period assumed before one is measured: kappa_min + period_mix (kappa_max - kappa_min) ticks."""
    deadband: float = 0.01
    """Stop when the target is nearer than this many g-hat, >= 0 (a robot at rest replans every tick)."""

    def validate(self, k_hops: int | None = None) -> WMSRParams:
        super().validate(k_hops)
        if self.trim > self.window:
            raise ValueError(f"wmsr: trim = {self.trim} discards more values on a side than the window of "
                             f"{self.window} hops holds; lower trim or widen the window")
        return self

    def kernel_args(self) -> dict[str, float]:
        return {"beta_scale": -1.0, "beta_fixed": self.momentum, "trim": int(self.trim), "bias_rate": 0.0,
                "bias_gate": 0.0, "distrust": self.distrust, "glue": self.glue}


@dataclass(frozen=True)
class BiasFilterParams(_Params):
    """Parameters of :class:`BiasFilter`."""

    RULE: ClassVar[str] = "bias_filter"
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {**_COMMON_RANGES, "momentum": (0.0, 0.99),
                                                        "bias_rate": (0.0, 10.0), "bias_gate": (0.0, 10.0)}

    window: int = 2
    """Hops on each side averaged over, 1 .. k_hops + 1."""
    gain: float = 1.0
    """Fraction of the offset to the target covered per planning period, > 0."""
    momentum: float = 0.0
    """Heavy-ball coefficient on the robot's own speed, in [0, 0.99]."""
    feedforward: float = 0.0
    """Weight of the neighbours' mean broadcast speed, in [0, 2]."""
    bias_rate: float = 0.1
    """Gain of the bias estimate per planning period: the estimate moves by bias_rate x (the neighbourhood's common
    speed x T / gain), >= 0 (0: no filter). The common speed is the one of the robot's and its seen neighbours'
    speeds nearest 0 when they all have one sign, else 0."""
    bias_gate: float = 1.0
    """The estimate moves only while the corrected target is within this many g-hat, >= 0."""
    estimate_rate: float = 0.05
    """Weight per tick of a new local mean gap in the ideal-gap estimate g-hat, in (0, 1]."""
    period_mix: float = 0.0
    """The period assumed before one is measured: kappa_min + period_mix (kappa_max - kappa_min) ticks."""
    deadband: float = 0.01
    """Stop when the target is nearer than this many g-hat, >= 0 (a robot at rest replans every tick)."""

    def kernel_args(self) -> dict[str, float]:
        return {"beta_scale": -1.0, "beta_fixed": self.momentum, "trim": 0, "bias_rate": self.bias_rate,
                "bias_gate": self.bias_gate, "distrust": 0.0, "glue": 0.0}


def critical_momentum(n: float | np.ndarray, window: int, gain: float = 1.0) -> float | np.ndarray:
    """The heavy-ball coefficient that damps the slowest mode of a ring of n robots critically.

    Averaging the w nearest neighbours on each side, mode j of the ring decays by ``gain * mu_j`` per period with
    mu_j = 1 - (1/w) sum_{m=1..w} cos(2 pi j m / n); with momentum beta the slowest mode (j = 1) contracts fastest,
    by 1 - sqrt(gain * mu_1) per period, at beta = (1 - sqrt(gain * mu_1))^2 (Polyak 1964; for consensus:
    Ghadimi, Shames and Johansson 2013, "Multi-step gradient methods for networked optimization"). It grows
    towards 1 as the ring grows.
    """
    n = np.asarray(n, dtype=float)
    m = np.arange(1, window + 1)
    mu = 1.0 - np.mean(np.cos(2.0 * np.pi * m[None, :] / np.maximum(n.reshape(-1, 1), 1.0)), axis=1)
    lam = np.clip(gain * mu, 0.0, 1.0)
    out = (1.0 - np.sqrt(lam)) ** 2
    return float(out[0]) if n.ndim == 0 else out.reshape(n.shape)


class AdaptiveState:
    """The per-row state of the adaptive rules for M rows (module docstring)."""

    def __init__(self, m: int) -> None:
        self.last_cmd_radps = np.zeros(m)
        self.since_plan = np.zeros(m, dtype=np.int64)
        self.period_ticks = np.zeros(m)
        self.ideal_gap_rad = np.zeros(m)
        """g-hat: the estimate of the ideal gap 2 pi / n, radians."""
        self.bias_rad = np.zeros(m)
        """The estimate of the robot's sensor bias, radians (``BiasFilter``; 0 for the others)."""
        self.momentum = np.zeros(m)
        """The momentum beta of the last planning tick."""
        self.prev_gaps_rad = np.zeros((m, 2))
        """The robot's own gaps ahead and behind on the previous tick, radians."""
        self.mismatch_radps = np.zeros((m, 2))
        """Averaged mismatch between the change of the robot's own gap ahead (behind) and the speeds that
        neighbour and the robot broadcast, rad/s (``WMSR``'s ``distrust``)."""
        self.closeness = np.zeros((m, 2))
        """Averaged share of ticks on which the nearest neighbour ahead (behind) was pressed against the robot or
        its own next neighbour (``WMSR``'s ``glue``)."""
        self.fresh = np.ones(m, dtype=np.bool_)

    @property
    def n_estimate(self) -> np.ndarray:
        """(M,) n-hat = 2 pi / g-hat (0 where g-hat is 0: a row that has not been seen)."""
        g = self.ideal_gap_rad
        return np.where(g > 0, 2.0 * np.pi / np.where(g > 0, g, 1.0), 0.0)


@numba.njit(cache=True)
def _wmsr_mean(vals, cnt, own, trim):
    """W-MSR's reduced mean of ``vals[:cnt]`` around ``own``: the ``trim`` largest values above own and the
    ``trim`` smallest below it are discarded (all of them where fewer), the rest averaged with own."""
    s = np.sort(vals[:cnt])
    above = 0
    below = 0
    for i in range(cnt):
        if s[i] > own:
            above += 1
        elif s[i] < own:
            below += 1
    lo = min(trim, below)
    hi = cnt - min(trim, above)
    tot = own
    c = 1
    for i in range(lo, hi):
        tot += s[i]
        c += 1
    return tot / c


@numba.njit(cache=True)
def _kernel(rows, idle, start, k, sensing, gscale, tau, dt, period0, n_nominal, window, gain, ff, beta_fixed,
            beta_scale, trim, est_rate, bias_rate, bias_gate, distrust, glue, deadband, last_cmd, since,
            period, ghat, bhat, beta_used, prev_gaps, mismatch, closeness, fresh, out):
    ng = 2 * k + 2
    sp0 = 2 * k + 2
    plan_ix = 6 * k + 3
    seen0 = 6 * k + 4
    g = np.empty(ng)
    seen = np.empty(ng, dtype=np.bool_)
    gi = np.empty(ng)
    tmp = np.empty(ng)
    pa = np.empty(k + 1)
    pb = np.empty(k + 1)
    vals = np.empty(2 * k + 2)
    spd = np.empty(2 * k + 1)
    two_pi = 2.0 * np.pi
    for r in range(rows.shape[0]):
        if idle[r]:
            out[r] = 0.0
            fresh[r] = True
            continue
        for m in range(ng):
            g[m] = rows[r, m] * gscale
            seen[m] = rows[r, seen0 + m] > 0.5 if sensing else True
        reset = start[r] or fresh[r]
        fresh[r] = False
        if reset:
            last_cmd[r] = 0.0
            since[r] = 0
            period[r] = period0
            bhat[r] = 0.0
            ghat[r] = 0.0
            for side in range(2):
                mismatch[r, side] = 0.0
                closeness[r, side] = 0.0
        # a neighbour whose own gap to the robot does not change as the two broadcast speeds say lies about its
        # speed: with ``distrust`` it is left out (an obstacle, as if absent), its two gaps one gap
        skip_b = False
        skip_a = False
        if distrust > 0.0:
            own_v0 = rows[r, sp0 + k] * tau
            for side in range(2):
                m = k + 1 - side  # ahead, then behind
                nb_v = rows[r, sp0 + k + 1 - 2 * side] * tau
                rate = (nb_v - own_v0) if side == 0 else (own_v0 - nb_v)
                jump = abs(g[m] - prev_gaps[r, side]) > 0.5 * max(ghat[r], 1e-9)
                if reset or not seen[m] or jump:
                    mismatch[r, side] = 0.0
                else:
                    e = (g[m] - prev_gaps[r, side]) / dt - rate
                    mismatch[r, side] += 0.05 * (e - mismatch[r, side])
                prev_gaps[r, side] = g[m]
            skip_a = abs(mismatch[r, 0]) > distrust * tau
            skip_b = abs(mismatch[r, 1]) > distrust * tau
        # a nearest neighbour that stays pressed against the robot or against its own next neighbour is one
        # robot of a pair: with ``glue`` the pair counts once (whichever of the two is left out, the place is
        # the same)
        if glue > 0.0 and ghat[r] > 0.0:
            near = glue * ghat[r]
            for side in range(2):
                m_own = k + 1 - side
                m_next = k + 2 - 3 * side  # the gap beyond that neighbour: k + 2 ahead, k - 1 behind
                hit = (seen[m_own] and g[m_own] < near) or (seen[m_next] and g[m_next] < near)
                closeness[r, side] += 0.05 * ((1.0 if hit else 0.0) - closeness[r, side])
            skip_a = skip_a or closeness[r, 0] > 0.5
            skip_b = skip_b or closeness[r, 1] > 0.5
        # the local mean gap: unseen gaps at least their reading and at least g-hat (W-MSR: trimmed)
        cnt = 0
        for m in range(ng):
            if (skip_a and m == k + 2) or (skip_b and m == k - 1):
                continue  # merged into the robot's own gap on that side
            gm = g[m] + (g[m + 1] if skip_a and m == k + 1 else 0.0) + (g[m - 1] if skip_b and m == k else 0.0)
            if seen[m]:
                tmp[cnt] = gm
                cnt += 1
            elif ghat[r] > 0.0:
                tmp[cnt] = max(gm, ghat[r])
                cnt += 1
        if cnt > 0:
            srt = np.sort(tmp[:cnt])
            t = trim if cnt > 2 * trim else 0
            loc = 0.0
            for i in range(t, cnt - t):
                loc += srt[i]
            loc /= cnt - 2 * t
            if ghat[r] <= 0.0:
                ghat[r] = loc
            else:
                ghat[r] += est_rate * (loc - ghat[r])
        elif ghat[r] <= 0.0:
            ghat[r] = two_pi / n_nominal
        gh = ghat[r]
        for m in range(ng):
            gi[m] = g[m] if seen[m] else max(g[m], gh)
        # positions of r_1 .. r_(k+1) and r_-1 .. r_-(k+1), corrected by the bias estimate: r_j is seen through
        # the robot's own sensor and the j - 1 neighbours that relay the gaps out to it, j biases that the
        # estimate takes to be alike
        acc = 0.0
        for j in range(1, k + 2):
            acc += gi[k + j]
            pa[j - 1] = acc - j * bhat[r]
        acc = 0.0
        for j in range(1, k + 2):
            acc += gi[k + 1 - j]
            pb[j - 1] = -acc - j * bhat[r]
        na = k + 1
        nb = k + 1
        if skip_a:
            for j in range(k):
                pa[j] = pa[j + 1]
            na = k
        if skip_b:
            for j in range(k):
                pb[j] = pb[j + 1]
            nb = k
        w = min(window, na, nb)
        if trim > 0:
            c = 0
            for j in range(w):
                vals[c] = pa[j] - (j + 1) * gh
                vals[c + 1] = pb[j] + (j + 1) * gh
                c += 2
            x = _wmsr_mean(vals, c, 0.0, trim)
        else:
            x = 0.0
            for j in range(w):
                x += 0.5 * (pa[j] + pb[j])
            x /= w
        # the seen neighbours' broadcast speeds within min(window, k) hops
        own_v = rows[r, sp0 + k] * tau
        c = 0
        for j in range(1, min(window, k) + 1):
            if seen[k + j] and not (skip_a and j == 1):
                spd[c] = rows[r, sp0 + k + j] * tau
                c += 1
            if seen[k + 1 - j] and not (skip_b and j == 1):
                spd[c] = rows[r, sp0 + k - j] * tau
                c += 1
        if c == 0:
            vbar = own_v
        elif trim > 0:
            vbar = _wmsr_mean(spd, c, own_v, trim)
        else:
            vbar = 0.0
            for i in range(c):
                vbar += spd[i]
            vbar /= c
        since[r] += 1
        if rows[r, plan_ix] > 0.5:
            if last_cmd[r] != 0.0 and not reset:
                period[r] = since[r]
            since[r] = 0
            t_s = period[r] * dt
            if beta_scale >= 0.0:
                n_hat = two_pi / gh
                mu = 0.0
                for m in range(1, window + 1):
                    mu += np.cos(two_pi * m / max(n_hat, 1.0))
                lam = min(max(gain * (1.0 - mu / window), 0.0), 1.0)
                beta = min(beta_scale * (1.0 - np.sqrt(lam)) ** 2, beta_fixed)
            else:
                beta = beta_fixed
            beta_used[r] = beta
            if bias_rate > 0.0 and not reset and abs(x) < bias_gate * gh:
                # a motion the whole neighbourhood shares is the bias the robots have not cancelled yet: the
                # common part of the speeds (the one nearest 0 when all have one sign, else none)
                lo_v = own_v
                hi_v = own_v
                for i in range(c):
                    lo_v = min(lo_v, spd[i])
                    hi_v = max(hi_v, spd[i])
                drift = lo_v if lo_v > 0.0 else (hi_v if hi_v < 0.0 else 0.0)
                bhat[r] += bias_rate * drift * t_s / gain
                bhat[r] = min(max(bhat[r], -0.5 * gh), 0.5 * gh)
            if abs(x) < deadband * gh:
                u = 0.0
            else:
                u = gain * x / t_s + ff * vbar + beta * own_v
            last_cmd[r] = min(max(u, -tau), tau)
        out[r] = last_cmd[r]


class _AdaptivePolicy:
    """SB3's ``predict`` over (M, obs_dim) rows for one of the adaptive rules (module docstring)."""

    PARAMS: ClassVar[type[_Params]] = _Params

    def __init__(self, config: EnvConfig, params: _Params | dict[str, Any] | None = None,
                 tuned: str | None = None, **overrides: Any) -> None:
        name = type(self).__name__
        if not isinstance(config, EnvConfig):
            raise ValueError(f"{name} needs an EnvConfig, got {type(config).__name__}")
        if tuned is not None and params is not None:
            raise ValueError("give either params or tuned (a track name), not both")
        cls = self.PARAMS
        base = tuned_params_adaptive(cls.RULE, tuned) if tuned is not None else params
        if isinstance(base, dict):
            base = cls(**base)
        if base is not None and not isinstance(base, cls) and type(base) in cls.__mro__:
            base = cls(**asdict(base))  # a parent rule's parameters (the heavy-ball rule's for the resting one)
        if base is not None and not isinstance(base, cls):
            raise ValueError(f"{name} takes {cls.__name__}, got {type(base).__name__}")
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(overrides) - set(known))
        if unknown:
            raise ValueError(f"unknown {cls.RULE} parameter(s) {unknown}; known: {known}")
        start = asdict(base) if base is not None else {"window": config.k_hops + 1}
        self.params = cls(**{**start, **overrides}).validate(config.k_hops)
        self.config = config
        self.layout = task.layout_for(config)
        self.discrete = config.action_type == "discrete"
        self.state: AdaptiveState | None = None
        kmin, kmax = config.period_range_ticks
        p = self.params
        self._fixed = dict(
            k=config.k_hops, sensing=self.layout.sensing, gscale=GAP_SCALE_RAD, tau=config.tau_radps,
            dt=config.tick_s, period0=kmin + p.period_mix * (kmax - kmin), n_nominal=float(config.n_robots),
            window=int(p.window), gain=p.gain, ff=p.feedforward, est_rate=p.estimate_rate, deadband=p.deadband,
        )
        self._switches = p.kernel_args()

    def step(self, rows: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """One tick for every row of ``rows`` (M, >= local_dim): commands (M,) rad/s within [-tau, tau]."""
        m = rows.shape[0]
        if self.state is None or self.state.fresh.shape[0] != m:
            self.state = AdaptiveState(m)
        idle = task.idle_rows(rows, self.layout)
        start = checks.row_flags(episode_start, m)
        s, f, w = self.state, self._fixed, self._switches
        out = np.zeros(m)
        _kernel(
            np.ascontiguousarray(rows, dtype=np.float32), idle, start, f["k"], f["sensing"],
            f["gscale"], f["tau"], f["dt"], f["period0"], f["n_nominal"], f["window"], f["gain"], f["ff"],
            float(w["beta_fixed"]), float(w["beta_scale"]), int(w["trim"]), f["est_rate"], float(w["bias_rate"]),
            float(w["bias_gate"]), float(w["distrust"]), float(w["glue"]),
            f["deadband"], s.last_cmd_radps,
            s.since_plan, s.period_ticks, s.ideal_gap_rad, s.bias_rad, s.momentum, s.prev_gaps_rad,
            s.mismatch_radps, s.closeness, s.fresh, out,
        )
        return out

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        if obs.ndim == 0 or obs.shape[-1] < self.layout.local_dim:
            raise ValueError(f"{type(self).__name__}.predict: observations must be (M, >= {self.layout.local_dim}) "
                             f"(k_hops={self.config.k_hops}), got shape {obs.shape}")
        lead = obs.shape[:-1]
        cmd = self.step(obs.reshape(-1, obs.shape[-1]), episode_start)
        frac = np.clip(cmd / self.config.tau_radps, -1.0, 1.0)
        if self.discrete:
            return (np.rint(frac).astype(np.int64) + 1).reshape(lead), state
        return frac.astype(np.float32).reshape(lead), state

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params})"


class AdaptiveHeavyBall(_AdaptivePolicy):
    """Heavy-ball consensus whose momentum follows the ring's spectrum, estimated online.

    Sources: Polyak (1964), "Some methods of speeding up the convergence of iteration methods" (heavy-ball);
    for consensus, Ghadimi, Shames and Johansson (2013), "Multi-step gradient methods for networked optimization",
    whose optimal coefficients depend on the extreme eigenvalues of the network; the ring's are known in closed
    form given its size, so the rule estimates the size: n-hat = 2 pi / g-hat from the gaps it sees (module
    docstring), and at each planning tick uses beta = min(momentum_scale * critical_momentum(n-hat, window, gain),
    momentum_max) on its own speed. A rule tuned for one ring size keeps one beta; this one's beta grows with the
    ring (about 0.07 at n = 12 and 0.6 at n = 48 for a 3-hop window and gain 1). The planning period it divides by
    is the one it measures.
    """

    PARAMS = HeavyBallParams


class WMSR(_AdaptivePolicy):
    """Trimmed-mean consensus (W-MSR) against neighbours that lie in the speeds they broadcast or the gaps they
    relay.

    Source: LeBlanc, Zhang, Koutsoukos and Sundaram (2013), "Resilient asymptotic consensus in robust networks":
    each robot discards the F largest neighbour values above its own and the F smallest below it (all of them where
    fewer) and averages the rest with its own. The values here are the neighbours' offsets from their places as
    the robot sees them, p_j - j g-hat for r_j at hops 1 .. window on both sides (0 for every neighbour on an
    evenly spaced ring; a gap relayed by a liar moves every value beyond it), and, for the feed-forward, the
    neighbours' broadcast speeds around the robot's own; g-hat itself is the trimmed mean of the gaps in view.
    On a ring at k = 1 the guarantee (a (2F + 1)-robust graph) does not hold, and with window 1 and F = 1 the rule
    would discard both neighbours whenever they disagree: keep the window at k + 1.

    Trimming keeps a liar's values out of the average, but not the liar out of the ring, and the goal is the
    honest robots' (an adversary counts for no gap): an honest ring must space as if the adversaries were absent.
    Two detectors, on the robot's own two gaps (what its own sensor measures), do that for its nearest neighbours,
    in the manner of the consistency checks of misbehaviour detection (Pasqualetti, Bicchi and Bullo 2012,
    "Consensus computation in unreliable networks: a system theoretic approach"), and leave a flagged neighbour
    out of positions, speeds and g-hat, its two gaps counted as one:

    - ``distrust``: the change of the gap to a neighbour per tick, against what its broadcast speed and the
      robot's own say, averaged (weight 0.05 per tick); a neighbour that lies about its speed is off by up to
      tau whenever its lie and its motion differ;
    - ``glue``: a neighbour that stays (on average half the ticks) within ``glue`` g-hat of the robot or of its own
      next neighbour: a robot that drives into its neighbour to split the ring is one robot of a pair.

    A neighbour that relays false gaps is not detected: the robot has no second measurement of them.
    """

    PARAMS = WMSRParams


class BiasFilter(_AdaptivePolicy):
    """Consensus that estimates a constant sensor bias from the motion it causes and cancels it.

    A robot whose sensor reads every gap ahead b too large and every gap behind b too small perceives all its
    neighbours shifted by b, so the midpoint it heads for is b off its place. Where the ring's mean bias is not 0
    no configuration is at rest: the robots chase targets that move with them and the ring drifts (Mou, Belabbas,
    Morse, Sun and Anderson 2016, "Undirected rigid formations are problematic"). The remedy follows Garcia de
    Marina, Cao and Jayawardhana (2015), "Controlling rigid formations of mobile agents under inconsistent
    measurements": an estimator driven by the motion the mismatch causes, here an integrator of the
    neighbourhood's common speed (``BiasFilterParams.bias_rate``), bias-hat += bias_rate * drift * T / gain at each
    planning tick while the corrected target is within ``bias_gate`` g-hat. The estimate is the common bias of
    the robot and its neighbours: r_j, seen through the robot's own sensor and the j - 1 neighbours that relay the
    gaps out to it, is corrected by j times the estimate. At rest the drift is 0; the estimate then holds what the
    drift revealed.

    What it cannot estimate: the part of one robot's bias that differs from its neighbours'. A robot's own
    measurements do not change when it moves by d and its bias changes by d, and the gaps its neighbours relay do
    not involve its position, so no function of its own observations at rest tells its bias from the ring's shape.
    The filter cancels the common part (and with it the drift), the rest stays.
    """

    PARAMS = BiasFilterParams


def rest_allowed(own: Any, seen: Any, tolerance: Any, references: Sequence[tuple[Any, float]]) -> Any:
    """Where a robot may come to rest, as NumPy or torch arrays: ``own`` (..., 2) its own two gaps, ``seen`` (..., 2)
    whether it sees their far ends, ``tolerance`` (...) delta, ``references`` pairs of a reference gap (...) and a
    share. True where both gaps are seen, every reference is positive and neither gap exceeds any reference by more
    than its share of delta. Every gap above 2 pi / n + delta has a robot at each end that sees it as its own, so
    with a true reference and a share of at most 1 no robot rests beside a gap that keeps the ring out of G; the
    estimate g-hat is a neighbourhood's average, and a ring stretched evenly over a long arc looks in G from inside
    it, which the ideal gap of the robot count catches. The test reads both gaps alike (even under the mirror) and is
    scale-free."""
    ok = seen.all(-1)
    for ref, share in references:
        ok = ok & (ref > 0) & (own <= (ref + share * tolerance)[..., None]).all(-1)
    return ok


class RestingHeavyBall(AdaptiveHeavyBall):
    """:class:`AdaptiveHeavyBall` that comes to rest (a command of exactly 0) wherever ``rest_allowed`` holds for its
    own gaps against its ideal-gap estimate g-hat plus ``estimate_share`` delta and the nominal count's ideal gap 2 pi /
    n plus ``ideal_share`` delta (its parameters, ``REST_GATE`` by default), and sends the heavy-ball command elsewhere:
    the scripted counterpart of the learned rule choice's stop gate, with no learned part. The heavy-ball rule alone
    comes to rest only inside its dead band around the target; this one rests as soon as its own two gaps are near
    enough to ideal, so a ring whose gaps are all within the tolerance stops where it is."""

    PARAMS = RestingHeavyBallParams

    def __init__(self, config: EnvConfig, params: _Params | dict[str, Any] | None = None, tuned: str | None = None,
                 **overrides: Any) -> None:
        super().__init__(config, params, tuned, **overrides)
        self.shares = (float(self.params.estimate_share), float(self.params.ideal_share))

    def step(self, rows: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        out = super().step(rows, episode_start)
        lay, cfg = self.layout, self.config
        own_ix = [lay.own_gap_behind, lay.own_gap_ahead]
        own = np.asarray(rows, dtype=np.float64)[:, own_ix] * GAP_SCALE_RAD
        seen = (rows[:, lay.seen][:, own_ix] > 0.5) if lay.sensing else np.ones_like(own, dtype=bool)
        m = rows.shape[0]
        ideal = np.full(m, 2.0 * np.pi / cfg.n_robots)
        s = self.state
        rest = rest_allowed(own, seen, np.full(m, cfg.delta_rad),
                            [(s.ideal_gap_rad, self.shares[0]), (ideal, self.shares[1])]) & ~task.idle_rows(rows, lay)
        # a robot that plans on this tick holds the rest it is sent: the rule then measures its planning period from
        # the commands the robot really holds (a robot at rest replans every tick)
        s.last_cmd_radps[rest & (rows[:, lay.plans] > 0.5)] = 0.0
        return np.where(rest, 0.0, out)


def wmsr(config: EnvConfig, **kw: Any) -> WMSR:
    """W-MSR as registered: window k_hops + 1, F = 1, with the speed detector on (distrust 0.5 tau). The splitter
    detector stays off (``glue=0.35`` finds one splitter in 12, but it also takes crowded honest robots for pairs,
    and costs the rule on honest tracks)."""
    return WMSR(config, **{"window": config.k_hops + 1, "trim": 1, "distrust": 0.5, **kw})


TUNED_TRACKS = ("sparse", "hidden", "adversarial", "bias", "heterogeneous", "resilience")
"""The v3 tracks each with a registered tuned adaptive rule (``tuned_rule``)."""


def tuned_rule(config: EnvConfig, track: str, **overrides: Any) -> _AdaptivePolicy:
    """The adaptive rule tuned on ``track``'s train split: of the adaptive rules (``RULES``), the one whose tuning
    study (``python -m studies.tune_baselines --suite v3-train --rule <rule> --track <track>``) reached the highest
    train IQM, as the tuned file records it (``train_iqm``; the first in ``RULES`` on a tie), with the parameters it
    found. ValueError where no rule has an entry for ``track``."""
    rules = load_tuned_adaptive()["rules"]
    scores = {r: rules.get(r, {}).get("tracks", {}).get(track, {}).get("train_iqm") for r in RULES}
    tuned = [r for r in RULES if isinstance(scores[r], (int, float))]
    if not tuned:
        raise ValueError(f"no tuned adaptive rule for track {track!r}: tune one with python -m "
                         f"studies.tune_baselines --suite v3-train --rule adaptive_heavyball --track {track} --write")
    best = max(tuned, key=lambda r: scores[r])
    return RULES[best](config, tuned=track, **overrides)


RULES: dict[str, type[_AdaptivePolicy]] = {"adaptive_heavyball": AdaptiveHeavyBall, "wmsr": WMSR,
                                           "bias_filter": BiasFilter, "heavyball_rest": RestingHeavyBall}
"""The adaptive rules by registered name."""
FACTORIES = {"adaptive_heavyball": AdaptiveHeavyBall, "wmsr": wmsr, "bias_filter": BiasFilter,
             "heavyball_rest": RestingHeavyBall}
"""The registered factory of each rule (``factory(config, **params)``)."""


def load_tuned_adaptive(text: str | None = None) -> dict[str, Any]:
    """The adaptive rules' tuned-parameter file (or the JSON ``text``), validated: ``{"rules": {rule: {"tracks":
    {track: {"params": {...}}}}}}`` with every entry's parameters complete, known and in range; ValueError
    otherwise."""
    if text is None:
        text = resources.files(TUNED_PACKAGE).joinpath(TUNED_FILE).read_text()
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"the adaptive rules' tuned file {TUNED_FILE} is not valid JSON: {err}") from None
    rules = data.get("rules") if isinstance(data, dict) else None
    if not isinstance(rules, dict):
        raise ValueError(f"{TUNED_FILE}: expected {{'rules': {{rule: {{'tracks': {{track: {{'params': ...}}}}}}}}}}")
    for rule, entry in rules.items():
        if rule not in RULES:
            raise ValueError(f"{TUNED_FILE}: unknown rule {rule!r}; the adaptive rules are {', '.join(RULES)}")
        tracks = entry.get("tracks") if isinstance(entry, dict) else None
        if not isinstance(tracks, dict):
            raise ValueError(f"{TUNED_FILE}, rule {rule!r}: no 'tracks' mapping")
        for track, t in tracks.items():
            if not isinstance(t, dict) or "params" not in t:
                raise ValueError(f"{TUNED_FILE}, rule {rule!r}, track {track!r}: no 'params' mapping")
            RULES[rule].PARAMS.from_dict(t["params"], f"{TUNED_FILE}, rule {rule!r}, track {track!r}")
    return data


def tuned_params_adaptive(rule: str, track: str) -> _Params:
    """The parameters of ``rule`` tuned on ``track`` (ValueError for a rule or track without an entry)."""
    if rule not in RULES:
        raise ValueError(f"unknown adaptive rule {rule!r}; the adaptive rules are {', '.join(RULES)}")
    tracks = load_tuned_adaptive()["rules"].get(rule, {}).get("tracks", {})
    if track not in tracks:
        raise ValueError(f"no tuned parameters of {rule} for track {track!r}; tuned: {', '.join(tracks) or 'none'}")
    return RULES[rule].PARAMS.from_dict(tracks[track]["params"], f"{rule}, track {track!r}")
