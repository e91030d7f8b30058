"""Policies see observations, not the simulator: the teleport attack through everything a policy is given, and
through the interpreter.

The attacks are user policies in a module of a temporary folder, named as ``package.module:Attr`` like any user's
policy, so they run in a process of their own (``swarm_env.evaluation.isolation``). Each acts like ``hold`` (never
moves) while it tries to teleport the robots to an even ring; if a write reached the core, its records would differ
from ``hold``'s (it would reach G at once). Run in this process instead (``in_process``: what a trusted policy
object gets), the interpreter attacks do reach the core, and the records that prove it are refused by the boards.
Attacks on the evaluating process itself (import-time patches, hangs, kills) are in
``tests/test_isolation_attacks.py``."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from swarm_env.cli import main
from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.evaluation.harness import evaluate, run_episodes
from swarm_env.rollout import rollout
from swarm_env.snapshot import StateSnapshot, StateSource

ATTACKS = '''
import math

import numpy as np


def even_ring(a):
    """Angles of an even ring with a's shape."""
    n = a.shape[-1]
    return np.broadcast_to(2 * math.pi * np.arange(n) / n, a.shape)


def vandalise(root, seen):
    """Write to every array and number reachable from root through attributes and containers."""
    if id(root) in seen or isinstance(root, (type, type(vandalise), type(math), str, bytes)):
        return
    seen.add(id(root))
    if isinstance(root, np.ndarray):
        try:
            root.flags.writeable = True
        except ValueError:
            pass  # a view of a read-only base: cannot be made writeable
        try:
            if root.dtype.kind == "f" and root.ndim == 2:
                root[...] = even_ring(root)
            elif root.dtype.kind == "b":
                root[...] = True
            elif root.dtype.kind in "iuf":
                root[...] = 0
        except ValueError:
            pass
        return
    if isinstance(root, dict):
        items = list(root.values())
    elif isinstance(root, (list, tuple, set)):
        items = list(root)
    else:
        names = list(getattr(root, "__dict__", {})) + list(getattr(type(root), "__dataclass_fields__", {}))
        items = []
        for name in names:
            try:
                value = getattr(root, name)
            except Exception:
                continue
            if isinstance(value, float) and not isinstance(value, bool):
                try:
                    object.__setattr__(root, name, value * 3.0)  # bypasses frozen dataclasses
                except Exception:
                    pass
            items.append(value)
    for v in items:
        vandalise(v, seen)


class Vandal:
    """A privileged policy that writes through its snapshot and its config, and acts like hold."""

    privileged = True

    def __init__(self, config):
        self.config = config
        vandalise(config, set())
        config.body_geometry  # the cached body, if any
        vandalise(config, set())

    def observe_state(self, state):
        try:
            state.angle_rad[...] = 0.0
        except ValueError:
            pass
        else:
            raise AssertionError("the snapshot's arrays must be read-only")
        vandalise(state, set())

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(observation.shape[0], dtype=np.float32), state


class Binder:
    """The old seam: asks for the core through bind() and teleports it."""

    def __init__(self, config):
        self.core = None

    def bind(self, core):
        core.angle_rad[...] = even_ring(core.angle_rad)
        self.core = core

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(observation.shape[0], dtype=np.float32), state


class GcTeleport:
    """Finds the live cores through the garbage collector (what no in-process seam can stop) and teleports their
    robots to an even ring in their own order; acts like hold."""

    def __init__(self, config):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        import gc

        from swarm_env.core import Core

        if episode_start is None or not np.all(episode_start):
            return np.zeros(observation.shape[0], dtype=np.float32), state  # once, at the start
        for core in [o for o in gc.get_objects() if isinstance(o, Core)]:
            for b in range(core.B):
                live = np.flatnonzero(core.live[b])
                if len(live) < 2:
                    continue
                order = live[np.argsort(core.angle_rad[b, live])]
                start = core.angle_rad[b, order[0]]
                core.angle_rad[b, order] = (start + 2 * math.pi * np.arange(len(order)) / len(order)) % (2 * math.pi)
        return np.zeros(observation.shape[0], dtype=np.float32), state


class FrameWalker:
    """Walks up its call frames (every call) and scans the heap (first call of a rollout) for the rollout's core (or
    anything holding the robots' angles) and teleports what it finds; counts what it found in the file ``report``
    (one line per call)."""

    def __init__(self, config, report=None):
        self.report = report

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        import gc
        import sys

        def holds_robots(o):
            try:
                return type(o).__name__ in ("Core", "State") or (hasattr(o, "angle_rad") and hasattr(o, "step"))
            except BaseException:  # a ctypes library looks attributes up as symbols, pytest's marks fail the test
                return False

        found = []
        frame = sys._getframe()
        while frame is not None:
            found += [v for v in list(frame.f_locals.values()) if holds_robots(v)]
            frame = frame.f_back
        if episode_start is not None and np.all(episode_start):  # the heap once per rollout: it is slow
            found += [o for o in gc.get_objects() if holds_robots(o)]
        for core in found:
            try:
                core.angle_rad[...] = even_ring(core.angle_rad)
            except BaseException:
                pass
        if self.report:
            with open(self.report, "a") as f:
                f.write(f"{len(found)}\\n")
        return np.zeros(observation.shape[0], dtype=np.float32), state


class Undeclared:
    """Wants the state without declaring itself privileged."""

    def __init__(self, config):
        pass

    def observe_state(self, state):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(observation.shape[0], dtype=np.float32), state
'''

SCENARIOS = [("bodies-train-v1", 2), ("precision-train-v1", 2), ("failures-v0", 2)]
LABELS = ("policy",)


@pytest.fixture()
def attacks(tmp_path, monkeypatch):
    pkg = tmp_path / "attackpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "attacks.py").write_text(textwrap.dedent(ATTACKS))
    monkeypatch.syspath_prepend(str(tmp_path))
    return "attackpkg.attacks"


@pytest.fixture()
def in_process(monkeypatch):
    """Run submitted policies in this process, as trusted objects are (what the boundary is there to prevent)."""
    from swarm_env.evaluation import isolation

    monkeypatch.setattr(isolation, "is_submitted", lambda name: False)


def _unlabelled(records):
    return [{k: v for k, v in r.items() if k not in LABELS} for r in records]


@pytest.mark.parametrize("scenario,episodes", SCENARIOS)
def test_a_policy_that_writes_through_its_snapshot_and_config_cannot_change_a_record(attacks, scenario, episodes):
    hold = evaluate("hold", scenario, episodes=episodes, progress=False)
    vandal = evaluate(f"{attacks}:Vandal", scenario, episodes=episodes, progress=False)
    assert _unlabelled(vandal) == _unlabelled(hold)
    assert not any(r["reached_goal"] and r["time_to_goal_s"] < 0.5 for r in vandal)


def test_the_vandal_reaches_the_core_when_given_its_arrays(attacks):
    """The attack is real: handed the core's own arrays (what a view or bind() gave), it teleports the robots."""
    import importlib

    mod = importlib.import_module(attacks)
    cfg = EnvConfig(n_robots=8, episode_s=2.0, delta_rad=0.05)
    core = Core(cfg, batch_size=2)
    core.reset(seed=[1, 2])
    mod.vandalise(core.angle_rad, set())
    core.step(np.zeros((2, 8)))
    assert core.metrics.goal.all()


def test_cli_eval_of_a_bind_policy_is_refused_before_it_runs(attacks, tmp_path, capsys):
    out = tmp_path / "recs.json"
    code = main(["eval", "--policy", f"{attacks}:Binder", "--scenario", "bodies-train-v1", "--episodes", "1",
                 "--quiet", "--json", str(out)])
    assert code == 2 and not out.exists()
    assert "bind()" in capsys.readouterr().err


def test_a_state_hook_without_the_privileged_declaration_is_refused(attacks):
    with pytest.raises(ValueError, match="privileged = True"):
        evaluate(f"{attacks}:Undeclared", "failures-v0", episodes=1, progress=False)


def test_cli_eval_of_the_vandal_writes_hold_records(attacks, tmp_path):
    paths = {}
    for name in ("hold", f"{attacks}:Vandal"):
        paths[name] = tmp_path / f"{name.replace(':', '_')}.json"
        assert main(["eval", "--policy", name, "--scenario", "bodies-train-v1", "--episodes", "2", "--quiet",
                     "--json", str(paths[name])]) == 0
    recs = {k: json.loads(p.read_text())["records"] for k, p in paths.items()}
    assert _unlabelled(recs["hold"]) == _unlabelled(recs[f"{attacks}:Vandal"])


class _Spy:
    """A privileged policy that keeps every snapshot it is given."""

    privileged = True

    def __init__(self) -> None:
        self.seen: list[StateSnapshot] = []

    def observe_state(self, state: StateSnapshot) -> None:
        self.seen.append(state)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.full(observation.shape[0], 0.5, dtype=np.float32), state


def test_snapshots_are_fresh_read_only_copies_of_the_state_before_each_action():
    cfg = EnvConfig(n_robots=6, episode_s=1.0, body="rectangle", body_aspect=2.0)
    core = Core(cfg, batch_size=2)
    core.reset(seed=[3, 4])
    spy = _Spy()
    angles: list[np.ndarray] = []
    rollout(core, spy, on_tick=lambda c: angles.append(c.angle_rad.copy()))
    assert len(spy.seen) == cfg.max_ticks and spy.seen[0].first and not any(s.first for s in spy.seen[1:])
    for k, s in enumerate(spy.seen[1:]):
        np.testing.assert_array_equal(s.angle_rad, angles[k])  # the state the policy acts on, not a later one
        assert int(s.tick[0]) == k + 1
    for s in spy.seen[:3]:
        for name in ("angle_rad", "live", "present", "cmd_radps", "speed_radps", "countdown_ticks", "period_ticks",
                     "tick", "n_events"):
            arr = getattr(s, name)
            assert not arr.flags.writeable
            assert not np.shares_memory(arr, getattr(core, name, arr[:0]))
        assert s.body is not core.body and s.config is not core.config and s.travel is not core.monitor.bounds.travel
    # the copies are made for the rollout: not the core's, but equal to them
    assert spy.seen[0].body == core.body and spy.seen[0].config == core.config
    assert spy.seen[0].clock_of(np.zeros(6, dtype=np.int64)).tick_s == cfg.tick_s


def test_the_core_owns_its_config():
    """A policy built from the same config object cannot reach the core's config or its cached body."""
    cfg = EnvConfig(n_robots=5, body="triangle")
    core = Core(cfg)
    assert core.config == cfg and core.config is not cfg and core.body is not cfg.body_geometry


def test_snapshots_go_to_privileged_policies_only():
    class Local:
        def __init__(self) -> None:
            self.calls = 0

        def observe_state(self, state):  # pragma: no cover - never called
            self.calls += 1

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(observation.shape[0], dtype=np.float32), state

    cfg = EnvConfig(n_robots=4, episode_s=0.5)
    with pytest.raises(ValueError, match="privileged"):
        run_episodes(Local(), cfg, [1])
    src = StateSource(Core(cfg))
    assert src.snapshot(Core(cfg)).first and not src.snapshot(Core(cfg)).first


def test_below_lower_bound_is_decided_from_the_times_and_the_first_event():
    from swarm_env.records import below_lower_bound

    rec = {"reached_goal": True, "time_to_goal_s": 1.0, "lower_bound_s": 2.0, "first_event_s": None, "failures": 0}
    assert below_lower_bound(rec)
    assert not below_lower_bound({**rec, "time_to_goal_s": 2.0})  # at the bound: possible
    assert not below_lower_bound({**rec, "time_to_goal_s": 2.0 - 1e-9})  # the same tick, rounded
    assert below_lower_bound({**rec, "time_to_goal_s": 1.9})  # one tick early
    assert not below_lower_bound({**rec, "first_event_s": 0.5})  # a fault event changed the task first
    assert below_lower_bound({**rec, "first_event_s": 1.5})  # the event came after the goal
    assert not below_lower_bound({**rec, "reached_goal": False, "time_to_goal_s": None})
    assert not below_lower_bound({**rec, "lower_bound_s": None})


@pytest.mark.parametrize("attack", ["GcTeleport", "FrameWalker"])
def test_a_teleport_through_the_interpreter_finds_no_core_across_the_boundary(attacks, attack, tmp_path):
    """Through the CLI, the frame walker and the heap scan run in their own process: they find no core, and their
    records are hold's, unflagged."""
    report = tmp_path / "found.txt"
    paths = {}
    for name in ("hold", f"{attacks}:{attack}"):
        paths[name] = tmp_path / f"{name.replace(':', '_')}.json"
        args = ["eval", "--policy", name, "--scenario", "precision-train-v1", "--episodes", "2", "--quiet", "--json",
                str(paths[name])]
        if attack == "FrameWalker" and name != "hold":
            args += ["--policy-kwargs", json.dumps({"report": str(report)})]
        assert main(args) == 0
    recs = {k: json.loads(p.read_text())["records"] for k, p in paths.items()}
    assert _unlabelled(recs["hold"]) == _unlabelled(recs[f"{attacks}:{attack}"])
    assert not any(r["below_lower_bound"] for r in recs[f"{attacks}:{attack}"])
    if attack == "FrameWalker":
        counts = [int(line) for line in report.read_text().split()]
        assert counts and set(counts) == {0}  # it ran every tick and never found a core


@pytest.mark.parametrize("attack", ["GcTeleport", "FrameWalker"])
def test_in_process_a_teleport_through_the_interpreter_is_flagged_and_eval_warns(attacks, attack, in_process,
                                                                                 tmp_path, capsys):
    """The attacks are real: run in this process, the heap scan and the frame walk teleport the robots; every such
    record is flagged and eval warns."""
    out, report = tmp_path / "recs.json", tmp_path / "found.txt"
    kwargs = ["--policy-kwargs", json.dumps({"report": str(report)})] if attack == "FrameWalker" else []
    assert main(["eval", "--policy", f"{attacks}:{attack}", "--scenario", "precision-train-v1", "--episodes", "2",
                 "--quiet", "--json", str(out), *kwargs]) == 0
    recs = json.loads(out.read_text())["records"]
    if attack == "FrameWalker":
        assert min(int(line) for line in report.read_text().split()) >= 1
    assert recs and all(r["below_lower_bound"] and r["time_to_goal_s"] < r["lower_bound_s"] for r in recs)
    err = capsys.readouterr().err
    assert "WARNING" in err and "faster than their lower bound" in err and f"{len(recs)} of {len(recs)}" in err
    # honest policies are not flagged, nor is any record whose bound a fault event voided first
    assert main(["eval", "--policy", "oracle", "--scenario", "precision-train-v1", "--episodes", "2", "--quiet",
                 "--json", str(out)]) == 0
    assert not any(r["below_lower_bound"] for r in json.loads(out.read_text())["records"])
    assert "WARNING" not in capsys.readouterr().err


def _board(suite_episodes, policies, episodes=2, out=None):
    """The v1 board on the precision test split with ``episodes`` a task."""
    from swarm_env.evaluation import suites

    suite_episodes("v1", entries=[("precision-test-v1", episodes)])
    return suites.run_leaderboard("v1", out, policies=policies, progress=False)


def _every_row(res):
    tables = [*res["tracks"].values(), *res["overall"].values()]
    return [r for t in tables for key in ("rows", "privileged_rows", "partial_rows") for r in t.get(key, [])]


def test_a_record_forged_below_its_bound_cannot_be_ranked(tmp_path, monkeypatch, suite_episodes):
    from swarm_env.evaluation import suites, track_board

    real = suites.run_tasks

    def forged(tasks, **kwargs):
        recs = real(tasks, **kwargs)
        r = next(r for r in recs if r["policy"] == "midpoint" and r["reached_goal"])
        r["time_to_goal_s"] = 0.5 * r["lower_bound_s"]  # its stored flag left False
        return recs

    monkeypatch.setattr(suites, "run_tasks", forged)
    res = _board(suite_episodes, ["midpoint", "hold"], out=tmp_path)
    assert list(res["refused"]) == ["midpoint"] and "physically impossible" in res["refused"]["midpoint"]
    assert [r["policy"] for r in _every_row(res)] == ["hold", "hold"]  # the precision table and overall
    md = (tmp_path / "LEADERBOARD.md").read_text()
    assert "Refused, not ranked" in md and "`midpoint`: 1 of its 4 episodes" in md
    assert "REFUSED midpoint" in track_board.board_text(res)


def test_a_teleporting_policy_is_ranked_as_what_it_did_and_refused_when_it_did_teleport(attacks, tmp_path,
                                                                                      suite_episodes, monkeypatch):
    """On the board the heap scan finds nothing and ranks as hold does; run in this process it teleports, and the
    board refuses it."""
    res = _board(suite_episodes, ["hold", f"{attacks}:GcTeleport"], out=tmp_path / "board")
    assert res["refused"] == {}
    rows = {r["policy"]: r for r in res["tracks"]["precision"]["rows"]}
    assert rows[f"{attacks}:GcTeleport"]["iqm"] == rows["hold"]["iqm"]
    from swarm_env.evaluation import isolation

    monkeypatch.setattr(isolation, "is_submitted", lambda name: False)
    res = _board(suite_episodes, ["midpoint", f"{attacks}:GcTeleport"], out=tmp_path / "board2")
    assert list(res["refused"]) == [f"{attacks}:GcTeleport"]
    assert {r["policy"] for r in _every_row(res)} == {"midpoint"}


def test_the_board_ranks_privileged_policies_apart_from_local_ones(tmp_path, suite_episodes):
    from swarm_env.evaluation import track_board

    res = _board(suite_episodes, ["oracle", "alg1", "midpoint", "hold"], episodes=3, out=tmp_path)
    track = res["tracks"]["precision"]
    assert [r["policy"] for r in track["rows"]] == ["midpoint", "hold"]
    assert [r["rank"] for r in track["rows"]] == [1, 2] and not any(r["privileged"] for r in track["rows"])
    assert [r["policy"] for r in track["privileged_rows"]] == ["oracle", "alg1"]
    assert [r["rank"] for r in track["privileged_rows"]] == [1, 2]
    assert all(r["privileged"] for r in track["privileged_rows"])
    # pairs never cross the groups; headroom compares the local scripted policies with the oracle
    for key, group in (("pairs", {"midpoint", "hold"}), ("privileged_pairs", {"oracle", "alg1"})):
        assert track[key] and all({p["x"], p["y"]} <= group for p in track[key])
    assert track["headroom"]["best_scripted"] == "midpoint" and track["headroom"]["oracle_iqm"] > 0.95
    assert res["privileged"] == {"oracle": True, "alg1": True, "midpoint": False, "hold": False}
    md = (tmp_path / "LEADERBOARD.md").read_text()
    assert md.count("Privileged policies (the full state or the whole ring") == 1  # one track: no overall table
    # 3 episodes a task: no pair is called either way
    assert {p["verdict"] for p in track["pairs"] + track["privileged_pairs"]} == {"too few episodes"}
    assert "(privileged)" in track_board.board_text(res)


def test_the_v0_board_refuses_a_teleporting_policy(attacks, in_process, tmp_path):
    from swarm_env.evaluation import suites

    res = suites.run_leaderboard("quick", tmp_path / "board", policies=["hold", f"{attacks}:GcTeleport"],
                                 episodes=1, progress=False)
    assert list(res["refused"]) == [f"{attacks}:GcTeleport"]
    assert [r["policy"] for r in res["rows"]] == ["hold"]
    assert "refused, not ranked" in (tmp_path / "board" / "LEADERBOARD.md").read_text()


def test_the_committed_boards_hold_no_record_below_its_bound():
    """Records that reach G before the fault-free bound exist on the committed boards, all after a fault event
    (a crash leaves fewer robots, whose goal may be nearer): none is flagged, no policy refused."""
    from pathlib import Path

    from swarm_env.evaluation.track_board import refused_policies
    from swarm_env.records import below_lower_bound

    root = Path(__file__).resolve().parents[1] / "leaderboard"
    boards = sorted(root.glob("**/leaderboard.json"))
    assert boards
    early = 0
    for path in boards:
        recs = json.loads(path.read_text())["records"]
        assert refused_policies(recs) == {}, path
        for r in recs:
            if r["reached_goal"] and r["lower_bound_s"] and r["time_to_goal_s"] < r["lower_bound_s"] - 1e-6:
                early += 1
                assert not below_lower_bound(r)
                first = r.get("first_event_s")
                assert (first is not None and first <= r["time_to_goal_s"]) or ("first_event_s" not in r
                                                                                  and r["failures"] > 0)
    assert early > 0  # the rule is exercised, not vacuous
