"""studies/tune_baselines.py: the tuning of the consensus and adaptive rules runs on train splits only."""

from __future__ import annotations

import pytest

from swarm_env.baselines import adaptive
from swarm_env.baselines.adaptive import WMSR, BiasFilter
from swarm_env.config import EnvConfig

RULES = ("adaptive_heavyball", "wmsr", "bias_filter", "heavyball_rest")


def test_the_tuning_study_tunes_each_adaptive_rule_on_provisional_train_tracks(tmp_path, monkeypatch):
    optuna = pytest.importorskip("optuna")
    from studies import tune_baselines as tb

    assert set(tb.RULE_CHOICES) == {"consensus", *RULES}
    for track in tb.PROVISIONAL:
        assert all(sc.split == "train" for sc, _ in tb.entries(tb.PROVISIONAL_SUITE, track))
    with pytest.raises(ValueError, match="no track"):
        tb.entries(tb.PROVISIONAL_SUITE, "juggling")
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    for rule in RULES:
        for _ in range(20):  # every point of the space is a valid parameter set for k = 1
            p = tb.suggest_adaptive(study.ask(), rule, 1)
            assert p.validate(1) is p
        defaults = adaptive.RULES[rule](EnvConfig(k_hops=1)).params
        assert tb.suggest_adaptive(optuna.trial.FixedTrial(tb.adaptive_as_trial(defaults, rule)), rule, 1) == defaults
    monkeypatch.setattr(tb, "TUNED_DIR", tmp_path)
    iqm, tasks = tb.evaluate(WMSR(EnvConfig(k_hops=1)).params, tb.PROVISIONAL_SUITE, "sparse")
    assert 0.0 <= iqm <= 1.0 and len(tasks) == len(tb.PROVISIONAL["sparse"][1])
    tb.write_entry(tb.PROVISIONAL_SUITE, "sparse", "wmsr", {"params": WMSR(EnvConfig(k_hops=1)).params.to_dict()})
    tb.write_entry(tb.PROVISIONAL_SUITE, "bias", "bias_filter", {"params": BiasFilter(EnvConfig()).params.to_dict()})
    text = (tmp_path / adaptive.TUNED_FILE).read_text()
    data = adaptive.load_tuned_adaptive(text)
    assert set(data["rules"]) == {"wmsr", "bias_filter"}
    assert set(data["rules"]["wmsr"]["tracks"]) == {"sparse-provisional"}  # never a v3 track's own entry
    with pytest.raises(SystemExit, match="version's train suite"):
        tb.write_entry(tb.PROVISIONAL_SUITE, "sparse", "consensus", {"params": {}})


def test_the_tuning_study_runs_on_train_splits_only():
    from studies import tune_baselines

    with pytest.raises(ValueError, match="not a train split"):
        tune_baselines.entries("v1", "precision")
    with pytest.raises(ValueError, match="pymunk"):
        tune_baselines.entries("v1-train", "transport")
    with pytest.raises(ValueError, match="no scenario of track"):
        tune_baselines.entries("v1-train", "juggling")
    assert all(sc.split == "train" for sc, _ in tune_baselines.entries("v1-train", "scale"))


def test_studies_side_by_side_keep_each_others_entries(tmp_path, monkeypatch):
    """Six studies that finish at once each read the tuned file, add their entry and write it back; with the write
    slowed down, an unlocked read-update-write would keep only the last one."""
    import threading
    import time

    from studies import tune_baselines as tb

    monkeypatch.setattr(tb, "TUNED_DIR", tmp_path)
    write = tb.atomic_write_json

    def slow_write(path, data):
        time.sleep(0.05)
        write(path, data)

    monkeypatch.setattr(tb, "atomic_write_json", slow_write)
    params = adaptive.HeavyBallParams().to_dict()
    tracks = ["sparse", "hidden", "adversarial", "bias", "heterogeneous", "resilience"]
    threads = [threading.Thread(target=tb.write_entry, args=("v3-train", t, "adaptive_heavyball", {"params": params}))
               for t in tracks]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    data = adaptive.load_tuned_adaptive((tmp_path / adaptive.TUNED_FILE).read_text())
    assert set(data["rules"]["adaptive_heavyball"]["tracks"]) == set(tracks)
