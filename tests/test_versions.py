"""Benchmark versions as data: every version is one file, and a new one added from one file runs its board."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarm_env.evaluation import scenarios, suites
from swarm_env.evaluation.versions import BenchmarkVersion, Split, SuiteSpec, Track, discover, track_suites

ROOT = Path(__file__).resolve().parents[1]

TOY = '''
"""A toy benchmark version: one precision track of four robots, short episodes."""
from swarm_env.evaluation.scores import V2_SCORING
from swarm_env.evaluation.versions import BenchmarkVersion, Split, Track, track_suites
from swarm_env.evaluation.versions import variants as v

KNOBS = {"precision": {"delta_x_ideal": 0.3, "episode_s": 6.0}}
VERSION = BenchmarkVersion(
    number=97,
    summary="a toy version for the plugin test",
    tracks={"precision": Track(
        "four to five robots, a loose goal",
        train=Split(2, 97_000, (v.precision(4, **KNOBS["precision"]),)),
        test=Split(2, 97_500, (v.precision(5, **KNOBS["precision"]),)),
        quick_episodes=1,
    )},
    knobs=KNOBS,
    scoring=V2_SCORING,
    suites=track_suites(97, "1 a task", readme=False),
)
'''


def _plugin(tmp_path: Path) -> dict[str, str]:
    """A distribution on PYTHONPATH whose entry point adds the toy version; the environment to run it with."""
    tmp_path.mkdir(exist_ok=True)
    (tmp_path / "toy_bench_version.py").write_text(TOY)
    info = tmp_path / "toy_bench-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-bench\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[swarm_env.benchmark_versions]\ntoy = toy_bench_version\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}


def test_every_builtin_version_is_one_module_and_registers_its_scenarios_and_suites():
    found = discover()
    assert [v.name for v in found][:3] == ["v0", "v1", "v2"]
    for v in found:
        ids = [s.id for s in v.all_scenarios()]
        assert ids and all(i.endswith(f"-{v.name}") and i in scenarios.SCENARIOS for i in ids)
        assert {s.name for s in v.suites} <= set(suites.SUITES)
        for spec in v.suites:
            listed = [sid for sid, _ in suites.SUITES[spec.name].scenarios]
            if spec.split is not None:  # a split's suite runs every track's scenarios of that split, in track order
                assert listed == [s.id for s in scenarios.track_scenarios(v.number, spec.split)]
    # quick boards run each track's quick episodes, the others the split's own
    quick = suites.SUITES["v2-quick"]
    assert all(n == scenarios.VERSIONS["v2"].tracks[scenarios.SCENARIOS[sid].track].quick_episodes
               for sid, n in quick.scenarios)
    assert suites.SUITES["v2"].no_ceiling == {"transport": scenarios.VERSIONS["v2"].tracks["transport"].no_ceiling}


def test_version_pins_reach_every_variant():
    # v0 and v1 pin the euler motion so that their published numbers stay those published; v2 does not
    for sid in ("paper-n10-v0", "precision-test-v1"):
        assert all(cfg.path_motion == "euler" for _, cfg in scenarios.get_scenario(sid).configs())
    assert all(cfg.path_motion != "euler" for _, cfg in scenarios.get_scenario("precision-test-v2").configs())


def test_tuned_files_come_from_the_versions():
    from swarm_env.baselines.consensus import load_tuned, tuned_files

    assert tuned_files() == {v.name: v.tuned_file for v in discover() if v.tuned_file}
    with pytest.raises(ValueError, match="no tuned parameters for suite 'v0'"):
        load_tuned("v0")


def test_bad_versions_are_refused_with_what_to_do():
    split = Split(1, 0, (("n4", {"n_robots": 4}),))
    with pytest.raises(ValueError, match="either variants or carried bodies"):
        Split(1, 0)
    with pytest.raises(ValueError, match="positive integer"):
        Split(0, 0, (("n4", {}),))
    with pytest.raises(ValueError, match="non-negative integer"):
        BenchmarkVersion(number=-1, summary="x")
    with pytest.raises(ValueError, match="has no tracks"):
        BenchmarkVersion(number=5, summary="x", suites=track_suites(5, "q"))
    with pytest.raises(ValueError, match="either a split"):
        BenchmarkVersion(number=5, summary="x", tracks={"t": Track("t", split, split, 1)},
                         suites=(SuiteSpec("s", "d", "o"),))
    with pytest.raises(ValueError, match="unknown benchmark version"):
        scenarios.get_version("v99")
    with pytest.raises(ValueError, match="has no tracks"):
        scenarios.track_scenarios(0, "test")


def test_a_version_added_from_one_file_runs_its_board_through_the_cli(tmp_path):
    env = _plugin(tmp_path / "plugin")
    cli = [sys.executable, "-m", "swarm_env"]
    listed = subprocess.run([*cli, "scenarios"], env=env, capture_output=True, text=True, timeout=300, check=True)
    assert "v97: a toy version for the plugin test" in listed.stdout
    assert "precision-train-v97" in listed.stdout and "precision-test-v97" in listed.stdout
    helped = subprocess.run([*cli, "leaderboard", "--help"], env=env, capture_output=True, text=True, timeout=300,
                            check=True)
    assert "v97-train" in helped.stdout
    out = tmp_path / "board"
    run = subprocess.run([*cli, "leaderboard", "--suite", "v97-train", "--policies", "hold,midpoint", "--out",
                          str(out), "--quiet"], env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    data = json.loads((out / "leaderboard.json").read_text())
    assert data["suite"] == "v97-train"
    runs = {(r["policy"], r["scenario"]) for r in data["records"]}
    assert {("hold", "precision-train-v97"), ("midpoint", "precision-train-v97")} <= runs
    # the oracle, the reference of the toy version's scoring, ran on the same seeds
    assert ("oracle", "precision-train-v97") in runs
    # the same machine without the plugin does not know the suite
    bare = {**os.environ, "PYTHONPATH": str(ROOT)}
    gone = subprocess.run([*cli, "leaderboard", "--suite", "v97-train"], env=bare, capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert gone.returncode == 2 and "v97-train" in gone.stderr


def test_a_version_number_defined_twice_is_refused(tmp_path):
    env = _plugin(tmp_path)
    (tmp_path / "toy_bench_version.py").write_text(TOY.replace("number=97", "number=2").replace(
        "track_suites(97", "track_suites(2"))
    code = "from swarm_env.evaluation import scenarios"
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode != 0 and "v2 is defined twice" in run.stderr


def test_a_numbered_table_seeds_each_track_by_its_place_and_carries_bodies_apart():
    from swarm_env.evaluation.versions import TrackRow, numbered_tracks

    pair, carried = ("n4", {"n_robots": 4}), ("box", {"n_robots": 4}, {"target_m": [1.0, 0.0]})
    tracks = numbered_tracks(7, {
        "a": TrackRow("first", (2, [pair]), (3, [pair])),
        "b": TrackRow("second", (1, [carried]), (1, [carried]), quick_episodes=4, no_ceiling="none known"),
    }, quick_episodes=1)
    assert [(t.train.seed, t.test.seed) for t in tracks.values()] == [(71_000, 71_500), (72_000, 72_500)]
    assert tracks["a"].train == Split(2, 71_000, (pair,)) and tracks["a"].test.episodes == 3
    assert tracks["b"].train.carry == (carried,) and not tracks["b"].train.variants
    assert [t.quick_episodes for t in tracks.values()] == [1, 4] and tracks["b"].no_ceiling == "none known"
    # the built-in versions follow the same rule: track i of version N starts at 10000 N + 1000 i
    for v in discover():
        for i, t in enumerate(v.tracks.values(), start=1):
            assert (t.train.seed, t.test.seed) == (10_000 * v.number + 1000 * i, 10_000 * v.number + 1000 * i + 500)
    with pytest.raises(ValueError, match="quick episodes"):
        numbered_tracks(7, {"a": TrackRow("first", (2, [pair]), (3, [pair]))})
    with pytest.raises(ValueError, match="at most 9 tracks"):
        numbered_tracks(7, {str(i): TrackRow("t", (1, [pair]), (1, [pair]), 1) for i in range(10)})


def test_builders_with_knobs_bound_are_the_builders_called_with_the_knobs():
    from swarm_env.evaluation.versions import v1, v2
    from swarm_env.evaluation.versions import variants as v

    b = v.with_knobs(v2.KNOBS)
    assert b.realism(12, 0.005, 0.1, 0.2, 3, 8) == v.realism(12, 0.005, 0.1, 0.2, 3, 8, **v2.KNOBS["realism"])
    assert b.resilience(16, 0.02, 0.01, 0.03, 20.0, 2) == v.resilience(16, 0.02, 0.01, 0.03, 20.0, 2,
                                                                       **v2.KNOBS["resilience"])
    assert b.transport("s", 8, {"body": "square"}, (2.0,)) == v.carry("s", 8, {"body": "square"}, (2.0,),
                                                                       **v2.KNOBS["transport"])
    # v2 keeps v1's knobs but for resilience, where theta is tighter
    assert {k: x for k, x in v2.KNOBS.items() if k != "resilience"} == {k: x for k, x in v1.KNOBS.items()
                                                                       if k != "resilience"}
    assert v2.KNOBS["resilience"]["theta_x_ideal"] < v1.KNOBS["resilience"]["theta_x_ideal"]
