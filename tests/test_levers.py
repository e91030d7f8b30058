"""The levers of the v3 tracks: sparse sensing, hidden per-episode draws, adversaries, sensor bias, heterogeneous
robots, and the public view of the config that a policy's factory gets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.config import HIDDEN_FIELDS, LEVER_DEFAULTS, EnvConfig, HiddenFieldError, PublicConfig
from swarm_env.core import make_core
from swarm_env.evaluation.harness import episode_batches, run_episodes
from swarm_env.policies import make_policy
from swarm_env.task import GAP_SCALE_RAD, layout_for

TWO_PI = 2 * math.pi


def _core(cfg: EnvConfig, angles, seed: int = 0, batch: int = 1):
    core = make_core(cfg, batch)
    core.reset(seed=seed, options={"angles": angles, "phases": [0] * cfg.n_robots})
    return core


# ---------------------------------------------------------------------------------------------- sparse sensing
def test_k1_is_a_layout_and_the_range_adds_seen_flags():
    assert layout_for(EnvConfig(k_hops=1)).dim == 10
    lay = layout_for(EnvConfig(k_hops=1, sensing_range_rad=0.5))
    assert lay.dim == 14 and lay.seen == slice(10, 14)
    core = _core(EnvConfig(n_robots=4, k_hops=1, sensing_range_rad=0.5), [0.0, 0.3, 1.5, 4.0])
    assert core.observe().shape == (1, 4, 14)


def test_a_neighbour_out_of_range_is_not_seen_and_never_reads_as_a_zero_gap():
    # robot 0 at 0: r_1 at 0.3 (seen), r_2 at 0.7 (the gap r_1 -> r_2 is 0.4 < range, but r_2 is 0.7 away: not
    # seen), r_-1 at 4.0 (2*pi - 4 away: not seen).
    cfg = EnvConfig(n_robots=4, k_hops=1, sensing_range_rad=0.5)
    core = _core(cfg, [0.0, 0.3, 0.7, 4.0])
    lay = layout_for(cfg)
    o = core.observe()[0, 0].astype(np.float64)
    gaps, seen = o[lay.gaps] * GAP_SCALE_RAD, o[lay.seen]
    # gaps: (r_-2, r_-1), (r_-1, i), (i, r_1), (r_1, r_2)
    np.testing.assert_array_equal(seen, [0, 0, 1, 0])
    assert gaps[2] == pytest.approx(0.3, abs=1e-6)
    np.testing.assert_allclose(gaps[[0, 1, 3]], 0.5, atol=1e-6)  # the range itself, flagged unseen
    speeds, live = o[lay.speeds], o[lay.neighbour_live]
    assert live.tolist() == [0.0, 1.0]  # r_-1 unseen reads 0 (flagged), r_1 seen and live
    assert speeds[0] == 0.0
    # without the range every gap is the true one, and the layout has no seen slice
    full = _core(cfg.replace(sensing_range_rad=None), [0.0, 0.3, 0.7, 4.0]).observe()[0, 0]
    np.testing.assert_allclose(full[:4] * GAP_SCALE_RAD, [3.3, TWO_PI - 4.0, 0.3, 0.4], atol=1e-6)


def test_sensing_windows_limit_the_range_to_part_of_the_episode():
    cfg = EnvConfig(n_robots=4, k_hops=1, sensing_range_rad=0.5, sensing_windows_s=((1.0, 2.0),))
    core = _core(cfg, [0.0, 1.5, 3.0, 4.5])
    seen = layout_for(cfg).seen
    assert core.observe()[0, :, seen].min() == 1.0  # t = 0: outside the window, everything seen
    for _ in range(10):
        core.step(np.zeros((1, 4)))
    assert core.observe()[0, :, seen].max() == 0.0  # t = 1 s: inside, every gap (1.5 rad) beyond the range
    for _ in range(10):
        core.step(np.zeros((1, 4)))
    assert core.observe()[0, :, seen].min() == 1.0  # t = 2 s: the window's end is excluded


def test_sensing_mirror_reverses_the_seen_flags():
    cfg = EnvConfig(n_robots=5, k_hops=1, sensing_range_rad=0.9)
    angles = np.array([0.0, 0.5, 1.6, 2.0, 4.0])
    lay = layout_for(cfg)
    o = _core(cfg, angles).observe()[0]
    m = _core(cfg, np.mod(-angles, TWO_PI)).observe()[0]
    perm, sign = lay.mirror()
    np.testing.assert_allclose(o[:, perm] * sign, m, atol=1e-6)


def test_the_privileged_ring_follows_the_seen_flags():
    cfg = EnvConfig(n_robots=4, k_hops=1, sensing_range_rad=0.5, privileged_obs=True)
    lay = layout_for(cfg)
    o = _core(cfg, [0.0, 0.3, 0.7, 4.0]).observe()[0, 0]
    assert lay.ring_gaps.start == lay.local_dim == 14 and o.shape == (lay.dim,)
    np.testing.assert_allclose(o[lay.ring_gaps] * GAP_SCALE_RAD, [0.3, 0.4, 3.3, TWO_PI - 4.0], atol=1e-6)


# --------------------------------------------------------------------------------------- hidden per-episode draws
DRAW = EnvConfig(n_robots=10, draw={"n_robots": (6, 14), "period_ticks": (3, 8), "max_speed_mps": (0.1, 0.3),
                                    "delta_rad": (0.05, 0.3)})


def test_draws_differ_across_episodes_and_repeat_with_one_seed():
    configs = [DRAW.resolve(s) for s in range(20)]
    assert len({c.n_robots for c in configs}) > 3 and len({c.max_speed_mps for c in configs}) == 20
    assert all(6 <= c.n_robots <= 14 and 3 <= c.period_ticks <= 8 and 0.1 <= c.max_speed_mps <= 0.3 for c in configs)
    assert DRAW.resolve(7) == DRAW.resolve(7)
    assert dict(configs[0].drawn)["n_robots"] == configs[0].n_robots and not configs[0].draw
    # one field's stream does not depend on which others are drawn
    assert EnvConfig(draw={"delta_rad": (0.05, 0.3)}).resolve(7).delta_rad == DRAW.resolve(7).delta_rad


def test_a_core_refuses_an_unresolved_draw_and_one_episode_has_no_public_view():
    with pytest.raises(ValueError, match="resolve"):
        make_core(DRAW)
    with pytest.raises(ValueError, match="one episode"):
        DRAW.resolve(0).public()
    with pytest.raises(ValueError, match="cannot be drawn"):
        EnvConfig(draw={"theta_rad": (1.0, 2.0)})
    with pytest.raises(ValueError, match="high end"):
        EnvConfig(draw={"n_robots": (2, 10**7)})


def test_the_harness_runs_each_episode_with_its_draw_and_the_records_carry_it():
    cfg = DRAW.replace(episode_s=2.0)
    seen: list[int] = []

    class Spy:
        def __init__(self, config):
            seen.append(config.n_robots)

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros(len(obs), dtype=np.float32), state

    import swarm_env.policies as pol

    # built where every factory is built (what a registered name goes through), then run on each episode's draw
    recs = run_episodes(pol.build_policy(Spy, "spy", "test:Spy", cfg, {}), cfg, [11, 12, 13])
    again = run_episodes(pol.build_policy(Spy, "spy", "test:Spy", cfg, {}), cfg, [11, 12, 13])
    assert recs == again
    for r, s in zip(recs, [11, 12, 13]):
        want = cfg.resolve(s)
        assert r["drawn"]["n_robots"] == r["n_robots"] == want.n_robots
        assert r["drawn"]["delta_rad"] == r["delta"] == want.delta_rad
    assert len({r["n_robots"] for r in recs}) > 1 or len({r["delta"] for r in recs}) == 3
    assert seen == [10, 10]  # the factory saw the nominal n, never a draw
    assert [len(b) for _, b in episode_batches(cfg, [11, 12, 13])] == [1, 1, 1]
    assert episode_batches(EnvConfig(), [1, 2]) == [(EnvConfig(), [1, 2])]


def test_a_scenario_variant_states_its_ranges_as_a_draw_mapping():
    from swarm_env.evaluation.harness import evaluate
    from swarm_env.evaluation.scenarios import Scenario

    variant = {"episode_s": 1.0, "n_robots": 8, "draw": {"n_robots": (5, 11), "max_speed_mps": (0.1, 0.3)}}
    sc = Scenario("levers-toy", 3, "drawn n and speed", (("drawn", variant),), episodes=4, seed=9)
    recs = evaluate("midpoint", sc, progress=False)
    assert [r["episode"] for r in recs] == [0, 1, 2, 3]
    assert [r["drawn"]["n_robots"] for r in recs] == [sc.configs()[0][1].resolve(r["seed"]).n_robots for r in recs]
    assert len({r["drawn"]["max_speed_mps"] for r in recs}) == 4


def test_records_without_levers_have_no_drawn_field():
    rec = run_episodes("hold", EnvConfig(n_robots=4, episode_s=0.5), [0])[0]
    assert "drawn" not in rec
    assert set(EnvConfig().to_dict()).isdisjoint(LEVER_DEFAULTS)


# ------------------------------------------------------------------------------------------------ adversaries
def _adversarial(behaviour: str, n: int = 8, seed: int = 0, **kw):
    cfg = EnvConfig(n_robots=n, k_hops=1, adversary_share=(0.25, 0.25), adversary_behaviours=(behaviour,), **kw)
    angles = np.arange(n) * TWO_PI / n
    return cfg, _core(cfg, angles, seed=seed)


def test_a_speed_liar_broadcasts_a_speed_that_is_not_its_own():
    cfg, core = _adversarial("lie_speed")
    for _ in range(3):
        core.step(np.full((1, 8), 0.3))
    liars = np.flatnonzero(~core.honest[0])
    assert len(liars) == 2
    lay = layout_for(cfg)
    o = core.observe()[0]
    for i in range(8):
        behind_is = int(core.prv[0, i])
        shown = o[i, lay.speeds][0] * core.tau_radps
        if behind_is in liars:
            assert shown == pytest.approx(core.lie_speed_radps[0, behind_is], rel=1e-5)
            assert abs(shown) == pytest.approx(core.tau_radps, rel=1e-5)
            assert shown != pytest.approx(core.speed_radps[0, behind_is], rel=1e-3)
        else:
            assert shown == pytest.approx(core.speed_radps[0, behind_is], rel=1e-5)
    assert o[:, lay.neighbour_live].min() == 1.0  # an adversary looks live to everyone


def test_a_gap_liar_relays_scaled_gaps_and_no_robot_lies_to_itself():
    cfg, core = _adversarial("lie_gaps", n=8)
    lay = layout_for(cfg)
    o = core.observe()[0].astype(np.float64) * GAP_SCALE_RAD
    ideal = TWO_PI / 8
    for i in range(8):
        ahead, behind = int(core.nxt[0, i]), int(core.prv[0, i])
        assert o[i, 1] == pytest.approx(ideal, abs=1e-6) and o[i, 2] == pytest.approx(ideal, abs=1e-6)
        assert o[i, 3] == pytest.approx(ideal * core.gap_factor[0, ahead], abs=1e-6)  # (r_1, r_2) relayed by r_1
        assert o[i, 0] == pytest.approx(ideal * core.gap_factor[0, behind], abs=1e-6)  # (r_-2, r_-1) by r_-1
    assert sorted(set(np.round(core.gap_factor[0], 6))) != [1.0]
    assert lay.dim == 10


def test_the_goal_and_safety_count_the_honest_robots_only():
    # 6 honest robots evenly spaced and 2 adversaries squeezed beside two of them: the honest ring is in G.
    cfg = EnvConfig(n_robots=8, adversary_share=(0.25, 0.25), adversary_behaviours=("lie_speed",), delta_rad=0.01)
    core = make_core(cfg, 1)
    core.reset(seed=3, options={"angles": np.arange(8) * TWO_PI / 8})  # pinned angles: the draws of any pinned start
    adv = np.flatnonzero(~core.honest[0])
    honest = np.flatnonzero(core.honest[0])
    angles = np.zeros(8)
    angles[honest] = np.arange(6) * TWO_PI / 6
    angles[adv] = angles[honest[:2]] + 0.2
    core.reset(seed=3, options={"angles": angles})
    assert np.array_equal(np.flatnonzero(~core.honest[0]), adv)  # same seed, same adversaries
    assert core.metrics.n_alive[0] == 6 and core.metrics.goal[0]
    assert core.metrics.max_gap_rad[0] == pytest.approx(TWO_PI / 6)
    assert np.all(core.rewards()[0, adv] == 0.0)


def test_a_splitter_drives_towards_its_nearer_neighbour_whatever_the_policy_says():
    cfg = EnvConfig(n_robots=6, adversary_share=(0.2, 0.2), adversary_behaviours=("split",))
    core = make_core(cfg, 1)
    core.reset(seed=1, options={"angles": np.arange(6) * TWO_PI / 6, "phases": [0] * 6})
    (a,) = np.flatnonzero(~core.honest[0])
    angles = np.arange(6) * TWO_PI / 6
    angles[a] += 0.3  # nearer to the robot ahead
    core.reset(seed=1, options={"angles": angles, "phases": [0] * 6})
    core.step(np.zeros((1, 6)))
    assert core.speed_radps[0, a] > 0 and np.all(core.speed_radps[0, core.honest[0]] == 0)


def test_adversaries_and_their_behaviour_are_drawn_per_episode():
    cfg = EnvConfig(n_robots=10, adversary_share=(0.1, 0.4))
    core = make_core(cfg, 16)
    core.reset(seed=5)
    slots = {tuple(np.flatnonzero(~core.honest[b])) for b in range(16)}
    counts = {int((~core.honest[b]).sum()) for b in range(16)}
    assert len(slots) > 8 and counts <= {1, 2, 3, 4} and len(counts) > 1
    assert len(set(core.adversary_kind.tolist())) > 1
    again = make_core(cfg, 16)
    again.reset(seed=5)
    assert np.array_equal(again.honest, core.honest)


# ------------------------------------------------------------------------------------------------ sensor bias
def test_a_biased_robot_measures_its_gaps_off_by_its_bias():
    cfg = EnvConfig(n_robots=6, k_hops=1, sensor_bias_rad=0.1)
    angles = np.arange(6) * TWO_PI / 6
    core = _core(cfg, angles, seed=2)
    bias = core.bias_rad[0]
    assert np.all(np.abs(bias) <= 0.1) and len(set(bias)) == 6
    ideal = TWO_PI / 6
    for _ in range(2):  # constant over the episode
        o = core.observe()[0].astype(np.float64) * GAP_SCALE_RAD
        for i in range(6):
            ahead, behind = int(core.nxt[0, i]), int(core.prv[0, i])
            assert o[i, 2] == pytest.approx(ideal + bias[i], abs=1e-6)  # own gap ahead
            assert o[i, 1] == pytest.approx(ideal - bias[i], abs=1e-6)  # own gap behind
            assert o[i, 3] == pytest.approx(ideal + bias[ahead], abs=1e-6)  # relayed by r_1: its gap ahead
            assert o[i, 0] == pytest.approx(ideal - bias[behind], abs=1e-6)  # relayed by r_-1: its gap behind
        core.step(np.zeros((1, 6)))
    other = _core(cfg, angles, seed=3)
    assert not np.allclose(other.bias_rad, core.bias_rad)


# ------------------------------------------------------------------------------------------------ heterogeneity
@pytest.mark.parametrize("body", ["circle", "square"])
def test_each_robot_moves_at_its_own_top_speed(body):
    angles = [0.1, 0.9, 2.4, 3.9, 5.2]
    fast = _core(EnvConfig(n_robots=5, body=body), angles, seed=4)
    slow = _core(EnvConfig(n_robots=5, body=body, speed_factor_range=(0.3, 0.9)), angles, seed=4)
    f = slow.speed_factor[0]
    assert np.all((0.3 <= f) & (f <= 0.9)) and len(set(f)) == 5
    for core in (fast, slow):
        core.step(np.ones((1, 5)))
    if body == "circle":
        np.testing.assert_allclose(slow.speed_radps[0], f * fast.speed_radps[0], rtol=1e-12)
    else:
        assert np.all(slow.speed_radps[0] <= f * slow.tau_radps + 1e-12)
        assert np.all(slow.speed_radps[0] < fast.speed_radps[0])


# ------------------------------------------------------------------------------------------------ public view
LEVERED = EnvConfig(n_robots=8, draw={"n_robots": (6, 12)}, sensor_bias_rad=0.05, adversary_share=(0.1, 0.3),
                    adversary_lie=0.5, speed_factor_range=(0.5, 1.0), adversary_behaviours=("split",))


@pytest.mark.parametrize("name", HIDDEN_FIELDS)
def test_the_public_view_hides_every_hidden_field(name):
    pub = LEVERED.public()
    with pytest.raises(HiddenFieldError, match="hidden from policies"):
        getattr(pub, name)
    assert getattr(pub, name, None) is None and not hasattr(pub, name)
    assert name not in pub.to_dict() and name not in repr(pub)
    assert object.__getattribute__(pub, name) == LEVER_DEFAULTS[name]  # not held either


def test_the_public_view_is_a_config_with_the_public_fields():
    pub = LEVERED.public()
    assert isinstance(pub, EnvConfig) and pub.public() is pub
    assert pub.n_robots == 8 and pub.k_hops == LEVERED.k_hops and pub.tau_radps == LEVERED.tau_radps
    assert layout_for(pub) == layout_for(LEVERED)
    assert pub.replace(k_hops=1).k_hops == 1 and isinstance(pub.replace(k_hops=1), PublicConfig)
    with pytest.raises(ValueError, match="public view"):
        pub.replace(sensor_bias_rad=0.0)
    import copy
    import pickle

    assert pickle.loads(pickle.dumps(pub)) == pub == copy.deepcopy(pub)


def test_a_policy_built_by_name_gets_the_public_view():
    cfg = LEVERED.resolve(0).replace(draw=(), drawn=())
    policy = make_policy("midpoint", cfg)
    assert isinstance(policy.config, PublicConfig)
    with pytest.raises(AttributeError):
        policy.config.sensor_bias_rad  # noqa: B018
    assert isinstance(make_policy("heavyball", cfg).config, PublicConfig)


# ------------------------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"sensing_range_rad": 0.0}, "sensing_range_rad"),
        ({"sensing_windows_s": ((1.0, 2.0),)}, "set sensing_range_rad"),
        ({"sensing_range_rad": 0.5, "sensing_windows_s": ((2.0, 1.0),)}, "start_s < end_s"),
        ({"adversary_share": (0.5, 0.2)}, "low <= high"),
        ({"adversary_behaviours": ("bribe",)}, "lie_speed"),
        ({"adversary_lie": 0.0}, "adversary_lie"),
        ({"speed_factor_range": (0.5, 1.5)}, "high <= 1"),
        ({"sensor_bias_rad": -0.1}, "sensor_bias_rad"),
        ({"draw": {"n_robots": (5.5, 8)}}, "integers"),
        ({"privileged_obs": True, "draw": {"n_robots": (5, 8)}}, "privileged_obs"),
        ({"drawn": {"n_robots": 7}}, "resolve"),
    ],
)
def test_bad_lever_fields_say_what_to_do(fields, match):
    with pytest.raises(ValueError, match=match):
        EnvConfig(**fields)


# ------------------------------------------------------------------------------------------------ the env's views
def test_the_pettingzoo_env_poses_every_per_robot_lever_within_its_spaces():
    import swarm_env

    kw = {"n_robots": 8, "episode_s": 3.0, "k_hops": 1, "sensing_range_rad": 0.7, "message_loss_prob": 0.2,
          "sensor_bias_rad": 0.05, "adversary_share": (0.2, 0.3), "adversary_lie": 1.0,
          "speed_factor_range": (0.4, 1.0)}
    env = swarm_env.parallel_env(**kw)
    space = env.observation_space("robot_0")
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        assert all(space.contains(o) for o in obs.values())
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    with pytest.raises(ValueError, match="resolve"):
        swarm_env.parallel_env(draw={"n_robots": (5, 9)})
