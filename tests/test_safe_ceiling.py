"""The resilience ceiling: no policy keeps the ring in S(theta) on more ticks than an episode's safe_rate_ceiling."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from swarm_env.config import EnvConfig
from swarm_env.core import make_core
from swarm_env.evaluation.harness import run_episodes
from swarm_env.evaluation.scenarios import get_scenario
from swarm_env.policies import registered_policies

TWO_PI = 2.0 * math.pi
SLACK = 1e-9


def resilience_configs() -> list[EnvConfig]:
    """Two resilience tasks, short: the first v2 train variant with its burst early, and a small ring with many
    crashes, stuck robots and joins."""
    _label, v2 = next(iter(get_scenario("resilience-train-v2").configs()))
    burst = tuple((4.0, kind, -1) for _t, kind, _r in v2.fault_events)
    n = 8
    busy = EnvConfig(n_robots=n, n_spare=4, theta_rad=2.0 * TWO_PI / n, delta_rad=0.1 * TWO_PI / n,
                     crash_rate_hz=0.3, stuck_rate_hz=0.15, join_rate_hz=0.4, min_live_robots=5, episode_s=12.0)
    return [v2.replace(fault_events=burst, episode_s=12.0), busy]


def beyond_ceiling(records: list[dict]) -> list[dict]:
    return [r for r in records if r["safe_rate"] > r["safe_rate_ceiling"] + SLACK]


@pytest.mark.parametrize("k", [pytest.param(0, marks=pytest.mark.expensive), 1])
def test_no_registered_policy_is_safe_beyond_the_ceiling(k):
    cfg = resilience_configs()[k]
    seeds = [3, 4]
    ran = 0
    for spec in registered_policies():
        try:
            recs = run_episodes(spec.name, cfg, seeds)
        except ImportError:  # an optional extra this machine lacks
            continue
        ran += 1
        assert not beyond_ceiling(recs), spec.name
        assert all(0.0 <= r["safe_rate_ceiling"] <= 1.0 for r in recs)
    assert ran >= 10
    # The events do cost safe time: the ceiling is below 1 somewhere.
    assert any(r["safe_rate_ceiling"] < 1.0 for r in run_episodes("oracle", cfg, seeds))


class SafeSeeker:
    """The adversary: the oracle aiming at S(theta) itself. Whenever it plans (at the start and after every event)
    its goal slack is set so that G(delta) is S(theta) for the robots then live: it re-solves the fastest re-entry
    into S after every event."""

    privileged = True

    def __init__(self, config: EnvConfig) -> None:
        from swarm_env.baselines.oracle import OraclePolicy

        class Seeker(OraclePolicy):
            def _plan(self, b: int) -> None:
                snap = self.snapshot
                n = int(snap.live[b].sum())
                cfg = snap.config
                delta = max(cfg.theta_rad - TWO_PI / max(n, 1), 0.0)
                self.snapshot = dataclasses.replace(snap, config=cfg.replace(delta_rad=delta))
                try:
                    super()._plan(b)
                finally:
                    self.snapshot = snap

        self.inner = Seeker(config)

    def observe_state(self, state) -> None:
        self.inner.observe_state(state)

    def predict(self, *args, **kwargs):
        return self.inner.predict(*args, **kwargs)


def test_an_oracle_that_heads_for_the_safe_state_comes_close_to_the_ceiling_and_never_beats_it():
    """The seeker meets the ceiling in most episodes and never exceeds it."""
    for cfg in resilience_configs():
        recs = run_episodes(SafeSeeker(cfg), cfg, list(range(10, 22)))
        assert not beyond_ceiling(recs)
        ratio = np.array([r["safe_rate"] / r["safe_rate_ceiling"] for r in recs if r["safe_rate_ceiling"] > 0])
        assert np.median(ratio) >= 0.97, ratio


def _episode(cfg: EnvConfig, angles, events, policy="hold") -> dict:
    cfg = cfg.replace(fault_events=tuple(events))
    core = make_core(cfg, 1)
    core.reset(seed=0, options={"angles": angles, "phases": [0] * cfg.n_robots})
    from swarm_env.evaluation.harness import policy_config, resolve_policy
    from swarm_env.rollout import rollout

    rollout(core, resolve_policy(policy, policy_config(policy, cfg)))
    return core.records([0])[0]


def test_a_join_that_closes_the_gap_ends_the_unsafe_stretch_at_once():
    """A crash opens a gap wider than theta; a robot joins in its middle on the next tick, which makes the ring safe
    without any motion. Robots that never move are then safe on every tick but one, and the ceiling allows exactly
    that: the stretch a crash forces ends at the next event (a ceiling that ran on past it would be beaten)."""
    n = 6
    cfg = EnvConfig(n_robots=n, n_spare=1, theta_rad=1.5 * TWO_PI / n, delta_rad=0.1, episode_s=5.0)
    angles = np.arange(n) * TWO_PI / n
    rec = _episode(cfg, angles, [(1.0, "crash", 2), (1.1, "join", n, 2 * TWO_PI / n)])
    ticks = round(cfg.episode_s / cfg.tick_s)
    assert rec["safe_rate"] == pytest.approx((ticks - 1) / ticks)
    assert rec["safe_rate_ceiling"] == pytest.approx(rec["safe_rate"])


def test_the_ceiling_of_an_unsafe_start_is_its_bound():
    """Start outside S(theta) with no events: no tick before the clock-aware bound on reaching S can be safe."""
    n = 6
    cfg = EnvConfig(n_robots=n, theta_rad=1.2 * TWO_PI / n, delta_rad=0.1, episode_s=10.0, period_ticks=1)
    angles = np.arange(n) * 0.9  # five gaps of 0.9 rad and one of 2 pi - 4.5 rad, above theta = 1.26 rad
    rec = _episode(cfg, angles, [], policy="oracle")
    core = make_core(cfg, 1)
    core.reset(seed=0, options={"angles": angles, "phases": [0] * n})
    lb = core.monitor.bounds.safe_bound_of(angles, np.zeros(n, dtype=np.int64), None)
    ticks = round(cfg.episode_s / cfg.tick_s)
    k = round(lb / cfg.tick_s)
    assert k > 5
    assert rec["safe_rate_ceiling"] == pytest.approx((ticks - (k - 1)) / ticks)
    assert rec["safe_rate"] <= rec["safe_rate_ceiling"] + SLACK


def v3_resilience_configs(episode_s: float = 20.0) -> list[EnvConfig]:
    """The v3 resilience track's train variants (k = 1, theta = 1.4 x the ideal gap, bursts of crashes and stuck
    robots, joins), shortened, with their burst moved into the shortened episode."""
    out = []
    for _label, cfg in get_scenario("resilience-train-v3").configs():
        burst = tuple((episode_s / 2, *ev[1:]) for ev in cfg.fault_events)
        out.append(cfg.replace(episode_s=episode_s, fault_events=burst))
    return out


class Spinner:
    """An adversary that keeps every robot moving counter-clockwise at full speed: after an event no robot waits for
    its planning tick (the ceiling's clock lets a moving robot go on at once)."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.ones(len(observation)), state


def adversaries(cfg: EnvConfig) -> dict[str, object]:
    from swarm_env.baselines.oracle import OraclePolicy

    return {"safe seeker": SafeSeeker(cfg), "rest seeker": OraclePolicy(cfg, rest=True, aim="safe"),
            "rest oracle": OraclePolicy(cfg, rest=True), "spinner": Spinner(cfg)}


@pytest.mark.parametrize("k", [0, 1])
def test_no_adversary_is_safe_beyond_the_ceiling_on_the_v3_resilience_track(k):
    """Oracles that head for S(theta) (moving or at rest) and a ring that never stops, on the v3 resilience train
    variants: no record above its ceiling (+ 1e-9), and the strongest comes within 10 % of it on average (a burst
    in mid-episode: re-entry after a large event is what the ceiling bounds)."""
    cfg = v3_resilience_configs()[k]
    seeds = [5, 6, 7]
    best = 0.0
    for name, pol in adversaries(cfg).items():
        recs = run_episodes(pol, cfg, seeds)
        assert not beyond_ceiling(recs), name
        best = max(best, float(np.mean([r["safe_rate"] / r["safe_rate_ceiling"] for r in recs])))
    assert best >= 0.9


@pytest.mark.expensive
def test_no_registered_policy_is_safe_beyond_the_ceiling_on_the_v3_resilience_track():
    for cfg in v3_resilience_configs():
        for spec in registered_policies():
            try:
                recs = run_episodes(spec.name, cfg, [5, 6])
            except ImportError:  # an optional extra this machine lacks
                continue
            except ValueError:  # a policy that refuses the variant (a 3-hop rule on k = 1)
                continue
            assert not beyond_ceiling(recs), spec.name
