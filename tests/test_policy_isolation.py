"""Policies see observations, not the simulator: the teleport attack through everything a policy is given.

The attacks are user policies in a module of a temporary folder, named as ``package.module:Attr`` like any user's
policy. Each acts like ``hold`` (never moves) while it tries to teleport the robots to an even ring; if a write
reached the core, its records would differ from ``hold``'s (it would reach G at once)."""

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
        assert s.body is not core.body and s.config is not core.config and s.travel is not core.travel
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
