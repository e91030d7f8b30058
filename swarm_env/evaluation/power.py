"""Statistical power of a board: how many episodes a task needs for a small gain to be told apart.

A board tells two policies apart when the 95 % stratified-bootstrap CI of the probability of improvement P(Y > X)
excludes 0.5 (``swarm_env.evaluation.scores.probability_of_improvement``). ``detection_power`` estimates, by
simulation from observed episode scores (a train split's), how often a policy Y whose every episode score is
``(1 + gain)`` times X's (at most 1: a uniform ``gain`` in IQM where no score is capped) is told apart from X, with
``episodes`` episodes on each of ``n_tasks`` tasks:

1. every simulated task takes one observed task's scores (cycling through them when ``n_tasks`` is larger, so the
   test split's task count can be simulated from the train split's tasks);
2. X's episodes are drawn from those scores with replacement, Y's are drawn independently and scaled;
3. the board's test runs on the pair; the power is the fraction of ``sims`` simulations in which the CI's lower
   end is above 0.5.

Scores capped at 1 and failures (score 0) gain nothing: a policy at the ceiling cannot be told apart from a better
one, and the power says so.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from swarm_env.evaluation.scores import probability_of_improvement


def detection_power(
    tasks: Sequence[Sequence[float]], episodes: int, *, gain: float = 0.05, n_tasks: int | None = None,
    sims: int = 200, seed: int = 0, resamples: int = 500,
) -> float:
    """The fraction of ``sims`` simulated boards (``episodes`` per task, ``n_tasks`` tasks, default as many as
    ``tasks``) in which a ``(1 + gain)`` times better policy is told apart from the one that scored ``tasks`` (one
    sequence of episode scores per task), as the module docstring describes. ``resamples``: the bootstrap's per
    simulated board (the boards use 2000; 500 moves a CI end by about 0.01 and costs a quarter)."""
    src = [np.asarray(t, dtype=np.float64) for t in tasks if len(t)]
    if not src:
        raise ValueError("no scores: give at least one task with at least one episode score")
    if not (isinstance(episodes, int | np.integer) and episodes >= 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if not (np.isfinite(gain) and gain >= 0):
        raise ValueError(f"gain must be a finite number >= 0 (0.05 for 5 %), got {gain!r}")
    k = len(src) if n_tasks is None else int(n_tasks)
    if k < 1 or sims < 1:
        raise ValueError(f"n_tasks and sims must be >= 1, got {n_tasks!r} and {sims!r}")
    rng = np.random.default_rng(seed)
    told = 0
    for _ in range(sims):
        xs = [rng.choice(src[j % len(src)], episodes) for j in range(k)]
        ys = [np.minimum(1.0, (1.0 + gain) * rng.choice(src[j % len(src)], episodes)) for j in range(k)]
        _, lo, _ = probability_of_improvement(ys, xs, seed=int(rng.integers(2**31)), resamples=resamples)
        told += lo > 0.5
    return told / sims


def episodes_for_power(
    tasks: Sequence[Sequence[float]], candidates: Sequence[int], *, target: float = 0.8, **kw: object
) -> tuple[int | None, dict[int, float]]:
    """The smallest of ``candidates`` (episodes per task) whose ``detection_power`` reaches ``target``, or None, and
    the power of every candidate tried (in increasing order; stops at the first that reaches it)."""
    powers: dict[int, float] = {}
    for n in sorted(candidates):
        powers[n] = detection_power(tasks, n, **kw)  # type: ignore[arg-type]
        if powers[n] >= target:
            return n, powers
    return None, powers
