"""Benchmark v0: the paper's experiment and stand-alone scenarios, ranked on raw figures (frozen).

The paper's groups (Table 1, random starts), failures as in its Fig. 3, polygons, realism, churn, large rings and a
first transport scenario. Boards: ``quick`` (a documented subset with fewer episodes) and ``full``.
"""

from __future__ import annotations

import math

from swarm_env.evaluation.scenario import Scenario
from swarm_env.evaluation.versions import BenchmarkVersion, SuiteSpec

PINNED = {"path_motion": "euler"}
"""The motion that holds the start-of-tick speed limit for the whole tick (``EnvConfig.path_motion``; the same on
the circle): pinned so that the published numbers stay those published."""


def _scenario(name: str, description: str, variants: tuple, **kw: object) -> Scenario:
    return Scenario(name, 0, description, variants, pinned=PINNED, **kw)  # type: ignore[arg-type]


def _paper(n: int) -> Scenario:
    return _scenario(f"paper-n{n}", f"Table 1, {n} robots on the 2 m circle, random starts, no faults",
                     ((f"n{n}", {"n_robots": n, "episode_s": 60.0, "robot_radius_m": 0.05}),), episodes=50,
                     seed=1000 + n, tags=("formation",))


SCENARIOS = (
    *(_paper(n) for n in (3, 5, 10, 20, 39)),
    _scenario(
        "failures",
        "theta = 2*pi/3 as in the paper's Fig. 3, 12 robots, Poisson crash failures (0.05 /s, at least 6 left)",
        (("n12", {"n_robots": 12, "theta_rad": 2 * math.pi / 3, "crash_rate_hz": 0.05, "min_live_robots": 6,
                  "episode_s": 60.0}),),
        episodes=50, seed=2000, tags=("failures",),
    ),
    _scenario(
        "polygons", "10 robots around a triangle, a square, a 3:1 rectangle and two random convex polygons",
        (
            ("triangle", {"n_robots": 10, "body": "triangle"}),
            ("square", {"n_robots": 10, "body": "square"}),
            ("rectangle3", {"n_robots": 10, "body": "rectangle", "body_aspect": 3.0}),
            ("random1", {"n_robots": 10, "body": "random", "body_seed": 1}),
            ("random2", {"n_robots": 10, "body": "random", "body_seed": 2}),
        ),
        episodes=20, seed=3000, tags=("formation",),
    ),
    _scenario(
        "realism",
        "12 robots with sensor noise (0.01 rad), 10% lost messages, actuator lag (0.2 rad/s^2), periods 3-8 ticks",
        (("n12", {"n_robots": 12, "sensor_noise_rad": 0.01, "message_loss_prob": 0.1, "max_accel_radps2": 0.2,
                  "period_ticks": 3, "period_max_ticks": 8}),),
        episodes=50, seed=4000, tags=("formation",),
    ),
    _scenario(
        "churn", "10 robots, 6 spare slots: crashes (0.03 /s, at least 5 left) and joins (0.05 /s)",
        (("n10", {"n_robots": 10, "n_spare": 6, "crash_rate_hz": 0.03, "join_rate_hz": 0.05,
                  "min_live_robots": 5}),),
        episodes=50, seed=5000, tags=("failures",),
    ),
    _scenario(
        "large",
        "100 and 1000 robots on the circle (robot radius 2 mm so that 1000 fit); delta = 2*pi/n, i.e. no gap over "
        "twice the ideal (delta = 0.2 rad would make random starts of 1000 robots goal states already)",
        (
            ("n100", {"n_robots": 100, "robot_radius_m": 0.002, "delta_rad": 2 * math.pi / 100}),
            ("n1000", {"n_robots": 1000, "robot_radius_m": 0.002, "delta_rad": 2 * math.pi / 1000}),
        ),
        episodes=4, seed=6000, tags=("formation",),
    ),
    _scenario(
        "transport",
        "pymunk backend: 8 robots form around a square, grip it and carry it 1.1 m; one crash 2 s into the carry",
        (("square8", {"n_robots": 8, "body": "square", "delta_rad": 0.4, "backend": "pymunk"}),),
        episodes=5, seed=7000, tags=("transport", "failures"),
        transport={"target_m": [1.0, 0.5], "form_s": 60.0, "transport_s": 60.0,
                   "transport_events": [[2.0, "crash", 3]]},
    ),
)

QUICK_EPISODES = {"paper-n10-v0": 100, "paper-n20-v0": 100, "failures-v0": 100, "polygons-v0": 20}
"""Episodes per variant in the quick suite: the paper's mid-size groups, failures and polygons (under 3 minutes
for every registered policy on 2 cores)."""

VERSION = BenchmarkVersion(
    number=0,
    summary="the paper's experiment and stand-alone scenarios, ranked on success, time to goal and safe rate",
    scenarios=SCENARIOS,
    pinned=PINNED,
    suites=(
        SuiteSpec("quick", "the v0 quick suite: paper n10 and n20, failures, polygons, fewer episodes", "leaderboard",
                  scenarios=tuple(QUICK_EPISODES.items()), readme_marker="leaderboard", episodes_override=True),
        SuiteSpec("full", "every v0 scenario", "leaderboard", scenarios=tuple((s.id, s.episodes) for s in SCENARIOS),
                  readme_marker="leaderboard", episodes_override=True),
    ),
)
