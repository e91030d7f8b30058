"""Evaluation over the batched core: the scenario suite, the harness, statistics and the leaderboard."""

from swarm_env.evaluation.harness import evaluate, run_episodes
from swarm_env.evaluation.scenarios import SCENARIOS, Scenario, get_scenario
from swarm_env.evaluation.stats import summarize
from swarm_env.evaluation.suites import SUITES, get_suite, run_leaderboard, suite

__all__ = [
    "SCENARIOS", "SUITES", "Scenario", "evaluate", "get_scenario", "get_suite", "run_episodes", "run_leaderboard",
    "suite", "summarize",
]
