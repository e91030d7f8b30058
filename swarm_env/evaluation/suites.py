"""The registry of suites: what ``swarm-env leaderboard --suite NAME`` runs, and how it is written and scored.

A suite (``swarm_env.evaluation.board.Suite``) is a name, its scenarios with the episodes per variant, its board
writer and its scoring. Every suite is one of a benchmark version's ``SuiteSpec`` (``swarm_env.evaluation.versions``:
a new version's file brings its suites). ``run_leaderboard`` is the same for every suite: plan the tasks, run them,
hand the records to the suite's board.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_env.evaluation.board import (
    BoardRun,
    Suite,
    available_policies,
    is_other_board,
    is_output,
    plan,
)
from swarm_env.evaluation.harness import check_run_cost, run_tasks
from swarm_env.evaluation.rank_board import RankBoard
from swarm_env.evaluation.scenarios import VERSIONS, Scenario, track_scenarios
from swarm_env.evaluation.track_board import TrackBoard
from swarm_env.evaluation.versions import BenchmarkVersion, SuiteSpec
from swarm_env.io import (
    atomic_folder,
    check_replaceable_folder,
    check_writable_file,
    finish_staged,
    marked_block_text,
    read_text_file,
    stage_text,
    staged_path,
)
from swarm_env.policies import registered_policies
from swarm_env.provenance import canonical_kwargs, provenance

SUITES: dict[str, Suite] = {}


def register_suite(s: Suite) -> None:
    """Add a suite (its name must be new)."""
    if s.name in SUITES:
        raise ValueError(f"suite {s.name!r} already exists; register a new name")
    SUITES[s.name] = s


_RANK, _TRACKS = RankBoard(), TrackBoard()


def suite_of(version: BenchmarkVersion, spec: SuiteSpec) -> Suite:
    """The suite a version's ``SuiteSpec`` describes: its scenarios with their episodes, its board and scoring."""
    if spec.split is None:
        return Suite(spec.name, spec.description, spec.scenarios, _RANK if version.scoring is None else _TRACKS,
                     scoring=version.scoring, out=spec.out, readme_marker=spec.readme_marker,
                     episodes_override=spec.episodes_override)
    scenarios = tuple((s.id, version.tracks[s.track or ""].quick_episodes if spec.quick else s.episodes)
                      for s in track_scenarios(version.number, spec.split))
    no_ceiling = {t: tr.no_ceiling for t, tr in version.tracks.items() if tr.no_ceiling}
    return Suite(spec.name, spec.description, scenarios, _TRACKS, scoring=version.scoring, out=spec.out,
                 readme_marker=spec.readme_marker, split=spec.split, ranks_on=spec.ranks_on,
                 tracks={t: tr.about for t, tr in version.tracks.items()}, no_ceiling=no_ceiling,
                 episodes_override=spec.episodes_override)


for _version in VERSIONS.values():
    for _spec in _version.suites:
        register_suite(suite_of(_version, _spec))


def get_suite(name: str) -> Suite:
    """A registered suite by name."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; choose one of {', '.join(SUITES)}")
    return SUITES[name]


def suite(name: str) -> list[tuple[Scenario, int]]:
    """The scenarios of a suite with the episodes per variant to run."""
    return get_suite(name).entries()


def run_leaderboard(
    suite_name: str = "quick",
    out: str | Path | None = None,
    *,
    workers: int = 1,
    engine: str = "local",
    policies: list[str] | None = None,
    readme: str | Path | None = None,
    progress: bool = True,
    episodes: int | None = None,
    policy_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, Any]:
    """Evaluate every policy on the suite, write the suite's board into ``out`` (default: the suite's folder) and
    return its result; ``readme``: a file whose block for this suite is replaced (None: touch no README).

    ``out`` is replaced as one set of files (``swarm_env.io.atomic_folder``): a reader sees the complete old
    leaderboard or the complete new one. It and ``readme`` are checked before anything runs. ``episodes`` overrides
    the suite's episodes per variant where the suite allows it (a smoke run; the published board uses the suite's).
    ``policy_kwargs``: policy name -> keyword arguments of its factory (each name must be one of the policies run).
    The result's ``command`` reruns the board: ``leaderboard_command`` of these arguments and the policies run."""
    s = get_suite(suite_name)
    entries = s.entries(episodes)
    out_arg = s.out if out is None else out  # as given: the recorded command names the folder the same way
    out = check_replaceable_folder(s.out if out is None else out, is_output, "leaderboard folder", keep=is_other_board)
    with_readme = readme is not None and s.readme_marker is not None
    if readme is not None and Path(readme).exists():
        check_writable_file(readme, "README")
    if with_readme:  # a set left by a kill between the board's swap and the README's rename: completed first
        finish_staged(readme, board_stamp(out))
    prov = provenance(suite=suite_name)  # before anything is written: the commit's state as the run starts
    if policy_kwargs is not None and not (
        isinstance(policy_kwargs, Mapping) and all(isinstance(v, Mapping) for v in policy_kwargs.values())
    ):
        raise ValueError('--policy-kwargs takes policy names to JSON objects of keyword arguments, e.g. '
                         f'{{"alg2": {{"psi_rad": 0.25}}}}; got {policy_kwargs!r}')
    names, skipped = available_policies(policies, only=policies, policy_kwargs=policy_kwargs)
    for p in policy_kwargs or {}:
        if p in skipped:
            raise ValueError(f"--policy-kwargs for {p!r}: {skipped[p]}")
    if policies is not None:
        unknown = [p for p in policies if p not in names and p not in skipped]
        if unknown:
            known = ", ".join(spec.name for spec in registered_policies())
            raise ValueError(f"unknown policy {unknown[0]!r}; registered: {known}")
        names = [p for p in names if p in policies]
    asked = list(names)  # the recorded command names these: a rerun adds the references the same way
    if s.scoring is not None:  # the policies its scores are normalised by run too
        names += [p for p in s.scoring.references if p not in names]
    kwargs = check_policy_kwargs(policy_kwargs, names, entries)
    tasks, not_run = plan(names, entries, workers, policy_kwargs=kwargs)
    check_run_cost([t.config for t in tasks], 1, f"the {suite_name} board",
                   episodes_of=[len(t.seeds) for t in tasks])
    records = run_tasks(tasks, workers=workers, engine=engine, progress=progress, desc=f"leaderboard {suite_name}")
    command = leaderboard_command(suite_name, out_arg, asked, workers=workers, engine=engine, readme=readme,
                                  episodes=episodes, policy_kwargs=kwargs)
    run = BoardRun(s, entries, names, skipped, not_run, records, prov, command, kwargs)
    staged = False
    try:
        with atomic_folder(out, is_output, keep=is_other_board) as folder:  # the board's files as one set
            result = s.board.write(run, folder)
            if with_readme:  # the README's next text joins the set: staged before the swap, completed after it
                text = read_text_file(readme, "README")
                new = None if text is None else marked_block_text(text, s.readme_marker,
                                                                  s.board.readme_block(result, Path(out_arg)))
                if new is not None:
                    stage_text(readme, new, board_stamp(folder))
                    staged = True
    except BaseException:
        if staged:  # the board was not swapped in: its README text goes too
            staged_path(readme).unlink(missing_ok=True)
        raise
    if staged:
        finish_staged(readme, board_stamp(out))
    return result


def board_stamp(folder: str | Path) -> str | None:
    """The identity of a board folder's set: the hash of its ``leaderboard.json`` (None without one)."""
    import hashlib

    try:
        return hashlib.sha256((Path(folder) / "leaderboard.json").read_bytes()).hexdigest()
    except OSError:
        return None


def scoring_of(scenario: Scenario) -> Any:
    """The scoring of the first registered suite with normalised scores that holds ``scenario``."""
    for s in SUITES.values():
        if s.scoring is not None and any(i == scenario.id for i, _ in s.scenarios):
            return s.scoring
    raise ValueError(f"scenario {scenario.id!r} is in no suite with normalised scores; name a track's scenario "
                     "(`swarm-env scenarios`)")


def evaluate_scenario(
    policy: str | Any, scenario_id: str, episodes: int | None = None, seed: int | None = None, *,
    workers: int = 1, progress: bool = False, overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Score ``policy`` on every variant of a track's scenario under its suite's scoring: what a tuner calls.

    ``policy`` is a registered name (or ``package.module:Attr``, or a checkpoint), a policy object with
    ``predict``, or a factory ``policy(config)`` that builds one for each variant's config. **A policy object or a
    factory is trusted**: it runs in this process, beside the simulator, the scorer and the references, and
    nothing stops it from reaching or patching them (a tuner's own candidate, not a submission). A name runs as the
    boards run it: a submitted ``package.module:Attr`` in a process of its own
    (``swarm_env.evaluation.isolation``). ``episodes`` per variant and the base ``seed`` default to the scenario's
    (its board's episodes); ``overrides`` replace config fields of every variant. The reference policies of the
    scoring (the oracle, for v2 resilience) run on the same seeds. Returns ``{"iqm", "fail_rate", "tasks": {variant:
    [score per episode]}, "records"}`` (the policy's records)."""
    from swarm_env.evaluation.harness import episode_plan, evaluate, plan_tasks, run_episodes
    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.evaluation.scores import iqm_with_ci
    from swarm_env.records import label_records

    sc = get_scenario(scenario_id)
    scoring = scoring_of(sc)
    if isinstance(policy, str):
        name = policy
        records = evaluate(policy, sc, episodes=episodes, seed=seed, workers=workers, progress=progress,
                           overrides=overrides)
    else:
        if not callable(getattr(policy, "predict", None)) and not callable(policy):
            raise ValueError("policy must be a registered name, an object with predict() or a factory "
                             f"policy(config), got {policy!r}")
        name = "<object>"
        records = []
        for t in plan_tasks(name, sc, episodes=episodes, seed=seed, overrides=overrides):
            pol = policy if callable(getattr(policy, "predict", None)) else policy(t.config)
            recs = run_episodes(pol, t.config, t.seeds, plan=episode_plan(t.transport))
            records += label_records(recs, policy=name, scenario=t.scenario, variant=t.variant,
                                     first_episode=t.first_episode)
    refs = [r for p in scoring.references if p != name and sc.score_kind in getattr(scoring, "reference_kinds", ())
            for r in evaluate(p, sc, episodes=episodes, seed=seed, workers=workers, progress=progress,
                              overrides=overrides)]
    scorer = scoring.prepare(records + refs)
    tasks: dict[str, list[float]] = {}
    for r in sorted(records, key=lambda r: r["episode"]):
        tasks.setdefault(r["variant"], []).append(scorer.score(r, sc.score_kind))
    return {"iqm": iqm_with_ci(list(tasks.values()))[0],
            "fail_rate": sum(scorer.failed(r, sc.score_kind) for r in records) / len(records),
            "tasks": tasks, "records": records}


def check_policy_kwargs(
    policy_kwargs: Mapping[str, Mapping[str, Any]] | None, names: Sequence[str], entries: Sequence[tuple[Scenario, int]]
) -> dict[str, dict[str, Any]]:
    """``policy_kwargs`` as plain dicts, each checked by building its policy for a variant of the suite (a name not
    run, a keyword its factory does not take, a value it refuses: ValueError before anything runs)."""
    from swarm_env.evaluation.harness import policy_config, resolve_policy

    if policy_kwargs is None:
        return {}
    if not isinstance(policy_kwargs, Mapping):
        raise ValueError(f"policy_kwargs must map policy names to keyword arguments, got {policy_kwargs!r}")
    out: dict[str, dict[str, Any]] = {}
    for name, kw in policy_kwargs.items():
        if name not in names:
            raise ValueError(f"--policy-kwargs names {name!r}, which this board does not run (it runs "
                             f"{', '.join(names)})")
        if not isinstance(kw, Mapping) or not all(isinstance(k, str) for k in kw):
            raise ValueError(f"--policy-kwargs for {name!r} must be a JSON object of keyword arguments, got {kw!r}")
        out[name] = dict(kw)
        _, cfg = entries[0][0].configs()[0]
        resolve_policy(name, policy_config(name, cfg), **out[name])  # ValueError names the keyword that failed
    return out


def leaderboard_command(
    suite_name: str, out: str | Path, policies: Sequence[str], *, workers: int = 1, engine: str = "local",
    readme: str | Path | None = None, episodes: int | None = None,
    policy_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """The ``swarm-env leaderboard`` command line that reruns a board: every argument, the policies run by name
    (registered names, ``package.module:Attr`` or checkpoint files, as given), shell-quoted; ``policy_kwargs`` in
    their canonical form (``swarm_env.provenance.canonical_kwargs``), the one the provenance stores."""
    args = ["swarm-env", "leaderboard", "--suite", suite_name, "--out", Path(out).as_posix(),
            "--policies", ",".join(policies), "--workers", str(workers), "--engine", engine]
    if episodes is not None:
        args += ["--episodes", str(episodes)]
    if policy_kwargs:
        args += ["--policy-kwargs", json.dumps(canonical_kwargs(policy_kwargs), separators=(",", ":"))]
    if readme is not None:
        args += ["--readme", Path(readme).as_posix()]
    return shlex.join(args)
