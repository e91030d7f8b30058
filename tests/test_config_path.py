"""A scenario's EnvConfig travels to the core as itself: no dict round trip between the harness and the core."""

import pickle

import pytest

from swarm_env.config import EnvConfig
from swarm_env.evaluation import harness
from swarm_env.evaluation.scenarios import get_scenario


def test_a_task_carries_the_variants_config_and_pickles_with_it():
    sc = get_scenario("failures-v0")
    tasks = harness.plan_tasks("alg2", sc, episodes=1, overrides={"episode_s": 3.0})
    configs = dict(sc.configs(episode_s=3.0))
    assert tasks and all(type(t.config) is EnvConfig and t.config == configs[t.variant] for t in tasks)
    again = pickle.loads(pickle.dumps(tasks[0]))  # what worker processes and Ray receive
    assert again == tasks[0] and again.config.to_dict() == tasks[0].config.to_dict()


def test_running_a_task_builds_its_core_from_that_config_without_rebuilding_it(monkeypatch):
    sc = get_scenario("failures-v0")
    task = harness.plan_tasks("alg2", sc, episodes=1, overrides={"episode_s": 2.0})[0]
    seen = []
    make_core = harness.make_core
    monkeypatch.setattr(harness, "make_core", lambda cfg, **kw: seen.append(cfg) or make_core(cfg, **kw))

    def refuse(*_args, **_kwargs):
        raise AssertionError("the config went through a dict on its way to the core")

    monkeypatch.setattr(EnvConfig, "from_kwargs", classmethod(refuse))
    monkeypatch.setattr(EnvConfig, "to_dict", refuse)
    recs = harness._run_task(task)
    assert len(recs) == 1 and recs[0]["variant"] == task.variant
    assert seen and seen[0] is task.config  # alg2 has no env overrides: the very object the task holds


@pytest.mark.parametrize("policy", ["alg1"])
def test_a_policys_env_overrides_are_applied_on_top_of_the_tasks_config(policy, monkeypatch):
    sc = get_scenario("failures-v0")
    task = harness.plan_tasks(policy, sc, episodes=1, overrides={"episode_s": 2.0})[0]
    seen = []
    make_core = harness.make_core
    monkeypatch.setattr(harness, "make_core", lambda cfg, **kw: seen.append(cfg) or make_core(cfg, **kw))
    harness._run_task(task)
    assert seen[0] == harness.policy_config(policy, task.config) and seen[0].episode_s == 2.0
