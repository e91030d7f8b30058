"""PettingZoo's own seed tests (``parallel_seed_test``, AEC ``seed_test``) on configurations no other test uses,
with faults of every kind, and infos that stay finite (``NOT_YET`` = -1.0 where a time is not defined yet)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo.test import parallel_seed_test, seed_test

import swarm_env
from swarm_env.structure_forming import NOT_YET

# Faults early and often (rates in events per second, episodes of 6 s), so that the seed tests see them.
CONFIGS = {
    "n7": {"n_robots": 7},
    "n23": {"n_robots": 23},
    "rectangle": {"n_robots": 8, "body": "rectangle"},
    "triangle": {"n_robots": 9, "body": "triangle", "action_type": "discrete"},
    "crashes": {"n_robots": 8, "crash_rate_hz": 1.0},
    "stuck": {"n_robots": 8, "stuck_rate_hz": 1.0},
    "joins": {"n_robots": 6, "n_spare": 3, "join_rate_hz": 1.0},
    "noise": {"n_robots": 8, "sensor_noise_rad": 0.02},
    "loss": {"n_robots": 8, "message_loss_prob": 0.3},
    "everything": {"n_robots": 7, "n_spare": 2, "crash_rate_hz": 0.5, "stuck_rate_hz": 0.5, "join_rate_hz": 0.5,
                   "sensor_noise_rad": 0.01, "message_loss_prob": 0.2, "body": "rectangle"},
}
MAX_CYCLES = 60


@pytest.mark.parametrize("fixed_roster", [False, True], ids=["dynamic", "fixed"])
@pytest.mark.parametrize("name", list(CONFIGS))
def test_pettingzoo_parallel_seed_test_passes(name, fixed_roster):
    cfg = CONFIGS[name]
    parallel_seed_test(lambda: swarm_env.parallel_env(max_cycles=MAX_CYCLES, fixed_roster=fixed_roster, **cfg))


@pytest.mark.parametrize("fixed_roster", [False, True], ids=["dynamic", "fixed"])
@pytest.mark.parametrize("name", ["n7", "triangle", "crashes", "joins", "everything"])
def test_pettingzoo_aec_seed_test_passes(name, fixed_roster):
    cfg = CONFIGS[name]
    seed_test(lambda: swarm_env.env(max_cycles=MAX_CYCLES, fixed_roster=fixed_roster, **cfg), num_cycles=MAX_CYCLES)


def _episode(cfg, fixed_roster, seed=42):
    """Every step's dicts of one episode with seeded random actions (the seed test's comparison, but over the whole
    episode: PettingZoo's parallel_seed_test stops after its first step)."""
    env = swarm_env.parallel_env(max_cycles=MAX_CYCLES, fixed_roster=fixed_roster, **cfg)
    out = [env.reset(seed=seed)]
    rng = np.random.default_rng(seed)
    while env.agents:
        acts = {a: (rng.uniform(-1, 1, 1).astype(np.float32) if cfg.get("action_type") != "discrete"
                    else int(rng.integers(3))) for a in env.agents}
        out.append(env.step(acts))
    return out, env


@pytest.mark.parametrize("fixed_roster", [False, True], ids=["dynamic", "fixed"])
def test_whole_episodes_with_every_fault_repeat_exactly_and_infos_stay_finite(fixed_roster):
    cfg = CONFIGS["everything"]
    a, env = _episode(cfg, fixed_roster)
    b, _ = _episode(cfg, fixed_roster)
    assert len(a) == MAX_CYCLES + 1 and data_equivalence(a, b)
    kinds = {e["kind"] for e in env.episode_record()["events"]}
    assert {"crash", "stuck", "join"} <= kinds, kinds  # the episode did go through every fault
    for step in a:
        for info in step[-1].values():
            for k, v in info.items():
                assert type(v) in (bool, int, float) and math.isfinite(v), (k, v)


def test_not_yet_marks_the_times_before_the_goal_and_the_record_keeps_none():
    # 4 robots bunched together: 2 s are far too short to spread them out, so the goal is never reached
    env = swarm_env.parallel_env(n_robots=4, max_cycles=20)
    _, infos = env.reset(seed=0, options={"angles": [0.0, 0.3, 0.6, 0.9]})
    assert infos["robot_0"]["time_to_goal_s"] == NOT_YET == infos["robot_0"]["settle_time_s"]
    assert infos["robot_0"]["lower_bound_s"] > 0
    while env.agents:
        _, _, _, _, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
    assert infos["robot_0"]["time_to_goal_s"] == NOT_YET and not infos["robot_0"]["goal"]
    assert env.episode_record()["time_to_goal_s"] is None
    # evenly spread from the start: in the goal at once, time 0 (not the sentinel)
    _, infos = env.reset(seed=0, options={"angles": [0.0, math.pi / 2, math.pi, 3 * math.pi / 2]})
    assert infos["robot_0"]["goal"] and infos["robot_0"]["time_to_goal_s"] == 0.0 == infos["robot_0"]["settle_time_s"]



# ------------------------------------------------------------------ the env's own arguments
@pytest.mark.parametrize("typo, meant", [("max_cycle", "max_cycles"), ("fixed_rooster", "fixed_roster"),
                                         ("render_mod", "render_mode"), ("n_robot", "n_robots"), ("info", "infos")])
def test_a_misspelt_env_argument_gets_a_suggestion_and_the_known_keys_name_the_env_arguments(typo, meant):
    with pytest.raises(ValueError, match=f"did you mean '{meant}'") as err:
        swarm_env.make(swarm_env.ENV_ID, **{typo: 1})
    for key in ("max_cycles", "fixed_roster", "render_mode", "infos", "n_robots", "join_rate_hz"):
        assert key in str(err.value)


def test_join_rate_without_spare_slots_is_refused():
    with pytest.raises(ValueError, match="n_spare"):
        swarm_env.EnvConfig(n_robots=5, join_rate_hz=0.1)
    with pytest.raises(ValueError, match="n_spare"):
        swarm_env.make(swarm_env.ENV_ID, n_robots=5, join_rate_hz=0.1)
    assert swarm_env.EnvConfig(n_robots=5, n_spare=1, join_rate_hz=0.1).join_rate_hz == 0.1


def test_human_render_mode_without_a_display_raises_a_clear_error(monkeypatch):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(ValueError, match="needs a display.*rgb_array"):
        swarm_env.make(swarm_env.ENV_ID, n_robots=4, render_mode="human")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # a headless SDL driver asked for on purpose is allowed
    swarm_env.make(swarm_env.ENV_ID, n_robots=4, render_mode="human").close()
    monkeypatch.delenv("SDL_VIDEODRIVER")
    monkeypatch.setenv("DISPLAY", ":99")
    swarm_env.make(swarm_env.ENV_ID, n_robots=4, render_mode="human")  # a display: accepted (the window opens later)


def test_lean_infos_hold_the_active_flag_only_and_full_infos_agree_on_it():
    full = swarm_env.make(swarm_env.ENV_ID, n_robots=4, n_spare=1, fault_events=((0.5, "crash", 1), (1.0, "join", 4)),
                          fixed_roster=True, max_cycles=15)
    lean = swarm_env.make(swarm_env.ENV_ID, n_robots=4, n_spare=1, fault_events=((0.5, "crash", 1), (1.0, "join", 4)),
                          fixed_roster=True, max_cycles=15, infos="lean")
    (o1, i1), (o2, i2) = full.reset(seed=3), lean.reset(seed=3)
    while full.agents:
        acts = {a: np.full(1, 0.5, np.float32) for a in full.agents}
        o1, r1, _, _, i1 = full.step(acts)
        o2, r2, _, _, i2 = lean.step(acts)
        assert data_equivalence((o1, r1), (o2, r2))
        assert {a: {"active": i["active"]} for a, i in i1.items()} == i2
    assert [i2[a]["active"] for a in lean.possible_agents] == [True, False, True, True, True]
    with pytest.raises(ValueError, match="infos must be one of"):
        swarm_env.make(swarm_env.ENV_ID, infos="none")
