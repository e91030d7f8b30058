"""Determinism across engines: for every registered policy, with faults on, an episode's record depends only on
(policy, scenario, seed, episode index), never on the batch it ran in, the number of workers or the engine.

(tests/test_workers.py runs every policy on ``churn`` with 2 workers against 1, and on Ray; here: batch sizes 1
against 64, and the other fault kinds, noise and message loss, across 1 and 2 workers and Ray.)
"""

from __future__ import annotations

import warnings

import pytest

import swarm_env
from swarm_env.evaluation.board import available_policies
from swarm_env.evaluation.harness import episode_seed, evaluate, run_episodes
from swarm_env.evaluation.scenarios import get_scenario

POLICIES = [p.name for p in swarm_env.registered_policies()]


def _available(name: str) -> None:
    ok, skipped = available_policies(only=[name])
    if not ok:
        pytest.skip(f"{name}: {skipped[name]}")


@pytest.mark.parametrize("name", POLICIES)
def test_records_do_not_depend_on_the_batch_size(name):
    """64 episodes of churn (crashes and joins) in one batch, and the same 64 one by one."""
    _available(name)
    _, cfg = get_scenario("churn").configs(episode_s=5.0)[0]
    seeds = [episode_seed(7, i) for i in range(64)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        together = run_episodes(name, cfg, seeds)
        alone = [run_episodes(name, cfg, [s])[0] for s in seeds]
    assert sum(r["failures"] for r in together) > 0  # the faults did happen
    assert together == alone


@pytest.mark.expensive
@pytest.mark.parametrize("name", POLICIES)
@pytest.mark.parametrize("scenario", ["failures", "realism"])
def test_records_are_the_same_across_workers_and_engines(name, scenario):
    """Crashes (failures) and noise, message loss and actuator lag (realism): 1 worker, 2 workers, Ray."""
    _available(name)
    pytest.importorskip("ray")
    kw = dict(episodes=6, overrides={"episode_s": 8.0}, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = evaluate(name, scenario, workers=1, **kw)
        two = evaluate(name, scenario, workers=2, **kw)
        ray = evaluate(name, scenario, workers=2, engine="ray", **kw)
    assert len(one) == 6 and one == two == ray
