"""Residual control (agents.residual): the untrained policy is its base rule, the reach feature is the robot's own
scale, the whole policy stays mirror-equivariant, and the sidecar's description is validated and round-trips."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from gymnasium import spaces  # noqa: E402

from swarm_env import task  # noqa: E402
from swarm_env.agents.checkpoint import architecture, architecture_of, sb3_policy  # noqa: E402
from swarm_env.agents.residual import append_features, feature_values  # noqa: E402
from swarm_env.baselines.paper import MidpointPolicy  # noqa: E402
from swarm_env.config import EnvConfig  # noqa: E402
from swarm_env.core import Core  # noqa: E402
from tests.checkpoint_files import write_checkpoint  # noqa: E402

# the scale track's kind of config: speed and robot size scaled with the gap (a different reach per gap)
SCALED = {"n_robots": 100, "max_speed_mps": 0.1257, "robot_radius_m": 0.006, "delta_rad": 0.03}


def network(base, features=("reach",), arch="16,16", seed=0):
    desc = architecture_of({"policy": architecture("symmetric", arch, -1.0, 1.0, True, list(features), base)})
    cls, kwargs = sb3_policy(desc)
    torch.manual_seed(seed)
    dim = task.ObsLayout(2, 1, False, 1.0).local_dim + len(features)
    return cls(spaces.Box(-np.inf, np.inf, (dim,), np.float32), spaces.Box(-1, 1, (1,), np.float32),
               lambda _: 0.0, **kwargs)


def observations(cfg: EnvConfig, seed=1, batch=3):
    core = Core(cfg, batch_size=batch)
    core.reset(seed=seed)
    for _ in range(7):  # a few ticks in, so that speeds are not all zero
        core.step(np.full((batch, cfg.n_slots), 0.3, dtype=np.float32))
    obs = core.observe().reshape(batch * cfg.n_slots, -1)
    return obs, append_features(obs, feature_values(cfg, ["reach"]), task.layout_for(cfg))


def mean_of(pol, x):
    with torch.no_grad():
        return pol._predict(torch.as_tensor(x), deterministic=True).numpy().ravel()


@pytest.mark.parametrize("kw", [{"n_robots": 12}, SCALED, {"n_robots": 9, "period_ticks": 3, "tick_s": 0.05}])
@pytest.mark.parametrize("gain", [1.0, 0.5])
def test_the_untrained_residual_policy_is_its_base_rule(kw, gain):
    cfg = EnvConfig(**kw)
    obs, x = observations(cfg)
    want, _ = MidpointPolicy(cfg, gain=gain).predict(obs)
    for base in ({"rule": "midpoint", "gain": gain}, {"rule": "window", "gain": gain, "weights": [2.0, 0.0]}):
        np.testing.assert_allclose(mean_of(network(base), x), want.ravel(), atol=1e-5)


def test_the_window_rule_heads_for_the_mean_of_the_pairs_midpoints():
    cfg = EnvConfig(n_robots=11)
    obs, x = observations(cfg, seed=5)
    lay = task.layout_for(cfg)
    g = obs[:, lay.gaps].astype(np.float64)  # gaps (r_-3, r_-2), (r_-2, r_-1), (r_-1, r_0), (r_0, r_1), ...
    pos_ahead = np.cumsum(g[:, 3:], axis=1)  # r_1, r_2, r_3
    pos_behind = -np.cumsum(g[:, 2::-1], axis=1)  # r_-1, r_-2, r_-3
    w = np.array([3.0, 2.0, 1.0])
    offset = ((pos_ahead + pos_behind) / 2 * w).sum(1) / w.sum()
    reach = cfg.tau_radps * cfg.period_ticks * cfg.tick_s / np.pi
    want = np.clip(0.7 * offset / reach, -1, 1)
    got = mean_of(network({"rule": "window", "gain": 0.7, "weights": [3.0, 2.0, 1.0]}), x)
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.any(np.abs(want) < 0.99), "some commands are not saturated"


def test_a_trained_residual_policy_stays_odd_in_the_mirror():
    pol = network({"rule": "window", "gain": 1.0, "weights": [1.0, 1.0, 1.0]})
    with torch.no_grad():  # as if trained: the correction is no longer zero
        for p in pol.parameters():
            p.add_(0.3 * torch.randn_like(p))
    _, x = observations(EnvConfig(n_robots=10), seed=2)
    xt = torch.as_tensor(x)
    with torch.no_grad():
        a, am = pol._mean(xt).numpy(), pol._mean(pol.mirror(xt)).numpy()
        base = network({"rule": "window", "gain": 1.0, "weights": [1.0, 1.0, 1.0]})._mean(xt).numpy()
    np.testing.assert_allclose(am, -a, atol=1e-5)
    assert not np.allclose(a, base, atol=1e-3), "the correction changes the action"
    assert np.all(np.isfinite(mean_of(pol, np.zeros((2, x.shape[1]), np.float32))))  # idle rows


def test_reach_is_the_robots_own_travel_per_period_and_zero_on_idle_rows():
    cfg = EnvConfig(**SCALED)
    assert feature_values(cfg, ["reach"])[0] == pytest.approx(cfg.tau_radps * 0.5 / np.pi, rel=1e-6)
    lay = task.layout_for(cfg)
    obs = np.zeros((3, lay.dim), np.float32)
    obs[0, lay.gaps] = 0.02
    out = append_features(obs, feature_values(cfg, ["reach"]), lay)
    assert out.shape == (3, lay.dim + 1)
    assert out[0, -1] > 0 and np.all(out[1:, -1] == 0)


def test_the_sidecar_description_is_validated():
    ok = architecture("symmetric", "8", -1.0, 1.0, True, "reach", {"rule": "midpoint", "gain": 1.0})
    assert architecture_of({"policy": ok})["base"] == {"rule": "midpoint", "gain": 1.0}
    bad = [
        ({**ok, "base": {"rule": "mystery", "gain": 1.0}}, "unknown base rule"),
        ({**ok, "features": []}, "needs the 'reach' feature"),
        ({**ok, "features": ["reach", "clock"]}, "features"),
        ({**ok, "base": {"rule": "midpoint", "gain": float("nan")}}, "gain"),
        ({**ok, "base": {"rule": "midpoint", "gain": 1.0, "code": "import os"}}, "takes"),
        ({**ok, "base": {"rule": "window", "gain": 1.0, "weights": [0, 0]}}, "weights"),
        ({**ok, "base": {"rule": "window", "gain": 1.0, "weights": "1,1"}}, "weights"),
        ({**ok, "class": "mlp", "gap_norm": False}, "symmetric"),
    ]
    for desc, msg in bad:
        with pytest.raises(ValueError, match=msg):
            architecture_of({"policy": desc})
    with pytest.raises(ValueError, match="k_hops"):  # 4 pairs of neighbours, but k_hops = 2 sees 3
        network({"rule": "window", "gain": 1.0, "weights": [1.0] * 4})


def test_a_residual_checkpoint_round_trips_through_the_safe_loader(tmp_path):
    from swarm_env.agents.learned import LearnedPolicy

    pol = network({"rule": "window", "gain": 1.0, "weights": [1.0, 1.0, 1.0]}, arch="8")
    with torch.no_grad():
        for p in pol.parameters():
            p.add_(0.1 * torch.randn_like(p))
    train = {"policy": "symmetric", "net_arch": "8", "log_std_init": -1.0, "gap_scale": 1.0, "gap_norm": True,
             "features": "reach", "base": {"rule": "window", "gain": 1.0, "weights": [1.0, 1.0, 1.0]}}
    path = write_checkpoint(tmp_path / "res.zip", pol, EnvConfig(n_robots=10), train)
    obs, x = observations(EnvConfig(**SCALED))
    loaded = LearnedPolicy(EnvConfig(**SCALED), checkpoint=path)
    a, _ = loaded.predict(obs)
    np.testing.assert_allclose(a.ravel(), np.clip(mean_of(pol, x), -1, 1), atol=1e-6)


@pytest.mark.parametrize("kw", [
    {"n_robots": 12},
    {"n_robots": 16, "n_spare": 4, "stuck_rate_hz": 0.3, "crash_rate_hz": 0.1, "min_live_robots": 6},
    {"n_robots": 12, "period_ticks": 3, "period_max_ticks": 8},
])
def test_the_consensus_base_is_the_stateless_consensus_rule(kw):
    """Without its filter, measured period and alarm the consensus rule is a function of one observation: the base
    rule gives its commands on every planning tick, stuck neighbours, deadband and jittered periods included."""
    from swarm_env.baselines.consensus import ConsensusPolicy

    cfg = EnvConfig(**kw)
    lay = task.layout_for(cfg)
    feats = ["reach", "reach_longest"]
    for params in ({"window": 3, "gain": 0.8, "momentum": 0.3, "feedforward": 0.8, "deadband": 0.05,
                    "skip_stuck": True, "period_mix": 0.5},
                   {"window": 2, "gain": 1.3, "momentum": 0.0, "feedforward": 0.0, "deadband": 0.0,
                    "skip_stuck": False, "period_mix": 0.0}):
        ref = ConsensusPolicy(cfg, **params)
        pol = network({"rule": "consensus", **params}, features=feats)
        core = Core(cfg, batch_size=3)
        core.reset(seed=3)
        planned = 0
        for t in range(60):
            obs = core.observe().reshape(-1, lay.dim)
            want, _ = ref.predict(obs, episode_start=np.full(obs.shape[0], t == 0))
            got = mean_of(pol, append_features(obs, feature_values(cfg, feats), lay))
            plans = (obs[:, lay.plans] > 0.5) & ~task.idle_rows(obs, lay)  # the rule holds its command in between
            np.testing.assert_allclose(got[plans], np.ravel(want)[plans], atol=1e-5)
            planned += int(plans.sum())
            core.step(np.ravel(want).reshape(3, -1))
        assert planned > 100
