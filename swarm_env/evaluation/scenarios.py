"""The scenario suite: versioned, seeded task definitions that every policy is compared on.

A scenario is a name (``paper-n10-v0``), a short description, one or more *variants* (config overrides of the
paper scenario's defaults, e.g. one per body shape), the number of episodes per variant and a seed. Every field
that matters for comparing numbers (episode length, theta, delta) is in its config. A name without its version
(``paper-n10``) means the newest version. The quick suite is a documented subset of the full suite.

Changing what a scenario measures means a new version, never an edit of an old one: published numbers stay
comparable.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm_env.config import EnvConfig

PAPER = {"body": "circle", "body_radius_m": 2.0, "max_speed_mps": 0.2, "tick_s": 0.1, "period_ticks": 5}
"""Table 1 of the paper (docs/paper.md): a circle of radius 2 m, 0.2 m/s, 0.1 s ticks, a 5-tick planning period."""
PINNED_BEFORE_V2 = {"path_motion": "euler"}
"""Config fields that scenarios of versions 0 and 1 pin, so that their numbers stay those published: the motion
that holds the start-of-tick speed limit for the whole tick (``EnvConfig.path_motion``; the same on the circle)."""


def episode_seed(seed: int, index: int) -> int:
    """The seed of episode ``index`` of a run seeded ``seed``: independent streams for every episode."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


@dataclass(frozen=True)
class Scenario:
    """A named, versioned task: ``variants`` of config overrides, ``episodes`` per variant, a base ``seed``."""

    name: str
    version: int
    description: str
    variants: tuple[tuple[str, dict[str, Any]], ...]
    episodes: int = 50
    seed: int = 0
    tags: tuple[str, ...] = field(default_factory=tuple)
    transport: dict[str, Any] | None = None
    """For a transport scenario: the keyword arguments of ``swarm_env.physics.transport.run_transport`` (form the
    structure, grip the body, carry it to a target); None for structure forming alone."""
    track: str | None = None
    """The track this scenario belongs to (``TRACKS`` for v1, ``TRACKS_V2`` for v2); None for v0 scenarios."""
    split: str | None = None
    """``train`` or ``test`` for a track's scenarios: train on the first, rank on the second only."""

    @property
    def id(self) -> str:
        return f"{self.name}-v{self.version}"

    @property
    def base(self) -> dict[str, Any]:
        """The fields every variant starts from: the paper's (``PAPER``), and before version 2 the pinned ones
        (``PINNED_BEFORE_V2``)."""
        return {**PAPER, **(PINNED_BEFORE_V2 if self.version < 2 else {})}

    def configs(self, **overrides: Any) -> list[tuple[str, EnvConfig]]:
        """(variant label, EnvConfig) for every variant, with ``overrides`` applied on top."""
        return [(label, EnvConfig.from_kwargs({**self.base, **cfg, **overrides})) for label, cfg in self.variants]

    def summary_line(self) -> str:
        label, cfg = self.configs()[0]
        return (
            f"{self.id:<22} {len(self.variants)} variant(s) x {self.episodes} episodes, {cfg.episode_s:g} s, "
            f"theta {cfg.theta_rad:.3g} rad, delta {cfg.delta_rad:.3g} rad: {self.description}"
        )

    def seeds(self, episodes: int | None = None) -> list[int]:
        """The episode seeds of every variant in order (what the harness runs), ``episodes`` per variant."""
        eps = self.episodes if episodes is None else int(episodes)
        return [episode_seed(self.seed, k) for k in range(len(self.variants) * eps)]

    @property
    def score_kind(self) -> str:
        """Which normalised score an episode of this scenario gets (``swarm_env.evaluation.scores``)."""
        if self.transport is not None:
            return "transport"
        return "resilience" if self.track == "resilience" else "formation"


def _paper(n: int) -> Scenario:
    extra = {"robot_radius_m": 0.05}
    return Scenario(
        f"paper-n{n}", 0, f"Table 1, {n} robots on the 2 m circle, random starts, no faults",
        ((f"n{n}", {"n_robots": n, "episode_s": 60.0, **extra}),), episodes=50, seed=1000 + n, tags=("formation",),
    )


SCENARIOS: dict[str, Scenario] = {}


def register_scenario(s: Scenario) -> None:
    """Add a scenario (its id must be new)."""
    if s.id in SCENARIOS:
        raise ValueError(f"scenario {s.id!r} already exists; bump its version instead of redefining it")
    SCENARIOS[s.id] = s


for _n in (3, 5, 10, 20, 39):
    register_scenario(_paper(_n))
register_scenario(
    Scenario(
        "failures", 0,
        "theta = 2*pi/3 as in the paper's Fig. 3, 12 robots, Poisson crash failures (0.05 /s, at least 6 left)",
        (("n12", {"n_robots": 12, "theta_rad": 2 * math.pi / 3, "crash_rate_hz": 0.05, "min_live_robots": 6,
                  "episode_s": 60.0}),),
        episodes=50, seed=2000, tags=("failures",),
    )
)
register_scenario(
    Scenario(
        "polygons", 0, "10 robots around a triangle, a square, a 3:1 rectangle and two random convex polygons",
        (
            ("triangle", {"n_robots": 10, "body": "triangle"}),
            ("square", {"n_robots": 10, "body": "square"}),
            ("rectangle3", {"n_robots": 10, "body": "rectangle", "body_aspect": 3.0}),
            ("random1", {"n_robots": 10, "body": "random", "body_seed": 1}),
            ("random2", {"n_robots": 10, "body": "random", "body_seed": 2}),
        ),
        episodes=20, seed=3000, tags=("formation",),
    )
)
register_scenario(
    Scenario(
        "realism", 0,
        "12 robots with sensor noise (0.01 rad), 10% lost messages, actuator lag (0.2 rad/s^2), periods 3-8 ticks",
        (("n12", {"n_robots": 12, "sensor_noise_rad": 0.01, "message_loss_prob": 0.1, "max_accel_radps2": 0.2,
                  "period_ticks": 3, "period_max_ticks": 8}),),
        episodes=50, seed=4000, tags=("formation",),
    )
)
register_scenario(
    Scenario(
        "churn", 0, "10 robots, 6 spare slots: crashes (0.03 /s, at least 5 left) and joins (0.05 /s)",
        (("n10", {"n_robots": 10, "n_spare": 6, "crash_rate_hz": 0.03, "join_rate_hz": 0.05, "min_live_robots": 5}),),
        episodes=50, seed=5000, tags=("failures",),
    )
)
register_scenario(
    Scenario(
        "large", 0,
        "100 and 1000 robots on the circle (robot radius 2 mm so that 1000 fit); delta = 2*pi/n, i.e. no gap over "
        "twice the ideal (delta = 0.2 rad would make random starts of 1000 robots goal states already)",
        (
            ("n100", {"n_robots": 100, "robot_radius_m": 0.002, "delta_rad": 2 * math.pi / 100}),
            ("n1000", {"n_robots": 1000, "robot_radius_m": 0.002, "delta_rad": 2 * math.pi / 1000}),
        ),
        episodes=4, seed=6000, tags=("formation",),
    )
)

register_scenario(
    Scenario(
        "transport", 0,
        "pymunk backend: 8 robots form around a square, grip it and carry it 1.1 m; one crash 2 s into the carry",
        (("square8", {"n_robots": 8, "body": "square", "delta_rad": 0.4, "backend": "pymunk"}),),
        episodes=5, seed=7000, tags=("transport", "failures"),
        transport={"target_m": [1.0, 0.5], "form_s": 60.0, "transport_s": 60.0,
                   "transport_events": [[2.0, "crash", 3]]},
    )
)

# --------------------------------------------------------------------------------------------------------------
# Suite v1: tracks with train and test splits (docs/benchmark.md). The test split has disjoint seeds and parameter
# values the train split never uses; the leaderboard ranks on the test split only. Parameters were chosen by
# looking at train-split results only.
# --------------------------------------------------------------------------------------------------------------

TRACKS: dict[str, str] = {
    "precision": "a tight goal: delta = 0.05 x the ideal gap 2*pi/n, 10-40 robots on the circle",
    "scale": "100 to 10000 robots, delta = 0.5 x the ideal gap, speed and robot size scaled with the gap",
    "resilience": "theta = 2.2 x the ideal gap, bursts of crashes and stuck robots, joins",
    "realism": "sensor noise, lost messages, actuator lag, jittered planning periods, delta = 0.1 x the ideal gap",
    "bodies": "elongated and random polygons, delta = 0.03 x the ideal gap",
    "transport": "pymunk: form around a body, grip it and carry it; crashes during the carry",
}
"""The v1 tracks and what makes each hard."""


def _ideal(n: int) -> float:
    return 2 * math.pi / n


def _precision(n: int) -> tuple[str, dict[str, Any]]:
    return f"n{n}", {"n_robots": n, "delta_rad": 0.05 * _ideal(n), "episode_s": 60.0}


def _scale(n: int) -> tuple[str, dict[str, Any]]:
    # A tick's travel at full speed is a tenth of the ideal gap and the least separation about a tenth too:
    # with Table 1's speed a dense ring's order rule would hold back every robot (it lets a robot close at most
    # half the free space to a neighbour per tick), and no controller could come near the bound.
    g = _ideal(n)
    return f"n{n}", {"n_robots": n, "delta_rad": 0.5 * g, "robot_radius_m": 0.1 * g, "max_speed_mps": 2.0 * g,
                     "episode_s": 30.0}


def _resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int) -> tuple[str, dict]:
    g = _ideal(n)
    events = tuple((burst_s, "crash" if k % 2 == 0 else "stuck", -1) for k in range(burst))
    return f"n{n}-crash{crash:g}-burst{burst}", {
        "n_robots": n, "n_spare": n // 2, "theta_rad": 2.2 * g, "delta_rad": 0.1 * g, "crash_rate_hz": crash,
        "stuck_rate_hz": stuck, "join_rate_hz": join, "min_live_robots": n // 2, "fault_events": events,
        "episode_s": 60.0,
    }


def _realism(n: int, noise: float, loss: float, accel: float, kmin: int, kmax: int) -> tuple[str, dict[str, Any]]:
    return f"n{n}-noise{noise:g}-loss{loss:g}-accel{accel:g}-k{kmin}to{kmax}", {
        "n_robots": n, "sensor_noise_rad": noise, "message_loss_prob": loss, "max_accel_radps2": accel,
        "period_ticks": kmin, "period_max_ticks": kmax, "delta_rad": 0.1 * _ideal(n), "episode_s": 60.0,
    }


def _bodies(label: str, n: int = 12, **body: Any) -> tuple[str, dict[str, Any]]:
    return label, {"n_robots": n, "delta_rad": 0.03 * _ideal(n), "episode_s": 60.0, **body}


def _carry(label: str, n: int, body: dict[str, Any], crash_s: tuple[float, ...]) -> tuple[str, dict[str, Any], dict]:
    cfg = {"n_robots": n, "delta_rad": 0.4, "backend": "pymunk", **body}
    run = {"target_m": [1.0, 0.5], "form_s": 60.0, "transport_s": 60.0,
           "transport_events": [[t, "crash", k] for k, t in enumerate(crash_s)]}
    return label, cfg, run


V1: dict[str, dict[str, Any]] = {
    "precision": {
        "train": {"variants": [_precision(n) for n in (10, 20, 40)], "episodes": 16, "seed": 11_000},
        "test": {"variants": [_precision(n) for n in (15, 30)], "episodes": 24, "seed": 11_500},
    },
    "scale": {
        "train": {"variants": [_scale(100), _scale(1000)], "episodes": 4, "seed": 12_000},
        "test": {"variants": [_scale(300), _scale(3000), _scale(10000)], "episodes": 3, "seed": 12_500},
    },
    "resilience": {
        "train": {"variants": [_resilience(16, 0.02, 0.01, 0.03, 20.0, 2), _resilience(24, 0.03, 0.01, 0.04, 30.0, 3)],
                  "episodes": 16, "seed": 13_000},
        "test": {"variants": [_resilience(20, 0.04, 0.02, 0.05, 25.0, 3), _resilience(12, 0.02, 0.02, 0.03, 40.0, 2)],
                 "episodes": 24, "seed": 13_500},
    },
    "realism": {
        "train": {"variants": [_realism(12, 0.005, 0.1, 0.2, 3, 8), _realism(20, 0.01, 0.2, 0.3, 3, 8)],
                  "episodes": 16, "seed": 14_000},
        "test": {"variants": [_realism(16, 0.02, 0.15, 0.1, 2, 10), _realism(24, 0.015, 0.3, 0.15, 4, 9)],
                 "episodes": 24, "seed": 14_500},
    },
    "bodies": {
        "train": {"variants": [_bodies("rectangle3", body="rectangle", body_aspect=3.0),
                               _bodies("triangle", body="triangle"),
                               _bodies("random1", body="random", body_seed=1),
                               _bodies("random2", body="random", body_seed=2)],
                  "episodes": 8, "seed": 15_000},
        "test": {"variants": [_bodies("rectangle5", body="rectangle", body_aspect=5.0),
                              _bodies("pentagon", body="ngon", body_sides=5),
                              _bodies("random101", body="random", body_seed=101),
                              _bodies("random102-n16", n=16, body="random", body_seed=102)],
                 "episodes": 12, "seed": 15_500},
    },
    "transport": {
        "train": {"carry": [_carry("square8", 8, {"body": "square"}, (2.0,))], "episodes": 4, "seed": 16_000},
        "test": {"carry": [_carry("rectangle10", 10, {"body": "rectangle", "body_aspect": 1.5}, (2.0, 4.0)),
                           _carry("hexagon9", 9, {"body": "ngon", "body_sides": 6}, (3.0,))],
                 "episodes": 4, "seed": 16_500},
    },
}
"""Per track and split: the variants (label, config overrides), episodes per variant and the base seed."""


def _register_tracks(tracks: dict[str, dict[str, Any]], version: int, about: dict[str, str]) -> None:
    for track, splits in tracks.items():
        for split, spec in splits.items():
            desc = f"{about[track]} ({split} split)"
            common = {"episodes": spec["episodes"], "seed": spec["seed"], "tags": (f"v{version}", track),
                      "track": track, "split": split}
            if "carry" in spec:
                # One scenario per carried body: each has its own transport plan and its own seeds.
                for k, (label, cfg, run) in enumerate(spec["carry"]):
                    register_scenario(Scenario(f"{track}-{split}-{label}", version, desc, ((label, cfg),),
                                               transport=run, **{**common, "seed": spec["seed"] + 100 * k}))
            else:
                register_scenario(Scenario(f"{track}-{split}", version, desc, tuple(spec["variants"]), **common))


_register_tracks(V1, 1, TRACKS)


def track_scenarios(version: int, split: str, track: str | None = None) -> list[Scenario]:
    """The scenarios of suite ``version``'s tracks in a split (``train`` or ``test``), of one track or all, in track
    order."""
    about = {1: TRACKS, 2: TRACKS_V2}.get(version)
    if about is None:
        raise ValueError(f"no tracks of version {version!r}; the track versions are 1 and 2")
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    if track is not None and track not in about:
        raise ValueError(f"unknown track {track!r}; choose one of {', '.join(about)}")
    return [s for t in about for s in SCENARIOS.values() if s.track == t and s.split == split
            and s.version == version and (track is None or t == track)]


def v1_scenarios(split: str, track: str | None = None) -> list[Scenario]:
    """The v1 scenarios of a split (``train`` or ``test``), of one track or all, in track order."""
    return track_scenarios(1, split, track)


# --------------------------------------------------------------------------------------------------------------
# Suite v2 (docs/benchmark.md): the v1 tracks with a formation score that asks for holding G, resilience scored
# against the oracle's own safe time under a tighter theta (2 x the ideal gap; v1: 2.2 x), and test splits whose
# parameter values no train split of any track uses, some outside the train ranges. Every knob of a track is in
# V2_KNOBS or V2 below.
# --------------------------------------------------------------------------------------------------------------

V2_KNOBS: dict[str, dict[str, float]] = {
    "precision": {"delta_x_ideal": 0.05, "episode_s": 60.0},
    "scale": {"delta_x_ideal": 0.5, "episode_s": 30.0},
    "resilience": {"theta_x_ideal": 2.0, "delta_x_ideal": 0.1, "min_live_fraction": 0.7, "episode_s": 60.0},
    "realism": {"delta_x_ideal": 0.1, "episode_s": 60.0},
    "bodies": {"delta_x_ideal": 0.03, "episode_s": 60.0},
    "transport": {"delta_rad": 0.4},
}
"""Per v2 track, the numbers every variant shares (multiples of the ideal gap 2*pi/n, episode lengths)."""

TRACKS_V2: dict[str, str] = {
    "precision": "a tight goal: delta = 0.05 x the ideal gap 2*pi/n, reached and held; 10 to 60 robots on the circle",
    "scale": "300 to 3000 robots, delta = 0.5 x the ideal gap, reached and held",
    "resilience": "theta = 2 x the ideal gap (a crash beside gaps above the ideal opens an unsafe gap), bursts of "
                  "crashes and stuck robots, joins; safe time against the oracle's",
    "realism": "sensor noise, lost messages, actuator lag, jittered planning periods, delta = 0.1 x the ideal gap, "
               "reached and held",
    "bodies": "elongated and random polygons, delta = 0.03 x the ideal gap, reached and held",
    "transport": "pymunk: form around a body, grip it and carry it; crashes during the carry",
}
"""The v2 tracks and what makes each hard."""


def _v2_precision(n: int) -> tuple[str, dict[str, Any]]:
    k = V2_KNOBS["precision"]
    return f"n{n}", {"n_robots": n, "delta_rad": k["delta_x_ideal"] * _ideal(n), "episode_s": k["episode_s"]}


def _v2_scale(n: int) -> tuple[str, dict[str, Any]]:
    k, g = V2_KNOBS["scale"], _ideal(n)
    return f"n{n}", {"n_robots": n, "delta_rad": k["delta_x_ideal"] * g, "robot_radius_m": 0.1 * g,
                     "max_speed_mps": 2.0 * g, "episode_s": k["episode_s"]}


def _v2_resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int) -> tuple[str, dict]:
    k, g = V2_KNOBS["resilience"], _ideal(n)
    events = tuple((burst_s, "crash" if j % 2 == 0 else "stuck", -1) for j in range(burst))
    return f"n{n}-crash{crash:g}-stuck{stuck:g}-join{join:g}-burst{burst}", {
        "n_robots": n, "n_spare": n // 2, "theta_rad": k["theta_x_ideal"] * g, "delta_rad": k["delta_x_ideal"] * g,
        "crash_rate_hz": crash, "stuck_rate_hz": stuck, "join_rate_hz": join,
        "min_live_robots": math.ceil(k["min_live_fraction"] * n), "fault_events": events, "episode_s": k["episode_s"],
    }


def _v2_realism(n: int, noise: float, loss: float, accel: float, kmin: int, kmax: int) -> tuple[str, dict]:
    k = V2_KNOBS["realism"]
    return f"n{n}-noise{noise:g}-loss{loss:g}-accel{accel:g}-k{kmin}to{kmax}", {
        "n_robots": n, "sensor_noise_rad": noise, "message_loss_prob": loss, "max_accel_radps2": accel,
        "period_ticks": kmin, "period_max_ticks": kmax, "delta_rad": k["delta_x_ideal"] * _ideal(n),
        "episode_s": k["episode_s"],
    }


def _v2_bodies(label: str, n: int, **body: Any) -> tuple[str, dict[str, Any]]:
    k = V2_KNOBS["bodies"]
    return label, {"n_robots": n, "delta_rad": k["delta_x_ideal"] * _ideal(n), "episode_s": k["episode_s"], **body}


def _v2_carry(label: str, n: int, body: dict[str, Any], crash_s: tuple[float, ...]) -> tuple[str, dict, dict]:
    cfg = {"n_robots": n, "delta_rad": V2_KNOBS["transport"]["delta_rad"], "backend": "pymunk", **body}
    run = {"target_m": [1.0, 0.5], "form_s": 60.0, "transport_s": 60.0,
           "transport_events": [[t, "crash", k] for k, t in enumerate(crash_s)]}
    return label, cfg, run


V2: dict[str, dict[str, Any]] = {
    "precision": {
        "train": {"variants": [_v2_precision(n) for n in (10, 20, 40)], "episodes": 16, "seed": 21_000},
        "test": {"variants": [_v2_precision(n) for n in (15, 60)], "episodes": 12, "seed": 21_500},
    },
    "scale": {
        "train": {"variants": [_v2_scale(100), _v2_scale(1000)], "episodes": 4, "seed": 22_000},
        "test": {"variants": [_v2_scale(300), _v2_scale(3000)], "episodes": 32, "seed": 22_500},
    },
    "resilience": {
        "train": {"variants": [_v2_resilience(16, 0.02, 0.01, 0.03, 20.0, 2),
                               _v2_resilience(24, 0.03, 0.01, 0.04, 30.0, 3)], "episodes": 16, "seed": 23_000},
        "test": {"variants": [_v2_resilience(18, 0.05, 0.02, 0.06, 25.0, 4),
                              _v2_resilience(32, 0.04, 0.03, 0.05, 40.0, 2)], "episodes": 96, "seed": 23_500},
    },
    "realism": {
        "train": {"variants": [_v2_realism(12, 0.005, 0.1, 0.2, 3, 8), _v2_realism(20, 0.01, 0.2, 0.3, 3, 8)],
                  "episodes": 16, "seed": 24_000},
        "test": {"variants": [_v2_realism(14, 0.02, 0.15, 0.1, 2, 10), _v2_realism(28, 0.015, 0.3, 0.15, 4, 9)],
                 "episodes": 32, "seed": 24_500},
    },
    "bodies": {
        "train": {"variants": [_v2_bodies("rectangle3", 12, body="rectangle", body_aspect=3.0),
                               _v2_bodies("triangle", 12, body="triangle"),
                               _v2_bodies("random1", 12, body="random", body_seed=1),
                               _v2_bodies("random2", 12, body="random", body_seed=2)],
                  "episodes": 8, "seed": 25_000},
        "test": {"variants": [_v2_bodies("rectangle5", 14, body="rectangle", body_aspect=5.0),
                              _v2_bodies("pentagon", 14, body="ngon", body_sides=5),
                              _v2_bodies("random101", 14, body="random", body_seed=101),
                              _v2_bodies("random102-n18", 18, body="random", body_seed=102)],
                 "episodes": 8, "seed": 25_500},
    },
    "transport": {
        "train": {"carry": [_v2_carry("square8", 8, {"body": "square"}, (2.0,))], "episodes": 4, "seed": 26_000},
        "test": {"carry": [_v2_carry("rectangle11", 11, {"body": "rectangle", "body_aspect": 1.5}, (2.0, 4.0)),
                           _v2_carry("hexagon9", 9, {"body": "ngon", "body_sides": 6}, (3.0,))],
                 "episodes": 12, "seed": 26_500},
    },
}
"""Suite v2, per track and split: the variants (label, config overrides), episodes per variant and the base seed.
The test split's episodes per variant are the least count at which a policy 5 % better than the track's strongest
scripted local policy on the train split is told apart with power >= 0.8, at least 8 (``python -m studies.power_table``,
docs/benchmark.md)."""

_register_tracks(V2, 2, TRACKS_V2)


TASK_FIELDS_IGNORED = ("episode_s", "k_hops", "action_type", "privileged_obs", "reward_var", "reward_unsafe",
                       "reward_goal", "reward_local")
"""Config fields that do not change the task a variant poses (its length, what a policy sees, training rewards)."""


def matching_test_variant(cfg: EnvConfig) -> str | None:
    """``scenario id/variant`` of a test-split variant (any track version) whose task ``cfg`` poses (every config
    field equal but those in ``TASK_FIELDS_IGNORED``), or None: how training refuses held-out data given as raw
    config fields."""
    def key(c: EnvConfig) -> dict[str, Any]:
        return {k: v for k, v in c.to_dict().items() if k not in TASK_FIELDS_IGNORED}

    mine = key(cfg)
    for sc in SCENARIOS.values():
        if sc.split == "test":
            for label, c in sc.configs():
                if key(c) == mine:
                    return f"{sc.id}/{label}"
    return None


def get_scenario(name: str) -> Scenario:
    """A scenario by id (``paper-n10-v0``) or by name (``paper-n10``: the newest version)."""
    if name in SCENARIOS:
        return SCENARIOS[name]
    versions = [s for s in SCENARIOS.values() if s.name == name]
    if versions:
        return max(versions, key=lambda s: s.version)
    close = difflib.get_close_matches(name, list(SCENARIOS) + [s.name for s in SCENARIOS.values()], n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ValueError(f"unknown scenario {name!r}{hint} (see `swarm-env scenarios`)")


def scenario_config(name: str, **overrides: Any) -> EnvConfig:
    """The config of a one-variant scenario (by id or name), with ``overrides``: how training and its targets
    refer to a scenario instead of redefining it."""
    sc = get_scenario(name)
    if len(sc.variants) != 1:
        raise ValueError(f"scenario {sc.id!r} has {len(sc.variants)} variants; name a one-variant scenario")
    return sc.configs(**overrides)[0][1]
