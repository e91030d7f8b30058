"""Summaries of episode records: success, robust central values and honest uncertainty.

Per (policy, scenario):

- ``success_rate``: fraction of episodes that reached G(delta).
- ``time_to_goal_median_s`` and ``time_to_goal_iqr_s``: over the episodes that reached G.
- ``time_to_goal_iqm_s`` with ``time_to_goal_iqm_ci95_s``: the interquartile mean over ALL episodes, an episode that
  never reached G counting as the episode length (a censored value, so a policy cannot look fast by failing
  often), with a 95 % stratified bootstrap confidence interval (strata: the scenario's variants, resampled
  separately; ``scipy.stats.bootstrap``, percentile method, 2000 resamples, fixed seed).
- ``time_over_bound_median``: median of time_to_goal / lower_bound over episodes that reached G with a bound > 0
  (1 is the physical limit).
- ``safe_rate_mean``: mean fraction of ticks in S(theta).
- ``recovery_median_s``: median recovery time over failures that recovered; ``recovered_rate``: fraction of failures
  followed by an entry into G; ``safe_during_recovery_rate``: fraction of episodes with failures whose
  recoveries all stayed safe.
- ``final_excess_median_rad``: median of the final max gap minus 2*pi/n.
- transport scenarios only (None elsewhere): ``transport_success_rate`` (carried to the target without tipping),
  ``transport_time_median_s`` (over successes) and ``max_load_share_median`` (the largest single robot's share of
  the weight while carried).
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np


def _median(x: Sequence[float]) -> float | None:
    return float(np.median(x)) if len(x) else None


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % (scipy.stats.trim_mean with 25 % cut from each end)."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(x, dtype=np.float64), 0.25))


def stratified_iqm_ci(strata: Sequence[np.ndarray], confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """95 % bootstrap CI of the IQM of the pooled strata, each stratum resampled on its own."""
    from scipy.stats import bootstrap, trim_mean

    data = tuple(np.asarray(s, dtype=np.float64) for s in strata if len(s))
    pooled = np.concatenate(data) if data else np.zeros(0)
    if pooled.size == 0:
        return (float("nan"), float("nan"))
    if np.all(pooled == pooled[0]) or any(len(s) < 2 for s in data):
        v = iqm(pooled)
        return (v, v) if np.all(pooled == pooled[0]) else (float("nan"), float("nan"))

    def stat(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        return trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = bootstrap(
            data, stat, n_resamples=2000, confidence_level=confidence, method="percentile", vectorized=True,
            paired=False, rng=np.random.default_rng(seed),
        )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _transport(recs: list[dict[str, Any]]) -> dict[str, Any]:
    carried = [r for r in recs if r.get("transport_success") is not None]
    if not carried:
        return {"transport_success_rate": None, "transport_time_median_s": None, "max_load_share_median": None}
    ok = [r["transport_time_s"] for r in carried if r["transport_success"]]
    shares = [r["max_load_share"] for r in carried if r["max_load_share"] is not None]
    return {
        "transport_success_rate": len(ok) / len(carried),
        "transport_time_median_s": _median(ok),
        "max_load_share_median": _median(shares),
    }


def summarize(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary per (policy, scenario), in first-seen order (definitions in the module docstring)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        groups[(r["policy"], r["scenario"])].append(r)
    out = []
    for (policy, scenario), recs in groups.items():
        reached = [r for r in recs if r["reached_goal"]]
        times = [r["time_to_goal_s"] for r in reached]
        by_variant: dict[str, list[float]] = defaultdict(list)
        for r in recs:
            by_variant[r["variant"]].append(r["time_to_goal_s"] if r["reached_goal"] else r["episode_s"])
        censored = np.concatenate([np.asarray(v) for v in by_variant.values()])
        lo, hi = stratified_iqm_ci([np.asarray(v) for v in by_variant.values()])
        ratios = [r["time_to_goal_over_lower_bound"] for r in reached if r["time_to_goal_over_lower_bound"]]
        recov = [t for r in recs for t in r["recovery_times_s"]]
        with_fail = [r for r in recs if r["failures"]]
        out.append(
            {
                "policy": policy,
                "scenario": scenario,
                "episodes": len(recs),
                "success_rate": len(reached) / len(recs),
                "time_to_goal_median_s": _median(times),
                "time_to_goal_iqr_s": (
                    [float(np.percentile(times, 25)), float(np.percentile(times, 75))] if times else None
                ),
                "time_to_goal_iqm_s": iqm(censored),
                "time_to_goal_iqm_ci95_s": [lo, hi],
                "time_over_bound_median": _median(ratios),
                "safe_rate_mean": float(np.mean([r["safe_rate"] for r in recs])),
                "failures": int(sum(r["failures"] for r in recs)),
                "recovery_median_s": _median([t for t in recov if t is not None]),
                "recovered_rate": (sum(t is not None for t in recov) / len(recov)) if recov else None,
                "safe_during_recovery_rate": (
                    sum(bool(r["safe_during_recovery"]) for r in with_fail) / len(with_fail) if with_fail else None
                ),
                "final_excess_median_rad": float(np.median([r["final_max_gap_excess_rad"] for r in recs])),
                **_transport(recs),
            }
        )
    return out


PERMUTATIONS = 10_000
"""Random relabellings of a permutation test of P(X > Y) = 1/2: its p-value cannot go below 1 / (R + 1) = 1e-4,
which leaves Holm room for a table of up to 500 pairs at 5 %."""


def improvement_permutation_p(
    x_tasks: Sequence[Sequence[float]], y_tasks: Sequence[Sequence[float]], rng: np.random.Generator,
    reps: int = PERMUTATIONS,
) -> float:
    """Two-sided p-value of P(X > Y) = 1/2 by a stratified permutation test.

    The statistic is the probability of improvement, the per-task Mann-Whitney U over n m averaged over the tasks
    that have episodes of both policies (ties count one half). Under the null hypothesis that, on every task, X's
    and Y's episodes come from one distribution, their labels are exchangeable within the task: each of ``reps``
    relabellings shuffles the pooled episodes of every task, keeping each policy's count, and recomputes the
    statistic. The p-value is ``(k + 1) / (reps + 1)``, k the relabellings whose statistic is at least as far from
    1/2 as the observed one: a valid test at any number of episodes (it rejects a true null with probability at
    most its level), ties and scores capped at 1 included.

    Parameters
    ----------
    x_tasks, y_tasks : sequences of (n_k,) and (m_k,) scores
        The two policies' episode scores, task by task (``x_tasks[k]`` and ``y_tasks[k]`` are the same task).
    rng : numpy.random.Generator
        The relabellings' generator.
    reps : int
        Relabellings (``PERMUTATIONS`` on the boards).
    """
    from scipy.stats import rankdata

    if len(x_tasks) != len(y_tasks):
        raise ValueError(f"x and y must cover the same tasks, got {len(x_tasks)} and {len(y_tasks)}")
    pairs = [(np.asarray(x, float), np.asarray(y, float)) for x, y in zip(x_tasks, y_tasks) if len(x) and len(y)]
    if not pairs:
        raise ValueError("no task has episodes of both policies")
    observed = 0.0
    perm = np.zeros(reps)
    for x, y in pairs:
        n, m = len(x), len(y)
        # U of X = (sum of X's midranks in the pooled sample) - n (n + 1) / 2: the midranks do not change when the
        # labels are shuffled, so a relabelling is a choice of which n of the pooled midranks are X's
        ranks = rankdata(np.concatenate([x, y]))
        shift, pairs_nm = n * (n + 1) / 2, n * m
        observed += (ranks[:n].sum() - shift) / pairs_nm
        chosen = np.argsort(rng.random((reps, n + m)), axis=1)[:, :n]
        perm += (ranks[chosen].sum(axis=1) - shift) / pairs_nm
    observed /= len(pairs)
    perm /= len(pairs)
    # every statistic is a multiple of 1 / (2 * prod n m) over the tasks: compare with a little slack for rounding
    extreme = int(np.sum(np.abs(perm - 0.5) >= abs(observed - 0.5) - 1e-12))
    return (extreme + 1) / (reps + 1)
