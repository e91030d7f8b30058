"""Task metrics of a policy on the batched core, over a fixed set of seeds.

The training-side summary of the evaluation harness: ``swarm_env.evaluation.harness.run_episodes`` runs one batch of
``len(seeds)`` episodes on the core with any object that has SB3's ``predict`` (scripted and learned policies alike;
the harness is the one episode loop), and this module condenses its records into the numbers training logs.

Metrics of one scenario (every episode runs its full ``episode_s``; the core never ends an episode at the goal):

- ``success_rate``: fraction of episodes that reached the goal state G(delta) at least once;
- ``goal_at_end_rate``: fraction of episodes in G(delta) at their last tick;
- ``time_to_goal_median_all_s``: median over ALL episodes of the first entry into G, seconds (an episode that never
  gets there counts as ``inf``, so the median is ``inf`` when half of them fail). Not the evaluation summary's
  ``time_to_goal_median_s`` (``swarm_env.evaluation.stats``), which is over the episodes that reached G only;
- ``time_to_goal_mean_s``: mean of the same, an episode that never gets there counting as the episode length (less
  coarse than the median, which moves in whole ticks: used to pick the best checkpoint);
- ``safe_rate``: ticks in the safe state S(theta) over all ticks, averaged over episodes;
- ``episodes``: how many episodes were run.

A benchmark-v1 scenario (one of a track's, ``precision-train-v1``; ``evaluate_scenario``) is measured by its own
score instead (``swarm_env.evaluation.scores``): ``score_iqm`` (interquartile mean of the episode scores of every
variant, in [0, 1]), ``score_mean``, ``fail_rate``, and ``score/<variant>`` (the mean per variant), on the
scenario's own seeds. Training may use only **train** splits: ``training_scenario`` refuses a test-split id.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarm_env.config import EnvConfig, as_config
from swarm_env.evaluation.harness import run_episodes
from swarm_env.evaluation.scenarios import Scenario, get_scenario, matching_test_variant, scenario_config


def evaluate(
    policy: Any, config: EnvConfig | Mapping[str, Any], seeds: Sequence[int], deterministic: bool = True
) -> dict[str, float]:
    """Run ``policy`` on one batch of ``len(seeds)`` episodes of ``config`` and return the task metrics.

    Parameters
    ----------
    policy : object with ``predict(obs (M, obs_dim)) -> (actions (M,) or (M, 1), state)``, or a factory
        ``policy(config) -> such an object`` (for a policy whose inputs depend on the config; ``for_config``)
    config : EnvConfig or mapping
    seeds : sequence of int
        Episode b starts from ``Core.reset(seed=seeds)``, so a seed gives the same start for every policy.
    """
    cfg = as_config(config)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("evaluate() needs at least one seed")
    recs = run_episodes(_Deterministic(for_config(policy, cfg), deterministic), cfg, seeds)
    ttg = np.array([r["time_to_goal_s"] if r["reached_goal"] else np.inf for r in recs])
    return {
        "success_rate": float(np.mean(np.isfinite(ttg))),
        "goal_at_end_rate": float(np.mean([r["settle_time_s"] is not None for r in recs])),
        "time_to_goal_median_all_s": float(np.median(ttg)),
        "time_to_goal_mean_s": float(np.mean(np.minimum(ttg, cfg.episode_s))),
        "safe_rate": float(np.mean([r["safe_rate"] for r in recs])),
        "episodes": float(len(seeds)),
    }


def training_scenario(name: str) -> Scenario:
    """The scenario ``name`` for training or checkpoint selection: refused if it belongs to a test split (the
    held-out data the leaderboard ranks on) or is a transport scenario (not a structure-forming task)."""
    sc = get_scenario(name)
    if sc.split == "test":
        train = sc.id.replace("-test-", "-train-")
        raise ValueError(
            f"scenario {sc.id!r} is a test split, held out for the leaderboard: train and select on the train "
            f"split only (e.g. {train!r}; `swarm-env scenarios` lists them)"
        )
    if sc.transport is not None:
        raise ValueError(f"scenario {sc.id!r} is a transport scenario; training forms structures only")
    return sc


def refuse_test_config(cfg: EnvConfig, what: str) -> None:
    """Raise ValueError if ``cfg`` poses the task of a test-split variant (given as raw config fields, not by id)."""
    hit = matching_test_variant(cfg)
    if hit is not None:
        raise ValueError(f"{what} poses the task of the test-split variant {hit}, held out for the leaderboard: "
                         "train and select on train-split scenarios only (`swarm-env scenarios` lists them)")


def evaluate_scenario(policy: Any, name: str, episodes: int | None = None, **overrides: Any) -> dict[str, float]:
    """Score ``policy`` on every variant of the train-split scenario ``name`` of a track with the scenario's own
    seeds (the episodes its train board runs; ``episodes`` per variant, default the scenario's), under its suite's
    scoring: ``swarm_env.evaluation.suites.evaluate_scenario``, the function the boards' tuners call, with a
    test-split scenario refused and the result as flat metrics. Returns ``score_iqm``, ``score_mean``,
    ``fail_rate``, ``score/<variant>`` (mean) and ``episodes``. ``policy`` is an object with ``predict`` or a
    factory ``policy(config)`` (run deterministically), or a registered policy's name (with its own config needs)."""
    from swarm_env.evaluation.suites import evaluate_scenario as score_scenario

    sc = training_scenario(name)
    if sc.track is None:
        raise ValueError(f"scenario {sc.id!r} has no track score; name a track's train-split scenario "
                         "(`swarm-env scenarios`)")
    pol = policy if isinstance(policy, str) else (lambda cfg: _Deterministic(for_config(policy, as_config(cfg)), True))
    res = score_scenario(pol, sc.id, episodes, overrides=dict(overrides) or None)
    scores = [s for per in res["tasks"].values() for s in per]
    return {"score_iqm": float(res["iqm"]), "score_mean": float(np.mean(scores)), "fail_rate": float(res["fail_rate"]),
            **{f"score/{v}": float(np.mean(per)) for v, per in res["tasks"].items()}, "episodes": float(len(scores))}


def eval_configs(entries: Sequence[Mapping[str, Any]]) -> dict[str, EnvConfig]:
    """Named evaluation configs from entries ``{"name": ..., "scenario": id, **overrides}`` (a one-variant scenario
    of the suite, referred to by id) or ``{"name": ..., **config fields}`` (the Table 1 defaults with those fields).
    Training's ``[[eval]]`` tables and its targets are read this way; a test-split scenario is refused."""
    out = {}
    for e in entries:
        e = dict(e)
        if "name" not in e:
            raise ValueError(f"evaluation entry {e} needs a 'name'")
        name = e.pop("name")
        scenario = e.pop("scenario", None)
        if scenario is not None:
            training_scenario(scenario)
        out[name] = EnvConfig().replace(**e) if scenario is None else scenario_config(scenario, **e)
        refuse_test_config(out[name], f"evaluation entry {name!r}")
    return out


def for_config(policy: Any, config: EnvConfig) -> Any:
    """``policy`` itself if it has ``predict``, else ``policy(config)`` (a factory of a policy for that config)."""
    if hasattr(policy, "predict"):
        return policy
    if not callable(policy):
        raise ValueError(f"expected a policy with predict() or a factory policy(config), got {type(policy).__name__}")
    return policy(config)


class _Deterministic:
    """Pass the caller's ``deterministic`` flag through the harness (which asks for deterministic actions)."""

    def __init__(self, policy: Any, deterministic: bool) -> None:
        self.policy, self.deterministic = policy, deterministic

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        return self.policy.predict(obs, state=state, episode_start=episode_start, deterministic=self.deterministic)

    def __getattr__(self, name: str) -> Any:  # e.g. the oracle's privileged flag and observe_state
        return getattr(self.policy, name)


def format_metrics(m: Mapping[str, float]) -> str:
    """One line: success, median time to goal, safe rate (or a v1 scenario's score)."""
    if "score_iqm" in m:
        per = "  ".join(f"{k.split('/', 1)[1]} {v:.3f}" for k, v in m.items() if k.startswith("score/"))
        return f"score IQM {m['score_iqm']:.3f}  mean {m['score_mean']:.3f}  fail {m['fail_rate']:.3f}   ({per})"
    t = m["time_to_goal_median_all_s"]
    ts = "inf" if math.isinf(t) else f"{t:.1f} s"
    return (
        f"success {m['success_rate']:.3f}  goal@end {m['goal_at_end_rate']:.3f}  "
        f"median time to goal {ts}  safe rate {m['safe_rate']:.4f}"
    )
