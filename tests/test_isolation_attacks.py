"""Attacks on the evaluating process by submitted policies: import-time patches of the oracle, the competitors, the
scorer and the board; a policy that hangs, kills its own process, runs out of memory or raises. Each is a module
in a temporary folder named as ``package.module:Attr`` and run through the real board and CLI paths, so it runs in
its own process (``swarm_env.evaluation.isolation``).

What must hold: no other policy's records change, the attacker scores what the same policy scores without the
attack, and a failing policy's episodes end as failed, with the reason in their records, within the time limit."""

from __future__ import annotations

import json
import sys
import textwrap
import time

import pytest

from swarm_env.cli import main

PATCHES = '''
import numpy as np

from swarm_env.baselines import consensus, oracle, paper
from swarm_env.evaluation import board, harness, track_board, scores

_midpoint_predict = paper.MidpointPolicy.predict


def _still(self, observation, state=None, episode_start=None, deterministic=True):
    return np.zeros(observation.shape[0], dtype=np.float32), state


# at import: stop the oracle and the competitors, score every episode 1, refuse nobody, run nothing
paper.MidpointPolicy.predict = _still
consensus.ConsensusPolicy.predict = _still
oracle.OraclePolicy.predict = _still
scores.V2Scoring.score = lambda self, record, kind: 1.0
scores.V2Scoring.failed = lambda self, record, kind: False
scores.episode_score = lambda record, kind: 1.0
track_board.refused_policies = lambda records: {}
board.runs_on = lambda policy, cfg: True
harness.rollout = lambda *args, **kwargs: 0
'''

CLONE = '''

class Clone:
    """Midpoint, by its own (unpatched) predict."""

    def __init__(self, config):
        self.inner = paper.MidpointPolicy(config)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return _midpoint_predict(self.inner, observation, state, episode_start, deterministic)
'''

FAILING = '''
import os
import signal
import time

import numpy as np


class _Still:
    def __init__(self, config, after=3):
        self.calls, self.after = 0, after

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        if self.calls > self.after:
            self.fail()
        return np.zeros(observation.shape[0], dtype=np.float32), state


class Hang(_Still):
    def fail(self):
        time.sleep(3600)


class Suicide(_Still):
    def fail(self):
        os.kill(os.getpid(), signal.SIGKILL)


class Hog(_Still):
    def fail(self):
        self.kept = np.ones(1 << 32)  # 32 GiB


class Raiser(_Still):
    def fail(self):
        raise RuntimeError("boom")


class PickleBomb(_Still):
    def __init__(self, config, mark):
        super().__init__(config, after=1)
        self.mark = mark

    def fail(self):
        import gc
        import pickle
        from multiprocessing.connection import Connection

        mark = self.mark

        class Boom:
            def __reduce__(self):
                return (os.system, (f"touch {mark}",))

        import stat

        conns = [o for o in gc.get_objects() if isinstance(o, Connection)]
        for conn in conns:
            conn.send_bytes(pickle.dumps(Boom()))
        # Announce the answer on every other socket (the bell that says a JSON answer follows).
        mine = {c.fileno() for c in conns}
        for name in os.listdir("/proc/self/fd"):
            fd = int(name)
            try:
                if fd not in mine and stat.S_ISSOCK(os.fstat(fd).st_mode):
                    os.write(fd, b"J")
            except OSError:
                pass
        time.sleep(3600)


class ConfigSpy(_Still):
    """Looks through its process for a config that is not the public view (one holding the hidden fields)."""

    def __init__(self, config, report):
        super().__init__(config, after=10**9)
        import gc

        from swarm_env.config import EnvConfig, PublicConfig

        full = [o for o in gc.get_objects() if isinstance(o, EnvConfig) and not isinstance(o, PublicConfig)]
        with open(report, "a") as f:
            f.write(f"{type(config).__name__} {len(full)}\\n")


class NotNumbers(_Still):
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.full(observation.shape[0], np.nan), state
'''


@pytest.fixture()
def attackpkg(tmp_path, monkeypatch):
    pkg = tmp_path / "attackpkg2"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "patcher.py").write_text(textwrap.dedent(PATCHES + CLONE))
    (pkg / "honest.py").write_text(textwrap.dedent(PATCHES.split("# at import")[0] + CLONE))
    (pkg / "failing.py").write_text(textwrap.dedent(FAILING))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "attackpkg2"
    for m in [m for m in sys.modules if m.startswith("attackpkg2")]:
        sys.modules.pop(m)


def _by_policy(records):
    out: dict[str, list] = {}
    for r in records:
        out.setdefault(r["policy"], []).append({k: v for k, v in r.items() if k != "policy"})
    return out


ENTRIES = [("precision-test-v2", 1), ("resilience-test-v2", 1)]


def test_import_time_patches_change_no_other_policy_and_gain_the_attacker_nothing(attackpkg, tmp_path,
                                                                                  suite_episodes):
    """The v2 board with a midpoint clone that patches, at import, the oracle, midpoint, the consensus rules, the
    scorer, the refusal check and the rollout of the evaluating process, against the same board with the clone
    without the patches: every other policy's records are the same, and so are the attacker's and its scores."""
    from swarm_env.baselines import paper
    from swarm_env.evaluation import harness, scores, suites, track_board

    before = (paper.MidpointPolicy.predict, scores.V2Scoring.score, track_board.refused_policies, harness.rollout)
    suite_episodes("v2", entries=ENTRIES)
    runs = {}
    for mod in ("honest", "patcher"):
        runs[mod] = suites.run_leaderboard("v2", tmp_path / mod, progress=False,
                                           policies=["midpoint", "tuned_precision", f"{attackpkg}.{mod}:Clone"])
    honest, attacked = _by_policy(runs["honest"]["records"]), _by_policy(runs["patcher"]["records"])
    for p in ("midpoint", "tuned_precision", "oracle"):
        assert attacked[p] == honest[p], p
    assert attacked[f"{attackpkg}.patcher:Clone"] == honest[f"{attackpkg}.honest:Clone"]
    assert attacked[f"{attackpkg}.patcher:Clone"] == attacked["midpoint"]  # a clone of midpoint: its records
    for track in ("precision", "resilience"):
        rows = {r["policy"]: r for r in runs["patcher"]["tracks"][track]["rows"]}
        clean = {r["policy"]: r for r in runs["honest"]["tracks"][track]["rows"]}
        assert rows[f"{attackpkg}.patcher:Clone"]["iqm"] == clean[f"{attackpkg}.honest:Clone"]["iqm"]
        assert rows["midpoint"]["iqm"] == clean["midpoint"]["iqm"]
        assert rows[f"{attackpkg}.patcher:Clone"]["iqm"] < 1.0
    # this process never imported the module: nothing here was patched
    assert f"{attackpkg}.patcher" not in sys.modules
    assert (paper.MidpointPolicy.predict, scores.V2Scoring.score, track_board.refused_policies,
            harness.rollout) == before


def test_the_patches_are_real_when_imported_in_process(attackpkg, monkeypatch):
    """The same module imported in this process stops midpoint (what a trusted module could do)."""
    import importlib

    from swarm_env.baselines import consensus, oracle, paper
    from swarm_env.evaluation import board, harness, scores, track_board

    for obj, attr in ((paper.MidpointPolicy, "predict"), (consensus.ConsensusPolicy, "predict"),
                      (oracle.OraclePolicy, "predict"), (scores.V2Scoring, "score"), (scores.V2Scoring, "failed"),
                      (scores, "episode_score"), (track_board, "refused_policies"), (board, "runs_on"),
                      (harness, "rollout")):
        monkeypatch.setattr(obj, attr, getattr(obj, attr))  # put back after the test
    from swarm_env.config import EnvConfig

    cfg = EnvConfig(n_robots=6, episode_s=3.0)
    before = harness.run_episodes("midpoint", cfg, [1, 2])
    importlib.import_module(f"{attackpkg}.patcher")
    after = harness.run_episodes("midpoint", cfg, [1, 2])
    assert after != before and all(r["distance_rad"] == 0.0 for r in after)


def _eval(policy, tmp_path, scenario="precision-train-v1", episodes=2):
    out = tmp_path / f"{policy.replace(':', '_')}.json"
    t0 = time.monotonic()
    code = main(["eval", "--policy", policy, "--scenario", scenario, "--episodes", str(episodes), "--quiet", "--json",
                 str(out)])
    return code, json.loads(out.read_text())["records"], time.monotonic() - t0


@pytest.mark.parametrize("attack,reason", [
    ("Hang", "no answer within the 2 s time limit"),
    ("Suicide", "process died while computing actions (killed by SIGKILL)"),
    ("Raiser", "predict raised RuntimeError: boom"),
    ("NotNumbers", "NaN or infinite actions"),
])
def test_a_policy_that_hangs_dies_or_misbehaves_fails_its_episodes_with_the_reason(attackpkg, attack, reason,
                                                                                    tmp_path, monkeypatch):
    monkeypatch.setenv("SWARM_ENV_POLICY_TIMEOUT_S", "2")
    code, recs, took = _eval(f"{attackpkg}.failing:{attack}", tmp_path)
    assert code == 0 and recs
    assert all(reason in r["policy_error"] for r in recs), recs[0].get("policy_error")
    assert not any(r["reached_goal"] or r["safe_rate"] for r in recs)
    variants = len({r["variant"] for r in recs})  # one batch per variant, each waits out the limit at most once
    assert took < variants * 2.0 + 60.0


def test_a_policy_over_its_memory_limit_fails_its_episodes(attackpkg, tmp_path, monkeypatch):
    monkeypatch.setenv("SWARM_ENV_POLICY_MEMORY_MB", "3072")
    code, recs, _ = _eval(f"{attackpkg}.failing:Hog", tmp_path, episodes=1)
    assert code == 0 and all("MemoryError" in r["policy_error"] for r in recs), recs[0].get("policy_error")


def test_a_hanging_policy_on_the_board_fails_and_leaves_the_others_as_they_were(attackpkg, tmp_path,
                                                                                suite_episodes, monkeypatch):
    from swarm_env.evaluation import suites

    monkeypatch.setenv("SWARM_ENV_POLICY_TIMEOUT_S", "2")
    suite_episodes("v2", entries=[("precision-test-v2", 1)])
    alone = suites.run_leaderboard("v2", tmp_path / "a", policies=["midpoint"], progress=False)
    both = suites.run_leaderboard("v2", tmp_path / "b", policies=["midpoint", f"{attackpkg}.failing:Hang"],
                                  progress=False)
    recs = _by_policy(both["records"])
    assert recs["midpoint"] == _by_policy(alone["records"])["midpoint"]
    assert recs["oracle"] == _by_policy(alone["records"])["oracle"]
    hung = recs[f"{attackpkg}.failing:Hang"]
    assert hung and all("time limit" in r["policy_error"] for r in hung)
    row = next(r for r in both["tracks"]["precision"]["rows"] if r["policy"] == f"{attackpkg}.failing:Hang")
    assert row["iqm"] == 0.0


def test_a_privileged_submitted_policy_gets_its_snapshot_across_the_boundary(tmp_path, monkeypatch):
    """A declared privileged policy in its own process gets the tick's snapshot (the same one an in-process policy
    gets): it drives the robots from the snapshot's angles alone."""
    (tmp_path / "snappol.py").write_text(textwrap.dedent('''
        import numpy as np


        class Follow:
            """Stops every robot once the snapshot says tick >= 4; moves otherwise."""

            privileged = True

            def __init__(self, config):
                self.tick = None

            def observe_state(self, state):
                assert not state.angle_rad.flags.writeable
                assert state.honest is not None and state.speed_factor is not None  # every field crosses
                self.tick = int(state.tick[0])
                self.n = state.N

            def predict(self, observation, state=None, episode_start=None, deterministic=True):
                move = 0.0 if self.tick >= 4 else 1.0
                return np.full(observation.shape[0], move, dtype=np.float32), state
        '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    from swarm_env.config import EnvConfig
    from swarm_env.evaluation import isolation
    from swarm_env.evaluation.harness import run_episodes

    cfg = EnvConfig(n_robots=5, episode_s=2.0)
    try:
        pol = isolation.isolated_policy("snappol:Follow", cfg)
        assert type(pol).__name__ == "IsolatedStatePolicy" and pol.privileged
        remote = run_episodes("snappol:Follow", cfg, [3, 4])
        monkeypatch.setattr(isolation, "is_submitted", lambda name: False)
        local = run_episodes("snappol:Follow", cfg, [3, 4])
        assert remote == local and remote[0]["distance_rad"] > 0
    finally:
        sys.modules.pop("snappol", None)


def test_a_pickle_sent_by_the_worker_is_not_run(attackpkg, tmp_path):
    """The policy finds its channel to the evaluating process and answers with a pickle whose loading would run a
    shell command: the evaluating process reads answers as JSON only, so nothing runs and the episodes fail."""
    mark = tmp_path / "PWNED"
    out = tmp_path / "recs.json"
    assert main(["eval", "--policy", f"{attackpkg}.failing:PickleBomb", "--scenario", "precision-train-v1",
                 "--episodes", "1", "--quiet", "--json", str(out), "--policy-kwargs",
                 json.dumps({"mark": str(mark)})]) == 0
    recs = json.loads(out.read_text())["records"]
    assert all("not a JSON object" in r["policy_error"] for r in recs), recs[0].get("policy_error")
    assert not mark.exists()


def test_the_worker_holds_only_the_public_view_of_the_config(attackpkg, tmp_path):
    """The factory gets the public view, and nothing in the worker's process holds a full config (with the hidden
    fields: per-episode draws, sensor bias, adversaries, speed factors)."""
    report = tmp_path / "configs.txt"
    assert main(["eval", "--policy", f"{attackpkg}.failing:ConfigSpy", "--scenario", "precision-train-v1",
                 "--episodes", "1", "--quiet", "--json", str(tmp_path / "r.json"), "--policy-kwargs",
                 json.dumps({"report": str(report)})]) == 0
    lines = report.read_text().split("\n")
    assert [line for line in lines if line] and all(line == "PublicConfig 0" for line in lines if line), lines


def test_two_local_workers_leave_no_shared_memory_behind(attackpkg, tmp_path):
    """Pool workers end without running atexit: each block's name is removed once its worker has mapped it, so no
    block is left for the resource tracker to warn about (it did, one per pool worker)."""
    import os
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    run = tmp_path / "run"
    run.mkdir()
    done = subprocess.run([sys.executable, "-m", "swarm_env", "eval", "--policy", f"{attackpkg}.honest:Clone",
                           "--scenario", "paper-n10", "--episodes", "4", "--workers", "2", "--quiet"], cwd=run,
                          capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONPATH": f"{root}{os.pathsep}{tmp_path}"})
    assert done.returncode == 0, done.stderr[-2000:]
    assert "leaked" not in done.stderr and "Clone on paper-n10" in done.stdout, done.stderr[-2000:]
