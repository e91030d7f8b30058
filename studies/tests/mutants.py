"""Named mutants of Algorithm 1, Algorithm 2 and the metrics: plausible wrong implementations the claims tests
must catch (``test_claims.py::test_every_mutant_fails_a_claims_test``).

A mutant never edits the real code: it is a subclass of a policy or of the core, or a wrapper around a metrics
kernel, put in place of the real one by ``apply(name)``. As a pytest plugin this module applies the mutant named by
the environment variable ``SWARM_ENV_MUTANT`` before the test modules are imported, so that their
``from swarm_env... import X`` picks up the mutant::

    SWARM_ENV_MUTANT=alg1_localeven_stop PYTHONPATH=tests python -m pytest -p mutants tests/test_claims.py -x

Each mutant's docstring says what it changes and why it is a plausible slip.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable

import numpy as np

from swarm_env import core as _core
from swarm_env import metrics as _metrics
from swarm_env.baselines import paper as _paper
from swarm_env.observations import GAP_SCALE_RAD

ENV_VAR = "SWARM_ENV_MUTANT"
TWO_PI = 2.0 * math.pi


# ================================================================================================ Algorithm 1
def _ring_terms(pol: _paper.Alg1Policy, observation) -> tuple[np.ndarray, ...]:
    """Per row of the privileged observation: the ring's gap differences D (M, n) (ahead minus behind, radians,
    robot 0 = the row's own robot), the UnEven mask (M, n) and the number of robots on the ring (M,)."""
    lay = pol.layout
    rows = np.asarray(observation).reshape(-1, lay.dim)
    ring = rows[:, lay.ring_gaps].astype(np.float64)
    count = np.sum(ring >= 0.0, axis=1)
    n = ring.shape[1]
    m = np.arange(n)
    prev = np.where(m[None, :] > 0, m[None, :] - 1, count[:, None] - 1)
    behind = np.take_along_axis(ring, np.clip(prev, 0, n - 1), axis=1)
    d = np.where(m[None, :] < count[:, None], (ring - behind) * GAP_SCALE_RAD, 0.0)
    return d, np.abs(d) > pol.tol_rad, count


class _Alg1Mutant(_paper.Alg1Policy):
    """Algorithm 1 with the real kernel's speeds changed by ``_mutate`` (rows of absent robots stay 0)."""

    def speeds_radps(self, observation) -> np.ndarray:
        s = super().speeds_radps(observation)
        d, ue, count = _ring_terms(self, observation)
        rows = np.asarray(observation).reshape(-1, self.layout.dim)
        return np.where(self._absent(rows), 0.0, self._mutate(s, d, ue, count))

    def _mutate(self, s, d, ue, count):  # pragma: no cover - overridden
        raise NotImplementedError


class Alg1LocalEvenBangBang(_Alg1Mutant):
    """The LocalEven branch disabled: every robot moves at +-tau toward its larger gap (pure bang-bang), stopping
    only at exact equality. The worst-case times match Algorithm 1's; the fan-shaped opening does not exist."""

    def _mutate(self, s, d, ue, count):
        return np.where(ue[:, 0], s, self.tau_radps * np.sign(d[:, 0]))


class Alg1LocalEvenStop(_Alg1Mutant):
    """LocalEven robots stop instead of interpolating their UnEven neighbours' speeds."""

    def _mutate(self, s, d, ue, count):
        return np.where(ue[:, 0], s, 0.0)


class Alg1LocalEvenSignFlipped(_Alg1Mutant):
    """LocalEven robots move at minus the interpolated speed."""

    def _mutate(self, s, d, ue, count):
        return np.where(ue[:, 0], s, -s)


class Alg1SignFlipped(_Alg1Mutant):
    """Every speed sign-flipped: UnEven robots move toward their smaller gap (the paper's clockwise convention
    taken literally in our counter-clockwise numbering), LocalEven robots interpolate those speeds."""

    def _mutate(self, s, d, ue, count):
        return -s


class Alg1PairingSwapped(_Alg1Mutant):
    """The interpolation with each distance paired with its own side's speed,
    s = (minL s_L + minR s_R) / (minL + minR): the nearer UnEven robot gets the smaller weight."""

    def _mutate(self, s, d, ue, count):
        n = d.shape[1]
        m = np.arange(n)[None, :]
        ahead = ue & (m >= 1)
        min_r = np.where(ahead.any(axis=1), np.argmax(ahead, axis=1), -1)
        last = n - 1 - np.argmax(ahead[:, ::-1], axis=1)
        min_l = count - last
        tau = self.tau_radps
        s_r = tau * np.sign(np.take_along_axis(d, np.clip(min_r, 0, n - 1)[:, None], axis=1)[:, 0])
        s_l = tau * np.sign(np.take_along_axis(d, np.clip(last, 0, n - 1)[:, None], axis=1)[:, 0])
        with np.errstate(invalid="ignore", divide="ignore"):
            swapped = (min_l * s_l + min_r * s_r) / (min_l + min_r)
        le = ~ue[:, 0] & (min_r > 0)
        return np.where(le, swapped, s)


# ================================================================================================ Algorithm 2
class Alg2SignFlipped(_paper.Alg2Policy):
    """Moves toward the smaller gap."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        a, state = super().predict(observation, state, episode_start, deterministic)
        return (2 - a if self.discrete else -a), state


class Alg2ThresholdUnscaled(_paper.Alg2Policy):
    """Compares the observed gaps, stored in units of pi, with psi in radians: the threshold is pi * psi."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        rows, lead = self._rows(observation, self.layout.local_dim)
        ahead = rows[:, self.layout.own_gap_ahead].astype(np.float64)
        behind = rows[:, self.layout.own_gap_behind].astype(np.float64)
        psi = self.psi_rad
        frac = np.where(ahead > behind + psi, 1.0, np.where(ahead < behind - psi, -1.0, 0.0))
        return self._encode(frac, self._absent(rows), lead), state


class Alg2LowerThresholdSign(_paper.Alg2Policy):
    """The second comparison with the wrong sign, ``ahead < behind + psi``: a robot inside the dead band moves
    backwards instead of stopping."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        rows, lead = self._rows(observation, self.layout.local_dim)
        ahead, behind = self._gaps_rad(rows)
        psi = self.psi_rad
        frac = np.where(ahead > behind + psi, 1.0, np.where(ahead < behind + psi, -1.0, 0.0))
        return self._encode(frac, self._absent(rows), lead), state


class DroppedWaitCore(_core.Core):
    """Algorithm 2 without ``Wait(Delta_t)``: a moving robot plans again on the next tick instead of holding its
    command for its period (every live robot plans every tick)."""

    def _step(self, command_radps):  # every tick, from step() and step_commands() alike, goes through _step
        self.countdown_ticks[self.live] = 0
        super()._step(command_radps)


class StoppedWaitsFullPeriodCore(_core.Core):
    """Algorithm 2 without ``Wait(lambda)``: a robot that chose to stop waits its whole period before planning
    again (as if ``replan_when_stopped`` were off)."""

    def _step(self, command_radps):
        planning = self.live & (self.countdown_ticks == 0)
        super()._step(command_radps)
        stopped = planning & (self.cmd_radps == 0.0)
        self.countdown_ticks[stopped] = self.period_ticks[stopped] - 1


class WaitLongestPeriodCore(_core.Core):
    """Algorithm 2's ``Wait(Delta_t)`` as the longest period whatever the config says: every robot that plans a
    move holds it for kappa_max ticks (the literal reading, ``moving_wait="longest_period"``) even under the
    default ``moving_wait="own_period"``; the two agree when every period is equal."""

    def _step(self, command_radps):
        planning = self.live & (self.countdown_ticks == 0)
        super()._step(command_radps)
        moving = planning & (self.cmd_radps != 0.0)
        longest = np.maximum(self.config.period_range_ticks[1], self.period_ticks.max(axis=1, keepdims=True))
        self.countdown_ticks[moving] = np.broadcast_to(longest, self.countdown_ticks.shape)[moving] - 1


class IgnoresSpeedMapCore(_core.Core):
    """The core ignoring the body's speed map: every robot is capped at omega / (rad + robot radius), the speed on
    the enclosing circle's path, as if every body were its circle (the paper's tau = omega / rad taken as the
    real robots' angular speed everywhere); on a polygon the robots then run too fast near the vertices."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        body = copy.copy(self.body)
        body.is_circle = True
        body.path_h_m = np.array([body.rad_m + body.standoff_m])
        self.body = body


class Alg2NotStrict(_paper.Alg2Policy):
    """``>=`` for ``>``: a robot whose two gaps differ by exactly psi moves (the paper: "if xi_i > xi_{i-1} + psi")."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        rows, lead = self._rows(observation, self.layout.local_dim)
        ahead, behind = self._gaps_rad(rows)
        psi = self.psi_rad
        frac = np.where(ahead >= behind + psi, 1.0, np.where(ahead <= behind - psi, -1.0, 0.0))
        return self._encode(frac, self._absent(rows), lead), state


# ================================================================================================ metrics
_REAL_GAP_STATS = _metrics.gap_stats_kernel


def _wrap_gap_stats(after: Callable) -> Callable:
    def kernel(angle, live, lnxt, env_mask, theta, delta, max_gap, min_gap, gap_var, gap_var_rel, n_alive, margin,
               safe, goal):
        _REAL_GAP_STATS(angle, live, lnxt, env_mask, theta, delta, max_gap, min_gap, gap_var, gap_var_rel, n_alive,
                        margin, safe, goal)
        after(angle, live, env_mask, theta, delta, max_gap, gap_var, n_alive, safe, goal)

    return kernel


def _goal_without_delta(angle, live, env_mask, theta, delta, max_gap, gap_var, n_alive, safe, goal):
    """G(delta) tested as max gap <= 2 pi / n: delta dropped."""
    n = np.maximum(n_alive, 1)
    goal[env_mask] = (max_gap <= TWO_PI / n + _metrics.EPS_RAD)[env_mask]


def _max_gap_skips_wrap(angle, live, env_mask, theta, delta, max_gap, gap_var, n_alive, safe, goal):
    """The gaps taken as ``diff(sort(angles))``: the gap that wraps past 2 pi is forgotten."""
    inner = np.diff(np.sort(np.where(live, angle, np.nan), axis=1), axis=1)  # NaN past the last live robot
    with np.errstate(invalid="ignore"):
        mx = np.where(np.all(np.isnan(inner), axis=1), TWO_PI, np.nanmax(np.nan_to_num(inner, nan=-1.0), axis=1))
    n = np.maximum(n_alive, 1)
    m = env_mask
    max_gap[m] = mx[m]
    safe[m] = ((n_alive >= 2) & (mx <= theta + _metrics.EPS_RAD))[m]
    goal[m] = (mx <= TWO_PI / n + delta + _metrics.EPS_RAD)[m]


def _variance_unsquared(angle, live, env_mask, theta, delta, max_gap, gap_var, n_alive, safe, goal):
    """Lemma 2's variance as sum |gap - 2 pi / n| (absolute values instead of squares)."""
    a = np.where(live, angle, np.nan)
    s = np.sort(a, axis=1)
    n = np.maximum(n_alive, 1)
    first = s[:, :1]
    last = np.take_along_axis(s, (n - 1)[:, None], axis=1)
    wrap = first + TWO_PI - last
    inner = np.nan_to_num(np.diff(s, axis=1), nan=0.0)
    ideal = (TWO_PI / n)[:, None]
    cols = np.arange(inner.shape[1])[None, :] < (n - 1)[:, None]
    dev = np.sum(np.where(cols, np.abs(inner - ideal), 0.0), axis=1) + np.abs(wrap[:, 0] - ideal[:, 0])
    gap_var[env_mask] = dev[env_mask]


# ================================================================================================ registry
def _policy(module_attr: str, cls: type) -> Callable[[], list[tuple[object, str, object]]]:
    return lambda: [(_paper, module_attr, cls)]


MUTANTS: dict[str, tuple[str, Callable[[], list[tuple[object, str, object]]]]] = {
    "alg1_localeven_bang_bang": (Alg1LocalEvenBangBang.__doc__, _policy("Alg1Policy", Alg1LocalEvenBangBang)),
    "alg1_localeven_stop": (Alg1LocalEvenStop.__doc__, _policy("Alg1Policy", Alg1LocalEvenStop)),
    "alg1_localeven_sign_flipped": (Alg1LocalEvenSignFlipped.__doc__,
                                    _policy("Alg1Policy", Alg1LocalEvenSignFlipped)),
    "alg1_sign_flipped": (Alg1SignFlipped.__doc__, _policy("Alg1Policy", Alg1SignFlipped)),
    "alg1_pairing_swapped": (Alg1PairingSwapped.__doc__, _policy("Alg1Policy", Alg1PairingSwapped)),
    "alg2_sign_flipped": (Alg2SignFlipped.__doc__, _policy("Alg2Policy", Alg2SignFlipped)),
    "alg2_threshold_unscaled": (Alg2ThresholdUnscaled.__doc__, _policy("Alg2Policy", Alg2ThresholdUnscaled)),
    "alg2_lower_threshold_sign": (Alg2LowerThresholdSign.__doc__, _policy("Alg2Policy", Alg2LowerThresholdSign)),
    "alg2_dropped_wait": (DroppedWaitCore.__doc__, lambda: [(_core, "Core", DroppedWaitCore)]),
    "alg2_stopped_waits_full_period": (StoppedWaitsFullPeriodCore.__doc__,
                                       lambda: [(_core, "Core", StoppedWaitsFullPeriodCore)]),
    "alg2_threshold_not_strict": (Alg2NotStrict.__doc__, _policy("Alg2Policy", Alg2NotStrict)),
    "alg2_wait_longest_period": (WaitLongestPeriodCore.__doc__, lambda: [(_core, "Core", WaitLongestPeriodCore)]),
    "core_ignores_speed_map": (IgnoresSpeedMapCore.__doc__, lambda: [(_core, "Core", IgnoresSpeedMapCore)]),
    "metrics_goal_without_delta": (_goal_without_delta.__doc__,
                                   lambda: [(_metrics, "gap_stats_kernel", _wrap_gap_stats(_goal_without_delta))]),
    "metrics_max_gap_skips_wrap": (_max_gap_skips_wrap.__doc__,
                                   lambda: [(_metrics, "gap_stats_kernel", _wrap_gap_stats(_max_gap_skips_wrap))]),
    "metrics_variance_unsquared": (_variance_unsquared.__doc__,
                                   lambda: [(_metrics, "gap_stats_kernel", _wrap_gap_stats(_variance_unsquared))]),
}


def apply(name: str) -> list[tuple[object, str, object]]:
    """Put mutant ``name`` in place; returns the (module, attribute, original) triples to undo it."""
    if name not in MUTANTS:
        raise ValueError(f"unknown mutant {name!r}; known: {', '.join(MUTANTS)}")
    undo = []
    for module, attr, value in MUTANTS[name][1]():
        undo.append((module, attr, getattr(module, attr)))
        setattr(module, attr, value)
    return undo


def pytest_configure(config) -> None:
    """As a plugin (``-p mutants``): apply the mutant named by ``SWARM_ENV_MUTANT`` before collection."""
    name = os.environ.get(ENV_VAR, "")
    if name:
        apply(name)


def pytest_report_header(config) -> str:
    return f"mutant: {os.environ.get(ENV_VAR) or 'none'}"
