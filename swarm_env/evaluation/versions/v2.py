"""Benchmark v2: the v1 tracks with scores that ask for reaching and holding the structure (frozen).

Formation scores the bound over the time from which G stayed reached to the end; resilience scores the safe time
against the oracle's on the same seed under a tighter theta (2 x the ideal gap; v1: 2.2 x). Test splits use
parameter values no train split of any track uses, some outside the train ranges. The test split's episodes per
variant are the least count at which a policy 5 % better than the track's strongest scripted local policy on the
train split is told apart with power >= 0.8, at least 8 (``python -m studies.power_table``, docs/benchmark.md).
Its ceilings are empirical: the oracle's score is not a proved bound on either event.
"""

from __future__ import annotations

from swarm_env.evaluation.scores import V2_SCORING
from swarm_env.evaluation.versions import BenchmarkVersion, Split, Track, track_suites
from swarm_env.evaluation.versions import variants as v

KNOBS = {
    "precision": {"delta_x_ideal": 0.05, "episode_s": 60.0},
    "scale": {"delta_x_ideal": 0.5, "episode_s": 30.0},
    "resilience": {"theta_x_ideal": 2.0, "delta_x_ideal": 0.1, "min_live_fraction": 0.7, "episode_s": 60.0},
    "realism": {"delta_x_ideal": 0.1, "episode_s": 60.0},
    "bodies": {"delta_x_ideal": 0.03, "episode_s": 60.0},
    "transport": {"delta_rad": 0.4},
}
"""Per track, the numbers every variant shares (multiples of the ideal gap 2*pi/n, episode lengths)."""

TRANSPORT_NO_CEILING = (
    "no policy is known to carry these bodies as well as physics allows. The oracle plans for the kinematic core, "
    "open loop: on the pymunk backend it forms slower than the closed-loop midpoint rule, and every policy's score "
    "sits within a few hundredths of the others' (docs/benchmark.md)."
)


def resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int,
               knobs: dict | None = None) -> v.Variant:
    """A v2 resilience variant (``knobs``: the track's, by default)."""
    return v.resilience(n, crash, stuck, join, burst_s, burst, **(knobs or KNOBS["resilience"]))


def _realism(n: int, noise: float, loss: float, accel: float, kmin: int, kmax: int) -> v.Variant:
    return v.realism(n, noise, loss, accel, kmin, kmax, **KNOBS["realism"])


def _bodies(label: str, n: int, **body: object) -> v.Variant:
    return v.bodies(label, n, **KNOBS["bodies"], **body)


def _carry(label: str, n: int, body: dict, crash_s: tuple[float, ...]) -> tuple:
    return v.carry(label, n, body, crash_s, **KNOBS["transport"])


TRACKS = {
    "precision": Track(
        "a tight goal: delta = 0.05 x the ideal gap 2*pi/n, reached and held; 10 to 60 robots on the circle",
        train=Split(16, 21_000, tuple(v.precision(n, **KNOBS["precision"]) for n in (10, 20, 40))),
        test=Split(12, 21_500, tuple(v.precision(n, **KNOBS["precision"]) for n in (15, 60))),
        quick_episodes=5,
    ),
    "scale": Track(
        "300 to 3000 robots, delta = 0.5 x the ideal gap, reached and held",
        train=Split(4, 22_000, tuple(v.scale(n, **KNOBS["scale"]) for n in (100, 1000))),
        test=Split(32, 22_500, tuple(v.scale(n, **KNOBS["scale"]) for n in (300, 3000))),
        quick_episodes=5,
    ),
    "resilience": Track(
        "theta = 2 x the ideal gap (a crash beside gaps above the ideal opens an unsafe gap), bursts of crashes and "
        "stuck robots, joins; safe time against the oracle's",
        train=Split(16, 23_000, (resilience(16, 0.02, 0.01, 0.03, 20.0, 2), resilience(24, 0.03, 0.01, 0.04, 30.0, 3))),
        test=Split(96, 23_500, (resilience(18, 0.05, 0.02, 0.06, 25.0, 4), resilience(32, 0.04, 0.03, 0.05, 40.0, 2))),
        quick_episodes=5,
    ),
    "realism": Track(
        "sensor noise, lost messages, actuator lag, jittered planning periods, delta = 0.1 x the ideal gap, reached "
        "and held",
        train=Split(16, 24_000, (_realism(12, 0.005, 0.1, 0.2, 3, 8), _realism(20, 0.01, 0.2, 0.3, 3, 8))),
        test=Split(32, 24_500, (_realism(14, 0.02, 0.15, 0.1, 2, 10), _realism(28, 0.015, 0.3, 0.15, 4, 9))),
        quick_episodes=5,
    ),
    "bodies": Track(
        "elongated and random polygons, delta = 0.03 x the ideal gap, reached and held",
        train=Split(8, 25_000, (_bodies("rectangle3", 12, body="rectangle", body_aspect=3.0),
                                _bodies("triangle", 12, body="triangle"),
                                _bodies("random1", 12, body="random", body_seed=1),
                                _bodies("random2", 12, body="random", body_seed=2))),
        test=Split(8, 25_500, (_bodies("rectangle5", 14, body="rectangle", body_aspect=5.0),
                               _bodies("pentagon", 14, body="ngon", body_sides=5),
                               _bodies("random101", 14, body="random", body_seed=101),
                               _bodies("random102-n18", 18, body="random", body_seed=102))),
        quick_episodes=5,
    ),
    "transport": Track(
        "pymunk: form around a body, grip it and carry it; crashes during the carry",
        train=Split(4, 26_000, carry=(_carry("square8", 8, {"body": "square"}, (2.0,)),)),
        test=Split(12, 26_500, carry=(_carry("rectangle11", 11, {"body": "rectangle", "body_aspect": 1.5}, (2.0, 4.0)),
                                      _carry("hexagon9", 9, {"body": "ngon", "body_sides": 6}, (3.0,)))),
        quick_episodes=5,
        no_ceiling=TRANSPORT_NO_CEILING,
    ),
}

VERSION = BenchmarkVersion(
    number=2,
    summary="the v1 tracks, scored for reaching and holding the structure and for safe time against the oracle's",
    tracks=TRACKS,
    knobs=KNOBS,
    scoring=V2_SCORING,
    suites=track_suites(2, "5 a task"),
    tuned_file="v2.json",
)
