"""studies/records_dump.py, the before/after check of refactors."""

from __future__ import annotations

import pytest


def test_the_records_dump_study_finds_a_changed_record(tmp_path):
    """studies/records_dump.py, the before/after check of refactors: two dumps of the same code compare equal, and
    a record changed in one field (or a case missing) is reported with exit code 1."""
    import json

    from studies import records_dump

    a, b = tmp_path / "a.json", tmp_path / "b.json"
    args = ["--scenarios", "failures-v0", "--policies", "midpoint", "--seeds", "0", "--episode-s", "3"]
    assert records_dump.main([str(a), *args]) == 0 and records_dump.main([str(b), *args]) == 0
    assert records_dump.main(["--compare", str(a), str(b)]) == 0
    data = json.loads(b.read_text())
    (key,) = data
    data[key][0]["reversals"] += 1
    b.write_text(json.dumps(data))
    assert records_dump.compare(json.loads(a.read_text()), data) == [key]
    assert records_dump.main(["--compare", str(a), str(b)]) == 1


def test_the_trace_differs_when_a_reward_changes(tmp_path, monkeypatch):
    """``--trace`` digests every tick's observations, rewards and states: two traces of the same code are equal, and
    a task whose rewards differ in one robot's reward changes the digest of its case."""
    from studies import records_dump
    from swarm_env.task import Task

    args = ["--trace", "--scenarios", "failures-v0", "--seeds", "0", "--ticks", "20"]
    a, b, c = (tmp_path / f"{x}.json" for x in "abc")
    assert records_dump.main([str(a), *args]) == 0 and records_dump.main([str(b), *args]) == 0
    assert records_dump.main(["--compare", str(a), str(b)]) == 0
    rewards = Task.rewards
    monkeypatch.setattr(Task, "rewards", lambda self, state, m: rewards(self, state, m) + (state.tick[0] == 7))
    assert records_dump.main([str(c), *args]) == 0
    assert records_dump.main(["--compare", str(a), str(c)]) == 1
    with pytest.raises(ValueError, match="ticks"):
        records_dump.trace(["failures-v0"], [0], 0)
