"""Benchmark versions as data: one module per version, each holding a ``VERSION = BenchmarkVersion(...)``.

A version holds everything that defines it: its tracks (what each measures, its train and test splits with
variants, episodes per variant and base seeds), the knobs its variants share, stand-alone scenarios (v0), the
config fields it pins, its scoring, its suites (the boards ``swarm-env leaderboard --suite`` runs, the quick one
among them) and the name of its tuned-parameter file. The scenario registry (``swarm_env.evaluation.scenarios``),
the suites (``swarm_env.evaluation.suites``), the command line (``swarm-env scenarios``, ``--suite`` choices and
help), the web page and the tuned consensus rules all read it; nothing else names a version's numbers.

Adding a version is adding one file:

- a module ``vN.py`` in this package (found by name: ``v`` and digits), or
- a module of another installed distribution, named by an entry point in the group ``swarm_env.benchmark_versions``
  (``toy = "mypkg.toy_version"``): a plugin, trusted like any installed package.

Either defines ``VERSION``. Published versions are frozen: a change of what a track measures is a new version.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from swarm_env.evaluation.scenario import Scenario

SPLITS = ("train", "test")
ENTRY_POINT_GROUP = "swarm_env.benchmark_versions"
"""The entry-point group through which another distribution adds a benchmark version."""


@dataclass(frozen=True)
class Split:
    """One split of a track: its variants, episodes per variant and base seed.

    ``variants`` are (label, config overrides) pairs of one scenario ``<track>-<split>-vN``; ``carry`` instead holds
    (label, config overrides, transport plan) triples, one scenario ``<track>-<split>-<label>-vN`` each (the base
    seed plus 100 per carried body), for a transport track."""

    episodes: int
    seed: int
    variants: tuple[tuple[str, dict[str, Any]], ...] = ()
    carry: tuple[tuple[str, dict[str, Any], dict[str, Any]], ...] = ()

    def __post_init__(self) -> None:
        if bool(self.variants) == bool(self.carry):
            raise ValueError("a split has either variants or carried bodies (carry), exactly one of them")
        if not (isinstance(self.episodes, int) and self.episodes >= 1):
            raise ValueError(f"a split's episodes per variant must be a positive integer, got {self.episodes!r}")


@dataclass(frozen=True)
class Track:
    """A track: what it measures (``about``, one line), its two splits and the quick board's episodes per variant.

    ``no_ceiling``: why the track has no measured ceiling, when it has none (the board leaves it out of the headroom
    count and prints the reason)."""

    about: str
    train: Split
    test: Split
    quick_episodes: int
    no_ceiling: str | None = None


@dataclass(frozen=True)
class SuiteSpec:
    """A board of a version: a name, a description (shown in ``--help``), what it runs and where it writes.

    ``split``: for a version with tracks, the split it runs (every track's scenarios of it). ``scenarios``: for a
    version without tracks, (scenario id, episodes per variant) pairs. ``quick``: run each track's
    ``quick_episodes`` instead of the split's. ``ranks_on``: for a train split, the suite that ranks on its test
    split."""

    name: str
    description: str
    out: str
    split: str | None = None
    scenarios: tuple[tuple[str, int], ...] = ()
    quick: bool = False
    readme_marker: str | None = None
    ranks_on: str | None = None
    episodes_override: bool = False


@dataclass(frozen=True)
class BenchmarkVersion:
    """One benchmark version (see the module docstring). ``number`` makes its name ``v<number>`` and the suffix of
    its scenario ids."""

    number: int
    summary: str
    """What this version asks of a policy, one line (``swarm-env scenarios`` prints it)."""
    tracks: Mapping[str, Track] = field(default_factory=dict)
    scenarios: tuple[Scenario, ...] = ()
    """Stand-alone scenarios (outside any track)."""
    knobs: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    """Per track, the numbers every variant shares (multiples of the ideal gap, episode lengths): documentation of
    the variants, which are built from them."""
    pinned: Mapping[str, Any] = field(default_factory=dict)
    """Config fields every scenario of this version pins on top of the paper's (``Scenario.pinned``)."""
    scoring: Any = None
    """The episode scores of its boards (``swarm_env.evaluation.board.Scoring``); None: the ranked raw figures."""
    suites: tuple[SuiteSpec, ...] = ()
    tuned_file: str | None = None
    """The file of ``baselines/tuned`` that holds the consensus rules' parameters tuned on its train splits."""

    @property
    def name(self) -> str:
        return f"v{self.number}"

    def __post_init__(self) -> None:
        if not (isinstance(self.number, int) and not isinstance(self.number, bool) and self.number >= 0):
            raise ValueError(f"a version number is a non-negative integer, got {self.number!r}")
        for s in self.suites:
            if (s.split is None) == (not s.scenarios):
                raise ValueError(f"suite {s.name!r} of {self.name}: give either a split (a version with tracks) or "
                                 "its scenarios")
            if s.split is not None and s.split not in SPLITS:
                raise ValueError(f"suite {s.name!r} of {self.name}: split must be one of {SPLITS}, got {s.split!r}")
            if s.split is not None and not self.tracks:
                raise ValueError(f"suite {s.name!r} of {self.name} runs a split, but the version has no tracks")

    def track_scenarios(self) -> list[Scenario]:
        """Every scenario of its tracks, track by track, train split first: ``<track>-<split>-v<number>``."""
        out = []
        for track, t in self.tracks.items():
            for split in SPLITS:
                spec: Split = getattr(t, split)
                common = {"episodes": spec.episodes, "tags": (self.name, track), "track": track, "split": split,
                          "pinned": dict(self.pinned)}
                desc = f"{t.about} ({split} split)"
                if spec.carry:  # one scenario per carried body: each has its own transport plan and seeds
                    out += [Scenario(f"{track}-{split}-{label}", self.number, desc, ((label, cfg),), transport=run,
                                     seed=spec.seed + 100 * k, **common)
                            for k, (label, cfg, run) in enumerate(spec.carry)]
                else:
                    out.append(Scenario(f"{track}-{split}", self.number, desc, tuple(spec.variants), seed=spec.seed,
                                        **common))
        return out

    def all_scenarios(self) -> list[Scenario]:
        """Its stand-alone scenarios, then its tracks' (the registry's order)."""
        return [*self.scenarios, *self.track_scenarios()]


def track_suites(number: int, quick_note: str, *, readme: bool = True) -> tuple[SuiteSpec, ...]:
    """The three boards of a version with tracks: ``vN`` (the test split, what it ranks on), ``vN-quick`` (the test
    split with each track's quick episodes; ``quick_note`` says what it is) and ``vN-train`` (for training and
    tuning). ``readme``: whether ``vN`` has a README block ``leaderboard-vN``."""
    v = f"v{number}"
    return (
        SuiteSpec(v, f"every {v} track's test split (what the {v} board ranks on)", f"leaderboard/{v}", split="test",
                  readme_marker=f"leaderboard-{v}" if readme else None),
        SuiteSpec(f"{v}-quick", f"the {v} test split with fewer episodes ({quick_note})", f"leaderboard/{v}-quick",
                  split="test", quick=True),
        SuiteSpec(f"{v}-train", f"every {v} track's train split (for training and tuning)", f"leaderboard/{v}-train",
                  split="train", ranks_on=v),
    )


class TrackRow(NamedTuple):
    """One track of a version's table (:func:`numbered_tracks`): what it measures, (episodes per variant, variants)
    of its train and of its test split, the quick board's episodes per variant (None: the table's) and why it has no
    measured ceiling, when it has none. A split's variants are (label, config overrides) pairs or, for a transport
    track, (label, config overrides, transport plan) triples (``Split.carry``)."""

    about: str
    train: tuple[int, tuple]
    test: tuple[int, tuple]
    quick_episodes: int | None = None
    no_ceiling: str | None = None


def numbered_tracks(number: int, rows: Mapping[str, TrackRow], quick_episodes: int | None = None) -> dict[str, Track]:
    """The tracks of version ``number`` from its table: the i-th track (from 1) has the base seed
    ``10000 * number + 1000 * i`` on its train split and 500 more on its test split. ``quick_episodes``: the quick
    board's episodes per variant of every row that gives none."""
    if len(rows) > 9:
        raise ValueError(f"a numbered table holds at most 9 tracks (their seeds are 1000 apart), got {len(rows)}")
    out = {}
    for i, (name, row) in enumerate(rows.items(), start=1):
        quick = row.quick_episodes if row.quick_episodes is not None else quick_episodes
        if quick is None:
            raise ValueError(f"track {name!r}: give its quick episodes, or the table's")
        seed = 10_000 * number + 1000 * i
        out[name] = Track(row.about, _split(*row.train, seed), _split(*row.test, seed + 500), quick, row.no_ceiling)
    return out


def _split(episodes: int, variants: tuple, seed: int) -> Split:
    variants = tuple(variants)
    if variants and len(variants[0]) == 3:
        return Split(episodes, seed, carry=variants)
    return Split(episodes, seed, variants)


def track_version(number: int, summary: str, tracks: Mapping[str, Track], knobs: Mapping[str, Mapping[str, Any]],
                  scoring: Any, quick_note: str, pinned: Mapping[str, Any] | None = None) -> BenchmarkVersion:
    """A version with tracks: its three boards (:func:`track_suites`) and its tuned file ``v<number>.json``."""
    return BenchmarkVersion(number=number, summary=summary, tracks=tracks, knobs=knobs, pinned=dict(pinned or {}),
                            scoring=scoring, suites=track_suites(number, quick_note), tuned_file=f"v{number}.json")


_VERSION_MODULE = re.compile(r"v\d+")


def _version_of(module_name: str) -> BenchmarkVersion:
    version = getattr(importlib.import_module(module_name), "VERSION", None)
    if not isinstance(version, BenchmarkVersion):
        raise ValueError(f"benchmark version module {module_name!r} must define VERSION = BenchmarkVersion(...)")
    return version


def discover() -> list[BenchmarkVersion]:
    """Every benchmark version, by number: this package's ``vN`` modules and the entry points of the group
    ``swarm_env.benchmark_versions`` (a module, or ``module:attr`` naming a ``BenchmarkVersion``). Two versions with
    one number: ValueError."""
    from importlib.metadata import entry_points

    found = [_version_of(f"{__name__}.{m.name}") for m in pkgutil.iter_modules(__path__)
             if _VERSION_MODULE.fullmatch(m.name)]
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.attr:
            version = ep.load()
            if not isinstance(version, BenchmarkVersion):
                raise ValueError(f"entry point {ep.name!r} ({ep.value}) of {ENTRY_POINT_GROUP} must name a "
                                 "BenchmarkVersion")
        else:
            version = _version_of(ep.module)
        found.append(version)
    numbers = [v.number for v in found]
    dup = sorted({n for n in numbers if numbers.count(n) > 1})
    if dup:
        raise ValueError(f"benchmark version v{dup[0]} is defined twice; give the new one a new number")
    return sorted(found, key=lambda v: v.number)
