"""Crash, stuck, join, corruption, noise and message loss, through the core and the PettingZoo env."""

import math

import numpy as np
import pytest

import swarm_env
from swarm_env.core import Core

TWO_PI = 2 * math.pi


def even(n):
    return np.arange(n) * TWO_PI / n


def test_crash_removes_the_robot_from_the_ring():
    core = Core(n_robots=4, fault_events=[(0.1, "crash", 2)], synchronous=True)
    core.reset(seed=0, options={"angles": even(4)})
    core.step(np.zeros((1, 4)))
    assert not core.live[0, 2] and not core.present[0, 2] and core.crashed[0, 2]
    assert core.nxt[0, 1] == 3 and core.metrics.n_alive[0] == 3
    assert core.metrics.max_gap_rad[0] == pytest.approx(math.pi)
    ev = core.episode.events[0][0]
    assert ev["kind"] == "crash" and ev["robots"] == [2] and ev["time_s"] == pytest.approx(0.1)


def test_stuck_robot_is_an_obstacle_but_gives_no_support():
    core = Core(n_robots=4, fault_events=[(0.1, "stuck", 2)], synchronous=True, period_ticks=1)
    core.reset(seed=0, options={"angles": even(4)})
    core.step(np.zeros((1, 4)))
    assert core.present[0, 2] and not core.live[0, 2]
    assert core.metrics.n_alive[0] == 3 and core.metrics.max_gap_rad[0] == pytest.approx(math.pi)
    o = core.observe()[0]
    L = core.layout
    # robot 1 sees robot 2 ahead (stuck: live flag 0) and its own gap ahead is still pi/2
    assert o[1, L.own_gap_ahead] * math.pi == pytest.approx(math.pi / 2, abs=1e-6)
    assert o[1, L.neighbour_live][L.k_hops] == 0.0
    for _ in range(200):  # robot 1 drives at it forever: it stops at the least separation, never passes
        core.step(np.array([[0.0, 1.0, 0.0, 0.0]]))
    assert core.angle_rad[0, 2] == pytest.approx(math.pi)
    gap = core.angle_rad[0, 2] - core.angle_rad[0, 1]
    assert gap == pytest.approx(core.min_sep_rad, abs=1e-9)


def test_join_takes_a_spare_slot_at_a_free_angle():
    core = Core(n_robots=3, n_spare=2, fault_events=[(0.2, "join", -1), (0.3, "join", 4, 1.0)])
    core.reset(seed=0, options={"angles": even(3)})
    for _ in range(3):
        core.step(np.zeros((1, 5)))
    assert core.live[0].sum() == 5 and core.joined[0, 3] and core.joined[0, 4]
    assert core.angle_rad[0, 4] == pytest.approx(1.0)
    s = np.sort(core.angle_rad[0])
    assert np.diff(np.append(s, s[0] + TWO_PI)).min() >= core.min_sep_rad


def test_join_without_a_spare_slot_is_skipped():
    core = Core(n_robots=3, fault_events=[(0.1, "join", -1)])
    core.reset(seed=0)
    core.step(np.zeros((1, 3)))
    assert core.live[0].sum() == 3 and core.episode.events[0] == []


def test_corruption_kicks_robots_and_the_ring_is_rebuilt():
    core = Core(n_robots=8, fault_events=[(0.1, "corrupt", 3)])
    core.reset(seed=1, options={"angles": even(8)})
    before = core.angle_rad.copy()
    core.step(np.zeros((1, 8)))
    kicked = core.episode.events[0][0]["robots"]
    assert len(kicked) == 3
    assert np.count_nonzero(~np.isclose(core.angle_rad, before)) == 3
    order = np.argsort(core.angle_rad[0])
    for m in range(8):
        assert core.nxt[0, order[m]] == order[(m + 1) % 8]


def test_min_live_robots_is_respected():
    core = Core(n_robots=6, crash_rate_hz=5.0, min_live_robots=4, episode_s=10.0)
    core.reset(seed=0)
    for _ in range(100):
        core.step(np.zeros((1, 6)))
    assert core.live[0].sum() == 4


def test_poisson_schedule_is_reproducible_and_seed_dependent():
    def run(seed):
        core = Core(
            n_robots=10,
            n_spare=3,
            crash_rate_hz=0.1,
            join_rate_hz=0.05,
            corrupt_rate_hz=0.05,
            stuck_rate_hz=0.05,
            batch_size=3,
        )
        core.reset(seed=seed)
        for _ in range(600):
            core.step(np.full((3, 13), 0.3))
        return [[(e["time_s"], e["kind"], e["robots"]) for e in evs] for evs in core.episode.events], core.angle_rad

    ev1, a1 = run(4)
    ev2, a2 = run(4)
    ev3, _ = run(5)
    assert ev1 == ev2 and np.array_equal(a1, a2)
    assert ev1 != ev3
    assert sum(len(e) for e in ev1) > 3


def test_recovery_time_and_safety_during_recovery():
    # 6 evenly spaced robots; robot 0 crashes at 1 s; the rest re-spread with "toward the larger gap".
    core = Core(
        n_robots=6,
        delta_rad=0.05,
        theta_rad=math.pi,
        fault_events=[(1.0, "crash", 0)],
        period_ticks=1,
        synchronous=True,
    )
    core.reset(seed=0, options={"angles": even(6)})
    L = core.layout
    for _ in range(400):
        o = core.observe()[0]
        diff = o[:, L.own_gap_ahead] - o[:, L.own_gap_behind]
        core.step(np.clip(diff * 20, -1, 1)[None])
    ev = core.episode.event_records(core, 0)[0]
    assert ev["kind"] == "crash"
    assert ev["recovery_time_s"] is not None and ev["recovery_time_s"] > 0
    assert ev["recovery_time_s"] >= ev["lower_bound_s"] - 1e-9
    assert ev["safe_during_recovery"] is True  # losing one of 6 even robots leaves max gap 2*pi/3 < pi


def test_sensor_noise_is_reproducible_and_has_the_given_std():
    core = Core(n_robots=20, sensor_noise_rad=0.01, batch_size=50)
    core.reset(seed=0)
    clean = Core(n_robots=20, batch_size=50)
    clean.reset(seed=0)
    clean.angle_rad[:] = core.angle_rad
    clean.relink()
    L = core.layout
    o1, o2, oc = core.observe(), core.observe(), clean.observe()
    assert np.array_equal(o1, o2)  # same tick, same noise
    err = (o1[..., L.gaps] - oc[..., L.gaps]) * math.pi
    assert err.std() == pytest.approx(0.01, rel=0.05)
    assert abs(err.mean()) < 0.001
    core.step(np.zeros((50, 20)))
    assert not np.array_equal(core.observe()[..., L.gaps], o1[..., L.gaps])


def test_message_loss_leaves_stale_speeds():
    core = Core(n_robots=6, message_loss_prob=0.5, period_ticks=1, synchronous=True, batch_size=20)
    core.reset(seed=0)
    core.step(np.ones((20, 6)))
    stale = core.msg_speed_radps != core.speed_radps
    assert 0.3 < stale.mean() < 0.7
    core.step(np.ones((20, 6)))
    assert np.all((core.msg_speed_radps == 0) | np.isclose(core.msg_speed_radps, core.speed_radps))


@pytest.mark.parametrize(
    "events, words",
    [
        ([(1.0, "explode", 1)], "unknown kind"),
        ([(-1.0, "crash", 1)], "time_s"),
        ([(1.0, "crash", 99)], "out of range"),
        ([(1.0, "corrupt", 0)], "number of robots"),
        ([(1.0, "crash", 1, 0.5)], "only a join"),
        ([(1.0,)], "time_s, kind, target"),
    ],
)
def test_bad_schedules_raise(events, words):
    with pytest.raises(ValueError, match=words):
        swarm_env.parallel_env(n_robots=4, fault_events=events)


FAULTY = dict(
    n_robots=6,
    n_spare=2,
    episode_s=4.0,
    min_live_robots=2,
    fault_events=[(0.5, "crash", 1), (1.0, "stuck", -1), (1.5, "join", -1), (2.0, "corrupt", 2), (2.5, "join", -1)],
    sensor_noise_rad=0.01,
    message_loss_prob=0.1,
)


def test_agents_leave_and_appear_in_the_env():
    env = swarm_env.parallel_env(**FAULTY)
    env.reset(seed=0)
    seen_terminated, appeared = set(), set()
    while env.agents:
        before = set(env.agents)
        obs, rew, term, trunc, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos)
        seen_terminated |= {a for a, t in term.items() if t}
        appeared |= set(env.agents) - before
    assert "robot_1" in seen_terminated and len(seen_terminated) == 2
    assert appeared == {"robot_6", "robot_7"}
    kinds = [e["kind"] for e in env.episode_record()["events"]]  # infos carry only the count
    assert infos["robot_0"]["n_events"] == len(kinds)
    assert kinds == ["crash", "stuck", "join", "corrupt", "join"]
