"""The learned policies: the shipped ``ppo`` (a choice among adaptive rules with memory) and the rule-switching row
``ppo_switching`` load by name, fit their envs, run through PettingZoo, and meet their targets against the paper's
policies (the full check on the fixed seeds is ``expensive``)."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

import swarm_env  # noqa: E402
from swarm_env.agents.checkpoint import read_metadata, sidecar_path  # noqa: E402
from swarm_env.agents.learned import CHECKPOINT_DIR, DEFAULT_CHECKPOINT, LearnedPolicy  # noqa: E402
from swarm_env.config import EnvConfig  # noqa: E402
from swarm_env.core import Core  # noqa: E402
from swarm_env.train.evaluate import evaluate  # noqa: E402

SWITCHING = CHECKPOINT_DIR / "ppo_switching.zip"
"""The rule-switching policy's checkpoint (the registered row ``ppo_switching``)."""
TRAIN_KEYS = ("n_robots", "delta_rad", "body", "body_aspect", "body_seed", "crash_rate_hz", "sensor_noise_rad")
"""The config fields by which a training group must differ from every test-split configuration."""


def scripted(name: str, cfg: EnvConfig):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Alg2's ThresholdWarning at Table 1 values (docs/paper.md, slip 4)
        return swarm_env.make_policy(name, cfg)


def _groups(meta: dict) -> list[dict]:
    """Each curriculum group's config, as a dict."""
    return [EnvConfig.from_kwargs({**meta["config"], **{k: v for k, v in g.items() if k not in ("envs", "teacher")}})
            .to_dict() for g in meta["curriculum"]]


def _trained_on_train_splits_only(meta: dict, versions: tuple[int, ...], keys: tuple[str, ...]) -> None:
    """No curriculum group has a test-split configuration of ``versions``, and every evaluation scenario is a train
    split of the last of them."""
    from swarm_env.evaluation.scenarios import get_scenario, track_scenarios

    test_cfgs = [c.to_dict() for v in versions for s in track_scenarios(v, "test") for _, c in s.configs()]
    for g in _groups(meta):
        assert all(any(g[k] != t[k] for k in keys) for t in test_cfgs), g
    assert meta["eval"] and all(get_scenario(f"{name}-train-v{versions[-1]}").split == "train" for name in meta["eval"])


def _retrained_by(meta: dict, toml: str) -> None:
    """The sidecar's command and recorded config name ``toml``: the file that retrains this checkpoint."""
    assert meta["command"].split()[:5] == ["python", "-m", "swarm_env.train.ppo", "--config", toml]
    assert meta["train"]["config"] == toml


def test_shipped_checkpoint_is_the_rule_choice_policy_small_and_described():
    assert DEFAULT_CHECKPOINT.is_file() and DEFAULT_CHECKPOINT.name == "ppo.zip"
    assert DEFAULT_CHECKPOINT.stat().st_size < 5 * 2**20
    meta = read_metadata(DEFAULT_CHECKPOINT)
    assert meta["env_id"] == swarm_env.ENV_ID
    assert meta["env_version"] == swarm_env.__version__
    assert meta["action"]["action_type"] == "continuous"
    # the run's best checkpoint on the train split (docs/training.md); the sidecar says after how many steps
    assert meta["training_steps"] >= 0 and "eval" in meta
    _retrained_by(meta, "agents/checkpoints/ppo.toml")
    # a choice among adaptive local rules and an exact stop, with memory, for every layout up to two hops; taught by
    # DAgger from teachers that end in one of its rules first
    pol = meta["policy"]
    assert pol["class"] == "memory" and pol["memory"]["max_hops"] == 2 and pol["memory"]["history"] >= 1
    rules = {r["name"]: r["rule"] for r in pol["memory"]["rules"]}
    assert "stop" in rules.values() and "adaptive_heavyball" in rules.values() and len(rules) >= 2
    assert meta["distillation"] and all(g["teacher"].split(":")[-1] in rules for g in meta["curriculum"])
    assert {g["k_hops"] for g in _groups(meta)} == {1, 2}  # trained on both layouts
    # trained and selected on the v3 train splits only
    _trained_on_train_splits_only(meta, (3,), (*TRAIN_KEYS, "k_hops", "sensing_range_rad", "sensor_bias_rad",
                                               "message_loss_prob"))
    json.loads(sidecar_path(DEFAULT_CHECKPOINT).read_text())


def test_the_switching_checkpoint_is_small_and_described():
    assert SWITCHING.is_file() and SWITCHING.stat().st_size < 5 * 2**20
    meta = read_metadata(SWITCHING)
    assert meta["env_id"] == swarm_env.ENV_ID
    assert meta["observation"]["obs_dim"] == 16 and meta["observation"]["k_hops"] == 2
    assert meta["action"]["action_type"] == "continuous"
    assert meta["training_steps"] >= 0 and "eval" in meta
    _retrained_by(meta, "agents/checkpoints/ppo_switching.toml")
    # a choice among scripted local rules, each stated with its parameters, distilled from teachers first
    pol = meta["policy"]
    assert pol["class"] == "switching" and len(pol["experts"]) >= 2 and "reach" in pol["features"]
    assert meta["distillation"] and all(g["teacher"] in {e["name"] for e in pol["experts"]}
                                        for g in meta["curriculum"])
    # trained and selected on train splits only: no curriculum group has a v1 or v2 test-split configuration
    _trained_on_train_splits_only(meta, (1, 2), TRAIN_KEYS)
    json.loads(sidecar_path(SWITCHING).read_text())


def test_ppo_is_registered_and_loads_the_shipped_checkpoint_by_name():
    assert {"ppo", "ppo_switching"} <= {s.name for s in swarm_env.registered_policies()}
    pol = swarm_env.make_policy("ppo", EnvConfig(n_robots=7))
    assert isinstance(pol, LearnedPolicy) and isinstance(pol, swarm_env.Policy)
    assert pol.checkpoint == DEFAULT_CHECKPOINT
    assert swarm_env.make_policy("ppo_switching", EnvConfig(n_robots=7)).checkpoint == SWITCHING


def test_swarm_env_policies_says_what_ppo_is(capsys):
    from swarm_env.cli import main

    assert main(["policies"]) == 0
    lines = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines() if ln.strip()}
    for phrase in ("choice among adaptive local rules", "memory", "DAgger", "PPO"):
        assert phrase in lines["ppo"], lines["ppo"]
    assert "five local consensus rules" in lines["ppo_switching"]


def test_a_mismatched_env_is_refused_with_what_to_do():
    # the rule-choice policy pads layouts up to two hops, and sends commands on the local observation
    with pytest.raises(ValueError, match="max_hops"):
        swarm_env.make_policy("ppo", EnvConfig(k_hops=3))
    with pytest.raises(ValueError, match="action_type"):
        swarm_env.make_policy("ppo", EnvConfig(action_type="discrete"))
    with pytest.raises(ValueError, match="privileged_obs"):
        swarm_env.make_policy("ppo", EnvConfig(n_robots=8, privileged_obs=True))
    # the rule-switching policy needs the two-hop layout it was trained on
    with pytest.raises(ValueError, match="k_hops.*train.ppo|train.ppo.*k_hops|k_hops"):
        swarm_env.make_policy("ppo_switching", EnvConfig(k_hops=1))
    with pytest.raises(ValueError, match="action_type"):
        swarm_env.make_policy("ppo_switching", EnvConfig(action_type="discrete"))


@pytest.mark.parametrize("name", ["ppo", "ppo_switching"])
def test_predict_takes_rows_single_observations_and_core_batches(name):
    cfg = EnvConfig(n_robots=5)
    pol = swarm_env.make_policy(name, cfg)
    core = Core(cfg, batch_size=3)
    core.reset(seed=1)
    obs = core.observe()
    # every call a first tick: a policy with state (its rules', its memory's) starts it from that observation
    a3, _ = pol.predict(obs, episode_start=np.ones((3, 5), dtype=bool))
    a2, _ = pol.predict(obs.reshape(15, -1), episode_start=np.ones(15, dtype=bool))
    a1, _ = pol.predict(obs[0, 0], episode_start=np.ones(1, dtype=bool))
    assert a3.shape == (3, 5, 1) and a2.shape == (15, 1) and a1.shape == (1,)
    assert a3.dtype == np.float32 and np.all(np.abs(a2) <= 1.0)
    np.testing.assert_array_equal(a3.reshape(-1), a2.reshape(-1))
    assert float(a1[0]) == a2[0, 0]
    with pytest.raises(ValueError, match="obs_dim|16"):
        pol.predict(np.zeros((4, 9), dtype=np.float32))


def test_sb3_reads_the_shipped_network_and_chooses_the_rule_whose_command_ppo_sends():
    """SB3's own loader reads the same network: on the same input (the memory encoding with the rules' commands) it
    chooses the rule whose command the policy sends."""
    from stable_baselines3 import PPO

    cfg = EnvConfig(n_robots=5)
    core = Core(cfg, batch_size=3)
    core.reset(seed=1)
    rows = core.observe().reshape(15, -1)
    pol = swarm_env.make_policy("ppo", cfg)
    sent = pol.predict(rows, episode_start=np.ones(15, dtype=bool))[0].reshape(-1)
    net_in = pol.inputs.encoder.last
    choice = PPO.load(DEFAULT_CHECKPOINT, device="cpu").predict(net_in, deterministic=True)[0]
    assert choice.shape == (15,)
    rules = pol.inputs.encoder.out.rules
    np.testing.assert_array_equal(net_in[np.arange(15), rules.start + choice], sent)


def test_sb3_reads_the_switching_network_and_chooses_the_rule_whose_command_it_sends():
    from stable_baselines3 import PPO

    from swarm_env.agents.experts import ExpertBank, append_experts, chosen_commands
    from swarm_env.agents.residual import append_features

    cfg = EnvConfig(n_robots=5)
    core = Core(cfg, batch_size=3)
    core.reset(seed=1)
    rows = core.observe().reshape(15, -1)
    pol = swarm_env.make_policy("ppo_switching", cfg)
    sb3 = PPO.load(SWITCHING, device="cpu")
    start = np.ones(15, dtype=bool)
    net_in = append_experts(append_features(rows, pol.feature_values, pol.layout),
                            ExpertBank(pol.metadata["policy"]["experts"], cfg), start)
    choice = sb3.predict(net_in, deterministic=True)[0]
    assert choice.shape == (15,)
    np.testing.assert_array_equal(chosen_commands(net_in, choice, len(pol.experts)),
                                  pol.predict(rows, episode_start=start)[0].reshape(-1))


@pytest.mark.parametrize(("name", "k_hops"), [("ppo", 1), ("ppo", 2), ("ppo_switching", 2)])
def test_shipped_policy_runs_on_the_pettingzoo_env(name, k_hops):
    env = swarm_env.parallel_env(n_robots=8, episode_s=5.0, crash_rate_hz=0.5, min_live_robots=4, seed=3,
                                 k_hops=k_hops)
    pol = swarm_env.make_policy(name, env.config)
    obs, _ = env.reset(seed=3)
    steps = 0
    while env.agents:
        names = list(env.agents)
        act, _ = pol.predict(np.stack([obs[a] for a in names]))
        actions = {a: act[i] for i, a in enumerate(names)}  # (M, 1): one row is one Box(1,) action
        assert all(env.action_space(a).contains(actions[a]) for a in names)
        obs, rewards, terms, truncs, infos = env.step(actions)
        steps += 1
    assert steps == env.config.max_ticks
    assert all(math.isfinite(r) for r in rewards.values())


@pytest.mark.parametrize("name", ["ppo", "ppo_switching"])
def test_shipped_policy_spreads_robots_better_than_algorithm_2_quick(name):
    """A fast version of the n = 10 target on 16 seeds: at least Algorithm 2's success rate; the rule-switching
    policy reaches G(0.2) on all of them (the rule-choice ``ppo`` on 14: docs/training.md)."""
    cfg = EnvConfig(n_robots=10)
    seeds = list(range(16))
    ours = evaluate(swarm_env.make_policy(name, cfg), cfg, seeds)
    alg2 = evaluate(scripted("alg2", cfg), cfg, seeds)
    assert ours["success_rate"] >= alg2["success_rate"]
    if name == "ppo_switching":
        assert ours["success_rate"] == 1.0


def test_the_mirror_of_an_observation_is_the_observation_of_the_mirrored_ring():
    from swarm_env.agents.symmetric import mirror_index

    cfg = EnvConfig(n_robots=7, period_ticks=1, synchronous=True)
    rng = np.random.default_rng(0)
    angles = np.sort(rng.uniform(0, 2 * np.pi, 7))
    act = rng.uniform(-1, 1, (1, 7))
    a, b = Core(cfg), Core(cfg)
    a.reset(seed=0, options={"angles": angles})
    b.reset(seed=0, options={"angles": (-angles) % (2 * np.pi)})
    a.step(act)
    b.step(-act)
    perm, sign = mirror_index(cfg.k_hops)
    oa, ob = a.observe()[0], b.observe()[0]
    np.testing.assert_allclose(ob, oa[:, perm] * sign, atol=1e-5)


def _mirrored_rows(n: int = 9) -> tuple[EnvConfig, np.ndarray, np.ndarray]:
    from swarm_env.agents.symmetric import mirror_index

    cfg = EnvConfig(n_robots=n)
    core = Core(cfg, batch_size=2)
    core.reset(seed=4)
    obs = core.observe().reshape(2 * n, -1)
    perm, sign = mirror_index(2)
    return cfg, obs, obs[:, perm] * sign


def test_the_shipped_policy_is_odd_in_the_mirror_and_its_value_even():
    import torch

    cfg, obs, mirrored = _mirrored_rows()
    start = np.ones(len(obs), dtype=bool)  # each call a first tick: the rules' state starts from that observation
    pol, twin = swarm_env.make_policy("ppo", cfg), swarm_env.make_policy("ppo", cfg)
    a, _ = pol.predict(obs, episode_start=start)
    am, _ = twin.predict(mirrored, episode_start=start)
    assert np.any(a != 0)  # not only stops: the mirror is seen in the commands
    np.testing.assert_allclose(am, -a, atol=1e-6)
    with torch.no_grad():
        v = pol.policy.predict_values(torch.as_tensor(pol.inputs.encoder.last)).numpy()
        vm = twin.policy.predict_values(torch.as_tensor(twin.inputs.encoder.last)).numpy()
    np.testing.assert_allclose(vm, v, atol=1e-5)


def test_the_switching_policy_is_odd_in_the_mirror_and_its_value_even():
    import torch

    cfg, obs, mirrored = _mirrored_rows()
    pol = swarm_env.make_policy("ppo_switching", cfg)
    start = np.ones(len(obs), dtype=bool)  # each call a first tick: the rules' state starts from that observation
    a, _ = pol.predict(obs, episode_start=start)
    am, _ = pol.predict(mirrored, episode_start=start)
    np.testing.assert_allclose(am, -a, atol=1e-6)
    from swarm_env.agents.experts import ExpertBank, append_experts
    from swarm_env.agents.residual import append_features

    def net_in(o):
        bank = ExpertBank(pol.metadata["policy"]["experts"], pol.config)
        return torch.as_tensor(append_experts(append_features(o, pol.feature_values, pol.layout), bank, start))

    with torch.no_grad():
        v = pol.policy.predict_values(net_in(obs)).numpy()
        vm = pol.policy.predict_values(net_in(mirrored)).numpy()
    np.testing.assert_allclose(vm, v, atol=1e-5)


def _features(scenario, cfg: EnvConfig) -> tuple:
    """What sets one variant's layout and dynamics apart: hops, sensing range, backend (and transport), scale, spare
    slots, faults, noise, lost messages, bias, adversaries, heterogeneous robots, per-episode draws, the body."""
    return (cfg.k_hops, cfg.sensing_range_rad is not None, cfg.backend, scenario.transport is not None,
            cfg.n_slots >= 1000, cfg.n_spare > 0, cfg.crash_rate_hz > 0 or bool(cfg.fault_events),
            cfg.stuck_rate_hz > 0, cfg.corrupt_rate_hz > 0, cfg.sensor_noise_rad > 0, cfg.message_loss_prob > 0,
            cfg.sensor_bias_rad != 0, max(cfg.adversary_share) > 0, tuple(cfg.speed_factor_range) != (1.0, 1.0),
            cfg.period_max_ticks is not None, cfg.max_accel_radps2 is not None, bool(cfg.draw), cfg.body)


def test_ppo_runs_on_every_layout_and_feature_of_every_suite():
    """The shipped ``ppo`` is built as a board builds it and steps a few ticks on one variant of each distinct set of
    features of every suite v0..v3 (the largest ring of each: n = 10000 on v1's scale track), k = 1 and 2, with and
    without a sensing range, messages lost or not, pymunk, drawn episodes: no variant is left out or refused."""
    from swarm_env.core import make_core
    from swarm_env.evaluation.board import runs_on
    from swarm_env.evaluation.harness import episode_batches, policy_config, resolve_policy
    from swarm_env.evaluation.suites import SUITES, get_suite

    picked: dict[tuple, tuple[str, EnvConfig]] = {}
    for suite in SUITES:
        for sc, _ in get_suite(suite).entries():
            for label, cfg in sc.configs():
                key = _features(sc, cfg)
                if key not in picked or cfg.n_slots > picked[key][1].n_slots:
                    picked[key] = (f"{sc.id}/{label}", cfg)
    assert {k[0] for k in picked} == {1, 2} and max(c.n_slots for _, c in picked.values()) >= 10000
    for where, cfg in picked.values():
        assert runs_on("ppo", cfg), where
        pol = resolve_policy("ppo", policy_config("ppo", cfg))  # what the board's `builds` tries: no ValueError
        ((episode, seeds),) = list(episode_batches(policy_config("ppo", cfg), [0]))
        core = make_core(episode, batch_size=1)
        core.reset(seed=seeds)
        for t in range(3):
            rows = core.observe().reshape(episode.n_slots, -1)
            act, _ = pol.predict(rows, episode_start=np.full(len(rows), t == 0))
            assert act.shape == (episode.n_slots, 1) and np.all(np.abs(act) <= 1.0), where
            core.step(act.reshape(1, episode.n_slots))


TARGET_SEEDS = list(range(100))
CRASH = {"n_robots": 12, "theta_rad": 2 * math.pi / 3, "crash_rate_hz": 0.05, "min_live_robots": 6}


@pytest.mark.expensive
@pytest.mark.parametrize("n", [10, 20])
def test_target_random_starts_success_and_time_to_goal(n):
    """The v0 targets on random starts, met by the rule-switching policy; the rule-choice ``ppo`` meets the success
    targets (Algorithm 2's and the midpoint rule's success rate) and misses the time target, as its first rule does
    (docs/training.md: ``python -m swarm_env.train.targets``)."""
    cfg = EnvConfig(n_robots=n)
    ours = evaluate(swarm_env.make_policy("ppo_switching", cfg), cfg, TARGET_SEEDS)
    alg2 = evaluate(scripted("alg2", cfg), cfg, TARGET_SEEDS)
    mid = evaluate(scripted("midpoint", cfg), cfg, TARGET_SEEDS)
    assert ours["success_rate"] >= alg2["success_rate"]
    assert ours["success_rate"] >= mid["success_rate"]
    assert ours["time_to_goal_median_all_s"] <= mid["time_to_goal_median_all_s"]
    shipped = evaluate(swarm_env.make_policy("ppo", cfg), cfg, TARGET_SEEDS)
    assert shipped["success_rate"] >= alg2["success_rate"]
    assert shipped["success_rate"] >= mid["success_rate"]


@pytest.mark.expensive
@pytest.mark.parametrize("name", ["ppo", "ppo_switching"])
def test_target_crash_failures_safe_rate(name):
    cfg = EnvConfig(**CRASH)
    ours = evaluate(swarm_env.make_policy(name, cfg), cfg, TARGET_SEEDS)
    alg2 = evaluate(scripted("alg2", cfg), cfg, TARGET_SEEDS)
    assert ours["safe_rate"] >= alg2["safe_rate"]


@pytest.mark.expensive
@pytest.mark.parametrize("name", ["ppo", "ppo_switching"])
@pytest.mark.parametrize("n", [39, 100])
def test_target_larger_groups_without_retraining(n, name):
    cfg = EnvConfig(n_robots=n, robot_radius_m=0.02)
    ours = evaluate(swarm_env.make_policy(name, cfg), cfg, TARGET_SEEDS)
    mid = evaluate(scripted("midpoint", cfg), cfg, TARGET_SEEDS)
    assert ours["success_rate"] >= mid["success_rate"]


def test_gap_norm_makes_the_policy_blind_to_the_size_of_the_neighbourhood():
    import torch
    from gymnasium import spaces

    from swarm_env.agents.checkpoint import architecture, architecture_of, sb3_policy
    from swarm_env.task import layout_for

    cfg = EnvConfig(n_robots=9)
    layout = layout_for(cfg)
    core = Core(cfg, batch_size=2)
    core.reset(seed=3)
    obs = torch.as_tensor(core.observe().reshape(18, -1))
    small = obs.clone()
    small[:, layout.gaps] *= 0.01  # the same shape of neighbourhood, a hundred times smaller (a ring of ~900)
    obs_space = spaces.Box(-2.0, 2.0, (layout.dim,), np.float32)
    act_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    means = {}
    for norm in (False, True):
        desc = architecture_of({"policy": architecture("symmetric", "16,16", -1.0, 8.0, norm)})
        assert desc["gap_norm"] is norm
        cls, kwargs = sb3_policy(desc)
        torch.manual_seed(0)
        pol = cls(obs_space, act_space, lambda _: 0.0, **kwargs)
        with torch.no_grad():
            means[norm] = (pol._mean(obs).numpy(), pol._mean(small).numpy(), pol._mean(torch.zeros(1, layout.dim)))
            np.testing.assert_allclose(pol._mean(pol.mirror(obs)).numpy(), -means[norm][0], atol=1e-6)  # still odd
        assert np.all(np.isfinite(means[norm][2].numpy()))  # an idle row (all zeros) does not divide by zero
    np.testing.assert_allclose(means[True][0], means[True][1], atol=1e-5)
    assert not np.allclose(means[False][0], means[False][1], atol=1e-3)
    with pytest.raises(ValueError, match="gap_norm"):
        architecture_of({"policy": {**architecture("mlp", "16", 0.0, 1.0), "gap_norm": True}})


def test_the_v1_checkpoint_is_small_trained_on_train_splits_only_and_loads():
    from swarm_env.agents.learned import CHECKPOINT_DIR
    from swarm_env.evaluation.scenarios import track_scenarios

    path = CHECKPOINT_DIR / "ppo_v1.zip"
    assert path.stat().st_size < 10 * 2**20
    meta = read_metadata(path)
    assert meta["policy"]["gap_norm"] is True
    assert meta["command"].split()[:5] == ["python", "-m", "swarm_env.train.ppo", "--config",
                                           "agents/checkpoints/ppo_v1.toml"]
    # no test-split configuration (n, delta, body, faults, noise) was trained on
    test_cfgs = [c.to_dict() for s in track_scenarios(1, "test") for _, c in s.configs()]
    keys = ("n_robots", "delta_rad", "body", "body_aspect", "body_seed", "crash_rate_hz", "sensor_noise_rad")
    for g in meta["curriculum"]:
        c = EnvConfig.from_kwargs({**meta["config"], **{k: v for k, v in g.items()
                                                       if k not in ("envs", "teacher")}}).to_dict()
        for t in test_cfgs:
            assert any(c[k] != t[k] for k in keys), (g, t)
    cfg = EnvConfig(n_robots=30, delta_rad=0.01)
    pol = LearnedPolicy(cfg, checkpoint=path)
    core = Core(cfg, batch_size=1)
    core.reset(seed=0)
    a, _ = pol.predict(core.observe().reshape(30, -1))
    assert a.shape == (30, 1) and np.all(np.abs(a) <= 1)
