"""Benchmark v1: six tracks with train and test splits, scored against a clock-aware lower bound (frozen).

The test split has disjoint seeds and parameter values the train split never uses; boards rank on the test split
only. Parameters were chosen by looking at train-split results only (docs/benchmark.md).
"""

from __future__ import annotations

from swarm_env.evaluation.scores import V1_SCORING
from swarm_env.evaluation.versions import BenchmarkVersion, Split, Track, track_suites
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


def _precision(n: int) -> v.Variant:
    return v.precision(n, **KNOBS["precision"])


def _scale(n: int) -> v.Variant:
    return v.scale(n, **KNOBS["scale"])


def _resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int) -> v.Variant:
    return v.resilience(n, crash, stuck, join, burst_s, burst, **KNOBS["resilience"],
                        label=f"n{n}-crash{crash:g}-burst{burst}")


def _realism(n: int, noise: float, loss: float, accel: float, kmin: int, kmax: int) -> v.Variant:
    return v.realism(n, noise, loss, accel, kmin, kmax, **KNOBS["realism"])


def _bodies(label: str, n: int = 12, **body: object) -> v.Variant:
    return v.bodies(label, n, **KNOBS["bodies"], **body)


def _carry(label: str, n: int, body: dict, crash_s: tuple[float, ...]) -> tuple:
    return v.carry(label, n, body, crash_s, **KNOBS["transport"])


TRACKS = {
    "precision": Track(
        "a tight goal: delta = 0.05 x the ideal gap 2*pi/n, 10-40 robots on the circle",
        train=Split(16, 11_000, tuple(_precision(n) for n in (10, 20, 40))),
        test=Split(24, 11_500, tuple(_precision(n) for n in (15, 30))),
        quick_episodes=8,
    ),
    "scale": Track(
        "100 to 10000 robots, delta = 0.5 x the ideal gap, speed and robot size scaled with the gap",
        train=Split(4, 12_000, (_scale(100), _scale(1000))),
        test=Split(3, 12_500, (_scale(300), _scale(3000), _scale(10000))),
        quick_episodes=1,
    ),
    "resilience": Track(
        "theta = 2.2 x the ideal gap, bursts of crashes and stuck robots, joins",
        train=Split(16, 13_000, (_resilience(16, 0.02, 0.01, 0.03, 20.0, 2),
                                 _resilience(24, 0.03, 0.01, 0.04, 30.0, 3))),
        test=Split(24, 13_500, (_resilience(20, 0.04, 0.02, 0.05, 25.0, 3),
                                _resilience(12, 0.02, 0.02, 0.03, 40.0, 2))),
        quick_episodes=8,
    ),
    "realism": Track(
        "sensor noise, lost messages, actuator lag, jittered planning periods, delta = 0.1 x the ideal gap",
        train=Split(16, 14_000, (_realism(12, 0.005, 0.1, 0.2, 3, 8), _realism(20, 0.01, 0.2, 0.3, 3, 8))),
        test=Split(24, 14_500, (_realism(16, 0.02, 0.15, 0.1, 2, 10), _realism(24, 0.015, 0.3, 0.15, 4, 9))),
        quick_episodes=8,
    ),
    "bodies": Track(
        "elongated and random polygons, delta = 0.03 x the ideal gap",
        train=Split(8, 15_000, (_bodies("rectangle3", body="rectangle", body_aspect=3.0),
                                _bodies("triangle", body="triangle"),
                                _bodies("random1", body="random", body_seed=1),
                                _bodies("random2", body="random", body_seed=2))),
        test=Split(12, 15_500, (_bodies("rectangle5", body="rectangle", body_aspect=5.0),
                                _bodies("pentagon", body="ngon", body_sides=5),
                                _bodies("random101", body="random", body_seed=101),
                                _bodies("random102-n16", n=16, body="random", body_seed=102))),
        quick_episodes=3,
    ),
    "transport": Track(
        "pymunk: form around a body, grip it and carry it; crashes during the carry",
        train=Split(4, 16_000, carry=(_carry("square8", 8, {"body": "square"}, (2.0,)),)),
        test=Split(4, 16_500, carry=(_carry("rectangle10", 10, {"body": "rectangle", "body_aspect": 1.5}, (2.0, 4.0)),
                                     _carry("hexagon9", 9, {"body": "ngon", "body_sides": 6}, (3.0,)))),
        quick_episodes=1,
    ),
}

VERSION = BenchmarkVersion(
    number=1,
    summary="six tracks, each scored per episode against a clock-aware lower bound that an oracle meets",
    tracks=TRACKS,
    knobs=KNOBS,
    pinned=PINNED,
    scoring=V1_SCORING,
    suites=track_suites(1, "the board `make run` prints"),
    tuned_file="v1.json",
)
