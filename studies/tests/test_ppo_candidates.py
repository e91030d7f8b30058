"""studies.ppo_candidates: the candidates table reads a run's evaluations, and --best is the run's `best`."""

from __future__ import annotations

import json

import pytest

from studies import ppo_candidates


def run_dir(tmp_path, sums):
    run = tmp_path / "run"
    run.mkdir()
    (run / "args.json").write_text(json.dumps({"exp_name": "cand"}))
    lines = []
    for i, s in enumerate(sums):
        e = {"steps": i * 1000, "wall_s": 1.0}
        for t in ppo_candidates.TRACKS:
            e[t] = {"score_iqm": s / len(ppo_candidates.TRACKS), "fail_rate": 0.0}
        lines.append(json.dumps(e))
    (run / "eval.jsonl").write_text("\n".join(lines) + "\n")
    return run


def test_best_is_the_last_evaluation_with_the_highest_sum(tmp_path, capsys):
    run = run_dir(tmp_path, [4.0, 4.5, 4.2, 4.5, 4.1])
    rows = ppo_candidates.rows_of(run)
    assert [round(r["sum"], 6) for r in rows] == [4.0, 4.5, 4.2, 4.5, 4.1]
    assert ppo_candidates.main([str(run), "--best"]) == 0
    out = capsys.readouterr().out.splitlines()
    # a tie replaces the best checkpoint in training, so the later of the two 4.5s is the one shipped
    assert len(out) == 3 and out[2].startswith("| cand | 3,000 |") and out[2].endswith("| 4.500 |")


def test_a_folder_without_evaluations_is_refused(tmp_path):
    with pytest.raises(ValueError, match="eval.jsonl"):
        ppo_candidates.rows_of(tmp_path)
    assert ppo_candidates.main([str(tmp_path)]) == 2


def test_every_candidate_config_parses_and_trains_on_train_splits_only():
    from pathlib import Path

    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.train.ppo import parse_args, training_groups

    folder = Path(__file__).resolve().parents[2] / "studies" / "ppo_candidates"
    configs = sorted(folder.glob("*.toml"))
    assert configs
    for path in configs:
        args = parse_args(["--config", str(path)])
        # distilled from teachers: among expert rules, or among a memory policy's own rules
        assert args.exp_name == path.stem and (args.experts or args.memory_rules) and args.distill_rounds >= 1
        named = [g["scenario"] for g in args.curriculum + args.eval if "scenario" in g]
        assert named and all(get_scenario(s).split == "train" for s in named)
        training_groups(args.env, args.curriculum)  # refuses a test-split configuration
