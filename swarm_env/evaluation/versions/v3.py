"""Benchmark v3: tracks where tuned local rules fall short and a better local policy can exist.

Each track is built on one lever that the literature says breaks tuned local rules while a better local policy can
exist (docs/benchmark.md, section "Levers for v3 tracks", gives the fields and a source for each): sparse sensing,
hidden per-episode parameters, adversarial neighbours, sensor bias, heterogeneous robots, and resilience to bursts
of failures. Every score is normalised by a proved ceiling of its own event (``swarm_env.evaluation.scores.
V3_SCORING``): formation is being in G(delta) with every live robot at rest, held to the end, over the least time
at which that is possible; resilience is the safe time over the episode's ``safe_rate_ceiling``. No train split
uses a test value. The tracks were chosen by looking at train-split results only (docs/benchmark.md).
"""

from __future__ import annotations

from typing import Any

from swarm_env.evaluation.scores import V3_SCORING
from swarm_env.evaluation.versions import BenchmarkVersion, Split, Track, track_suites
from swarm_env.evaluation.versions import variants as v

KNOBS: dict[str, dict[str, Any]] = {
    "sparse": {"range_x_ideal": 0.6, "window_s": 30.0, "delta_x_ideal": 0.1, "episode_s": 60.0},
    "hidden": {"episode_s": 60.0},
    "adversarial": {"delta_x_ideal": 0.1, "lie": 1.0, "episode_s": 60.0},
    "bias": {"delta_x_ideal": 0.05, "episode_s": 60.0},
    "heterogeneous": {"delta_x_ideal": 0.05, "episode_s": 60.0},
    "resilience": {"theta_x_ideal": 2.0, "delta_x_ideal": 0.1, "min_live_fraction": 0.7, "episode_s": 60.0},
}
"""Per track, the numbers every variant shares (multiples of the ideal gap 2*pi/n, episode lengths)."""


def _sparse(n: int, loss: float) -> v.Variant:
    k, g = KNOBS["sparse"], v.ideal_gap(n)
    return f"n{n}-loss{loss:g}", {
        "n_robots": n, "k_hops": 1, "sensing_range_rad": k["range_x_ideal"] * g,
        "sensing_windows_s": ((0.0, k["window_s"]),), "message_loss_prob": loss,
        "delta_rad": k["delta_x_ideal"] * g, "episode_s": k["episode_s"],
    }


def _hidden(label: str, n: tuple[int, int], period: tuple[int, int], speed: tuple[float, float],
            delta: tuple[float, float]) -> v.Variant:
    return label, {
        "n_robots": n[1], "period_ticks": period[0], "period_max_ticks": period[1],
        "draw": (("n_robots", *n), ("period_ticks", *period), ("max_speed_mps", *speed), ("delta_rad", *delta)),
        "delta_rad": delta[0], "episode_s": KNOBS["hidden"]["episode_s"],
    }


def _adversarial(n: int, k_hops: int, share: tuple[float, float]) -> v.Variant:
    k, g = KNOBS["adversarial"], v.ideal_gap(n)
    return f"n{n}-k{k_hops}-share{share[0]:g}to{share[1]:g}", {
        "n_robots": n, "k_hops": k_hops, "adversary_share": share, "adversary_behaviours": ("lie_speed", "lie_gaps"),
        "adversary_lie": k["lie"], "delta_rad": k["delta_x_ideal"] * g, "episode_s": k["episode_s"],
    }


def _bias(n: int, bias_x_ideal: float) -> v.Variant:
    k, g = KNOBS["bias"], v.ideal_gap(n)
    return f"n{n}-bias{bias_x_ideal:g}", {
        "n_robots": n, "sensor_bias_rad": bias_x_ideal * g, "delta_rad": k["delta_x_ideal"] * g,
        "episode_s": k["episode_s"],
    }


def _heterogeneous(n: int, slowest: float, kmin: int, kmax: int) -> v.Variant:
    k, g = KNOBS["heterogeneous"], v.ideal_gap(n)
    return f"n{n}-speed{slowest:g}to1-k{kmin}to{kmax}", {
        "n_robots": n, "speed_factor_range": (slowest, 1.0), "period_ticks": kmin, "period_max_ticks": kmax,
        "delta_rad": k["delta_x_ideal"] * g, "episode_s": k["episode_s"],
    }


def _resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int) -> v.Variant:
    return v.resilience(n, crash, stuck, join, burst_s, burst, **KNOBS["resilience"])


TRACKS = {
    "sparse": Track(
        "k = 1 and a sensing range of 0.6 x the ideal gap for the first half of the episode, lost messages: a robot "
        "sees a neighbour only within range",
        train=Split(8, 31_000, (_sparse(12, 0.2), _sparse(20, 0.1))),
        test=Split(8, 31_500, (_sparse(16, 0.15), _sparse(28, 0.25))),
        quick_episodes=3,
    ),
    "hidden": Track(
        "robots, planning periods, speed limit and delta drawn per episode from ranges the policy is not told",
        train=Split(8, 32_000, (_hidden("n10to30", (10, 30), (2, 6), (0.1, 0.3), (0.01, 0.03)),)),
        test=Split(8, 32_500, (_hidden("n14to40", (14, 40), (3, 8), (0.08, 0.25), (0.008, 0.025)),)),
        quick_episodes=3,
    ),
    "adversarial": Track(
        "a share of the robots, drawn per episode, lie in their broadcast speeds or relayed gaps; the goal is the "
        "honest robots'",
        train=Split(8, 33_000, (_adversarial(16, 1, (0.1, 0.2)), _adversarial(20, 2, (0.05, 0.15)))),
        test=Split(8, 33_500, (_adversarial(18, 1, (0.08, 0.25)), _adversarial(24, 2, (0.1, 0.2)))),
        quick_episodes=3,
    ),
    "bias": Track(
        "a constant unknown bias per robot on its measured gaps, drawn per episode",
        train=Split(8, 34_000, (_bias(12, 0.3), _bias(20, 0.2))),
        test=Split(8, 34_500, (_bias(16, 0.25), _bias(24, 0.35))),
        quick_episodes=3,
    ),
    "heterogeneous": Track(
        "top speeds and planning periods that differ per robot and that neighbours are not told",
        train=Split(8, 35_000, (_heterogeneous(12, 0.3, 2, 8), _heterogeneous(20, 0.4, 3, 8))),
        test=Split(8, 35_500, (_heterogeneous(16, 0.25, 2, 9), _heterogeneous(28, 0.35, 3, 10))),
        quick_episodes=3,
    ),
    "resilience": Track(
        "theta = 2 x the ideal gap, bursts of crashes and stuck robots, joins; safe time against the episode's "
        "proved ceiling",
        train=Split(8, 36_000, (_resilience(16, 0.02, 0.01, 0.03, 20.0, 3),
                                _resilience(24, 0.03, 0.02, 0.04, 30.0, 4))),
        test=Split(8, 36_500, (_resilience(20, 0.04, 0.02, 0.05, 25.0, 4),
                               _resilience(30, 0.03, 0.03, 0.05, 35.0, 3))),
        quick_episodes=3,
    ),
}

VERSION = BenchmarkVersion(
    number=3,
    summary="six tracks on levers that break tuned local rules, scored against proved ceilings",
    tracks=TRACKS,
    knobs=KNOBS,
    scoring=V3_SCORING,
    suites=track_suites(3, "3 a task"),
    tuned_file="v3.json",
)
