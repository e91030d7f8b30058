"""Benchmark v3: tracks where tuned local rules fall short and a better local policy can exist.

Each track is built on one lever that the literature says breaks tuned local rules while a better local policy can
exist (docs/benchmark.md, section "Levers for v3 tracks", gives the fields and a source for each): sparse sensing,
hidden per-episode parameters, adversarial neighbours, sensor bias, heterogeneous robots, and resilience to bursts
of failures. Every score is normalised by a proved ceiling of its own event (``swarm_env.evaluation.scores.
V3_SCORING``): formation is being in G(delta) with every live robot at rest, held to the end, over the least time
at which that is possible; resilience is the safe time over the episode's ``safe_rate_ceiling``. No train split
uses a test value. The tracks were chosen by looking at train-split results only (``python -m studies.v3_search``,
docs/benchmark.md). The test split's episodes per variant are the least count at which a policy 5 % better than the
track's strongest scripted local rule of the search is told apart with power >= 0.8, at most 128 (``python -m
studies.power_table --search``); the quick board runs 5 a task.
"""

from __future__ import annotations

from typing import Any

from swarm_env.evaluation.scores import V3_SCORING
from swarm_env.evaluation.versions import TrackRow, numbered_tracks, track_version
from swarm_env.evaluation.versions import variants as v

KNOBS: dict[str, dict[str, Any]] = {
    "sparse": {"range_x_ideal": 0.7, "window_s": 10.0, "delta_x_ideal": 0.1, "episode_s": 60.0},
    "hidden": {"episode_s": 60.0},
    "adversarial": {"delta_x_ideal": 0.15, "lie": 0.5, "episode_s": 60.0},
    "bias": {"delta_x_ideal": 0.15, "episode_s": 60.0},
    "heterogeneous": {"delta_x_ideal": 0.1, "episode_s": 60.0},
    "resilience": {"theta_x_ideal": 1.4, "delta_x_ideal": 0.1, "min_live_fraction": 0.7, "episode_s": 60.0,
                   "k_hops": 1},
}
"""Per track, the numbers every variant shares (multiples of the ideal gap 2*pi/n, episode lengths)."""


def _sparse(n: int, loss: float) -> v.Variant:
    k = KNOBS["sparse"]
    return f"n{n}-loss{loss:g}", v.on_ring(
        n, k_hops=1, sensing_range_rad=k["range_x_ideal"] * v.ideal_gap(n), sensing_windows_s=((0.0, k["window_s"]),),
        message_loss_prob=loss, delta_x_ideal=k["delta_x_ideal"], episode_s=k["episode_s"])


def _hidden(n: tuple[int, int], period: tuple[int, int], speed: tuple[float, float],
            delta: tuple[float, float]) -> v.Variant:
    """Every field drawn per episode in its range; the nominal values (what a policy's public view shows) are the
    ranges' middles (the period and robots rounded down)."""
    return f"n{n[0]}to{n[1]}-k{period[0]}to{period[1]}-speed{speed[0]:g}to{speed[1]:g}", {
        "n_robots": (n[0] + n[1]) // 2, "period_ticks": (period[0] + period[1]) // 2,
        "max_speed_mps": (speed[0] + speed[1]) / 2, "delta_rad": (delta[0] + delta[1]) / 2,
        "draw": (("n_robots", *n), ("period_ticks", *period), ("max_speed_mps", *speed), ("delta_rad", *delta)),
        "episode_s": KNOBS["hidden"]["episode_s"],
    }


def _adversarial(n: int, k_hops: int, share: tuple[float, float]) -> v.Variant:
    k = KNOBS["adversarial"]
    return f"n{n}-k{k_hops}-share{share[0]:g}to{share[1]:g}", v.on_ring(
        n, k_hops=k_hops, adversary_share=share, adversary_behaviours=("lie_speed", "lie_gaps"), adversary_lie=k["lie"],
        delta_x_ideal=k["delta_x_ideal"], episode_s=k["episode_s"])


def _bias(n: int, bias_x_ideal: float) -> v.Variant:
    return f"n{n}-bias{bias_x_ideal:g}", v.on_ring(n, sensor_bias_rad=bias_x_ideal * v.ideal_gap(n), **KNOBS["bias"])


def _heterogeneous(n: int, slowest: float, kmin: int, kmax: int) -> v.Variant:
    return f"n{n}-speed{slowest:g}to1-k{kmin}to{kmax}", v.on_ring(
        n, speed_factor_range=(slowest, 1.0), period_ticks=kmin, period_max_ticks=kmax, **KNOBS["heterogeneous"])


def _resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int) -> v.Variant:
    knobs = dict(KNOBS["resilience"])
    k_hops = knobs.pop("k_hops")
    label, cfg = v.resilience(n, crash, stuck, join, burst_s, burst, **knobs)
    return label, {**cfg, "k_hops": k_hops}


TRACKS = numbered_tracks(3, {
    "sparse": TrackRow(
        "k = 1 and a sensing range of 0.7 x the ideal gap for the first 10 s, lost messages: a robot sees a "
        "neighbour only within range",
        (16, [_sparse(10, 0.1), _sparse(14, 0.2)]), (128, [_sparse(11, 0.15), _sparse(15, 0.25)]),
    ),
    "hidden": TrackRow(
        "robots, planning periods, speed limit and delta drawn per episode from ranges the policy is not told",
        (16, [_hidden((25, 34), (2, 10), (0.08, 0.4), (0.03, 0.06))]),
        (128, [_hidden((41, 52), (11, 14), (0.42, 0.5), (0.02, 0.029))]),
    ),
    "adversarial": TrackRow(
        "a share of the robots, drawn per episode, lie in their broadcast speeds or relayed gaps; the goal is the "
        "honest robots'",
        (16, [_adversarial(12, 1, (0.0, 0.1)), _adversarial(14, 2, (0.0, 0.09))]),
        (128, [_adversarial(13, 1, (0.0, 0.11)), _adversarial(17, 2, (0.0, 0.095))]),
    ),
    "bias": TrackRow(
        "a constant unknown bias per robot on its measured gaps, drawn per episode",
        (16, [_bias(12, 0.1), _bias(20, 0.08)]), (128, [_bias(13, 0.09), _bias(22, 0.12)]),
    ),
    "heterogeneous": TrackRow(
        "top speeds and planning periods that differ per robot and that neighbours are not told",
        (16, [_heterogeneous(12, 0.5, 2, 8), _heterogeneous(20, 0.6, 3, 8)]),
        (64, [_heterogeneous(15, 0.45, 2, 9), _heterogeneous(22, 0.55, 3, 10)]),
    ),
    "resilience": TrackRow(
        "k = 1, theta = 1.4 x the ideal gap, bursts of crashes and stuck robots, joins; safe time against the "
        "episode's proved ceiling",
        (16, [_resilience(16, 0.02, 0.01, 0.03, 20.0, 3), _resilience(24, 0.03, 0.02, 0.04, 30.0, 4)]),
        (96, [_resilience(18, 0.04, 0.025, 0.05, 25.0, 4), _resilience(23, 0.035, 0.03, 0.045, 35.0, 3)]),
    ),
}, quick_episodes=5)

VERSION = track_version(3, "six tracks on levers that break tuned local rules, scored against proved ceilings", TRACKS,
                        KNOBS, V3_SCORING, "5 a task")
