"""Normalised episode scores and the aggregate statistics of the v1 leaderboard; the v2 and v3 scorings
(``V2Scoring``, ``V3Scoring``: v3 normalises each score by a proved ceiling of its own event) are at the end.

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
  episodes of every task independently (``PAIR_RESAMPLES`` resamples, seeded by ``pair_seed``: from the two
  policies' names alone, so a verdict never depends on the run or on which other policies ran).
- **Told apart** (``compare_pairs``): the two-sided p-value of P(X > Y) = 1/2 by a stratified permutation test
  (the episodes of every task relabelled at random, ``(k + 1) / (R + 1)``; valid at any number of episodes),
  corrected with Holm's step-down method over the comparisons of a table; a pair is told apart when its corrected
  p-value is below ``ALPHA``. A pair with fewer than ``MIN_EPISODES_PER_TASK`` episodes of either policy on some
  task is not tested at all ("too few episodes") and is left out of the correction.
- **Equal-weight IQM** (``equal_weight_iqm_with_ci``, the overall tables): every task weighs the same whatever its
  episode count (each episode of a task with n episodes weighs 1/n); the interquartile mean trims 25 % of the
  *weight* from each end (an episode straddling a cut counts in part). With equal counts divisible by 4 it is the
  pooled IQM.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

RESAMPLES = 2000  # bootstrap resamples
CONFIDENCE = 0.95
PAIR_RESAMPLES = 10_000
"""Bootstrap resamples of a pairwise comparison: its p-value cannot go below 2 / (R + 1) = 2e-4, which leaves Holm
room for a table of up to 250 pairs at ALPHA."""
ALPHA = 0.05
"""Family-wise error rate of the comparisons of a table (Holm)."""
MIN_EPISODES_PER_TASK = 5
"""Fewest episodes of each policy on every task for a pair to be tested at all."""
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
    x_tasks: Sequence[Sequence[float]], y_tasks: Sequence[Sequence[float]], seed: int = 0, resamples: int = RESAMPLES
) -> tuple[float, float, float]:
    """(P(X > Y), CI low, CI high) over paired tasks (``x_tasks[k]`` and ``y_tasks[k]`` are the same task);
    ``resamples`` bootstrap resamples (the boards use ``RESAMPLES``)."""
    point, boot = _improvement_boot(x_tasks, y_tasks, np.random.default_rng(seed), resamples)
    lo, hi = _ci(boot)
    return point, lo, hi


def _improvement_boot(
    x_tasks: Sequence[Sequence[float]], y_tasks: Sequence[Sequence[float]], rng: np.random.Generator, reps: int
) -> tuple[float, np.ndarray]:
    """P(X > Y) and its ``reps`` stratified-bootstrap resamples."""
    from scipy.stats import mannwhitneyu

    if len(x_tasks) != len(y_tasks):
        raise ValueError(f"x and y must cover the same tasks, got {len(x_tasks)} and {len(y_tasks)}")
    pairs = [(np.asarray(x, float), np.asarray(y, float)) for x, y in zip(x_tasks, y_tasks) if len(x) and len(y)]
    if not pairs:
        raise ValueError("no task has episodes of both policies")
    point = float(np.mean([mannwhitneyu(x, y).statistic / (len(x) * len(y)) for x, y in pairs]))
    boot = np.zeros(reps)
    for x, y in pairs:
        # A resample with counts cx, cy of each episode scores sum_ij cx_i cy_j S_ij / (n m), S_ij = 1 if x_i > y_j,
        # 1/2 if equal: the same pair average as on the resampled lists, without building them. With y sorted,
        # sum_j cy_j S_ij = (draws of y below x_i) + (draws equal) / 2, read off the cumulative counts: O(n + m) per
        # resample instead of O(n m). Every term is a multiple of 1/2, so the sums are exact.
        cx, cy = _counts(len(x), rng, reps), _counts(len(y), rng, reps)
        order = np.argsort(y, kind="stable")
        ys = y[order]
        cum = np.concatenate([np.zeros((reps, 1)), np.cumsum(cy[:, order], axis=1)], axis=1)
        below = cum[:, np.searchsorted(ys, x, side="left")]
        upto = cum[:, np.searchsorted(ys, x, side="right")]
        boot += np.sum(cx * (0.5 * (below + upto)), axis=1) / (len(x) * len(y))
    boot /= len(pairs)
    return point, boot


def _counts(n: int, rng: np.random.Generator, reps: int) -> np.ndarray:
    """(reps, n) how often each of n episodes is drawn in each of ``reps`` resamples of n draws with replacement
    (multinomial counts; one bincount over all rows, much faster than ``rng.multinomial`` row by row)."""
    idx = rng.integers(0, n, (reps, n)) + (np.arange(reps) * n)[:, None]
    return np.bincount(idx.ravel(), minlength=reps * n).reshape(reps, n)


def pair_seed(x: str, y: str) -> int:
    """The bootstrap seed of the comparison of policies ``x`` and ``y``: a hash of their two names, in either order
    (stable across runs, machines and whichever other policies ran)."""
    a, b = sorted((str(x), str(y)))
    return int.from_bytes(hashlib.sha256(f"{a}\0{b}".encode()).digest()[:8], "little")


def compare_pair(
    x: str, x_tasks: Sequence[Sequence[float]], y: str, y_tasks: Sequence[Sequence[float]]
) -> dict[str, Any]:
    """P(X > Y) with its 95 % bootstrap CI, the two-sided p-value of P(X > Y) = 1/2 by a stratified permutation
    test (``swarm_env.evaluation.stats.improvement_permutation_p``: valid at any number of episodes, where the
    bootstrap's p-value rejected too often at 5 episodes a task) and the fewest episodes of either policy on a task.
    Both run with the names in sorted order, seeded by ``pair_seed`` (the test on a stream of its own): swapping X
    and Y gives 1 - P, the mirrored CI and the same p-value."""
    from swarm_env.evaluation.stats import improvement_permutation_p

    flip = str(x) > str(y)
    a_tasks, b_tasks = (y_tasks, x_tasks) if flip else (x_tasks, y_tasks)
    point, boot = _improvement_boot(a_tasks, b_tasks, np.random.default_rng(pair_seed(x, y)), PAIR_RESAMPLES)
    lo, hi = _ci(boot)
    if flip:
        point, lo, hi = 1.0 - point, 1.0 - hi, 1.0 - lo
    p_value = improvement_permutation_p(a_tasks, b_tasks, np.random.default_rng([pair_seed(x, y), 1]))
    fewest = min(min(len(a), len(b)) for a, b in zip(x_tasks, y_tasks))
    return {"x": x, "y": y, "p": point, "ci95": [lo, hi], "p_value": p_value, "min_episodes": int(fewest)}


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the input order: the k-th smallest of m is multiplied by m - k + 1
    (k from 1), made non-decreasing in that order, capped at 1. A comparison is significant at level alpha when its
    adjusted p-value is below alpha; the family-wise error rate is then at most alpha."""
    p = np.asarray(p_values, dtype=np.float64)
    if p.size == 0:
        return []
    if not np.all((p >= 0) & (p <= 1)):
        raise ValueError(f"p-values must lie in [0, 1], got {p_values!r}")
    order = np.argsort(p, kind="stable")
    m = p.size
    adj = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adj
    return [float(v) for v in out]


def compare_pairs(named_tasks: Sequence[tuple[str, Sequence[Sequence[float]]]]) -> list[dict[str, Any]]:
    """Every pair of a table's policies (in the given order: X before Y) compared (``compare_pair``), with the
    verdict: ``distinct`` when the Holm-corrected p-value over the tested pairs of this table is below ALPHA,
    ``not distinct`` otherwise, ``too few episodes`` (untested, outside the correction) when some task has fewer than
    MIN_EPISODES_PER_TASK episodes of either policy. ``distinct`` is True for the first verdict only."""
    import itertools

    out = [compare_pair(x, xt, y, yt) for (x, xt), (y, yt) in itertools.combinations(named_tasks, 2)]
    tested = [c for c in out if c["min_episodes"] >= MIN_EPISODES_PER_TASK]
    for c, adj in zip(tested, holm([c["p_value"] for c in tested])):
        c["p_holm"], c["verdict"] = adj, "distinct" if adj < ALPHA else "not distinct"
    for c in out:
        if c["min_episodes"] < MIN_EPISODES_PER_TASK:
            c["p_holm"], c["verdict"] = None, "too few episodes"
        c["distinct"] = c["verdict"] == "distinct"
        c["family"] = len(tested)
    return out


def _wiqm_rows(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted interquartile mean along the last axis: ``weights`` (n,) sum to 1; the middle half of the weight."""
    order = np.argsort(values, axis=-1, kind="stable")
    v = np.take_along_axis(values, order, axis=-1)
    w = weights[order]
    top = np.cumsum(w, axis=-1)
    inside = np.clip(np.minimum(top, 0.75) - np.maximum(top - w, 0.25), 0.0, None)
    return np.sum(v * inside, axis=-1) / np.sum(inside, axis=-1)


def equal_weight_iqm_with_ci(tasks: Sequence[Sequence[float]], seed: int = 0) -> tuple[float, float, float]:
    """(IQM, CI low, CI high) with every task weighing the same (module docstring), and the stratified bootstrap
    of ``iqm_with_ci``."""
    t = _tasks(tasks)
    weights = np.concatenate([np.full(len(x), 1.0 / (len(x) * len(t))) for x in t])
    point = float(_wiqm_rows(np.concatenate(t), weights))
    lo, hi = _ci(_wiqm_rows(_resample(t, np.random.default_rng(seed), RESAMPLES), weights))
    return point, lo, hi


def tasks_of(records: Sequence[Mapping[str, Any]], kinds: Mapping[str, str]) -> dict[str, dict[tuple, list[float]]]:
    """Scores grouped as {policy: {(scenario, variant): [score per episode, in episode order]}}; ``kinds`` maps a
    scenario id to its score kind."""
    out: dict[str, dict[tuple, list[float]]] = {}
    for r in sorted(records, key=lambda r: (r["policy"], r["scenario"], r["variant"], r["episode"])):
        kind = kinds[r["scenario"]]
        out.setdefault(r["policy"], {}).setdefault((r["scenario"], r["variant"]), []).append(episode_score(r, kind))
    return out



LEARNED_POLICY = "ppo"
"""The shipped learned policy, which the v3 README block sets against each track's strongest scripted local rule: a
per-robot choice among adaptive local rules with memory, trained on the v3 train splits, that runs on every layout
of every suite (docs/training.md)."""
V2_LEARNED_POLICY = "ppo_switching"
"""The learned policy trained on the v2 train splits (a choice among five tuned consensus rules), which the v1 and v2
README blocks set against each track's strongest scripted local rule: each block shows the policy trained for its
suite's tracks."""


class V1Scoring:
    """The scores of suite v1 (``episode_score``, ``episode_failed``)."""

    name = "v1"

    def score(self, record: Mapping[str, Any], kind: str) -> float:
        return episode_score(record, kind)

    def failed(self, record: Mapping[str, Any], kind: str) -> bool:
        return episode_failed(record, kind)

    references: tuple[str, ...] = ()
    """Policies whose records the scores need (none)."""
    learned = V2_LEARNED_POLICY
    """The learned policy the README block sets against each track's strongest scripted local rule."""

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
    ceiling = ("empirical ceilings: the clock-aware bound on reaching G, not on holding it; for resilience, the "
               "oracle's safe time on the same seed")
    references: tuple[str, ...] = (REFERENCE_POLICY,)
    reference_kinds = ("resilience",)
    learned = V2_LEARNED_POLICY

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


V3_REFERENCE_POLICY = "oracle"
V3_CEILING_POLICY = "oracle_rest"
"""The oracle that comes to rest in G on the formation bound's targets: the policy that meets v3's ceilings."""
"""The policy whose resilience ratio a v3 board reports beside the scores (it runs on the same seeds)."""
V3_BOUND_TOLERANCE = 1e-9
"""Slack of the v3 impossibility tests: seconds for the formation bound, a fraction for the safe ceiling."""


class V3Scoring:
    """The scores of suite v3, each normalised by a proved ceiling of its own event (``docs/benchmark.md``):

    - **formation**: ``formed_bound_s / formed_at_s``, the formation event's bound (the least time at which every
      robot can be at rest in G(delta)) over the time from which the state was formed (in G with every live robot
      at rest) to the end; 0 if it was not formed at the end; 1 if it was formed from the start.
    - **resilience**: ``safe_rate / safe_rate_ceiling``, the fraction of ticks in S(theta) over the most any
      controller could keep given the episode's events; 1 where the ceiling is 0 (nothing could be kept safe).
    - **transport**: as in v1.

    Neither score is capped: a record above 1 beats a proved ceiling (``impossible`` says so). The oracle's
    resilience ratio, ``safe_rate`` over the oracle's on the same seed, is a reported figure (``oracle_ratio``),
    not the score; ``prepare(records)`` reads the oracle's records among ``records`` for it.
    """

    name = "v3"
    ceiling = ("proved ceilings: the formation event's clock-aware bound; for resilience, the episode's "
               "safe_rate_ceiling")
    references: tuple[str, ...] = (V3_CEILING_POLICY, V3_REFERENCE_POLICY)
    reference_kinds = ("resilience",)
    learned = LEARNED_POLICY
    headroom_target = {"oracle": V3_CEILING_POLICY, "scripted_iqm": 0.75, "scripted_fail": None, "oracle_iqm": 0.95}
    """A track has headroom when its strongest scripted local rule's IQM is at most 0.75 while the policy that
    meets the proved ceilings (the oracle at rest, ``oracle_rest``) scores at least 0.95."""

    def __init__(self, reference_safe: Mapping[tuple[str, str, int], float] | None = None) -> None:
        self.reference_safe = dict(reference_safe or {})

    def prepare(self, records: Sequence[Mapping[str, Any]]) -> V3Scoring:
        """A scorer with the reference policy's safe rates of ``records`` (by scenario, variant and seed), for
        ``oracle_ratio``; the scores themselves need nothing but the record."""
        return V3Scoring({(r["scenario"], r["variant"], int(r["seed"])): float(r["safe_rate"]) for r in records
                          if r.get("policy") == V3_REFERENCE_POLICY})

    def score(self, record: Mapping[str, Any], kind: str) -> float:
        if kind == "formation":
            t, lb = _v3_field(record, "formed_at_s"), _v3_field(record, "formed_bound_s")
            if t is None:
                return 0.0
            if t <= 0:
                return 1.0  # formed from the start and held
            return float((lb or 0.0) / t)
        if kind == "resilience":
            ceiling = _v3_field(record, "safe_rate_ceiling")
            if ceiling is None or ceiling <= 0.0:
                return 1.0  # no controller could keep a tick safe: none is held to more
            return float(record["safe_rate"]) / float(ceiling)
        return episode_score(record, kind)

    def failed(self, record: Mapping[str, Any], kind: str) -> bool:
        """Not formed at the end (formation); as in v1 otherwise."""
        if kind == "formation":
            return _v3_field(record, "formed_at_s") is None
        return episode_failed(record, kind)

    def oracle_ratio(self, record: Mapping[str, Any]) -> float | None:
        """``safe_rate`` over the reference policy's on the same scenario, variant and seed (uncapped); None
        without its record, or where it kept no tick safe."""
        ref = self.reference_safe.get((record["scenario"], record["variant"], int(record["seed"])))
        return None if not ref else float(record["safe_rate"]) / ref

    def impossible(self, record: Mapping[str, Any]) -> bool:
        """Whether a record beats a proved ceiling: formed sooner than the formation bound before any fault event
        (the bound is the fault-free task's), or safe on more ticks than its ``safe_rate_ceiling``."""
        t, lb = _v3_field(record, "formed_at_s"), _v3_field(record, "formed_bound_s")
        first = record.get("first_event_s")
        if t is not None and lb is not None and (first is None or first > t) and t < lb - V3_BOUND_TOLERANCE:
            return True
        ceiling = _v3_field(record, "safe_rate_ceiling")
        return ceiling is not None and float(record["safe_rate"]) > ceiling + V3_BOUND_TOLERANCE


def _v3_field(record: Mapping[str, Any], key: str) -> Any:
    """A v3 field of a record; ValueError for a record written before the field existed."""
    if key not in record:
        raise ValueError(f"this record has no {key!r}: it was written before suite v3's fields existed; "
                         "rerun the episodes to score them under v3")
    return record[key]


V3_SCORING = V3Scoring()
