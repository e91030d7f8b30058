"""Scripted rules as inputs of a learned policy (agents.experts): the bank is each rule run on its own, the gated
mixture stays mirror-equivariant, the sidecar is validated and round-trips through training and the safe loader,
the training env appends the same commands across auto-resets, and distillation is seeded and fits its teacher."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from gymnasium import spaces  # noqa: E402

import swarm_env  # noqa: E402
from swarm_env import task  # noqa: E402
from swarm_env.agents.checkpoint import (  # noqa: E402
    architecture,
    architecture_of,
    param_count,
    sb3_policy,
)
from swarm_env.agents.experts import MAX_EXPERTS, ExpertBank, append_experts, expert_from_registry  # noqa: E402
from swarm_env.agents.residual import FeaturedPolicy, append_features, feature_values  # noqa: E402
from swarm_env.agents.symmetric import mirror_index  # noqa: E402
from swarm_env.baselines.consensus import ConsensusParams, ConsensusPolicy  # noqa: E402
from swarm_env.config import EnvConfig, as_config  # noqa: E402
from swarm_env.core import Core  # noqa: E402
from tests.checkpoint_files import write_checkpoint  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")

PLAIN = {"n_robots": 10}
# the realism track's kind of config: sensor noise, lost messages, bounded acceleration, jittered periods
REALISM = {"n_robots": 12, "sensor_noise_rad": 0.005, "message_loss_prob": 0.1, "max_accel_radps2": 0.2,
           "period_ticks": 3, "period_max_ticks": 8, "delta_rad": 0.05}
FAULTY = {"n_robots": 12, "n_spare": 3, "stuck_rate_hz": 0.3, "crash_rate_hz": 0.1, "min_live_robots": 6}
# stateful rules (filtered gaps, measured period, fault alarm) and a plain one
NAMES = ["tuned_realism", "filtered", "faultaware", "midpoint"]


def experts_for(cfg: EnvConfig, names=NAMES) -> list[dict]:
    return [expert_from_registry(n, cfg) for n in names]


def reference_rules(cfg: EnvConfig, names=NAMES) -> list[ConsensusPolicy]:
    """Each rule on its own: the registry's policy (the consensus rule with every idea off for 'midpoint')."""
    out = [ConsensusPolicy(cfg) if n == "midpoint" else swarm_env.make_policy(n, cfg) for n in names]
    assert all(isinstance(p, ConsensusPolicy) for p in out)
    return out


def network(experts, features=(), arch="16,16", seed=0, k_hops=2):
    desc = architecture_of({"policy": architecture("symmetric", arch, -1.0, 1.0, True, list(features), None,
                                                   experts)})
    cls, kwargs = sb3_policy(desc)
    torch.manual_seed(seed)
    dim = task.ObsLayout(k_hops, 1, False, 1.0).local_dim + len(features) + len(experts)
    return cls(spaces.Box(-np.inf, np.inf, (dim,), np.float32), spaces.Box(-1, 1, (1,), np.float32),
               lambda _: 0.0, **kwargs)


def perturb(pol, scale=0.3, seed=1):
    torch.manual_seed(seed)
    with torch.no_grad():
        for p in pol.parameters():
            p.add_(scale * torch.randn_like(p))


def mean_of(pol, x):
    with torch.no_grad():
        return pol._mean(torch.as_tensor(x, dtype=torch.float32)).numpy().ravel()


def gate_of(pol, x):
    with torch.no_grad():
        both = pol._both(torch.as_tensor(x, dtype=torch.float32))
        return pol.gate(pol.mlp_extractor.forward_actor(pol.extract_features(both))).numpy()


def network_inputs(cfg: EnvConfig, experts, features=(), ticks=12, batch=3, seed=1):
    """Input rows (observation, features, the bank's commands) after ``ticks`` ticks driven by the first rule."""
    lay = task.layout_for(cfg)
    bank = ExpertBank(experts, cfg)
    vals = feature_values(cfg, list(features))
    core = Core(cfg, batch_size=batch)
    core.reset(seed=seed)
    for t in range(ticks + 1):
        x = append_experts(append_features(core.observe().reshape(-1, lay.dim), vals, lay), bank,
                           np.full(batch * cfg.n_slots, t == 0))
        core.step(x[:, -len(experts)].reshape(batch, -1))
    return x


# ---------------------------------------------------------------------------------------------- the bank
@pytest.mark.parametrize("kw", [PLAIN, REALISM, FAULTY])
def test_the_bank_gives_each_rules_own_commands_episode_starts_included(kw):
    cfg = EnvConfig(**kw)
    lay, n, b = task.layout_for(cfg), cfg.n_slots, 3
    bank = ExpertBank(experts_for(cfg), cfg)
    refs = reference_rules(cfg)
    core = Core(cfg, batch_size=b)
    core.reset(seed=4)
    spread = 0.0
    for t in range(30):
        start = np.full(b * n, t == 0)
        if t == 15:  # a new episode in environment 1 only: its rules restart, the others' keep their state
            core.reset(env_ids=[1])
            start[n : 2 * n] = True
        obs = core.observe().reshape(-1, lay.dim)
        got = bank.commands(obs, start)
        want = np.stack([r.predict(obs, episode_start=start)[0].ravel() for r in refs], axis=1)
        assert got.shape == (b * n, len(NAMES)) and got.dtype == np.float32
        np.testing.assert_allclose(got, want, atol=1e-6, err_msg=f"tick {t}")
        spread = max(spread, float(np.ptp(got, axis=1).max()))
        core.step(got[:, 0].reshape(b, n))
    assert spread > 0.05, "the rules disagree somewhere, so a mixed-up column would show"


def test_select_ticks_the_selected_rows_and_leaves_the_others_state_alone():
    cfg = EnvConfig(**REALISM)
    lay, n = task.layout_for(cfg), cfg.n_slots
    experts = experts_for(cfg)
    sel = np.zeros(3 * n, dtype=bool)
    sel[:n] = sel[2 * n :] = True  # environments 0 and 2
    whole, chosen, others = ExpertBank(experts, cfg), ExpertBank(experts, cfg), ExpertBank(experts, cfg)
    with pytest.raises(ValueError, match="select"):
        ExpertBank(experts, cfg).commands(np.zeros((3 * n, lay.dim), np.float32), select=sel)
    core = Core(cfg, batch_size=3)
    core.reset(seed=6)
    obs = core.observe().reshape(-1, lay.dim)
    first = whole.commands(obs, True)
    np.testing.assert_array_equal(first[sel], chosen.commands(obs[sel], True))
    np.testing.assert_array_equal(first[~sel], others.commands(obs[~sel], True))
    frozen = [{k: v[~sel].copy() for k, v in vars(st).items()} for st in whole.states]
    acts = first[:, 0]
    for t in range(1, 25):
        core.step(acts.reshape(3, n))
        obs = core.observe().reshape(-1, lay.dim)
        start = np.zeros(3 * n, dtype=bool)
        if t == 12:
            core.reset(env_ids=[0])
            obs = core.observe().reshape(-1, lay.dim)
            start[:n] = True
        got = whole.commands(obs, start, select=sel)
        np.testing.assert_array_equal(got[sel], chosen.commands(obs[sel], start[sel]), err_msg=f"tick {t}")
        assert np.all(got[~sel] == 0.0)
        acts = np.where(sel, got[:, 1], 0.2)
    for st, before in zip(whole.states, frozen, strict=True):
        for k, v in before.items():
            np.testing.assert_array_equal(getattr(st, k)[~sel], v, err_msg=k)
    # the other rows pick up where they were: as a bank that saw only their first tick and this one
    core.step(acts.reshape(3, n))
    obs = core.observe().reshape(-1, lay.dim)
    got = whole.commands(obs)
    np.testing.assert_array_equal(got[~sel], others.commands(obs[~sel]))
    np.testing.assert_array_equal(got[sel], chosen.commands(obs[sel]))


def test_a_bank_refuses_discrete_actions_and_a_window_the_observation_cannot_see():
    cfg = EnvConfig(n_robots=8, k_hops=1)
    with pytest.raises(ValueError, match="continuous"):
        ExpertBank(experts_for(cfg, ["midpoint"]), EnvConfig(n_robots=8, action_type="discrete"))
    wide = expert_from_registry("window", EnvConfig(k_hops=3))  # window 4 hops: k_hops = 1 sees 2
    with pytest.raises(ValueError, match="window"):
        ExpertBank([wide], cfg)
    with pytest.raises(ValueError, match="not a consensus rule"):
        expert_from_registry("hold", cfg)


# ---------------------------------------------------------------------------------------------- the network
def test_the_untrained_mixture_is_the_uniform_mean_of_the_clipped_commands():
    cfg = EnvConfig(**REALISM)
    feats = ["reach", "tolerance"]
    experts = experts_for(cfg)
    x = network_inputs(cfg, experts, feats)
    k = len(experts)
    x[:, -k:] *= 1.8  # some commands beyond the action range, which the mixture clips
    assert np.any(np.abs(x[:, -k:]) > 1.0) and np.any((np.abs(x[:, -k:]) < 0.9) & (x[:, -k:] != 0))
    pol = network(experts, feats)
    np.testing.assert_allclose(mean_of(pol, x), np.clip(x[:, -k:], -1, 1).mean(axis=1), atol=1e-6)
    np.testing.assert_allclose(gate_of(pol, x), 1.0 / k, atol=1e-7)


def test_a_trained_mixture_is_odd_in_the_mirror_and_its_gate_even():
    cfg = EnvConfig(**FAULTY)
    feats = ["reach"]
    experts = experts_for(cfg)
    k = len(experts)
    pol = network(experts, feats)
    perturb(pol)  # as if trained: every parameter, the gate's too
    assert pol.gate_net.weight.abs().sum() > 0
    x = network_inputs(cfg, experts, feats)
    # the mirror built here: the observation's own, features unchanged, the rules' commands negated
    perm, sign = mirror_index(cfg.k_hops)
    local = len(perm)
    perm = np.concatenate([perm, np.arange(local, x.shape[1])])
    sign = np.concatenate([sign, np.ones(len(feats)), -np.ones(k)]).astype(np.float32)
    mx = x[:, perm] * sign
    a, am = mean_of(pol, x), mean_of(pol, mx)
    np.testing.assert_allclose(am, -a, atol=1e-5)
    uniform = np.clip(x[:, -k:], -1, 1).mean(axis=1)
    assert not np.allclose(a, uniform, atol=1e-2), "the gate and the correction move the action"
    w, wm = gate_of(pol, x), gate_of(pol, mx)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-6)
    assert np.all(w >= 0) and w.std(axis=1).max() > 1e-3, "a gate that is not uniform"
    np.testing.assert_allclose(wm, w, atol=1e-6)
    assert np.all(np.isfinite(mean_of(pol, np.zeros((2, x.shape[1]), np.float32))))  # idle rows


@pytest.mark.parametrize("j", range(len(NAMES)))
def test_a_large_gate_bias_selects_that_rules_command(j):
    cfg = EnvConfig(**PLAIN)
    experts = experts_for(cfg)
    x = network_inputs(cfg, experts, ["reach"])
    x[:, -len(experts):] *= 1.5
    pol = network(experts, ["reach"])
    with torch.no_grad():
        pol.gate_net.bias[j] = 40.0
    np.testing.assert_allclose(mean_of(pol, x), np.clip(x[:, -len(experts) + j], -1, 1), atol=1e-6)


# ---------------------------------------------------------------------------------------------- the sidecar
def test_the_sidecar_refuses_bad_experts():
    cfg = EnvConfig()
    experts = experts_for(cfg, ["filtered", "midpoint"])
    ok = architecture("symmetric", "8", -1.0, 1.0, True, "reach", None, experts)
    assert architecture_of({"policy": ok})["experts"] == experts
    p = experts[0]["params"]
    missing = {k: v for k, v in p.items() if k != "gain"}
    many = [{"name": f"rule{i}", "params": p} for i in range(MAX_EXPERTS + 1)]
    bad = [
        ({**ok, "experts": [{"name": "x", "params": {**p, "code": "import os"}}]}, "unknown"),
        ({**ok, "experts": [{"name": "x", "params": missing}]}, "missing"),
        ({**ok, "experts": many}, f"1..{MAX_EXPERTS}"),
        ({**ok, "experts": [experts[0], experts[1], experts[0]]}, "twice"),
        ({**ok, "base": {"rule": "midpoint", "gain": 1.0}}, "no base rule"),
        ({**ok, "class": "mlp", "gap_norm": False, "features": []}, "symmetric"),
        ({**ok, "experts": [{"name": "x", "params": p, "extra": 1}]}, "an expert is"),
        ({**ok, "experts": [{"name": "x", "params": {**p, "gain": -1.0}}]}, "gain"),
        ({**ok, "experts": "filtered"}, "list"),
    ]
    for desc, msg in bad:
        with pytest.raises(ValueError, match=msg):
            architecture_of({"policy": desc})
    assert len(many) - 1 == MAX_EXPERTS
    architecture_of({"policy": {**ok, "experts": many[:-1]}})  # MAX_EXPERTS is allowed


def test_the_parameter_count_includes_the_gate():
    cfg = EnvConfig()
    experts = experts_for(cfg)
    pol = network(experts, ["reach"], arch="16,8")
    desc = architecture_of({"policy": architecture("symmetric", "16,8", -1.0, 1.0, True, ["reach"], None,
                                                   experts)})
    dim = task.layout_for(cfg).dim + 1 + len(experts)
    assert param_count(desc, dim, "continuous") == sum(p.numel() for p in pol.parameters())


def drive(policies, cfg: EnvConfig, ticks=30, seed=3):
    """Each policy's actions on one observation sequence (a Core driven by the first), a new episode in env 1
    half-way."""
    lay, n = task.layout_for(cfg), cfg.n_slots
    core = Core(cfg, batch_size=2)
    core.reset(seed=seed)
    out = [[] for _ in policies]
    for t in range(ticks):
        start = np.full(2 * n, t == 0)
        if t == ticks // 2:
            core.reset(env_ids=[1])
            start[n:] = True
        obs = core.observe().reshape(-1, lay.dim)
        for o, p in zip(out, policies, strict=True):
            o.append(np.asarray(p.predict(obs, episode_start=start)[0]).ravel())
        core.step(out[0][-1].reshape(2, n))
    return [np.stack(o) for o in out]


def test_a_mixture_checkpoint_with_features_round_trips_through_the_safe_loader(tmp_path):
    from swarm_env.agents.learned import LearnedPolicy

    cfg = EnvConfig(**REALISM)
    experts = experts_for(cfg)
    pol = network(experts, ["reach", "tolerance"], arch="8")
    perturb(pol, 0.2)
    train = {"policy": "symmetric", "net_arch": "8", "log_std_init": -1.0, "gap_scale": 1.0, "gap_norm": True,
             "features": "reach,tolerance", "experts": experts}
    path = write_checkpoint(tmp_path / "mix.zip", pol, cfg, train)
    loaded = LearnedPolicy(cfg, checkpoint=path)
    got, want = drive([loaded, FeaturedPolicy(pol, ["reach", "tolerance"], cfg)], cfg)
    np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=1e-6)
    assert np.ptp(got) > 0.1


@pytest.mark.parametrize("policy", ["symmetric", "switching"])
def test_a_checkpoint_trained_with_experts_round_trips(tmp_path, policy):
    """Training with experts (and no features), distillation from a per-group teacher, then the checkpoint: the
    same seed gives the same network, the safe loader acts as the network did in training, and the scenario
    evaluation runs on it."""
    from stable_baselines3 import PPO

    from swarm_env.agents.learned import LearnedPolicy
    from swarm_env.train.evaluate import evaluate_scenario
    from swarm_env.train.ppo import main

    f = tmp_path / "tiny.toml"
    f.write_text(
        'total_steps = 600\nseed = 1\nthreads = 1\nn_steps = 16\nbatch_size = 256\nn_epochs = 1\n'
        f'policy = "{policy}"\ngap_norm = true\nexperts = "tuned_precision,faultaware,midpoint"\n'
        'distill_rounds = 1\ndistill_ticks = 20\nnet_arch = "8"\neval_every_steps = 0\neval_episodes = 1\n'
        "[env]\nepisode_s = 2.0\n"
        '[[curriculum]]\nenvs = 2\nscenario = "precision-train-v2"\nvariant = "n10"\nepisode_s = 2.0\n'
        'teacher = "tuned_precision"\n'
        '[[curriculum]]\nenvs = 1\nn_robots = 6\nteacher = "faultaware"\n'
        '[[eval]]\nname = "tiny"\nn_robots = 4\nepisode_s = 1.0\n'
    )
    runs = []
    for i in range(2):
        assert main(["--config", str(f), "--out", str(tmp_path / f"runs{i}")]) == 0
        (run,) = (tmp_path / f"runs{i}").iterdir()
        runs.append(run)
    a, b = (PPO.load(r / "final.zip", device="cpu").policy.state_dict() for r in runs)
    assert all(torch.equal(a[k], b[k]) for k in a), "the same seed, the same network"
    run = runs[0]
    best = run / "best.zip"
    meta = json.loads((run / "best.json").read_text())
    base = as_config(meta["config"])
    assert meta["policy"]["experts"] == experts_for(base, ["tuned_precision", "faultaware", "midpoint"])
    assert [g["teacher"] for g in meta["curriculum"]] == ["tuned_precision", "faultaware"]
    assert len(meta["distillation"]) == 1
    net = PPO.load(best, device="cpu").policy  # the network as training left it (SB3's own loader)
    head = net.action_net if policy == "switching" else net.gate_net  # the logits over the rules
    assert head.weight.abs().sum() > 0, "distillation and PPO moved the gate"
    assert type(net).__name__ == ("RuleSwitchingPolicy" if policy == "switching" else "SymmetricActorCriticPolicy")
    cfg = EnvConfig(**REALISM)
    got, want = drive([LearnedPolicy(cfg, checkpoint=best), FeaturedPolicy(net, [], cfg)], cfg)
    np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=1e-6)
    res = evaluate_scenario(str(best), "precision-train-v2", episodes=2)
    assert res["episodes"] == 6 and math.isfinite(res["score_iqm"])


# ---------------------------------------------------------------------------------------------- the training env
def test_the_training_env_appends_each_rules_commands_across_auto_resets():
    from swarm_env.train.vec_env import SwarmVecEnv

    names = ["tuned_realism", "filtered", "faultaware"]
    cfgs = [EnvConfig(**{**REALISM, "n_robots": 6, "episode_s": 2.0}), EnvConfig(n_robots=5, episode_s=1.5)]
    sizes = [3, 2]
    experts = experts_for(cfgs[0], names)
    venv = SwarmVecEnv(cfgs, sizes, stagger=True, features=["reach"], experts=experts)
    dim = venv.layout.dim
    assert venv.observation_space.shape == (dim + 1 + len(names),)
    # one rule object per environment: a reference that cannot mix up environments
    refs = [[[ConsensusPolicy(c, params=ConsensusParams.from_dict(e["params"])) for e in experts] for _ in range(b)]
            for c, b in zip(cfgs, sizes, strict=True)]
    reach = [feature_values(c, ["reach"])[0] for c in cfgs]

    def check(rows, g, b, start, what):
        want = np.stack([r.predict(rows[:, :dim], episode_start=np.full(len(rows), start))[0].ravel()
                         for r in refs[g][b]], axis=1)
        np.testing.assert_allclose(rows[:, dim + 1 :], want, atol=1e-6, err_msg=what)
        np.testing.assert_allclose(rows[:, dim], reach[g], rtol=1e-6)

    venv.seed(5)
    obs = first = venv.reset()
    envs = [(g, b, slice(venv.offsets[g] + b * c.n_slots, venv.offsets[g] + (b + 1) * c.n_slots))
            for g, c in enumerate(cfgs) for b in range(sizes[g])]
    for g, b, s in envs:
        check(obs[s], g, b, True, "reset")
    partial = 0
    for t in range(45):
        obs, _, dones, infos = venv.step(np.clip(obs[:, dim + 1], -1, 1).reshape(-1, 1))
        for g in range(len(cfgs)):
            ended = [dones[s].all() for gg, _, s in envs if gg == g]
            partial += any(ended) and not all(ended)
        for g, b, s in envs:
            if dones[s].all():  # an auto-reset: the last tick's rows, then the new episode's first
                term = np.stack([infos[i]["terminal_observation"] for i in range(s.start, s.stop)])
                check(term, g, b, False, f"tick {t}, terminal rows of group {g} env {b}")
                check(obs[s], g, b, True, f"tick {t}, first rows of group {g} env {b}")
            else:
                assert not dones[s].any()
                check(obs[s], g, b, False, f"tick {t}, group {g} env {b}")
    assert partial >= 2, "some environments of a group restarted while the others went on"
    venv.seed(5)  # a reset restarts every rule: the same seed, the same first rows
    np.testing.assert_array_equal(venv.reset(), first)


# ---------------------------------------------------------------------------------------------- distillation
DISTILL_NAMES = ["midpoint", "faultaware", "tuned_precision"]


def distill_setup(teacher_cfg=PLAIN, seed=0):
    from swarm_env.train.vec_env import SwarmVecEnv

    cfg = EnvConfig(**{**teacher_cfg, "episode_s": 4.0})
    experts = experts_for(cfg, DISTILL_NAMES)
    venv = SwarmVecEnv([cfg], [2], stagger=False, features=["reach"], experts=experts)
    return venv, network(experts, ["reach"], arch="16", seed=seed)


def test_distillation_with_the_same_seed_gives_the_same_network():
    from swarm_env.train.distill import distill

    def run(seed):
        venv, pol = distill_setup()
        out = distill(pol, venv, ["faultaware"], rounds=2, ticks=15, epochs=2, lr=3e-3, batch_size=64,
                      seed=seed, log=lambda _: None)
        assert [s["round"] for s in out] == [0, 1] and out[1]["rows"] > out[0]["rows"] > 0
        assert math.isfinite(out[1]["student_mse_on_its_states"])
        return torch.cat([p.detach().ravel() for p in pol.parameters()])

    a, b, c = run(3), run(3), run(4)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


def test_distillation_fits_the_groups_teacher():
    from swarm_env.train.distill import distill

    venv, pol = distill_setup()
    teacher = "midpoint"
    out = distill(pol, venv, [teacher], rounds=2, ticks=60, epochs=4, lr=1e-2, batch_size=64, seed=1,
                  log=lambda _: None)
    # the fit moves the gate to the teacher (its deterministic command: the largest-weight rule's, see _predict)
    assert out[-1]["loss_after"] <= out[0]["loss_before"] and out[-1]["gate_picks_teacher"] > 0.9
    # fresh states, driven by the teacher: the student's mean on planning rows against each column
    lay = venv.layout
    dim = lay.dim + 1
    venv.seed(99)
    obs = venv.reset()
    xs = []
    for _ in range(40):
        keep = (obs[:, lay.plans] > 0.5) & ~task.idle_rows(obs[:, : lay.dim], lay)
        xs.append(obs[keep])
        obs, *_ = venv.step(obs[:, dim + DISTILL_NAMES.index(teacher)].reshape(-1, 1))
    x = np.concatenate(xs)
    assert len(x) > 50
    student = mean_of(pol, x)
    cols = np.clip(x[:, dim:], -1, 1)
    mse = {n: float(np.mean((student - cols[:, j]) ** 2)) for j, n in enumerate(DISTILL_NAMES)}
    uniform = float(np.mean((student - cols.mean(axis=1)) ** 2))
    others = [v for n, v in mse.items() if n != teacher]
    assert mse[teacher] < uniform and mse[teacher] < min(others), (mse, uniform)
    # the teacher's column is not a near-copy of the mixture, so the comparison means something
    assert float(np.mean((cols[:, DISTILL_NAMES.index(teacher)] - cols.mean(axis=1)) ** 2)) > 4 * mse[teacher]


def test_a_teacher_must_be_one_of_the_experts():
    from swarm_env.train.distill import distill, teacher_columns

    venv, pol = distill_setup()
    with pytest.raises(ValueError, match="not one of the experts"):
        distill(pol, venv, ["window"], rounds=1, ticks=2, epochs=1, lr=1e-3, batch_size=64, seed=0)
    with pytest.raises(ValueError, match="one per group"):
        teacher_columns(venv, ["midpoint", "midpoint"], DISTILL_NAMES)
    cols = teacher_columns(venv, ["faultaware"], DISTILL_NAMES)
    assert np.all(cols == venv.layout.dim + 1 + 1)  # after the observation and the reach feature


def test_a_curriculum_teacher_is_not_a_config_field(tmp_path):
    from swarm_env.train.ppo import main, training_groups
    from swarm_env.train.vec_env import SwarmVecEnv

    base, groups = training_groups({}, [{"envs": 1, "n_robots": 6, "teacher": "midpoint"}])
    assert groups[0]["teacher"] == "midpoint"
    with pytest.raises((ValueError, TypeError)):  # what training must not pass on to the config
        SwarmVecEnv.from_groups(base, groups)
    f = tmp_path / "c.toml"
    f.write_text('experts = "midpoint,filtered"\ndistill_rounds = 1\n[[curriculum]]\nenvs = 1\nn_robots = 6\n')
    with pytest.raises(ValueError, match="teacher"):
        main(["--config", str(f), "--out", str(tmp_path / "runs")])


def test_the_sidecar_holds_numbers_not_names():
    """A checkpoint acts the same after the registry's tuned numbers change: the bank runs the sidecar's."""
    cfg = EnvConfig(**REALISM)
    (e,) = experts_for(cfg, ["tuned_realism"])
    changed = {**e, "params": {**e["params"], "gain": e["params"]["gain"] * 0.5}}
    x = network_inputs(cfg, [e])
    lay = task.layout_for(cfg)
    a = ExpertBank([e], cfg).commands(x[:, : lay.dim], True)
    b = ExpertBank([changed], cfg).commands(x[:, : lay.dim], True)
    ref = ConsensusPolicy(cfg, params=ConsensusParams.from_dict(changed["params"]))
    np.testing.assert_allclose(b.ravel(), ref.predict(x[:, : lay.dim], episode_start=True)[0].ravel(), atol=1e-6)
    assert not np.allclose(a, b)


def test_a_switching_env_sends_the_chosen_rules_command():
    """SwarmVecEnv(switch=True) takes a rule index per slot and sends that rule's command of the current
    observation: the same trajectory as a continuous env given that column."""
    from swarm_env.train.vec_env import SwarmVecEnv

    cfg = EnvConfig(**PLAIN)
    experts = experts_for(cfg)
    envs = [SwarmVecEnv([cfg], [3], stagger=False, experts=experts, switch=s) for s in (True, False)]
    obs = []
    for env in envs:
        env.seed(5)
        obs.append(env.reset())
    first = envs[0].layout.dim
    rng = np.random.default_rng(0)
    for _ in range(25):
        np.testing.assert_array_equal(obs[0], obs[1])
        choice = rng.integers(0, len(experts), envs[0].num_envs)
        command = obs[1][np.arange(envs[1].num_envs), first + choice].reshape(-1, 1)
        obs = [envs[0].step(choice)[0], envs[1].step(command)[0]]
    assert envs[0].action_space.n == len(experts)
    with pytest.raises(ValueError, match="chooses among experts"):
        SwarmVecEnv([cfg], [1], switch=True)
