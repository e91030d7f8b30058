"""Evaluation over the batched core: the scenario suite, the harness, statistics and the leaderboard."""

from swarm_env.evaluation.harness import evaluate, run_episodes
from swarm_env.evaluation.scenarios import SCENARIOS, SUITES, Scenario, get_scenario, suite
from swarm_env.evaluation.stats import summarize

__all__ = ["SCENARIOS", "SUITES", "Scenario", "evaluate", "get_scenario", "run_episodes", "suite", "summarize"]
