"""The scenario registry: every benchmark version's scenarios, by id, and the lookups over them.

A scenario (``swarm_env.evaluation.scenario.Scenario``) is data of the benchmark version that defines it
(``swarm_env.evaluation.versions``: one file per version). This module registers every version's scenarios in
version order and answers the questions asked of them: a scenario by id or name, a version's track scenarios of a
split, the test variant a raw config poses. A name without its version (``paper-n10``) means the newest version.
"""

from __future__ import annotations

import difflib
from typing import Any

from swarm_env.config import EnvConfig
from swarm_env.evaluation.scenario import PAPER, Scenario, episode_seed
from swarm_env.evaluation.versions import SPLITS, BenchmarkVersion, discover

__all__ = [
    "PAPER", "SCENARIOS", "TASK_FIELDS_IGNORED", "VERSIONS", "Scenario", "episode_seed", "get_scenario", "get_version",
    "matching_test_variant", "register_scenario", "scenario_config", "track_scenarios",
]

SCENARIOS: dict[str, Scenario] = {}
VERSIONS: dict[str, BenchmarkVersion] = {}
"""Every benchmark version by name (``v0``, ``v1``, ...), in number order."""


def register_scenario(s: Scenario) -> None:
    """Add a scenario (its id must be new)."""
    if s.id in SCENARIOS:
        raise ValueError(f"scenario {s.id!r} already exists; bump its version instead of redefining it")
    SCENARIOS[s.id] = s


for _version in discover():
    VERSIONS[_version.name] = _version
    for _s in _version.all_scenarios():
        register_scenario(_s)


def get_version(name: str | int) -> BenchmarkVersion:
    """A benchmark version by name (``v2``) or number."""
    key = f"v{name}" if isinstance(name, int) and not isinstance(name, bool) else name
    if key not in VERSIONS:
        raise ValueError(f"unknown benchmark version {name!r}; the versions are {', '.join(VERSIONS)}")
    return VERSIONS[key]


def track_scenarios(version: int | str, split: str, track: str | None = None) -> list[Scenario]:
    """The scenarios of benchmark ``version``'s tracks in a split (``train`` or ``test``), of one track or all, in
    track order."""
    v = get_version(version)
    if not v.tracks:
        with_tracks = ", ".join(n for n, x in VERSIONS.items() if x.tracks)
        raise ValueError(f"benchmark version {v.name} has no tracks; the versions with tracks are {with_tracks}")
    if split not in SPLITS:
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    if track is not None and track not in v.tracks:
        raise ValueError(f"unknown track {track!r}; choose one of {', '.join(v.tracks)}")
    return [s for t in v.tracks for s in SCENARIOS.values() if s.track == t and s.split == split
            and s.version == v.number and (track is None or t == track)]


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
