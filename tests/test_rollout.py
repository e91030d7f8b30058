"""The one episode loop (swarm_env.rollout): what it passes to policies, phases, hooks, and that every caller's
episodes are the loop's."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from swarm_env.config import EnvConfig
from swarm_env.core import Core
from swarm_env.evaluation.harness import run_episodes
from swarm_env.rollout import Phase, rollout


class Recorder:
    """Midpoint actions; remembers every call's episode_start and deterministic."""

    def __init__(self, cfg: EnvConfig) -> None:
        self.inner = swarm_env.make_policy("midpoint", cfg)
        self.calls: list[tuple[np.ndarray, bool]] = []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.calls.append((np.array(episode_start, copy=True), deterministic))
        return self.inner.predict(obs, state, episode_start, deterministic)


def test_the_policy_gets_episode_start_on_its_first_call_only_and_the_deterministic_flag():
    cfg = EnvConfig(n_robots=5, episode_s=1.0)
    core = Core(cfg, batch_size=3)
    core.reset(seed=0)
    pol = Recorder(cfg)
    assert rollout(core, pol, deterministic=False) == cfg.max_ticks
    assert len(pol.calls) == cfg.max_ticks
    starts = np.array([s for s, _ in pol.calls])
    assert starts.shape == (cfg.max_ticks, 3 * 5) and starts[0].all() and not starts[1:].any()
    assert all(d is False for _, d in pol.calls)


def test_the_harness_records_are_those_of_a_hand_written_loop():
    cfg = EnvConfig(n_robots=6, episode_s=3.0, crash_rate_hz=0.5, min_live_robots=3)
    seeds = [5, 6]
    core = Core(cfg, batch_size=2)
    core.reset(seed=seeds)
    pol = swarm_env.make_policy("midpoint", cfg)
    for _ in range(cfg.max_ticks):
        act, _ = pol.predict(core.observe().reshape(12, -1))
        core.step(act.reshape(2, 6))
    assert run_episodes("midpoint", cfg, seeds) == core.records(seeds)


class Push(Phase):
    """Everyone drives counter-clockwise at tau until robot 0 has gone 0.05 rad."""

    def commands(self, core):
        return np.full((core.B, core.N), core.tau_radps)

    def done(self, core):
        return bool(core.distance_rad[0, 0] >= 0.05)


def test_phases_run_in_order_end_when_done_and_stop_ends_the_rollout():
    cfg = EnvConfig(n_robots=4, episode_s=10.0, period_ticks=1, synchronous=True)
    core = Core(cfg)
    core.reset(seed=1)
    seen = []
    pol = Recorder(cfg)
    n = rollout(core, pol, [Push(), Phase(ticks=7)], on_tick=lambda c: seen.append(int(c.tick[0])))
    pushed = n - 7
    assert 0 < pushed < 10 and len(pol.calls) == 7  # the push phase never called the policy
    assert seen == list(range(1, n + 1))
    core.reset(seed=1)
    assert rollout(core, pol, stop=lambda c: c.tick[0] >= 3) == 3


def test_bad_arguments_say_what_to_do():
    core = Core(EnvConfig(n_robots=3))
    core.reset(seed=0)
    with pytest.raises(ValueError, match="predict"):
        rollout(core, object())
    with pytest.raises(ValueError, match="ticks"):
        Phase(ticks=-1)


