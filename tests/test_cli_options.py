"""Smaller command-line behaviours: eval --variant, train's usage line, Algorithm 2's ThresholdWarning once per run."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from swarm_env import cli


def test_eval_variant_runs_only_that_variant_with_the_seeds_it_has_in_the_whole_scenario(tmp_path):
    whole, one = tmp_path / "whole.json", tmp_path / "one.json"
    base = ["eval", "--policy", "midpoint", "--scenario", "polygons-v0", "--episodes", "2", "--quiet"]
    assert cli.main([*base, "--json", str(whole)]) == 0
    assert cli.main([*base, "--variant", "square", "--json", str(one)]) == 0
    recs_whole = json.loads(whole.read_text())["records"]
    result = json.loads(one.read_text())
    assert {r["variant"] for r in result["records"]} == {"square"}
    assert result["records"] == [r for r in recs_whole if r["variant"] == "square"]
    assert list(result["provenance"]["variants"]) == ["square"]


def test_eval_refuses_an_unknown_variant_and_names_the_known_ones(capsys):
    code = cli.main(["eval", "--policy", "hold", "--scenario", "polygons-v0", "--variant", "hexagon", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "hexagon" in err and "square" in err


def test_train_help_shows_swarm_env_train_as_its_usage(capsys):
    pytest.importorskip("stable_baselines3")
    with pytest.raises(SystemExit) as done:
        cli.main(["train", "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: swarm-env train ") and "swarm_env.train.ppo" not in out.splitlines()[0]


def test_alg2_threshold_warning_is_printed_once_per_run(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "swarm_env", "eval", "--policy", "alg2", "--scenario", "polygons-v0", "--episodes", "1",
         "--quiet"], capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    # five variants, each built once to check it and once to run it: still one warning
    assert proc.stderr.count("ThresholdWarning") == 1, proc.stderr
