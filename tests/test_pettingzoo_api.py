"""PettingZoo's own API tests (``parallel_api_test``, the AEC ``api_test``), once, on every kind of env the package
makes: the plain task, other bodies and action types, the privileged view, faults, the fixed roster, the levers,
the pymunk backend."""

from __future__ import annotations

import pytest
from pettingzoo.test import api_test, parallel_api_test

import swarm_env

FAULTY = {
    "n_robots": 6, "n_spare": 2, "episode_s": 4.0, "min_live_robots": 2,
    "fault_events": [(0.5, "crash", 1), (1.0, "stuck", -1), (1.5, "join", -1), (2.0, "corrupt", 2), (2.5, "join", -1)],
    "sensor_noise_rad": 0.01, "message_loss_prob": 0.1,
}
"""Every event kind, sensor noise and message loss in one short episode."""
FIXED_FAULTS = {"n_robots": 4, "n_spare": 1, "fault_events": ((1.0, "crash", 1), (1.5, "stuck", 2), (2.0, "join", 4)),
                "fixed_roster": True, "max_cycles": 40}
LEVERS = {"n_robots": 8, "episode_s": 3.0, "k_hops": 1, "sensing_range_rad": 0.7, "message_loss_prob": 0.2,
          "sensor_bias_rad": 0.05, "adversary_share": (0.2, 0.3), "adversary_lie": 1.0,
          "speed_factor_range": (0.4, 1.0)}
"""Every per-robot lever at once."""

CASES = {
    "plain": {"n_robots": 6, "episode_s": 3.0},
    "square-discrete": {"n_robots": 6, "episode_s": 3.0, "body": "square", "action_type": "discrete"},
    "privileged": {"n_robots": 6, "episode_s": 3.0, "privileged_obs": True},
    "faults": FAULTY,
    "fixed-roster-faults": FIXED_FAULTS,
    "levers": LEVERS,
    "pymunk": {"n_robots": 6, "episode_s": 3.0, "backend": "pymunk"},
    "pymunk-square-discrete": {"n_robots": 6, "episode_s": 3.0, "backend": "pymunk", "body": "square",
                               "action_type": "discrete"},
}
AEC_CASES = ("plain", "faults", "fixed-roster-faults")
"""The AEC env is ``parallel_to_aec`` of the same env: these cover its roster changes."""


@pytest.mark.parametrize("case", list(CASES))
def test_parallel_api(case):
    if CASES[case].get("backend") == "pymunk":
        pytest.importorskip("pymunk")
    parallel_api_test(swarm_env.parallel_env(**CASES[case]), num_cycles=60 if "fixed_roster" in CASES[case] else 40)


@pytest.mark.parametrize("case", AEC_CASES)
def test_aec_api(case):
    api_test(swarm_env.env(**CASES[case]), num_cycles=40)
