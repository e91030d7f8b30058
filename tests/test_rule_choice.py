"""The rule-choice policy (agents.rule_choice) and its DAgger (train.dagger.distill_choice): a bank of adaptive and
consensus rules run beside the network, an untrained policy that is its first rule exactly on one- and two-hop
layouts, mirror symmetry, the env sending the chosen rule's command, set-valued labels, and a retrain that the same
seed reproduces."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from swarm_env import task  # noqa: E402
from swarm_env.agents.memory import MemoryEncoder, MemoryInputs, MemoryLayout, validate_memory  # noqa: E402
from swarm_env.agents.rule_choice import RuleBank, rule_from_registry, validate_rules  # noqa: E402
from swarm_env.baselines.adaptive import AdaptiveHeavyBall  # noqa: E402
from swarm_env.config import EnvConfig  # noqa: E402
from swarm_env.core import make_core  # noqa: E402
from tests.train_runs import tiny_memory_template, trained_twice_alike  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")

WIDE = EnvConfig(n_robots=8, k_hops=2)
RULES = [rule_from_registry(n, WIDE) for n in ("adaptive_heavyball", "stop", "faultaware")]
SPEC = validate_memory({"max_hops": 2, "history": 2, "stride": 3, "features": ["reach", "tolerance"],
                        "rules": RULES})


def model_for(config: EnvConfig, seed: int = 0):
    from stable_baselines3 import PPO

    from swarm_env.agents.checkpoint import architecture, sb3_policy
    from swarm_env.train.vec_env import SwarmVecEnv

    venv = SwarmVecEnv([config], [1], memory=SPEC)
    cls, kwargs = sb3_policy(architecture("memory", "16", 0.0, 1.0, memory=SPEC))
    return PPO(cls, venv, policy_kwargs=kwargs, n_steps=8, batch_size=48, seed=seed, device="cpu"), venv


def test_rules_from_the_registry_carry_their_parameters_and_bad_ones_are_refused():
    hb = rule_from_registry("adaptive_heavyball[deadband=0.03,gain=1.5]", WIDE)
    assert hb["rule"] == "adaptive_heavyball" and hb["params"]["deadband"] == 0.03 and hb["params"]["gain"] == 1.5
    assert hb["params"]["window"] == 3  # the registered window for two hops
    fa = rule_from_registry("faultaware", WIDE)
    assert fa["rule"] == "consensus" and fa["params"]["skip_stuck"] is True
    # a registered rule built on an adaptive one: its kind and tuned parameters, overrides on top
    from swarm_env.baselines.adaptive import tuned_rule

    for track in ("hidden", "bias"):
        tuned = tuned_rule(WIDE, track).params
        r = rule_from_registry(f"adaptive_tuned_{track}", WIDE)
        assert r["rule"] == tuned.RULE and r["params"] == tuned.to_dict()
        assert rule_from_registry(f"adaptive_tuned_{track}[gain=0.5]", WIDE)["params"] == {**tuned.to_dict(),
                                                                                            "gain": 0.5}
    bank = RuleBank(validate_rules([rule_from_registry("adaptive_tuned_bias", WIDE), RULES[1]]), WIDE)
    assert type(bank.policies[0]) is type(tuned_rule(WIDE, "bias"))
    for bad in ("midpoint_typo", "adaptive_heavyball[deadband]", "adaptive_heavyball[colour=1]", "hold"):
        with pytest.raises(ValueError):
            rule_from_registry(bad, WIDE)
    with pytest.raises(ValueError, match="twice"):
        validate_rules([RULES[0], RULES[0]])
    with pytest.raises(ValueError, match="stop rule takes no parameters"):
        validate_rules([{"name": "stop", "rule": "stop", "params": {"gain": 1}}])


@pytest.mark.parametrize("k_hops", [1, 2])
def test_the_untrained_policy_sends_its_first_rule_exactly_on_one_and_two_hop_layouts(k_hops):
    """The last layer starts at zero with a bias on rule 0: every command the untrained policy sends, on every tick
    of an episode, is the registered adaptive heavy-ball rule's, bit for bit (with the rule's window cut to the
    layout: a bank built for two hops runs on one)."""
    cfg = EnvConfig(n_robots=9, k_hops=k_hops, period_ticks=2, period_max_ticks=5)
    model, _ = model_for(cfg)
    pol, ref = MemoryInputs(model.policy, cfg), AdaptiveHeavyBall(cfg)
    a, b = make_core(cfg, batch_size=3), make_core(cfg, batch_size=3)
    a.reset(seed=[0, 1, 2])
    b.reset(seed=[0, 1, 2])
    moved = 0.0
    for t in range(120):
        ra, rb = a.observe().reshape(27, -1), b.observe().reshape(27, -1)
        start = np.full(27, t == 0)
        got, _ = pol.predict(ra, episode_start=start, deterministic=True)
        want, _ = ref.predict(rb, episode_start=start)
        np.testing.assert_array_equal(got.reshape(-1), np.asarray(want, np.float32).reshape(-1))
        moved += float(np.abs(want).sum())
        a.step(got.reshape(3, 9))
        b.step(np.asarray(want).reshape(3, 9))
    np.testing.assert_array_equal(a.angle_rad, b.angle_rad)
    assert moved > 1.0


def test_the_rules_commands_are_odd_under_the_mirror_and_the_choice_is_even():
    cfg = EnvConfig(n_robots=7, k_hops=1)
    core = make_core(cfg, batch_size=2)
    core.reset(seed=[3, 4])
    rows = core.observe().reshape(14, -1)
    perm, sign = task.layout_for(cfg).mirror()
    a, b = MemoryEncoder(SPEC, cfg), MemoryEncoder(SPEC, cfg)
    start = np.ones(14, bool)
    x, y = a.encode(rows, start), b.encode(rows[:, perm] * sign, start)
    lay = MemoryLayout(SPEC)
    mp, ms = lay.mirror()
    np.testing.assert_allclose(y, x[:, mp] * ms, atol=1e-6)
    assert np.abs(x[:, lay.rules]).max() > 1e-3  # the rules move: the test sees their sign
    np.testing.assert_allclose(y[:, lay.rules], -x[:, lay.rules], atol=1e-6)
    model, _ = model_for(cfg)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.normal_(0, 0.5)
        la, lb = model.policy.logits(torch.as_tensor(x)), model.policy.logits(torch.as_tensor(y))
    np.testing.assert_allclose(lb.numpy(), la.numpy(), atol=1e-5)


def test_a_bank_tick_on_selected_rows_leaves_the_other_rows_state_alone():
    cfg = EnvConfig(n_robots=6, k_hops=2)
    core = make_core(cfg, batch_size=2)
    core.reset(seed=[0, 1])
    full, part = RuleBank(RULES, cfg), RuleBank(RULES, cfg)
    sel = np.repeat([False, True], 6)
    for t in range(15):
        rows = core.observe().reshape(12, -1)
        start = np.full(12, t == 0)
        want = full.commands(rows, start)
        got = part.commands(rows, start) if t < 5 else part.commands(rows, start, select=sel)
        if t >= 5:  # the selected rows run their rules as before; the others are zero and keep their state
            np.testing.assert_array_equal(got[sel], want[sel])
            assert not got[~sel].any()
        core.step(np.zeros((2, 6)))
    # the unselected rows' state is the one of tick 4
    ref = RuleBank(RULES, cfg)
    core.reset(seed=[0, 1])
    for t in range(5):
        ref.commands(core.observe().reshape(12, -1), np.full(12, t == 0))
        core.step(np.zeros((2, 6)))
    for p_ref, p_part in zip(ref.policies, part.policies, strict=True):
        if p_ref is not None and hasattr(p_ref, "state"):
            np.testing.assert_array_equal(p_ref.state.ideal_gap_rad[:6], p_part.state.ideal_gap_rad[:6])


def test_a_training_env_sends_the_chosen_rules_command_exactly():
    from swarm_env.agents.rule_choice import chosen

    cfg = EnvConfig(n_robots=6, k_hops=1)
    _, venv = model_for(cfg)
    obs = venv.reset()
    assert venv.action_space.n == 3
    pick = np.array([0, 1, 2, 0, 1, 2])
    want = chosen(obs, pick, venv.rules)
    assert (want[pick == 1] == 0).all() and np.abs(want[pick == 0]).max() > 0
    venv.step(pick)
    sent = venv.cores[0].cmd_radps.reshape(-1)
    np.testing.assert_allclose(sent, want * cfg.tau_radps, rtol=1e-6)
    assert (sent[pick == 1] == 0.0).all()  # the stop is an exact 0


def test_distillation_counts_every_rule_that_sends_the_labels_command():
    """Where the heavy-ball rule stops in its dead band, it and the stop rule send the same 0: the set-valued label
    makes both right, so a student that keeps the rule there has no loss to pay."""
    from swarm_env.train.dagger import choice_teachers

    assert choice_teachers(["goal_stop:adaptive_heavyball", "faultaware"], [r["name"] for r in RULES]) == \
        [(0, 1), (2, 2)]
    with pytest.raises(ValueError, match="taught by one of its rules"):
        choice_teachers(["oracle"], [r["name"] for r in RULES])


TINY = tiny_memory_template(total_steps=2000, distill_ticks=40, episode_s=4.0,
                            teacher="goal_stop:adaptive_heavyball", memory_rules="adaptive_heavyball;stop;faultaware")


@pytest.mark.expensive
def test_the_same_seed_trains_the_same_rule_choice_policy_and_another_seed_does_not(tmp_path):
    da = trained_twice_alike(tmp_path, TINY)
    assert len(da) == 2 and da[1]["rows"] > da[0]["rows"] > 0


def test_the_stop_margin_keeps_a_resting_robot_at_rest_and_leaves_a_moving_one_alone():
    """``decide`` adds the margin for a robot at rest (holding 0 at speed 0) to the stop logit only: a resting robot
    whose logits lean slightly towards moving stays stopped, a moving robot with the same logits moves."""
    cfg = EnvConfig(n_robots=6, k_hops=2)
    model, venv = model_for(cfg)
    net = model.policy
    obs = torch.as_tensor(venv.reset())
    lay = MemoryLayout(SPEC)
    rest, moving = obs[0].clone(), obs[0].clone()
    rest[lay.held] = 0.0
    rest[lay.padded.speeds.start + 2] = 0.0
    moving[lay.held] = 0.4
    rows = torch.stack([rest, moving])
    with torch.no_grad():
        net.action_net.bias[:] = torch.tensor([1.0, 0.5, -5.0])  # rule 0 a little more likely than the stop
        assert net.decide(rows).tolist() == [0, 0]
        net.stop_margin = (0.0, 1.0)
        assert net.decide(rows).tolist() == [1, 0]
        net.stop_margin = (1.0, 0.0)
        assert net.decide(rows).tolist() == [0, 1]
        assert net._predict(rows, deterministic=True).tolist() == [0, 1]
    with pytest.raises(ValueError, match="stop_margin"):
        validate_memory({**SPEC, "stop_margin": [0.0]})


GATED = validate_memory({**SPEC, "features": ["reach", "tolerance", "ideal"], "stop_gate": {"estimate": 1.0}})


def gated_model(config: EnvConfig, spec=GATED):
    from stable_baselines3 import PPO

    from swarm_env.agents.checkpoint import architecture, sb3_policy
    from swarm_env.train.vec_env import SwarmVecEnv

    venv = SwarmVecEnv([config], [1], memory=spec)
    cls, kwargs = sb3_policy(architecture("memory", "16", 0.0, 1.0, memory=spec))
    return PPO(cls, venv, policy_kwargs=kwargs, n_steps=8, batch_size=48, seed=0, device="cpu"), venv


def test_the_stop_gate_forbids_the_stop_beside_a_gap_beyond_the_estimate_plus_the_tolerance():
    """With ``stop_gate`` g a robot may stop only where it sees both of its own gaps and neither exceeds its
    ideal-gap estimate by more than g times delta: the stop gets probability 0 (in the deterministic choice, in
    the sampled one and in PPO's log-probabilities) beside a wider gap, on either side (the gate is even under the
    mirror), and the logits elsewhere are the ungated policy's."""
    cfg = EnvConfig(n_robots=6, k_hops=2)
    model, venv = gated_model(cfg)
    net = model.policy
    lay = MemoryLayout(GATED)
    tol = lay.features.start + GATED["features"].index("tolerance")
    base = torch.as_tensor(venv.reset())[0].clone()
    base[lay.padded.gaps] = 1.0
    base[lay.gap_mask] = 1.0
    base[lay.estimate] = 1.0
    base[tol] = 0.2
    inside, behind, ahead, unseen = (base.clone() for _ in range(4))
    inside[lay.padded.own_gap_ahead] = 1.19  # within 1.0 + 1.0 x 0.2
    behind[lay.padded.own_gap_behind] = 1.21
    ahead[lay.padded.own_gap_ahead] = 1.21
    unseen[lay.gap_mask.start + lay.padded.own_gap_behind] = 0.0
    far = base.clone()
    far[0] = 3.0  # a gap two hops away is not the robot's own: the gate does not read it
    rows = torch.stack([inside, behind, ahead, unseen, far])
    with torch.no_grad():
        net.action_net.bias[:] = torch.tensor([0.0, 5.0, -5.0])  # the network wants the stop everywhere
        assert net.stop_allowed(rows).tolist() == [True, False, False, False, True]
        assert net.decide(rows).tolist() == [1, 0, 0, 0, 1]
        probs = net.get_distribution(rows).distribution.probs
        assert (probs[[1, 2, 3], 1] == 0).all() and (probs[[0, 4], 1] > 0.9).all()
        _, logp, _ = net.evaluate_actions(rows, torch.tensor([1, 1, 1, 1, 1]))
        assert (logp[[1, 2, 3]] < -1000).all() and (logp[[0, 4]] > -0.1).all()
        for _ in range(20):
            assert (net._predict(rows[1:4], deterministic=False) != 1).all()
        net.stop_gate = {"estimate": 1.1}  # a wider gate lets the robots of the 1.21 gaps stop
        assert net.stop_allowed(rows).tolist() == [True, True, True, False, True]
        # the ideal gap of the robot count as the reference: a ring stretched evenly, every gap 1.0, and the
        # count's ideal gap 0.85, is not allowed to stop with a share of 0.5 (0.85 + 0.1) and is with 1 (0.85 + 0.2)
        ideal = lay.features.start + GATED["features"].index("ideal")
        rows[:, ideal] = 0.85
        net.stop_gate = {"ideal": 0.5}
        assert net.stop_allowed(rows).tolist() == [False, False, False, False, False]
        net.stop_gate = {"ideal": 1.0, "estimate": 1.0}
        assert net.stop_allowed(rows).tolist() == [False, False, False, False, True]
        rows[:, ideal] = 1.0
        assert net.stop_allowed(rows).tolist() == [True, False, False, False, True]
        ungated, _ = gated_model(cfg, validate_memory({**GATED, "stop_gate": None}))
        ungated.policy.load_state_dict(net.state_dict())
        net.stop_gate = {}
        torch.testing.assert_close(net.logits(rows), ungated.policy.logits(rows))


def test_a_stop_gate_needs_the_tolerance_a_stop_and_an_adaptive_rule():
    from swarm_env.agents.memory import parse_stop_gate

    for bad in ({**SPEC, "stop_gate": {"estimate": -0.5}}, {**SPEC, "stop_gate": {"estimate": True}},
                {**SPEC, "stop_gate": 1.0}, {**SPEC, "stop_gate": {}}, {**SPEC, "stop_gate": {"median": 1.0}},
                {**SPEC, "features": ["reach"], "stop_gate": {"estimate": 1.0}},
                {**SPEC, "stop_gate": {"ideal": 0.5}},  # without the feature 'ideal'
                {**SPEC, "rules": [RULES[1], RULES[2]], "stop_gate": {"estimate": 1.0}},
                {**SPEC, "rules": [RULES[0], RULES[2]], "stop_gate": {"estimate": 1.0}},
                {"max_hops": 2, "features": ["tolerance"], "stop_gate": {"estimate": 1.0}}):
        with pytest.raises(ValueError, match="stop_gate"):
            validate_memory(bad)
    assert "stop_gate" not in SPEC and GATED["stop_gate"] == {"estimate": 1.0}
    assert parse_stop_gate("estimate=1, ideal=0.5") == {"estimate": 1.0, "ideal": 0.5} and parse_stop_gate("") == {}
    for bad in ("estimate", "estimate=x", "estimate=1,estimate=2"):
        with pytest.raises(ValueError, match="reference=share"):
            parse_stop_gate(bad)


def test_distillation_never_labels_a_stop_that_the_gate_forbids():
    """The DAgger teacher labels the stop where the ring is in G; with a stop gate it labels the group's rule
    instead on the rows where the gate forbids the stop, so no label asks for a choice of probability 0. A gate of 0
    forbids most stops (a robot's own gaps are rarely both at most its estimate); a gate of 10 almost none. Labels
    that ignored the gate would give both the same share of stops."""
    from swarm_env.train.dagger import distill_choice

    cfg = EnvConfig(n_robots=6, k_hops=2, delta_rad=0.3)
    shares = []
    for gate in (0.0, 10.0):
        model, venv = gated_model(cfg, validate_memory({**SPEC, "stop_gate": {"estimate": gate}}))
        out = distill_choice(model.policy, venv, ["goal_stop:adaptive_heavyball"], rounds=1, ticks=60, epochs=1,
                             lr=1e-3, batch_size=256, seed=0, set_labels=False, log=lambda _: None)
        shares.append(out[0]["label_shares"][1])
        assert np.isfinite(out[0]["loss_after"])
    assert shares[1] > 0.15 and shares[0] < 0.5 * shares[1]


def test_the_rules_hold_the_command_sent_so_a_stop_does_not_shorten_their_measured_period():
    """A robot held at rest by the stop rule replans every tick; the heavy-ball rule beside it must not take those
    ticks for its planning period (it would then divide its offset by one tick and send full speed on its next
    turn). Without ``RuleBank.record`` its measured period falls from 4 ticks to 1."""
    cfg = EnvConfig(n_robots=8, k_hops=2, period_ticks=4)
    core = make_core(cfg, batch_size=2)
    core.reset(seed=[5, 6])
    enc = MemoryEncoder(SPEC, cfg)
    lay = enc.out
    for t in range(40):
        rows = enc.encode(core.observe().reshape(16, -1), np.full(16, t == 0))
        pick = 0 if t < 20 else 1  # the heavy-ball rule, then the stop
        sent = rows[:, lay.rules.start + pick].astype(np.float32)
        enc.record(sent)
        core.step(sent.reshape(2, 8))
        if t == 19:
            assert (enc.bank.policies[0].state.period_ticks == 4).all()
    assert (core.cmd_radps == 0).all()
    assert (enc.bank.policies[0].state.period_ticks == 4).all()


def test_the_shipped_policy_acts_on_every_v3_layout_and_sends_only_its_rules_commands():
    """``ppo`` loads the shipped checkpoint on the one- and two-hop layouts of the v3 tracks (a sensing range,
    lost messages, adversaries), sends on every tick one of its three rules' commands (or 0), and refuses three
    hops with what to do."""
    import swarm_env
    from swarm_env.evaluation.scenarios import track_scenarios

    for track in ("sparse", "adversarial", "resilience"):
        sc = track_scenarios(3, "train", track)[0]
        cfg = EnvConfig.from_kwargs({**sc.base, **{k: v for k, v in sc.variants[0][1].items() if k != "draw"}})
        pol = swarm_env.make_policy("ppo", cfg)
        core = make_core(cfg, batch_size=2)
        core.reset(seed=[0, 1])
        for t in range(30):
            rows = core.observe().reshape(2 * cfg.n_slots, -1)
            act, _ = pol.predict(rows, episode_start=np.full(len(rows), t == 0))
            net_in = pol.inputs.encoder.last
            cmds = net_in[:, pol.inputs.encoder.out.rules]
            sent = act.reshape(-1)
            assert np.all(np.any(np.abs(cmds - sent[:, None]) <= 1e-7, axis=1) | (sent == 0))
            core.step(sent.reshape(2, cfg.n_slots))
    with pytest.raises(ValueError, match="max_hops"):
        swarm_env.make_policy("ppo", EnvConfig(n_robots=8, k_hops=3))


def test_the_feature_envelope_moves_a_config_beyond_the_trained_ones_to_the_nearest_and_leaves_the_rest_alone():
    """``feature_envelope`` records each feature's ratio to ``ideal`` over the configs trained on; the network's
    input of a config inside that range is the observed row bit for bit (so the same training gives the same
    weights), and a config whose robots reach further in one period than any trained one reads as the furthest
    trained reach. The stop gate still reads the observed row."""
    from swarm_env.agents.memory import feature_envelope, validate_feature_envelope

    feats = ["reach", "tolerance", "ideal"]
    trained = [EnvConfig(n_robots=6, k_hops=2, max_speed_mps=0.1), EnvConfig(n_robots=8, k_hops=2, period_ticks=8)]
    env = feature_envelope(trained, feats)
    assert set(env) == {"reach", "tolerance"} and all(lo < hi for lo, hi in env.values())
    spec = validate_memory({**GATED, "features": feats, "feature_envelope": env})
    model, venv = gated_model(trained[1], spec)
    net = model.policy
    lay = MemoryLayout(spec)
    reach = lay.features.start + feats.index("reach")
    ideal = lay.features.start + feats.index("ideal")
    rows = torch.as_tensor(venv.reset())
    live = rows[:, ideal] > 0
    assert torch.equal(net.within_envelope(rows), rows)  # the longest trained reach
    far = rows.clone()
    far[:, reach] *= 3.0  # three times as far as any trained config: clamped to the trained maximum
    far[:, lay.padded.own_gap_ahead] = 5.0  # and a gap the gate forbids the stop beside
    seen = net.within_envelope(far)
    torch.testing.assert_close(seen[live, reach], rows[live, reach], rtol=1e-4, atol=0)
    assert torch.equal(seen[:, :reach], far[:, :reach]) and torch.equal(seen[:, reach + 1:], far[:, reach + 1:])
    assert not net.stop_allowed(far)[live].any()
    with torch.no_grad():
        torch.manual_seed(0)
        net.action_net.weight.normal_()  # the untrained last layer is zero: the logits would not read the input
        torch.testing.assert_close(net.logits(far), net.logits(seen))
        net.set_feature_envelope(None)
        assert "feature_envelope" not in net.memory and torch.equal(net.within_envelope(far), far)
        assert not torch.allclose(net.logits(far), net.logits(seen))
        net.set_feature_envelope(env)
        assert net.memory["feature_envelope"] == env
    for bad in ({"reach": [0.5, 0.1]}, {"ideal": [0.1, 0.5]}, {"speed": [0.1, 0.2]}, {"reach": [0.1]}, {},
                {"reach": [0.1, float("inf")]}):
        with pytest.raises(ValueError, match="feature_envelope"):
            validate_feature_envelope(bad, feats, "test")
    with pytest.raises(ValueError, match="ideal"):
        validate_memory({**SPEC, "feature_envelope": {"reach": [0.1, 0.5]}})
    with pytest.raises(ValueError, match="need rules"):
        validate_memory({"max_hops": 2, "features": feats, "feature_envelope": {"reach": [0.1, 0.5]}})


def test_training_records_the_envelope_of_its_own_curriculum_and_refuses_it_without_rules():
    """``--feature-envelope`` measures the envelope on the curriculum's configs as the policy side reads them (a
    drawn config by its nominal values), the same envelope a checkpoint's metadata gives back."""
    from swarm_env.agents.memory import feature_envelope
    from swarm_env.train.ppo import curriculum_views, memory_spec, parse_args, training_envelope, training_groups

    args = parse_args(["--config", "agents/checkpoints/ppo.toml", "--feature-envelope"])
    spec = memory_spec(args)
    base, curriculum = training_groups(args.env, args.curriculum)
    views = curriculum_views(base, curriculum)
    assert spec["feature_envelope"] == feature_envelope(views, spec["features"])
    assert spec["feature_envelope"] == training_envelope({"config": base.to_dict(), "curriculum": curriculum},
                                                         spec["features"])
    # the fastest trained robots (33 of them, 9 ticks a period, 0.35 m/s) set the largest reach
    fastest = EnvConfig(n_robots=33, period_ticks=9, max_speed_mps=0.35, delta_rad=0.055)
    top = feature_envelope([fastest], spec["features"])["reach"][1]
    assert spec["feature_envelope"]["reach"][1] == pytest.approx(top)
    assert "feature_envelope" not in memory_spec(parse_args(["--config", "agents/checkpoints/ppo_nogate.toml"]))
    # the shipped policy carries its curriculum's envelope: the robots of a config that reach further in one period
    # than any trained one read as the furthest trained, and a trained config's rows pass unchanged
    import swarm_env
    from swarm_env.agents.residual import feature_values

    shipped = swarm_env.make_policy("ppo", fastest).policy
    assert shipped.memory["feature_envelope"] == spec["feature_envelope"]
    feats = spec["features"]
    cols = slice(shipped.features_start, shipped.features_start + len(feats))
    for cfg, clamped in ((fastest, False), (EnvConfig(n_robots=46, period_ticks=12, max_speed_mps=0.46), True)):
        row = torch.zeros(1, shipped.observation_space.shape[0])
        row[0, cols] = torch.as_tensor(feature_values(cfg, feats), dtype=torch.float32)
        seen = shipped.within_envelope(row)
        assert bool((seen != row).any()) is clamped
        if clamped:
            reach = feats.index("reach")
            ideal = feats.index("ideal")
            assert float(seen[0, cols][reach] / seen[0, cols][ideal]) == pytest.approx(top, rel=1e-5)
    for argv in (["--feature-envelope"], ["--feature-envelope", "--policy", "memory"]):
        with pytest.raises(ValueError, match="feature-envelope"):
            memory_spec(parse_args(argv))
