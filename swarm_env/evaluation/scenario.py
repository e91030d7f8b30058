"""What a scenario is: a name, a version, config variants, episodes per variant and a seed.

A scenario is a name (``paper-n10-v0``), a short description, one or more *variants* (config overrides of the
paper scenario's defaults, e.g. one per body shape), the number of episodes per variant and a seed. Every field
that matters for comparing numbers (episode length, theta, delta) is in its config. The scenarios themselves are
data of the benchmark version that defines them (``swarm_env.evaluation.versions``); the registry that holds them
all is ``swarm_env.evaluation.scenarios``.

Changing what a scenario measures means a new version, never an edit of an old one: published numbers stay
comparable.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm_env.config import EnvConfig

PAPER = {"body": "circle", "body_radius_m": 2.0, "max_speed_mps": 0.2, "tick_s": 0.1, "period_ticks": 5}
"""Table 1 of the paper (docs/paper.md): a circle of radius 2 m, 0.2 m/s, 0.1 s ticks, a 5-tick planning period."""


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
    """The track this scenario belongs to (a track of its version); None for a scenario outside any track."""
    split: str | None = None
    """``train`` or ``test`` for a track's scenarios: train on the first, rank on the second only."""
    pinned: Mapping[str, Any] = field(default_factory=dict)
    """Config fields that every variant starts from on top of the paper's (``PAPER``): what its version pins so
    that its published numbers stay those published."""

    @property
    def id(self) -> str:
        return f"{self.name}-v{self.version}"

    @property
    def base(self) -> dict[str, Any]:
        """The fields every variant starts from: the paper's (``PAPER``) and the version's pinned ones."""
        return {**PAPER, **self.pinned}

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
