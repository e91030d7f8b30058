"""The paper's scripted controllers, batched: Algorithm 1, Algorithm 2 and the naive midpoint rule.

Every policy has stable-baselines3's ``predict(observation, state=None, episode_start=None, deterministic=True)
-> (actions, state)`` over a batch of observations ``(M, obs_dim)`` (M = B * N robot slots; a single ``(obs_dim,)``
row or a core-shaped ``(B, N, obs_dim)`` array work too: the actions take the observation's leading shape). The
factory is ``Policy(config, **kwargs)`` with the env's ``EnvConfig``. Actions are in the env's action space:
``continuous`` float32 in [-1, 1] (a fraction of tau = omega / rad), ``discrete`` int64 in {0: -tau, 1: stop,
2: +tau}. Rows of slots without a live robot (absent or stuck: ``swarm_env.task.idle_rows``) get the stop action.

Conventions (docs/paper.md): angles counter-clockwise, positive speed = counter-clockwise = toward
the next robot r_{i+1}. The robot's gap ahead (to r_{i+1}) is ``obs[:, layout.own_gap_ahead]``, the gap behind
(from r_{i-1}) ``obs[:, layout.own_gap_behind]``, both in units of pi rad (``GAP_SCALE_RAD``). The paper numbers
robots clockwise and calls clockwise positive: it is the mirror image, so "move toward the larger of your two gaps"
is literally the same rule, +tau when the gap ahead is larger.

Timing is the core's job: a policy is called every tick and returns an action for every robot; the core applies it
only on the ticks where the robot plans (observation ``plans`` = 1), holds a moving robot's command (Algorithm 2's
``Wait(Delta_t)``: for the robot's own period by default, for the longest period kappa_max, the paper's Delta_t,
with ``EnvConfig.moving_wait="longest_period"``; the same when every period is equal) and, with
``replan_when_stopped``, lets a stopped robot plan again on the next tick (``Wait(lambda)``). So the policies here
are pure functions of the current observation: no state.

All the arithmetic is batched over robots: numpy for Algorithm 2 and the midpoint rule, a numba loop over rows for
Algorithm 1 (its searches for the nearest UnEven robot stop at the first one, so a call costs less than a core step).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numba
import numpy as np

from swarm_env import task
from swarm_env.config import EnvConfig
from swarm_env.task import GAP_SCALE_RAD

__all__ = ["Alg1CappedPolicy", "Alg1Policy", "Alg2Policy", "MidpointPolicy", "ThresholdWarning"]

PSI_DEFAULT_RAD = 0.2
"""Algorithm 2's threshold psi, Table 1."""
TOL_DEFAULT_RAD = 1e-3
"""Algorithm 1's equality tolerance (see :class:`Alg1Policy`)."""


_WARNED: set[tuple[float, float]] = set()
"""(psi, bound) pairs already warned about in this process."""


class ThresholdWarning(UserWarning):
    """Algorithm 2's threshold breaks the paper's constraint psi > 4 * tau * Delta_t (Lemma 1)."""


class _ScriptedPolicy:
    """Shared plumbing: the layout, observation checks and the action encoding."""

    def __init__(self, config: EnvConfig) -> None:
        if not isinstance(config, EnvConfig):
            raise ValueError(f"{type(self).__name__} needs an EnvConfig, got {type(config).__name__}")
        self.config = config
        self.layout = task.layout_for(config)
        self.tau_radps = config.tau_radps
        self.discrete = config.action_type == "discrete"

    # -------------------------------------------------------------- helpers
    def _rows(self, observation: Any, need_dim: int) -> tuple[np.ndarray, tuple[int, ...]]:
        """(M, dim) rows (a view: no copy of the batch) and the leading shape to give the actions back in."""
        obs = np.asarray(observation)
        if obs.ndim == 0:
            raise ValueError(f"{type(self).__name__}.predict: observation must be (M, obs_dim), got a scalar")
        lead = obs.shape[:-1]
        rows = obs.reshape(-1, obs.shape[-1])
        if rows.shape[1] < need_dim:
            raise ValueError(
                f"{type(self).__name__}.predict: observations have {rows.shape[1]} features, need at least "
                f"{need_dim} (k_hops={self.config.k_hops}); build the env and the policy from the same config"
            )
        return rows, lead

    def _absent(self, rows: np.ndarray) -> np.ndarray:
        """Rows of slots without a live robot (absent or stuck): ``swarm_env.task.idle_rows``."""
        return task.idle_rows(rows, self.layout)

    def _encode(self, speed_frac: np.ndarray, absent: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
        """Speeds as fractions of tau (M,) -> actions in the env's space, stop for absent rows.

        Discrete: the nearest of {-tau, 0, +tau} (|fraction| <= 1/2 stops).
        """
        frac = np.where(absent, 0.0, np.clip(speed_frac, -1.0, 1.0))
        if self.discrete:
            return (np.rint(frac).astype(np.int64) + 1).reshape(lead)
        return frac.astype(np.float32).reshape(lead)

    def _gaps_rad(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ahead, behind) own gaps in radians."""
        lay = self.layout
        ahead = rows[:, lay.own_gap_ahead].astype(np.float64) * GAP_SCALE_RAD
        return ahead, rows[:, lay.own_gap_behind].astype(np.float64) * GAP_SCALE_RAD

    @property
    def longest_period_s(self) -> float:
        """Delta_t: the longest planning period of the config (kappa_max ticks), seconds."""
        return self.config.period_range_ticks[1] * self.config.tick_s

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._describe()})"

    def _describe(self) -> str:
        return f"action_type={self.config.action_type!r}"


class Alg2Policy(_ScriptedPolicy):
    """Algorithm 2 as written: move at +tau toward the larger gap if it beats the other by more than psi.

    ``ahead > behind + psi`` -> +tau (counter-clockwise, toward r_{i+1}); ``ahead < behind - psi`` -> -tau;
    otherwise stop (strictly: at |D| = psi exactly the robot stops). The waits (``Wait(Delta_t)`` while moving,
    ``Wait(lambda)`` when stopped) are the core's (``period_ticks``, ``moving_wait``, ``replan_when_stopped``). The
    paper's Delta_t is the longest period of all the robots; the core's default holds a move for the robot's own
    period instead, which differs from the paper only when the periods differ (docs/paper.md, slip 11).

    Parameters
    ----------
    config : EnvConfig
    psi_rad : float, default 0.2
        The threshold psi, radians, >= 0 (Table 1: 0.2 rad).

    Warns
    -----
    ThresholdWarning
        Once per process and value, when ``psi_rad <= 4 * tau * Delta_t``, Delta_t being the config's longest
        planning period in seconds: the paper's Lemma 1 (and with it Lemma 2's termination proof) assumes
        ``psi > 4 * tau * Delta_t``. The Table 1
        defaults (tau = 0.1 rad/s, period 0.5 s, psi = 0.2 rad) sit exactly on the boundary 4 * 0.1 * 0.5 = 0.2, so
        the default warns: that is a property of the paper's parameters (docs/paper.md, slip 4), not a bug here.
    """

    def __init__(self, config: EnvConfig, psi_rad: float = PSI_DEFAULT_RAD) -> None:
        super().__init__(config)
        psi = float(psi_rad)
        if not (math.isfinite(psi) and psi >= 0.0):
            raise ValueError(f"psi_rad must be a finite number >= 0, got {psi_rad!r}")
        self.psi_rad = psi
        bound = 4.0 * self.tau_radps * self.longest_period_s
        self.constraint_rad = bound
        if psi <= bound * (1.0 + 1e-12) and (psi, bound) not in _WARNED:
            # once per process and (psi, bound): a run builds the policy once per variant and batch, and Python's
            # own once-per-location filter sees a new location for each caller
            _WARNED.add((psi, bound))
            at = "exactly on" if math.isclose(psi, bound, rel_tol=1e-9) else "below"
            warnings.warn(
                f"Algorithm 2 threshold psi = {psi:g} rad is {at} the paper's bound 4 * tau * Delta_t = "
                f"4 * {self.tau_radps:g} rad/s * {self.longest_period_s:g} s = {bound:g} rad; Lemma 1 needs "
                f"psi > {bound:g} rad. The paper's own Table 1 values (psi = 0.2, tau = 0.1, period 0.5 s) sit "
                "exactly on this boundary: this is a real finding about the paper, kept on "
                "purpose. Raise psi_rad or shorten the planning period to satisfy the constraint.",
                ThresholdWarning,
                stacklevel=2,
            )

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        rows, lead = self._rows(observation, self.layout.local_dim)
        ahead, behind = self._gaps_rad(rows)
        frac = np.where(ahead > behind + self.psi_rad, 1.0, np.where(ahead < behind - self.psi_rad, -1.0, 0.0))
        return self._encode(frac, self._absent(rows), lead), state

    def _describe(self) -> str:
        return f"psi_rad={self.psi_rad:g}, " + super()._describe()


class Alg1Policy(_ScriptedPolicy):
    """Algorithm 1 as the paper writes it, on the env's privileged (whole-ring) observation.

    For every robot of the ring (read from ``privileged_obs``: the gap ahead of each robot starting at this one):

    - UnEven (UE) if its two gaps differ by more than ``tol_rad``; then it moves at +tau if the gap ahead is
      larger, -tau if the gap behind is larger (the paper's first two branches);
    - LocalEven (LE) otherwise; then it looks along the ring for the nearest UE robot on each side: ``minL`` hops
      behind (clockwise), ``minR`` hops ahead (counter-clockwise), -1 if none, takes their speeds ``s_L``, ``s_R``
      and moves at ``s_i = (minL * s_R + minR * s_L) / (minL + minR)``: the linear interpolation, at its position,
      between the two UE robots' speeds, so that the LE chain between them stays evenly spaced.

    Decisions made here, and why:

    * **Which side is "L".** The paper numbers robots clockwise and defines ``LN_i(k) = r_{i-k}`` and
      ``RN_i(k) = r_{i+k}``. Our numbering is the mirror image (counter-clockwise), so ``LN_i(k)`` is the k-th
      robot *behind* (clockwise, the ``own_gap_behind`` side) and ``RN_i(k)`` the k-th robot *ahead*
      (counter-clockwise). The formula is symmetric under swapping (minL, s_L) with (minR, s_R), so the naming
      cannot change any speed; only the pairing of each distance with its own robot's speed matters.
    * **"Speed of LN_i(minL)" in a synchronous batched world.** All robots decide on the same tick from the same
      snapshot, so the speed used is the one that UE robot *takes this tick by its own rule* (+tau or -tau from its
      own two gaps, computed here from the ring), not the speed it reported last tick (that would lag one tick).
    * **The slips (docs/paper.md, slip 3).** ``s_R = 0`` if ``minR == -1`` (the text says minL); if both are -1 (no UE
      robot: the global even state) ``s_i = 0`` instead of 0/0. On a whole ring, one side finds a UE robot iff the
      other does (the search wraps around), so exactly one -1 never happens.
    * **Equality tolerance.** The gaps are float sums of angles and the observation stores them as float32
      (about 2e-7 rad resolution at pi), so ``xi_i == xi_{i-1}`` essentially never holds exactly: every robot would
      be UE forever and the LE branch (the whole interpolation idea) would be dead code. Two gaps are "equal" when
      they differ by at most ``tol_rad`` (default 1e-3 rad). Note that a UE robot moves tau * tick = 0.01 rad per
      tick at Table 1 values, ten times the default tolerance, so in discrete time it chatters around equality
      instead of landing on it (see docs/claims.md, Theorem 1).

    The ring carries no liveness flags: stuck robots in it are treated like the others (they cannot move anyway).
    The action is ``s_i / tau`` (continuous); with discrete actions the nearest of {-tau, 0, +tau}.

    Parameters
    ----------
    config : EnvConfig
        Must have ``privileged_obs=True``.
    tol_rad : float, default 1e-3
        Two gaps closer than this count as equal, radians, >= 0.
    """

    def __init__(self, config: EnvConfig, tol_rad: float = TOL_DEFAULT_RAD) -> None:
        super().__init__(config)
        if not config.privileged_obs:
            raise ValueError(
                "Alg1Policy needs the whole ring (the paper's idealised global information): build the env and "
                "the policy with privileged_obs=True"
            )
        tol = float(tol_rad)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ValueError(f"tol_rad must be a finite number >= 0, got {tol_rad!r}")
        self.tol_rad = tol

    def speeds_radps(self, observation: Any) -> np.ndarray:
        """Algorithm 1's angular speed s_i (rad/s) for each row (M,) (0 for absent rows)."""
        lay = self.layout
        need = lay.local_dim + 2 * lay.n_slots
        obs = np.asarray(observation)
        if obs.ndim >= 1 and obs.shape[-1] < need:
            raise ValueError(
                f"Alg1Policy.predict: observations have {obs.shape[-1]} features, the privileged observation has "
                f"{need}; set privileged_obs=True in the env's config (Algorithm 1 needs the whole ring)"
            )
        rows, _ = self._rows(obs, need)
        s = _alg1_kernel(np.ascontiguousarray(rows), lay.ring_gaps.start, lay.n_slots, self.tol_rad, self.tau_radps,
                         GAP_SCALE_RAD, self._cap_gain_per_s)
        return np.where(self._absent(rows), 0.0, s)

    _cap_gain_per_s = math.inf
    """UnEven speed = sign(D) * min(tau, |D| * gain), D = gap ahead - gap behind; inf: always tau (the paper)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        s = self.speeds_radps(observation)
        obs = np.asarray(observation)
        rows, lead = self._rows(obs, self.layout.dim)
        return self._encode(s / self.tau_radps, self._absent(rows), lead), state

    def _describe(self) -> str:
        return f"tol_rad={self.tol_rad:g}, " + super()._describe()


@numba.njit(cache=True, inline="always")
def _ring_diff(rows, r, base, m, count, scale):
    """Gap ahead minus gap behind of ring robot m of row r, radians."""
    behind = rows[r, base + (m - 1 if m > 0 else count - 1)]
    return (rows[r, base + m] - behind) * scale


@numba.njit(cache=True, inline="always")
def _ue_speed(d, tau, gain):
    """An UnEven robot's speed: toward its larger gap, at tau, or at |d| * gain if that is less (gain = inf: tau)."""
    v = min(tau, abs(d) * gain)
    return v if d > 0 else -v


@numba.njit(cache=True)
def _alg1_kernel(rows, base, n, tol, tau, scale, gain):
    """Algorithm 1's speed for every row (see Alg1Policy; ``gain`` caps the UnEven speeds, see Alg1CappedPolicy);
    the searches for the nearest UnEven robot on each side stop at the first one found, so a row costs O(1) hops
    while the ring is uneven and O(n) once even."""
    out = np.zeros(rows.shape[0])
    for r in range(rows.shape[0]):
        count = 0
        while count < n and rows[r, base + count] >= 0.0:
            count += 1
        if count == 0:
            continue
        d0 = _ring_diff(rows, r, base, 0, count, scale)
        if abs(d0) > tol:
            out[r] = _ue_speed(d0, tau, gain)
            continue
        min_r = -1
        s_r = 0.0
        for m in range(1, count):
            d = _ring_diff(rows, r, base, m, count, scale)
            if abs(d) > tol:
                min_r = m
                s_r = _ue_speed(d, tau, gain)
                break
        if min_r < 0:
            continue  # no UnEven robot anywhere: the global even state, s_i = 0
        s_l = 0.0
        last = min_r
        for m in range(count - 1, 0, -1):
            d = _ring_diff(rows, r, base, m, count, scale)
            if abs(d) > tol:
                last = m
                s_l = _ue_speed(d, tau, gain)
                break
        min_l = count - last
        out[r] = (min_l * s_r + min_r * s_l) / (min_l + min_r)
    return out


class Alg1CappedPolicy(Alg1Policy):
    """A discrete-time variant of Algorithm 1 (ours, not the paper's): UnEven robots slow down near equality.

    The paper's Algorithm 1 assumes instantaneous, exact actuation: an UnEven robot moves at tau until its two gaps
    are equal, and stops there. With a clock tick lambda it moves tau * lambda per tick, overshoots equality and
    chatters around it (docs/claims.md, Theorem 1). Here an UnEven robot with gap difference D (ahead minus
    behind) moves at ``sign(D) * min(tau, |D| / (cap_ticks * lambda))``: far from equality exactly as Algorithm 1,
    near it a step of at most |D| / cap_ticks. One tick changes a robot's D by twice its own step plus one step of
    each neighbour, so with the default ``cap_ticks = 4`` no step can overshoot equality on its own account. The
    LocalEven robots interpolate the (capped) speeds of the nearest UnEven ones, as in Algorithm 1.

    Every robot must plan every tick (``period_ticks = 1``, ``synchronous``): the cap is per tick.

    Parameters
    ----------
    config : EnvConfig
        Must have ``privileged_obs=True``.
    tol_rad : float, default 1e-3
        As for :class:`Alg1Policy`.
    cap_ticks : float, default 4
        The step near equality is |D| / cap_ticks per tick, > 0 (larger is gentler).
    """

    def __init__(self, config: EnvConfig, tol_rad: float = TOL_DEFAULT_RAD, cap_ticks: float = 4.0) -> None:
        super().__init__(config, tol_rad=tol_rad)
        cap = float(cap_ticks)
        if not (math.isfinite(cap) and cap > 0.0):
            raise ValueError(f"cap_ticks must be a finite number > 0, got {cap_ticks!r}")
        self.cap_ticks = cap
        self._cap_gain_per_s = 1.0 / (cap * config.tick_s)

    def _describe(self) -> str:
        return f"cap_ticks={self.cap_ticks:g}, " + super()._describe()


class MidpointPolicy(_ScriptedPolicy):
    """The naive rule the paper starts from (Section 3.2): move toward the middle of your two neighbours.

    The midpoint of r_{i-1} and r_{i+1} is (ahead - behind) / 2 away (counter-clockwise if positive); the robot
    commands the speed that covers ``gain`` times that in one planning period, clipped to [-tau, tau]::

        command = gain * (gap_ahead - gap_behind) / 2 / (period_ticks * tick_s)

    (the config's shortest period ``period_ticks``: robots with longer periods overshoot). With discrete actions the
    command is rounded to the nearest of {-tau, 0, +tau}.

    It can oscillate, as the paper warns: with ``gain = 1`` and synchronous planning every robot jumps to its
    neighbours' midpoint at once, the ring's alternating mode (gaps a, b, a, b, ... with even n) maps to itself
    with its sign flipped, forever. ``gain = 0.5`` damps it (each robot goes half way).

    Parameters
    ----------
    config : EnvConfig
    gain : float, default 1.0
        The fraction of the way to the midpoint covered per planning period, > 0.
    """

    def __init__(self, config: EnvConfig, gain: float = 1.0) -> None:
        super().__init__(config)
        gain = float(gain)
        if not (math.isfinite(gain) and gain > 0.0):
            raise ValueError(f"gain must be a finite number > 0, got {gain!r}")
        self.gain = gain
        self.period_s = config.period_ticks * config.tick_s

    def predict(self, observation, state=None, episode_start=None, deterministic=True) -> tuple[np.ndarray, Any]:
        rows, lead = self._rows(observation, self.layout.local_dim)
        ahead, behind = self._gaps_rad(rows)
        command = self.gain * (ahead - behind) / 2.0 / self.period_s
        return self._encode(command / self.tau_radps, self._absent(rows), lead), state

    def _describe(self) -> str:
        return f"gain={self.gain:g}, " + super()._describe()
