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
from swarm_env.evaluation.versions import TrackRow, numbered_tracks, track_version, v1
from swarm_env.evaluation.versions import variants as v

KNOBS = {
    **v1.KNOBS,
    "resilience": {"theta_x_ideal": 2.0, "delta_x_ideal": 0.1, "min_live_fraction": 0.7, "episode_s": 60.0},
}
"""Per track, the numbers every variant shares (multiples of the ideal gap 2*pi/n, episode lengths): v1's, with a
tighter theta and more robots kept live on the resilience track."""

TRANSPORT_NO_CEILING = (
    "no policy is known to carry these bodies as well as physics allows. The oracle plans for the kinematic core, "
    "open loop: on the pymunk backend it forms slower than the closed-loop midpoint rule, and every policy's score "
    "sits within a few hundredths of the others' (docs/benchmark.md)."
)


_b = v.with_knobs(KNOBS)


def resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int,
               knobs: dict | None = None) -> v.Variant:
    """A v2 resilience variant (``knobs``: the track's, by default)."""
    return v.resilience(n, crash, stuck, join, burst_s, burst, **(knobs or KNOBS["resilience"]))


def _v1_train(track: str) -> tuple[int, tuple]:
    """v1's train split of ``track`` (episodes, variants): the same tasks, under v2's knobs, which are v1's there."""
    split = v1.TRACKS[track].train
    return split.episodes, split.carry or split.variants


TRACKS = numbered_tracks(2, {
    "precision": TrackRow(
        "a tight goal: delta = 0.05 x the ideal gap 2*pi/n, reached and held; 10 to 60 robots on the circle",
        _v1_train("precision"), (12, [_b.precision(n) for n in (15, 60)]),
    ),
    "scale": TrackRow(
        "300 to 3000 robots, delta = 0.5 x the ideal gap, reached and held",
        _v1_train("scale"), (32, [_b.scale(n) for n in (300, 3000)]),
    ),
    "resilience": TrackRow(
        "theta = 2 x the ideal gap (a crash beside gaps above the ideal opens an unsafe gap), bursts of crashes and "
        "stuck robots, joins; safe time against the oracle's",
        (16, [resilience(16, 0.02, 0.01, 0.03, 20.0, 2), resilience(24, 0.03, 0.01, 0.04, 30.0, 3)]),
        (96, [resilience(18, 0.05, 0.02, 0.06, 25.0, 4), resilience(32, 0.04, 0.03, 0.05, 40.0, 2)]),
    ),
    "realism": TrackRow(
        "sensor noise, lost messages, actuator lag, jittered planning periods, delta = 0.1 x the ideal gap, reached "
        "and held",
        _v1_train("realism"),
        (32, [_b.realism(14, 0.02, 0.15, 0.1, 2, 10), _b.realism(28, 0.015, 0.3, 0.15, 4, 9)]),
    ),
    "bodies": TrackRow(
        "elongated and random polygons, delta = 0.03 x the ideal gap, reached and held",
        _v1_train("bodies"),
        (8, [_b.bodies("rectangle5", 14, body="rectangle", body_aspect=5.0),
             _b.bodies("pentagon", 14, body="ngon", body_sides=5),
             _b.bodies("random101", 14, body="random", body_seed=101),
             _b.bodies("random102-n18", 18, body="random", body_seed=102)]),
    ),
    "transport": TrackRow(
        "pymunk: form around a body, grip it and carry it; crashes during the carry",
        _v1_train("transport"),
        (12, [_b.transport("rectangle11", 11, {"body": "rectangle", "body_aspect": 1.5}, (2.0, 4.0)),
              _b.transport("hexagon9", 9, {"body": "ngon", "body_sides": 6}, (3.0,))]),
        no_ceiling=TRANSPORT_NO_CEILING,
    ),
}, quick_episodes=5)

VERSION = track_version(
    2, "the v1 tracks, scored for reaching and holding the structure and for safe time against the oracle's",
    TRACKS, KNOBS, V2_SCORING, "5 a task",
)
