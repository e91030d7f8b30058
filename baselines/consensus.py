"""Local consensus rules from the distributed-control literature, batched, on the local observation only.

One rule with switches, :class:`ConsensusPolicy`, registered under several names with different defaults (each name
turns on one idea; ``tuned_<track>`` names turn on all of them with the parameters tuned on that track's train
split, read from ``swarm_env/baselines/tuned/``). Every idea below reads only what a robot's own observation holds
(``swarm_env.task.ObsLayout``): the 2k + 2 gaps around it, the broadcast speeds of r_-k .. r_k, the live flags of its
neighbours and whether it plans this tick. Nothing reads the simulator.

The ideas, each a parameter of :class:`ConsensusParams` (all off: the midpoint rule with gain 1):

- **Wide-window averaging** (``window``): the robot heads for the mean position of its w nearest neighbours on each
  side, w up to k + 1 (every hop the observation holds: the gaps reach r_-(k+1) and r_(k+1)). On an evenly spaced
  ring that mean is the robot's own place, and it is the least-squares fit of a line through the neighbours'
  positions. A window of w hops spreads a disturbance w hops per planning period instead of one, so the ring's slow
  modes decay about w^2 times faster. This is the nearest-neighbour averaging of Vicsek, Czirok, Ben-Jacob, Cohen
  and Shochet (1995, "Novel type of phase transition in a system of self-driven particles") and of Jadbabaie, Lin
  and Morse (2003, "Coordination of groups of mobile autonomous agents using nearest neighbor rules"), with the
  neighbourhood widened to every robot the view holds.
- **Heavy-ball momentum** (``momentum``): the command adds beta times the robot's own current speed (the last step
  divided by the period: what the robot itself observes), Polyak's heavy-ball method (1964, "Some methods of speeding
  up the convergence of iteration methods") applied to consensus, as in the second-order diffusion of Muthukrishnan,
  Ghosh and Schultz (1998, "First- and second-order diffusive methods for rapid, coarse, distributed load balancing")
  and the node-memory averaging of Oreshkin, Coates and Rabbat (2010, "Optimization and analysis of distributed
  averaging with short node memory").
- **Feed-forward of the neighbours' broadcast speeds** (``feedforward``): the target (the neighbours' mean position)
  moves at the neighbours' mean speed, which the observation holds; the command adds that speed, so the robot tracks
  a moving target instead of lagging a period behind it: the velocity feed-forward of consensus-based formation
  tracking, Ren and Beard (2008, "Distributed Consensus in Multi-vehicle Cooperative Control"), and the predictive
  step of dynamic average consensus, Zhu and Martinez (2010, "Discrete-time dynamic average consensus").
- **Filtered gaps** (``filter_alpha``): each measured gap goes through a steady-state scalar Kalman filter (an
  alpha filter) whose prediction moves the gap by the two robots' broadcast speeds over a tick; alpha = 1 takes the
  raw measurement. Kalman (1960, "A new approach to linear filtering and prediction problems"); the constant-gain
  form is Kalata's alpha tracker (1984, "The tracking index: a generalized parameter for alpha-beta and
  alpha-beta-gamma target trackers").
- **Own period from the clock** (``learn_period``): planning periods are jittered per robot, and a command is held
  for the robot's own period, so the gain divides by the period the robot measured between its last two planning
  ticks while it moved (the ``plans`` flag), not by the config's shortest one.
- **Fault awareness** (``jump``, ``boost``, ``skip_stuck``, ``deadband``): a measured gap that jumps by more than
  ``jump`` times the local mean gap against its prediction means a neighbour was lost (or one joined): the filter
  restarts from the measurement (an innovation gate, as in Kalman-filter fault detection: Willsky, 1976, "A survey
  of design methods for failure detection in dynamic systems"), and a lost neighbour raises the gain by ``boost``
  for ``alarm_periods`` periods so the robots beside a hole close it at full speed. Stuck neighbours (live flag 0)
  are obstacles that take no part in the spacing, so the window skips them and averages over live robots only.
  Within ``deadband`` times the local mean gap of its place the robot stops: a stopped robot plans again on the
  next tick, so it can react to a fault at once instead of after a period of crawling.

The command, at a robot's planning tick, with x the offset of the target from the robot (radians, positive counter-
clockwise), T the period in seconds, v-bar the window's mean speed and v the robot's own speed (rad/s)::

    u = gain * boost? * x / T + feedforward * v-bar + momentum * v     (0 if |x| < deadband * mean gap)

clipped to [-tau, tau] and encoded as a fraction of tau. The gaps and the period must be in seconds and radians:
the observation's gaps are in units of pi and its speeds in units of tau (``ObsLayout``).

State: the filtered gaps, the last command, the ticks since the last planning tick, the measured period and the
alarm countdown, one row per robot slot, kept in the policy between ``predict`` calls and reset where
``episode_start`` is True (``swarm_env.rollout`` passes it on every call) and where a slot was idle on the previous
call (a robot that joins starts fresh). A row's state depends on its own observations only, so results do not
depend on how episodes are batched. ``consensus_step`` is the same rule as a plain function of arrays, for a network
that wants to build on it.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from importlib import resources
from typing import Any

import numba
import numpy as np

from swarm_env import checks, task
from swarm_env.config import EnvConfig
from swarm_env.task import GAP_SCALE_RAD

__all__ = [
    "ConsensusParams",
    "ConsensusPolicy",
    "ConsensusState",
    "consensus_step",
    "load_tuned",
    "tuned_params",
]


@dataclass(frozen=True)
class ConsensusParams:
    """The parameters of :class:`ConsensusPolicy` (module docstring: what each idea is, and its source).

    Every field is a finite number in its range; ``validate`` raises ValueError naming the one that is not.
    """

    window: int = 1
    """Hops on each side averaged over, 1 .. k_hops + 1 (1: the midpoint of the two neighbours)."""
    gain: float = 1.0
    """Fraction of the offset to the target covered per planning period, > 0."""
    momentum: float = 0.0
    """Heavy-ball coefficient on the robot's own speed, in [0, 1)."""
    feedforward: float = 0.0
    """Weight of the window's mean broadcast speed, in [0, 2]."""
    filter_alpha: float = 1.0
    """Weight of a new gap measurement in the filtered gap, in (0, 1] (1: no filter)."""
    period_mix: float = 0.0
    """The period assumed before one is measured (or always, without ``learn_period``): kappa_min + period_mix *
    (kappa_max - kappa_min) ticks, period_mix in [0, 1]."""
    learn_period: bool = False
    """Divide by the period measured between the robot's own planning ticks while it moved."""
    jump: float = math.inf
    """A gap off its prediction by more than this many local mean gaps restarts the filter, > 0 (inf: never)."""
    boost: float = 1.0
    """Gain factor for ``alarm_periods`` periods after a neighbour was lost, >= 1 (1: off)."""
    alarm_periods: float = 4.0
    """How long the boost lasts, in planning periods, > 0."""
    skip_stuck: bool = False
    """Average over live neighbours only (stuck ones are obstacles, not part of the spacing)."""
    deadband: float = 0.0
    """Stop when the target is nearer than this many local mean gaps, >= 0."""

    RANGES = {
        "window": (1, 64), "gain": (1e-6, 100.0), "momentum": (0.0, 0.999), "feedforward": (0.0, 2.0),
        "filter_alpha": (1e-6, 1.0), "period_mix": (0.0, 1.0), "jump": (1e-6, math.inf), "boost": (1.0, 100.0),
        "alarm_periods": (1e-6, 1000.0), "deadband": (0.0, 10.0),
    }

    def validate(self, k_hops: int | None = None) -> ConsensusParams:
        """This, checked and as plain numbers (``window`` an int, the rest floats, the switches bools): every number
        finite (``jump`` may be inf) and in its range, ``window`` a whole number <= k_hops + 1. A value of another
        type (a string, a number too large for a float) raises ValueError naming the field, so nothing reaches the
        compiled kernel that it cannot take."""
        plain: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("learn_period", "skip_stuck"):
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"consensus parameter {f.name} must be true or false, got {v!r}")
                plain[f.name] = bool(v)
                continue
            lo, hi = self.RANGES[f.name]
            shown = repr(v) if len(repr(v)) <= 40 else repr(v)[:37] + "..."
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"consensus parameter {f.name} must be a number in [{lo:g}, {hi:g}], got {shown}")
            try:
                x = float(v)
            except OverflowError:
                x = math.inf if v > 0 else -math.inf
            if math.isnan(x) or (math.isinf(x) and f.name != "jump") or not lo <= x <= hi:
                raise ValueError(f"consensus parameter {f.name} must be a finite number in [{lo:g}, {hi:g}], got "
                                 f"{shown}")
            plain[f.name] = x
        if plain["window"] != int(plain["window"]):
            raise ValueError(f"consensus parameter window must be a whole number of hops, got {self.window!r}")
        plain["window"] = int(plain["window"])
        if k_hops is not None and plain["window"] > k_hops + 1:
            raise ValueError(
                f"window = {plain['window']} hops, but the observation holds k_hops + 1 = {k_hops + 1} on each side; "
                "lower window or raise the config's k_hops"
            )
        return replace(self, **plain)

    @staticmethod
    def schema() -> dict[str, str]:
        """What each parameter accepts, by name (the declared parameters of every consensus rule)."""
        out = {}
        for f in fields(ConsensusParams):
            if f.name in ("learn_period", "skip_stuck"):
                out[f.name] = "true or false"
            else:
                lo, hi = ConsensusParams.RANGES[f.name]
                kind = "a whole number" if f.name == "window" else "a number"
                out[f.name] = f"{kind} in [{lo:g}, {hi:g}]" + (" (inf: never)" if f.name == "jump" else "")
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "parameters") -> ConsensusParams:
        """Parameters from a mapping that names every field exactly once (no missing or unknown key): ValueError
        otherwise, naming ``where``."""
        checks.exact_keys(d, {f.name for f in fields(cls)}, where, "consensus parameters")
        vals = {k: (math.inf if d[k] == "inf" else d[k]) for k in d}
        p = cls(**vals)
        try:
            return p.validate()
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None

    def to_dict(self) -> dict[str, Any]:
        """As plain JSON data (inf written as the string "inf")."""
        return {k: ("inf" if isinstance(v, float) and math.isinf(v) else v) for k, v in asdict(self).items()}


TUNED_PACKAGE = "swarm_env.baselines.tuned"


def tuned_files() -> dict[str, str]:
    """Tuned parameter files shipped in the package, by the benchmark version whose train splits they were tuned
    on (each version names its file: ``BenchmarkVersion.tuned_file``)."""
    from swarm_env.evaluation.scenarios import VERSIONS

    return {name: v.tuned_file for name, v in VERSIONS.items() if v.tuned_file}


DEFAULT_TUNED_SUITE = "v2"
"""The file the ``tuned_<track>`` policies read: the newest suite's (its train splits pose the same tasks as v1's,
under the reach-and-hold formation score; v1's file stays for reproducing the v1 study)."""


def load_tuned(suite: str = DEFAULT_TUNED_SUITE, text: str | None = None) -> dict[str, Any]:
    """The tuned-parameter file of ``suite`` (or the JSON ``text``), validated: ``{"suite", "tracks": {track:
    {"params": {...}, ...}}}`` with every track's parameters complete, known and finite; ValueError otherwise."""
    if text is None:
        files = tuned_files()
        if suite not in files:
            raise ValueError(f"no tuned parameters for suite {suite!r}; shipped: {', '.join(files)}")
        text = resources.files(TUNED_PACKAGE).joinpath(files[suite]).read_text()
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"tuned parameters of suite {suite!r} are not valid JSON: {err}") from None
    if not isinstance(data, dict) or not isinstance(data.get("tracks"), dict) or not data["tracks"]:
        raise ValueError(f"tuned parameters of suite {suite!r}: expected {{'tracks': {{track: {{'params': ...}}}}}}")
    for track, entry in data["tracks"].items():
        if not isinstance(entry, dict) or "params" not in entry:
            raise ValueError(f"tuned parameters of suite {suite!r}, track {track!r}: no 'params' mapping")
        ConsensusParams.from_dict(entry["params"], f"tuned parameters of suite {suite!r}, track {track!r}")
    return data


def tuned_params(track: str, suite: str = DEFAULT_TUNED_SUITE) -> ConsensusParams:
    """The parameters tuned on ``track``'s train split of ``suite`` (ValueError for an unknown track)."""
    data = load_tuned(suite)
    if track not in data["tracks"]:
        raise ValueError(f"no tuned parameters for track {track!r} in suite {suite!r}; tuned: "
                         f"{', '.join(data['tracks'])}")
    return ConsensusParams.from_dict(data["tracks"][track]["params"], f"track {track!r}")


class ConsensusState:
    """The per-row state of :class:`ConsensusPolicy` for M rows and 2k + 2 gaps (module docstring)."""

    def __init__(self, m: int, n_gaps: int) -> None:
        self.gaps_rad = np.zeros((m, n_gaps))
        self.last_cmd_radps = np.zeros(m)
        self.since_plan = np.zeros(m, dtype=np.int64)
        self.period_ticks = np.zeros(m)
        self.alarm_ticks = np.zeros(m)
        self.fresh = np.ones(m, dtype=np.bool_)


def consensus_step(
    rows: np.ndarray, layout: task.ObsLayout, params: ConsensusParams, config: EnvConfig,
    state: ConsensusState, episode_start: np.ndarray | None = None,
) -> np.ndarray:
    """One tick of the rule for every row: commands (M,) in rad/s within [-tau, tau] (0 for idle rows); updates
    ``state`` in place. ``rows`` (M, >= layout.local_dim) local observations; ``episode_start`` (M,) bool or None."""
    m = rows.shape[0]
    if state.gaps_rad.shape != (m, 2 * layout.k_hops + 2):
        raise ValueError(f"state is for {state.gaps_rad.shape[0]} rows of {state.gaps_rad.shape[1]} gaps, the "
                         f"observation has {m} rows of {2 * layout.k_hops + 2}; make a ConsensusState(M, 2k + 2)")
    idle = task.idle_rows(rows, layout)
    start = checks.row_flags(episode_start, m)
    kmin, kmax = config.period_range_ticks
    out = np.zeros(m)
    p = params
    _kernel(
        np.ascontiguousarray(rows, dtype=np.float32), idle, start, layout.k_hops,
        GAP_SCALE_RAD, config.tau_radps, config.tick_s, kmin + p.period_mix * (kmax - kmin), int(p.window),
        p.gain, p.momentum, p.feedforward, p.filter_alpha, bool(p.learn_period), p.jump, p.boost, p.alarm_periods,
        bool(p.skip_stuck), p.deadband, state.gaps_rad, state.last_cmd_radps, state.since_plan, state.period_ticks,
        state.alarm_ticks, state.fresh, out,
    )
    return out


@numba.njit(cache=True)
def _kernel(rows, idle, start, k, gscale, tau, dt, period0, window, gain, momentum, ff, alpha, learn, jump,
            boost, alarm_periods, skip_stuck, deadband, ghat, last_cmd, since, period, alarm, fresh, out):
    ng = 2 * k + 2
    sp0 = 2 * k + 2  # speeds of r_-k .. r_k
    lv0 = 4 * k + 3  # live flags of r_-k .. r_-1, r_1 .. r_k
    plan_ix = 6 * k + 3
    g = np.empty(ng)
    v = np.empty(2 * k + 3)  # speeds of r_-(k+1) .. r_(k+1) (outermost: their inner neighbour's)
    pa = np.empty(k + 1)
    pb = np.empty(k + 1)
    va = np.empty(k + 1)
    vb = np.empty(k + 1)
    la = np.empty(k + 1, dtype=np.bool_)
    lb = np.empty(k + 1, dtype=np.bool_)
    for r in range(rows.shape[0]):
        if idle[r]:
            out[r] = 0.0
            fresh[r] = True
            continue
        for mm in range(ng):
            g[mm] = rows[r, mm] * gscale
        for j in range(2 * k + 1):
            v[j + 1] = rows[r, sp0 + j] * tau
        v[0] = v[1]
        v[2 * k + 2] = v[2 * k + 1]
        mean_gap = 0.0
        for mm in range(ng):
            mean_gap += g[mm]
        mean_gap /= ng
        reset = start[r] or fresh[r]
        fresh[r] = False
        if reset:
            for mm in range(ng):
                ghat[r, mm] = g[mm]
            last_cmd[r] = 0.0
            since[r] = 0
            period[r] = period0
            alarm[r] = 0.0
        else:
            # gap m lies between r_(m-k-1) and r_(m-k): v indices m and m + 1
            lost = False
            worst = 0.0
            for mm in range(ng):
                pred = ghat[r, mm] + dt * (v[mm + 1] - v[mm])
                e = g[mm] - pred
                if abs(e) > worst:
                    worst = abs(e)
                    lost = e > 0.0
                ghat[r, mm] = pred + alpha * e
            if worst > jump * mean_gap:
                for mm in range(ng):
                    ghat[r, mm] = g[mm]
                if lost:
                    alarm[r] = alarm_periods * period[r]
        # positions of the neighbours (radians from the robot, ahead positive) from the filtered gaps
        acc = 0.0
        for j in range(1, k + 2):
            acc += ghat[r, k + j]
            pa[j - 1] = acc
            va[j - 1] = v[k + 1 + j]
            la[j - 1] = True if j == k + 1 else rows[r, lv0 + k + j - 1] > 0.5
        acc = 0.0
        for j in range(1, k + 2):
            acc += ghat[r, k + 1 - j]
            pb[j - 1] = -acc
            vb[j - 1] = v[k + 1 - j]
            lb[j - 1] = True if j == k + 1 else rows[r, lv0 + k - j] > 0.5
        # the window: the first `window` (live, with skip_stuck) neighbours on each side, as many on both
        sa = 0.0
        sb = 0.0
        s_va = 0.0
        s_vb = 0.0
        na = 0
        nb = 0
        ia = 0
        ib = 0
        while na < window and nb < window:
            while ia <= k and skip_stuck and not la[ia]:
                ia += 1
            while ib <= k and skip_stuck and not lb[ib]:
                ib += 1
            if ia > k or ib > k:
                break
            sa += pa[ia]
            s_va += va[ia]
            sb += pb[ib]
            s_vb += vb[ib]
            na += 1
            nb += 1
            ia += 1
            ib += 1
        if na == 0:  # no live neighbour in view on one side: the two nearest robots
            sa, sb, s_va, s_vb, na = pa[0], pb[0], va[0], vb[0], 1
        x = (sa + sb) / (2.0 * na)
        vbar = (s_va + s_vb) / (2.0 * na)
        since[r] += 1
        if rows[r, plan_ix] > 0.5:
            if learn and last_cmd[r] != 0.0 and since[r] >= 1:
                period[r] = since[r]
            since[r] = 0
            t_s = (period[r] if learn else period0) * dt
            gg = gain * (boost if alarm[r] > 0.0 else 1.0)
            if abs(x) < deadband * mean_gap and alarm[r] <= 0.0:
                u = 0.0
            else:
                u = gg * x / t_s + ff * vbar + momentum * v[k + 1]
            u = min(max(u, -tau), tau)
            last_cmd[r] = u
        out[r] = last_cmd[r]
        if alarm[r] > 0.0:
            alarm[r] -= 1.0


class ConsensusPolicy:
    """The local consensus rule with switches (module docstring), SB3's ``predict`` over (M, obs_dim) rows.

    Parameters
    ----------
    config : EnvConfig
        The env's config (its k_hops, tick, planning periods and tau).
    params : ConsensusParams or dict, optional
        The rule's parameters (default: every idea off, the midpoint rule); keyword arguments override fields.
    tuned : str, optional
        A track name: start from the parameters tuned on that track's train split (``tuned_suite``'s file).
    tuned_suite : str, default "v2"
        Which suite's tuned-parameter file ``tuned`` reads (``v1``, ``v2`` or ``v3``).
    **overrides
        Fields of :class:`ConsensusParams`.
    """

    def __init__(self, config: EnvConfig, params: ConsensusParams | dict[str, Any] | None = None,
                 tuned: str | None = None, tuned_suite: str = DEFAULT_TUNED_SUITE, **overrides: Any) -> None:
        if not isinstance(config, EnvConfig):
            raise ValueError(f"ConsensusPolicy needs an EnvConfig, got {type(config).__name__}")
        if tuned is not None and params is not None:
            raise ValueError("give either params or tuned (a track name), not both")
        if tuned is not None and not isinstance(tuned, str):
            raise ValueError(f"tuned must be a track name (a string), got {tuned!r}")
        if not isinstance(tuned_suite, str):
            raise ValueError(f"tuned_suite must be a suite name (one of {', '.join(tuned_files())}), got "
                             f"{tuned_suite!r}")
        base = tuned_params(tuned, tuned_suite) if tuned is not None else params
        names = {f.name for f in fields(ConsensusParams)}
        if isinstance(base, dict):
            bad = sorted(str(k) for k in set(base) - names)
            if bad:
                raise ValueError(f"unknown consensus parameter(s) {bad} in params; known: {sorted(names)}")
            base = ConsensusParams(**base)
        elif base is not None and not isinstance(base, ConsensusParams):
            raise ValueError(f"params must be a ConsensusParams or a dict of its fields, got {type(base).__name__}")
        base = base or ConsensusParams()
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(f"unknown consensus parameter(s) {unknown}; known: "
                             f"{[f.name for f in fields(ConsensusParams)]}")
        self.params = ConsensusParams(**{**asdict(base), **overrides}).validate(config.k_hops)
        self.config = config
        self.layout = task.layout_for(config)
        self.discrete = config.action_type == "discrete"
        self.state: ConsensusState | None = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        if obs.ndim == 0 or obs.shape[-1] < self.layout.local_dim:
            raise ValueError(f"ConsensusPolicy.predict: observations must be (M, >= {self.layout.local_dim}) "
                             f"(k_hops={self.config.k_hops}), got shape {obs.shape}")
        lead = obs.shape[:-1]
        rows = obs.reshape(-1, obs.shape[-1])
        m = rows.shape[0]
        if self.state is None or self.state.gaps_rad.shape[0] != m:
            self.state = ConsensusState(m, 2 * self.layout.k_hops + 2)
        cmd = consensus_step(rows, self.layout, self.params, self.config, self.state, episode_start)
        frac = np.clip(cmd / self.config.tau_radps, -1.0, 1.0)
        if self.discrete:
            return (np.rint(frac).astype(np.int64) + 1).reshape(lead), state
        return frac.astype(np.float32).reshape(lead), state

    def __repr__(self) -> str:
        return f"ConsensusPolicy({self.params})"


# ------------------------------------------------------------------------------------------------------------------
# The registered rules: one idea each on top of the wide window (hand-set defaults, chosen on v1 train seeds), and the
# tuned combinations (``tuned_<track>``: ConsensusPolicy(config, tuned=track)). Keyword arguments override fields.
# ------------------------------------------------------------------------------------------------------------------


def wide_window(config: EnvConfig, **kw: Any) -> ConsensusPolicy:
    """Wide-window averaging over every hop the observation holds (window = k_hops + 1), gain 1."""
    return ConsensusPolicy(config, **{"window": config.k_hops + 1, "gain": 1.0, **kw})


def heavy_ball(config: EnvConfig, **kw: Any) -> ConsensusPolicy:
    """The wide window with heavy-ball momentum 0.3 on the robot's own speed."""
    return wide_window(config, **{"momentum": 0.3, **kw})


def feed_forward(config: EnvConfig, **kw: Any) -> ConsensusPolicy:
    """The wide window plus the window's mean broadcast speed (feed-forward weight 1)."""
    return wide_window(config, **{"feedforward": 1.0, **kw})


def filtered(config: EnvConfig, **kw: Any) -> ConsensusPolicy:
    """Feed-forward on Kalman-filtered gaps (alpha 0.3), dividing by the robot's own measured period."""
    return feed_forward(config, **{"filter_alpha": 0.3, "learn_period": True, "period_mix": 0.5, "jump": 0.5, **kw})


def fault_aware(config: EnvConfig, **kw: Any) -> ConsensusPolicy:
    """Feed-forward that skips stuck neighbours, restarts on a gap jump (0.5 mean gaps), boosts its gain 2x for 4
    periods after losing a neighbour and stops within 0.02 mean gaps of its target."""
    return feed_forward(config, **{"skip_stuck": True, "jump": 0.5, "boost": 2.0, "deadband": 0.02, **kw})
