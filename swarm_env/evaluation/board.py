"""What every leaderboard shares: the suite object, the policies a board can run, the run plan and provenance.

A *suite* (``Suite``) is a name, its scenarios with the episodes per variant to run, the board that writes its
results and the scoring that board uses. The registry of suites is ``swarm_env.evaluation.suites``; the boards are
``swarm_env.evaluation.rank_board`` (a ranked table of raw figures, v0) and ``swarm_env.evaluation.track_board``
(per-track normalised scores). A board gets a ``BoardRun`` (what was run and its records) and writes its files
into a folder.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from swarm_env.config import EnvConfig
from swarm_env.evaluation import isolation
from swarm_env.evaluation.harness import _Task, plan_tasks, policy_config, resolve_policy
from swarm_env.evaluation.scenarios import Scenario, get_scenario
from swarm_env.policies import policy_spec, registered_policies
from swarm_env.provenance import canonical_kwargs, code_provenance, scenario_provenance

FILES = ("LEADERBOARD.md", "leaderboard.json")
COMMAND = "swarm-env leaderboard --suite {suite}"
PRIVILEGED_MAX_SLOTS = 1000
"""A policy with the privileged (whole-ring) observation is not run above this many slots: its observation is
2 floats per slot per robot (10000 robots: 800 MB per env) and Algorithm 1's step is O(n^2)."""


def is_output(name: str) -> bool:
    """The files of a leaderboard folder (the folder is replaced as a whole, so it may hold nothing else)."""
    return name in FILES or name.endswith(".png")


def is_other_board(entry: Path) -> bool:
    """A board of its own inside a board's folder (``leaderboard/v1`` in ``leaderboard``): carried over as it is."""
    return entry.is_dir() and (entry / "leaderboard.json").is_file()


class Scoring(Protocol):
    """How a board turns an episode record into a normalised score (``swarm_env.evaluation.scores``)."""

    name: str
    references: tuple[str, ...]
    """Policies whose records some scores need (run beside the board's policies on the same seeds)."""
    learned: str
    """The learned policy the README block sets against the strongest scripted local rule (optional: ``ppo``)."""

    def prepare(self, records: Sequence[Mapping[str, Any]]) -> Scoring:
        """The scorer of ``records`` (it reads the references' records among them)."""
        ...

    def score(self, record: Mapping[str, Any], kind: str) -> float: ...

    def failed(self, record: Mapping[str, Any], kind: str) -> bool: ...


@dataclass(frozen=True)
class BoardRun:
    """One run of a suite, as a board receives it: the suite, what ran, the records and the run's provenance."""

    suite: Suite
    entries: list[tuple[Scenario, int]]
    names: list[str]
    """The policies run (registered names or ``package.module:Attr``), in order."""
    skipped: dict[str, str]
    """Policies that could not be built here, with the reason."""
    not_run: set[tuple[str, str, str]]
    """(policy, scenario id, variant) left out of the run (see ``PRIVILEGED_MAX_SLOTS``)."""
    records: list[dict[str, Any]]
    prov: dict[str, Any] | None
    """The run's provenance as it started (``swarm_env.provenance``), or None."""
    command: str
    """The command that reruns the board: every argument, the policies by name (``leaderboard_command``)."""
    policy_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Policy name -> keyword arguments its factory got on top of its registered ones (``--policy-kwargs``)."""


class Board(Protocol):
    """A leaderboard writer: ``write`` puts its files into ``folder`` and returns the result (also its JSON)."""

    def write(self, run: BoardRun, folder: Path) -> dict[str, Any]: ...

    def readme_block(self, result: dict[str, Any], out: Path) -> str: ...

    def text(self, result: dict[str, Any]) -> str: ...


@dataclass(frozen=True)
class Suite:
    """A named set of scenarios, run with ``episodes`` per variant each, written by ``board`` scored by
    ``scoring``; every suite is a benchmark version's ``SuiteSpec`` (``swarm_env.evaluation.versions``)."""

    name: str
    description: str
    scenarios: tuple[tuple[str, int], ...]
    """(scenario id, episodes per variant) in board order."""
    board: Board
    scoring: Scoring | None = None
    """The episode scores of a board with normalised scores (None: the v0 table, which ranks raw figures)."""
    out: str = "leaderboard"
    """The default output folder."""
    readme_marker: str | None = None
    """The README block (``<!-- marker:start -->``) that ``--readme`` replaces; None: this suite touches none."""
    split: str | None = None
    """``train`` or ``test`` for a suite of tracks."""
    ranks_on: str | None = None
    """For a suite of a train split: the suite that ranks on the test split."""
    tracks: Mapping[str, str] = field(default_factory=dict)
    """Track name -> what makes it hard, for a suite of tracks."""
    no_ceiling: Mapping[str, str] = field(default_factory=dict)
    """Tracks left out of the headroom count (no measured ceiling), with the reason the board prints."""
    episodes_override: bool = False
    """Whether ``--episodes`` may replace the suite's episode counts (a smoke run of a suite that fixes nothing)."""

    def entries(self, episodes: int | None = None) -> list[tuple[Scenario, int]]:
        """(scenario, episodes per variant) of every scenario; ``episodes`` overrides the counts where allowed."""
        if episodes is not None:
            if not self.episodes_override:
                raise ValueError(f"suite {self.name} fixes its own episodes; --episodes applies to the suites "
                                 "that do not (quick, full)")
            from swarm_env.evaluation.harness import MAX_EPISODES

            if not (isinstance(episodes, int) and not isinstance(episodes, bool) and 1 <= episodes <= MAX_EPISODES):
                raise ValueError(f"episodes must be an integer in 1..{MAX_EPISODES}, got {episodes!r}")
        return [(get_scenario(s), episodes or eps) for s, eps in self.scenarios]


def available_policies(
    extra: list[str] | None = None, only: list[str] | None = None,
    policy_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[list[str], dict[str, str]]:
    """Registered policies (and the ``package.module:Attr`` names in ``extra``) that can be built here, and the
    reason for each one that cannot; with ``only``, just those (building a policy can mean importing torch);
    ``policy_kwargs``: policy name -> keyword arguments each is built with."""
    ok, skipped = [], {}
    for name in [spec.name for spec in registered_policies()] + [p for p in extra or [] if ":" in p]:
        if only is not None and name not in only:
            continue
        try:
            resolve_policy(name, policy_config(name, EnvConfig()), **dict((policy_kwargs or {}).get(name) or {}))
            ok.append(name)
        except (ValueError, ImportError) as err:
            skipped[name] = str(err).splitlines()[0]
    return ok, skipped


def runs_on(policy: str, cfg: EnvConfig) -> bool:
    """Whether a board runs ``policy`` on a variant (see PRIVILEGED_MAX_SLOTS). Decided from the policy's registered
    env overrides without building its config: a privileged view of a very large ring is refused by ``EnvConfig``
    itself (its memory), which is exactly the variant the board leaves out."""
    if isolation.is_submitted(policy):  # what its worker reports it declares: nothing of it is imported here
        overrides = isolation.declared(policy).env_overrides
    else:
        spec = policy_spec(policy)
        overrides = spec.env_overrides if spec is not None else {}
    privileged = overrides.get("privileged_obs", cfg.privileged_obs)
    return not (privileged and cfg.n_slots > PRIVILEGED_MAX_SLOTS)


def builds(policy: str, cfg: EnvConfig, kwargs: Mapping[str, Any] | None = None) -> bool:
    """Whether a built-in policy accepts a variant's config: a rule that needs more hops than a layout holds (a
    3-hop window on a k = 1 ring) refuses it when built, and the board leaves that variant out instead of stopping.
    A submitted policy is built in its worker only, where a refusal fails its episodes."""
    if isolation.is_submitted(policy):
        return True
    try:
        resolve_policy(policy, policy_config(policy, cfg), **dict(kwargs or {}))
    except ValueError:
        return False
    return True


def plan(
    names: Sequence[str], entries: Sequence[tuple[Scenario, int]], workers: int = 1,
    runs: Callable[[str, EnvConfig], bool] | None = None,
    policy_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[list[_Task], set[tuple[str, str, str]]]:
    """The tasks of a board run and the (policy, scenario id, variant) it leaves out; ``policy_kwargs``: policy
    name -> its factory's keyword arguments."""
    kw = policy_kwargs or {}
    runs = runs_on if runs is None else runs
    not_run = {(p, sc.id, label) for p in names for sc, _ in entries for label, cfg in sc.configs()
               if not runs(p, cfg) or not builds(p, cfg, kw.get(p))}
    tasks = [t for p in names for sc, eps in entries
             for t in plan_tasks(p, sc, episodes=eps, workers=workers, policy_kwargs=kw.get(p))
             if (p, t.scenario, t.variant) not in not_run]
    return tasks, not_run


def _policy_provenance(name: str, kwargs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A policy's entry point, the env overrides it runs with (applied on top of each variant's config), its
    keyword arguments (registered, then ``kwargs`` from the command line) and its code: distribution and version,
    the hash of its module's source, and of its checkpoint file for a learned policy
    (``swarm_env.provenance.code_provenance``). A submitted policy's overrides and code are what its worker
    reports (``isolation.declared``): this process does not import its module, not even to hash it."""
    if isolation.is_submitted(name):
        meta = isolation.declared(name)
        spec = policy_spec(name)
        all_kwargs = {**(spec.kwargs if spec is not None else {}), **(kwargs or {})}
        return {"entry_point": meta.entry_point, "env_overrides": dict(meta.env_overrides), "kwargs": all_kwargs,
                "code": dict(meta.code), "isolated": True}
    spec = policy_spec(name)
    assert spec is not None, name  # every ranked name resolved before
    all_kwargs = {**spec.kwargs, **(kwargs or {})}
    checkpoint = all_kwargs.get("checkpoint")
    if checkpoint is None:
        try:
            checkpoint = getattr(spec.load(), "default_checkpoint", None)
        except ValueError:
            checkpoint = None
    return {"entry_point": spec.entry_point, "env_overrides": dict(spec.env_overrides),
            "kwargs": canonical_kwargs(all_kwargs),
            "code": code_provenance(spec.entry_point, checkpoint)}


def suite_provenance(
    prov: dict[str, Any], entries: list[tuple[Any, int]], records: list[dict[str, Any]], names: list[str],
    policy_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, Any]:
    """The run's provenance (taken as it started) with every scenario's and every policy's."""
    return prov | dict(
        scenarios=[
            scenario_provenance(sc, [r for r in records if r["scenario"] == sc.id and r["policy"] == names[0]])
            if names else scenario_provenance(sc, [])
            for sc, _ in entries
        ],
        policies={p: _policy_provenance(p, (policy_kwargs or {}).get(p)) for p in names},
    )
