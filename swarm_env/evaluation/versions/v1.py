"""Benchmark v1: six tracks with train and test splits, scored against a clock-aware lower bound (frozen).

The test split has disjoint seeds and parameter values the train split never uses; boards rank on the test split
only. Parameters were chosen by looking at train-split results only (docs/benchmark.md).
"""

from __future__ import annotations

from swarm_env.evaluation.scores import V1_SCORING
from swarm_env.evaluation.versions import TrackRow, numbered_tracks, track_version
from swarm_env.evaluation.versions import variants as v
from swarm_env.evaluation.versions.v0 import PINNED

KNOBS = {
    "precision": {"delta_x_ideal": 0.05, "episode_s": 60.0},
    "scale": {"delta_x_ideal": 0.5, "episode_s": 30.0},
    "resilience": {"theta_x_ideal": 2.2, "delta_x_ideal": 0.1, "min_live_fraction": 0.5, "episode_s": 60.0},
    "realism": {"delta_x_ideal": 0.1, "episode_s": 60.0},
    "bodies": {"delta_x_ideal": 0.03, "episode_s": 60.0},
    "transport": {"delta_rad": 0.4},
}
"""Per track, the numbers every variant shares (multiples of the ideal gap 2*pi/n, episode lengths)."""

_b = v.with_knobs(KNOBS)


def _resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int) -> v.Variant:
    """v1's resilience labels name the crash rate and the burst only."""
    return _b.resilience(n, crash, stuck, join, burst_s, burst, label=f"n{n}-crash{crash:g}-burst{burst}")


TRACKS = numbered_tracks(1, {
    "precision": TrackRow(
        "a tight goal: delta = 0.05 x the ideal gap 2*pi/n, 10-40 robots on the circle",
        (16, [_b.precision(n) for n in (10, 20, 40)]), (24, [_b.precision(n) for n in (15, 30)]), quick_episodes=8,
    ),
    "scale": TrackRow(
        "100 to 10000 robots, delta = 0.5 x the ideal gap, speed and robot size scaled with the gap",
        (4, [_b.scale(n) for n in (100, 1000)]), (3, [_b.scale(n) for n in (300, 3000, 10000)]), quick_episodes=1,
    ),
    "resilience": TrackRow(
        "theta = 2.2 x the ideal gap, bursts of crashes and stuck robots, joins",
        (16, [_resilience(16, 0.02, 0.01, 0.03, 20.0, 2), _resilience(24, 0.03, 0.01, 0.04, 30.0, 3)]),
        (24, [_resilience(20, 0.04, 0.02, 0.05, 25.0, 3), _resilience(12, 0.02, 0.02, 0.03, 40.0, 2)]),
        quick_episodes=8,
    ),
    "realism": TrackRow(
        "sensor noise, lost messages, actuator lag, jittered planning periods, delta = 0.1 x the ideal gap",
        (16, [_b.realism(12, 0.005, 0.1, 0.2, 3, 8), _b.realism(20, 0.01, 0.2, 0.3, 3, 8)]),
        (24, [_b.realism(16, 0.02, 0.15, 0.1, 2, 10), _b.realism(24, 0.015, 0.3, 0.15, 4, 9)]),
        quick_episodes=8,
    ),
    "bodies": TrackRow(
        "elongated and random polygons, delta = 0.03 x the ideal gap",
        (8, [_b.bodies("rectangle3", 12, body="rectangle", body_aspect=3.0),
             _b.bodies("triangle", 12, body="triangle"),
             _b.bodies("random1", 12, body="random", body_seed=1),
             _b.bodies("random2", 12, body="random", body_seed=2)]),
        (12, [_b.bodies("rectangle5", 12, body="rectangle", body_aspect=5.0),
              _b.bodies("pentagon", 12, body="ngon", body_sides=5),
              _b.bodies("random101", 12, body="random", body_seed=101),
              _b.bodies("random102-n16", 16, body="random", body_seed=102)]),
        quick_episodes=3,
    ),
    "transport": TrackRow(
        "pymunk: form around a body, grip it and carry it; crashes during the carry",
        (4, [_b.transport("square8", 8, {"body": "square"}, (2.0,))]),
        (4, [_b.transport("rectangle10", 10, {"body": "rectangle", "body_aspect": 1.5}, (2.0, 4.0)),
             _b.transport("hexagon9", 9, {"body": "ngon", "body_sides": 6}, (3.0,))]),
        quick_episodes=1,
    ),
})

VERSION = track_version(1, "six tracks, each scored per episode against a clock-aware lower bound that an oracle meets",
                        TRACKS, KNOBS, V1_SCORING, "the board `make run` prints", pinned=PINNED)
