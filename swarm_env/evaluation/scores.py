"""Normalised episode scores and the aggregate statistics of the v1 leaderboard.

Every episode gets a score in [0, 1] (1: as good as the physical limit allows):

- **formation** (precision, scale, realism, bodies): ``lower_bound_s / time_to_goal_s``, the clock-aware bound over
  the time the policy took to reach G(delta); 0 if it never did; 1 if the start was already in G.
- **resilience**: ``safe_rate_after_bound``, the fraction of ticks in S(theta) from the bound's tick to the end of
  the episode. Before that tick no controller could have formed the structure, so it is left out; after it, every
  tick unsafe (a burst of failures that opened a gap wider than theta, a slow recovery) costs the same. 0 if the
  bound's tick is past the episode's end (nothing to score).
- **transport**: 0 unless the body was carried to its target without tipping; then ``1 / (n * max_load_share)``
  with n the live robots at the end: 1 when the largest load share is the even share 1/n, less when one robot
  carries more.

Aggregates follow the definitions of Agarwal et al., *Deep Reinforcement Learning at the Edge of the Statistical
Precipice* (NeurIPS 2021), written here with numpy and scipy. A *task* is one variant of one scenario (its episodes
are the runs of that task):

- **IQM**: the interquartile mean of all scores pooled over the tasks (``scipy.stats.trim_mean``, 25 % cut from
  each end).
- **Stratified bootstrap CI**: resample the episodes of every task with replacement, separately, recompute the
  statistic; the 95 % CI is the 2.5 and 97.5 percentiles of 2000 resamples (percentile method, fixed seed).
- **Performance profile**: for a threshold tau, the fraction of episodes with score > tau, averaged over tasks,
  with a pointwise stratified-bootstrap band.
- **Probability of improvement** P(X > Y): for every task, the fraction of episode pairs (x from X, y from Y) with
  x > y, ties counting one half (the Mann-Whitney U statistic divided by the number of pairs,
  ``scipy.stats.mannwhitneyu``), averaged over tasks; its CI from a stratified bootstrap that resamples X's and Y's
  episodes of every task independently. Two policies *cannot be told apart* when that CI contains 0.5.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

RESAMPLES = 2000  # bootstrap resamples
CONFIDENCE = 0.95
SCORE_KINDS = ("formation", "resilience", "transport")


def episode_score(record: Mapping[str, Any], kind: str) -> float:
    """The normalised score in [0, 1] of one episode record (definitions in the module docstring)."""
    if kind == "formation":
        if not record["reached_goal"]:
            return 0.0
        t, lb = record["time_to_goal_s"], record["lower_bound_s"]
        if t <= 0 or not lb:
            return 1.0  # started in G (or the bound is 0: nothing to do)
        return float(min(1.0, lb / t))
    if kind == "resilience":
        s = record["safe_rate_after_bound"]
        return 0.0 if s is None else float(min(1.0, max(0.0, s)))
    if kind == "transport":
        share, n = record["max_load_share"], record["n_alive_final"]
        if not record["transport_success"] or not share or n < 1:
            return 0.0
        return float(min(1.0, 1.0 / (n * share)))
    raise ValueError(f"unknown score kind {kind!r}; choose one of {', '.join(SCORE_KINDS)}")


def episode_failed(record: Mapping[str, Any], kind: str) -> bool:
    """Whether an episode failed its task: never reached G (formation), ended outside S(theta) (resilience), was
    not carried to its target (transport)."""
    if kind == "formation":
        return not record["reached_goal"]
    if kind == "resilience":
        return record["final_max_gap_rad"] > record["theta"] + 1e-9
    return not record["transport_success"]


def _iqm_rows(x: np.ndarray) -> np.ndarray:
    from scipy.stats import trim_mean

    return np.asarray(trim_mean(x, 0.25, axis=-1))


def _resample(tasks: Sequence[np.ndarray], rng: np.random.Generator, reps: int) -> np.ndarray:
    """(reps, total) pooled scores, each task's episodes resampled with replacement on their own."""
    return np.concatenate([t[rng.integers(0, len(t), (reps, len(t)))] for t in tasks], axis=1)


def _ci(samples: np.ndarray) -> tuple[float, float]:
    a = (1 - CONFIDENCE) / 2
    return float(np.quantile(samples, a)), float(np.quantile(samples, 1 - a))


def _tasks(tasks: Sequence[Sequence[float]]) -> list[np.ndarray]:
    out = [np.asarray(t, dtype=np.float64) for t in tasks if len(t)]
    if not out:
        raise ValueError("no scores: give at least one task with at least one episode")
    return out


def iqm_with_ci(tasks: Sequence[Sequence[float]], seed: int = 0) -> tuple[float, float, float]:
    """(IQM, CI low, CI high) of the pooled scores of ``tasks`` (one sequence of episode scores per task)."""
    t = _tasks(tasks)
    point = float(_iqm_rows(np.concatenate(t)))
    boot = _iqm_rows(_resample(t, np.random.default_rng(seed), RESAMPLES))
    lo, hi = _ci(boot)
    return point, lo, hi


def median_with_ci(tasks: Sequence[Sequence[float]], seed: int = 0) -> tuple[float, float, float]:
    """(median, CI low, CI high) of the pooled values of ``tasks``, with the same stratified bootstrap as the IQM
    (e.g. recovery times in seconds, one sequence per task)."""
    t = _tasks(tasks)
    point = float(np.median(np.concatenate(t)))
    lo, hi = _ci(np.median(_resample(t, np.random.default_rng(seed), RESAMPLES), axis=1))
    return point, lo, hi


def performance_profile(
    tasks: Sequence[Sequence[float]], taus: np.ndarray, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of episodes with score > tau, averaged over tasks, for every tau; with a pointwise 95 % band.
    Returns (profile, low, high), each shaped like ``taus``."""
    t = _tasks(tasks)
    taus = np.asarray(taus, dtype=np.float64)

    def prof(per_task: Sequence[np.ndarray]) -> np.ndarray:
        # per_task[k]: (..., n_k) scores -> (..., len(taus))
        return np.mean([np.mean(s[..., None] > taus, axis=-2) for s in per_task], axis=0)

    rng = np.random.default_rng(seed)
    boot = prof([s[rng.integers(0, len(s), (RESAMPLES, len(s)))] for s in t])
    a = (1 - CONFIDENCE) / 2
    return prof(t), np.quantile(boot, a, axis=0), np.quantile(boot, 1 - a, axis=0)


def probability_of_improvement(
    x_tasks: Sequence[Sequence[float]], y_tasks: Sequence[Sequence[float]], seed: int = 0
) -> tuple[float, float, float]:
    """(P(X > Y), CI low, CI high) over paired tasks (``x_tasks[k]`` and ``y_tasks[k]`` are the same task)."""
    from scipy.stats import mannwhitneyu

    if len(x_tasks) != len(y_tasks):
        raise ValueError(f"x and y must cover the same tasks, got {len(x_tasks)} and {len(y_tasks)}")
    pairs = [(np.asarray(x, float), np.asarray(y, float)) for x, y in zip(x_tasks, y_tasks) if len(x) and len(y)]
    if not pairs:
        raise ValueError("no task has episodes of both policies")
    point = float(np.mean([mannwhitneyu(x, y).statistic / (len(x) * len(y)) for x, y in pairs]))
    rng = np.random.default_rng(seed)
    boot = np.zeros(RESAMPLES)
    for x, y in pairs:
        # S[i, j] = 1 if x_i > y_j, 1/2 if equal: a resample with counts cx, cy of each episode scores
        # cx . S . cy / (n m), the same pair average as on the resampled lists, without building them.
        s = (x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])
        cx = rng.multinomial(len(x), np.full(len(x), 1 / len(x)), RESAMPLES)
        cy = rng.multinomial(len(y), np.full(len(y), 1 / len(y)), RESAMPLES)
        boot += np.einsum("rn,nm,rm->r", cx, s, cy) / (len(x) * len(y))
    boot /= len(pairs)
    lo, hi = _ci(boot)
    return point, lo, hi


def tasks_of(records: Sequence[Mapping[str, Any]], kinds: Mapping[str, str]) -> dict[str, dict[tuple, list[float]]]:
    """Scores grouped as {policy: {(scenario, variant): [score per episode, in episode order]}}; ``kinds`` maps a
    scenario id to its score kind."""
    out: dict[str, dict[tuple, list[float]]] = {}
    for r in sorted(records, key=lambda r: (r["policy"], r["scenario"], r["variant"], r["episode"])):
        kind = kinds[r["scenario"]]
        out.setdefault(r["policy"], {}).setdefault((r["scenario"], r["variant"]), []).append(episode_score(r, kind))
    return out



class V1Scoring:
    """The scores of suite v1 (``episode_score``, ``episode_failed``)."""

    name = "v1"

    def score(self, record: Mapping[str, Any], kind: str) -> float:
        return episode_score(record, kind)

    def failed(self, record: Mapping[str, Any], kind: str) -> bool:
        return episode_failed(record, kind)

    references: tuple[str, ...] = ()
    """Policies whose records the scores need (none)."""

    def prepare(self, records: Sequence[Mapping[str, Any]]) -> V1Scoring:
        """A scorer for ``records`` (v1 scores need nothing but the record)."""
        return self


V1_SCORING = V1Scoring()


REFERENCE_POLICY = "oracle"
"""The policy whose safe time normalises the v2 resilience score (it runs on the same seeds)."""


class V2Scoring:
    """The scores of suite v2 (``docs/benchmark.md``):

    - **formation**: ``lower_bound_s / settle_time_s``, the bound over the time from which the state stayed in
      G(delta) to the end of the episode; 0 if it was not in G at the end (reaching G and leaving it scores 0).
    - **resilience**: the episode's ``safe_rate`` (fraction of ticks in S(theta)) over the oracle's on the same
      seed, at most 1: what the oracle, which re-solves its targets after every event, kept safe is what was
      possible. 1 where the oracle was never safe and neither was the policy.
    - **transport**: as in v1.

    ``prepare(records)`` reads the oracle's records (``REFERENCE_POLICY``) among ``records`` and returns a scorer.
    """

    name = "v2"
    references: tuple[str, ...] = (REFERENCE_POLICY,)
    reference_kinds = ("resilience",)

    def __init__(self, reference_safe: Mapping[tuple[str, str, int], float] | None = None) -> None:
        self.reference_safe = dict(reference_safe or {})

    def prepare(self, records: Sequence[Mapping[str, Any]]) -> V2Scoring:
        """A scorer with the reference policy's safe rates of ``records`` (by scenario, variant and seed)."""
        return V2Scoring({(r["scenario"], r["variant"], int(r["seed"])): float(r["safe_rate"]) for r in records
                          if r["policy"] == REFERENCE_POLICY})

    def score(self, record: Mapping[str, Any], kind: str) -> float:
        if kind == "formation":
            t, lb = record["settle_time_s"], record["lower_bound_s"]
            if t is None:
                return 0.0
            if t <= 0 or not lb:
                return 1.0  # started in G and stayed (or the bound is 0: nothing to do)
            return float(min(1.0, lb / t))
        if kind == "resilience":
            key = (record["scenario"], record["variant"], int(record["seed"]))
            if key not in self.reference_safe:
                raise ValueError(f"no {REFERENCE_POLICY} record of {key[0]}/{key[1]} seed {key[2]}: the v2 resilience "
                                 f"score needs the {REFERENCE_POLICY} run on the same seeds (prepare(records))")
            ref, mine = self.reference_safe[key], float(record["safe_rate"])
            if ref <= 0.0:
                return 1.0  # nothing was kept safe by the oracle: no policy is held to more
            return float(min(1.0, mine / ref))
        return episode_score(record, kind)

    def failed(self, record: Mapping[str, Any], kind: str) -> bool:
        """Not in G at the end (formation); as in v1 otherwise."""
        if kind == "formation":
            return record["settle_time_s"] is None
        return episode_failed(record, kind)


V2_SCORING = V2Scoring()
