"""The memory policy (agents.memory) and its oracle teacher (train.dagger): one encoding for every layout, a window
of the robot's own past, a mirror-equivariant head whose stop is an exact 0, the sidecar round trip, the teacher
replanning once the student leaves its plan, and a training run that the same seed reproduces."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from gymnasium import spaces  # noqa: E402

from swarm_env import task  # noqa: E402
from swarm_env.agents.checkpoint import architecture, check_metadata, make_metadata, save_checkpoint  # noqa: E402
from swarm_env.agents.memory import (  # noqa: E402
    MemoryEncoder,
    MemoryInputs,
    MemoryLayout,
    StopOrMovePolicy,
    validate_memory,
)
from swarm_env.config import EnvConfig  # noqa: E402
from swarm_env.core import make_core  # noqa: E402
from tests.train_runs import tiny_memory_template, trained_twice_alike  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")

SPEC = validate_memory({"max_hops": 2, "history": 2, "stride": 3, "features": ["reach", "tolerance"]})


def rollout_rows(config: EnvConfig, ticks: int, seed: int = 0, batch: int = 2) -> list[np.ndarray]:
    """Observation rows (B * N, dim) of ``ticks`` ticks of a core driven by the midpoint rule."""
    from swarm_env.baselines.paper import MidpointPolicy

    core = make_core(config, batch_size=batch)
    core.reset(seed=list(range(seed, seed + batch)))
    pol = MidpointPolicy(config)
    out = []
    for _ in range(ticks):
        obs = core.observe()
        out.append(obs.reshape(-1, obs.shape[-1]).copy())
        act, _ = pol.predict(out[-1])
        core.step(np.asarray(act).reshape(core.B, core.N))
    return out


def mirrored(rows: np.ndarray, config: EnvConfig) -> np.ndarray:
    perm, sign = task.layout_for(config).mirror()
    return rows[:, perm] * sign


def test_padded_one_hop_rows_hold_the_observation_at_the_inner_hops_and_mask_the_rest():
    cfg = EnvConfig(n_robots=8, k_hops=1)
    rows = rollout_rows(cfg, 1)[0]
    enc = MemoryEncoder(SPEC, cfg)
    out = enc.encode(rows, np.ones(len(rows), bool))
    lay, raw = MemoryLayout(SPEC), task.layout_for(cfg)
    gaps = out[:, lay.padded.gaps]
    mean = rows[:, raw.gaps].mean(1, keepdims=True)
    # hops -2 and +2 (the outermost gaps) are padding, the inner four are the observed gaps over their mean
    np.testing.assert_allclose(gaps[:, 1:5], rows[:, raw.gaps] / mean, rtol=1e-6)
    assert np.all(gaps[:, [0, 5]] == 0)
    np.testing.assert_array_equal(out[0, lay.gap_mask], [0, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(out[0, lay.speed_mask], [0, 1, 1, 1, 0])
    np.testing.assert_allclose(out[:, lay.padded.speeds][:, 1:4], rows[:, raw.speeds])
    assert np.all(out[:, lay.padded.plans] == rows[:, raw.plans])
    # a two-hop layout fills every column and masks nothing
    cfg2 = EnvConfig(n_robots=8, k_hops=2)
    out2 = MemoryEncoder(SPEC, cfg2).encode(rollout_rows(cfg2, 1)[0])
    assert np.all(out2[0, lay.gap_mask] == 1) and np.all(out2[0, lay.speed_mask] == 1)
    # without speed messages the speed columns are zeros and masked out
    out3 = MemoryEncoder(SPEC, cfg, speeds=False).encode(rows)
    assert np.all(out3[:, lay.padded.speeds] == 0) and np.all(out3[:, lay.speed_mask] == 0)


def test_the_window_holds_the_frames_of_stride_and_twice_stride_ticks_ago():
    cfg = EnvConfig(n_robots=6, k_hops=2)
    seq = rollout_rows(cfg, 12)
    enc = MemoryEncoder(SPEC, cfg)
    lay = MemoryLayout(SPEC)
    outs = [enc.encode(r, np.ones(len(r), bool) if t == 0 else None) for t, r in enumerate(seq)]
    for t in (7, 11):
        now = seq[t]
        mean = now[:, task.layout_for(cfg).gaps].mean(1)
        for h in (1, 2):
            s = lay.history.start + (h - 1) * lay.frame
            past = seq[t - 3 * h]
            np.testing.assert_allclose(outs[t][:, s: s + lay.n_gaps], past[:, :6] / mean[:, None], rtol=1e-5)
            np.testing.assert_allclose(outs[t][:, s + lay.n_gaps: s + lay.frame], past[:, 6:11], rtol=1e-6)
    # before the window has filled, the missing frames are the first one of the episode
    s = lay.history.start + lay.frame
    mean = seq[4][:, :6].mean(1)
    np.testing.assert_allclose(outs[4][:, s: s + 6], seq[0][:, :6] / mean[:, None], rtol=1e-5)
    # a restart forgets the window
    again = enc.encode(seq[0], np.ones(len(seq[0]), bool))
    np.testing.assert_allclose(again, outs[0], rtol=1e-6)


def test_the_held_command_is_the_one_sent_at_the_last_planning_tick():
    cfg = EnvConfig(n_robots=6)
    seq = rollout_rows(cfg, 8)
    enc = MemoryEncoder(SPEC, cfg)
    lay = MemoryLayout(SPEC)
    held = np.zeros(len(seq[0]), np.float32)
    for t, r in enumerate(seq):
        out = enc.encode(r, np.ones(len(r), bool) if t == 0 else None)
        np.testing.assert_allclose(out[:, lay.held], np.where(task.idle_rows(r), 0.0, held))
        cmd = np.full(len(r), 0.01 * (t + 1), np.float32)
        enc.record(cmd)
        held = np.where(r[:, task.layout_for(cfg).plans] > 0.5, cmd, held)


def test_the_encoding_and_the_policy_are_mirror_equivariant():
    cfg = EnvConfig(n_robots=7, k_hops=1)
    seq = rollout_rows(cfg, 9, seed=3)
    a, b = MemoryEncoder(SPEC, cfg), MemoryEncoder(SPEC, cfg)
    perm, sign = MemoryLayout(SPEC).mirror()
    for t, r in enumerate(seq):
        start = np.ones(len(r), bool) if t == 0 else None
        x, y = a.encode(r, start), b.encode(mirrored(r, cfg), start)
        a.record(np.full(len(r), 0.3, np.float32))
        b.record(np.full(len(r), -0.3, np.float32))
        np.testing.assert_allclose(y, x[:, perm] * sign, atol=1e-6)
    net = policy_net()
    with torch.no_grad():
        sa, ma = net.stop_and_mean(torch.as_tensor(x))
        sb, mb = net.stop_and_mean(torch.as_tensor(y))
    # the mirrored state stops alike and sends the negated command
    np.testing.assert_allclose(sb.numpy(), sa.numpy(), atol=1e-5)
    np.testing.assert_allclose(mb.numpy(), -ma.numpy(), atol=1e-5)
    assert np.abs(ma.numpy()).max() > 1e-3


def policy_net(seed: int = 0) -> StopOrMovePolicy:
    torch.manual_seed(seed)
    net = StopOrMovePolicy(spaces.Box(-np.inf, np.inf, (MemoryLayout(SPEC).dim,)), spaces.Box(-1, 1, (1,)),
                           lambda _: 1e-3, memory=SPEC, net_arch=[16], log_std_init=-1.0)
    with torch.no_grad():
        for p in net.parameters():
            p.normal_(0, 0.5)
    return net


def test_the_head_stops_exactly_and_its_likelihood_has_a_point_mass_at_the_stop():
    net = policy_net(1)
    cfg = EnvConfig(n_robots=8)
    x = torch.as_tensor(MemoryEncoder(SPEC, cfg).encode(rollout_rows(cfg, 1)[0]))
    with torch.no_grad():
        stop, mean = net.stop_and_mean(x)
        det = net._predict(x, deterministic=True).reshape(-1)
        # deterministic: exactly 0 where the stop logit is positive, the mean elsewhere
        assert torch.all(det[stop > 0] == 0.0) and torch.all(det[stop <= 0] == mean[stop <= 0])
        assert (stop > 0).any() and (stop <= 0).any()
        torch.manual_seed(0)
        draws = torch.stack([net._predict(x, deterministic=False).reshape(-1) for _ in range(400)])
        freq = (draws == 0.0).float().mean(0)
        np.testing.assert_allclose(freq.numpy(), torch.sigmoid(stop).numpy(), atol=0.08)
        zero = torch.zeros(len(x), 1)
        _, logp0, _ = net.evaluate_actions(x, zero)
        np.testing.assert_allclose(logp0.numpy(), torch.nn.functional.logsigmoid(stop).numpy(), rtol=1e-5)
        a = torch.full((len(x), 1), 0.3)
        _, logp, _ = net.evaluate_actions(x, a)
        std = float(net.log_std.exp())
        want = (torch.nn.functional.logsigmoid(-stop) - 0.5 * ((0.3 - mean) / std) ** 2 - np.log(std)
                - 0.5 * np.log(2 * np.pi))
        np.testing.assert_allclose(logp.numpy(), want.numpy(), rtol=1e-5)


def test_a_training_env_sends_the_chosen_level_exactly_and_a_stop_is_a_stop():
    from swarm_env.train.vec_env import SwarmVecEnv

    venv = SwarmVecEnv([EnvConfig(n_robots=6, k_hops=1), EnvConfig(n_robots=5, k_hops=2)], [2, 1], stagger=False,
                       memory=SPEC)
    assert venv.action_space == spaces.Box(-1.0, 1.0, (1,), np.float32)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (17, MemoryLayout(SPEC).dim)
    plans = [obs[venv.offsets[g] : venv.offsets[g + 1], MemoryLayout(SPEC).padded.plans].reshape(c.B, c.N) > 0.5
             for g, c in enumerate(venv.cores)]
    act = np.zeros((venv.num_envs, 1), np.float32)
    act[0] = 0.37
    venv.step(act)
    core = venv.cores[0]
    want = 0.37 * core.tau_radps
    if plans[0][0, 0]:
        assert core.cmd_radps[0, 0] == pytest.approx(want, rel=1e-6)
    stopped = plans[0] & (np.arange(core.N)[None, :] != 0) | (plans[0] & (np.arange(core.B)[:, None] == 1))
    assert np.all(core.cmd_radps[stopped] == 0.0)  # exactly 0, not a crawl


def test_the_rest_reward_is_paid_exactly_when_the_ring_is_in_g_with_every_robot_at_rest():
    from swarm_env.train.vec_env import SwarmVecEnv

    cfg = EnvConfig(n_robots=4, delta_rad=0.3, reward_var=0.0, reward_unsafe=0.0, reward_goal=0.0, reward_local=0.0)
    venv = SwarmVecEnv([cfg], [1], stagger=False, memory=SPEC, rest_reward=0.7)
    venv.seed(0)
    venv.reset()
    core = venv.cores[0]
    angles = np.array([[0.0, np.pi / 2, np.pi, 3 * np.pi / 2]])
    core.reset(seed=[0], options={"angles": angles})
    _, r, _, _ = venv.step(np.zeros((4, 1), np.float32))
    assert core.metrics.goal[0] and np.all(core.speed_radps == 0.0) and np.all(core.cmd_radps == 0.0)
    np.testing.assert_allclose(r, 0.7)
    _, r, _, _ = venv.step(np.ones((4, 1), np.float32))  # everyone drives at full speed: not at rest
    moving = np.any(core.speed_radps != 0.0)
    assert moving and np.all(r == 0.0)


def test_the_teacher_replans_only_the_environments_whose_sent_commands_left_its_plan():
    from swarm_env.snapshot import StateSource
    from swarm_env.train.dagger import TeacherOracle

    cfg = EnvConfig(n_robots=6, period_ticks=1)
    core = make_core(cfg, batch_size=3)
    core.reset(seed=[0, 1, 2])
    t = TeacherOracle(cfg)
    src = StateSource(core)
    t.observe_state(src.snapshot(core))
    cmd = t.label(core.observe().reshape(18, -1)).copy()
    sent = cmd.copy()
    sent[6] += 0.2  # env 1, robot 0 leaves the plan; env 2 is off by less than the tolerance
    sent[12] += 0.01
    t.sent(sent)
    assert t.planned_tick.tolist()[1] == -1 and t.planned_tick[0] >= 0 and t.planned_tick[2] >= 0
    # the oracle plans with slack inside G: its targets are inside G(delta), not on its boundary
    assert t.snapshot.config.delta_rad == pytest.approx(0.5 * cfg.delta_rad)


def test_a_checkpoint_acts_on_one_and_two_hop_layouts_and_refuses_wider_ones(tmp_path):
    from stable_baselines3 import PPO

    from swarm_env.agents.learned import LearnedPolicy
    from swarm_env.train.vec_env import SwarmVecEnv

    venv = SwarmVecEnv([EnvConfig(n_robots=6, k_hops=1)], [1], memory=SPEC)
    arch = architecture("memory", "16", 0.0, 1.0, memory=SPEC)
    from swarm_env.agents.checkpoint import sb3_policy

    cls, kwargs = sb3_policy(arch)
    model = PPO(cls, venv, policy_kwargs=kwargs, n_steps=8, batch_size=48, seed=0, device="cpu")
    with torch.no_grad():
        for p in model.policy.parameters():
            p.normal_(0, 0.3)
    meta = make_metadata(EnvConfig(n_robots=6, k_hops=1), training_steps=0,
                         train_args={"policy": "memory", "net_arch": "16", "memory": SPEC})
    path = save_checkpoint(model, tmp_path / "m.zip", meta)
    for k in (1, 2):
        cfg = EnvConfig(n_robots=6, k_hops=k)
        pol = LearnedPolicy(cfg, checkpoint=path)
        ref = MemoryInputs(model.policy, cfg)
        for t, rows in enumerate(rollout_rows(cfg, 6)):
            start = np.full(len(rows), t == 0)
            got, _ = pol.predict(rows, episode_start=start)
            want, _ = ref.predict(rows, episode_start=start)
            np.testing.assert_array_equal(got.reshape(-1), want.reshape(-1))
            assert got.dtype == np.float32 and got.shape == (len(rows), 1)
    with pytest.raises(ValueError, match="max_hops"):
        check_metadata(json.loads(path.with_suffix(".json").read_text()), EnvConfig(n_robots=8, k_hops=3))
    with pytest.raises(ValueError, match="action_type"):
        LearnedPolicy(EnvConfig(n_robots=6, action_type="discrete"), checkpoint=path)


TINY = tiny_memory_template(total_steps=3000, distill_ticks=12, episode_s=3.0, teacher="oracle")


def test_the_same_seed_trains_the_same_memory_policy_and_another_seed_does_not(tmp_path):
    da = trained_twice_alike(tmp_path, TINY)
    assert len(da) == 2 and da[0]["rows"] > 0 and da[1]["rows"] > da[0]["rows"]


def test_the_switching_row_is_the_v2_policy_and_its_checkpoint_is_hashed_by_the_board():
    """``ppo_switching`` loads the rule-switching checkpoint trained on the v2 train splits, beside the shipped
    ``ppo`` (the rule-choice policy with memory), and a board hashes the file each of them loads."""
    import swarm_env
    from swarm_env.evaluation.board import _policy_provenance

    cfg = EnvConfig(n_robots=10)
    a, b = swarm_env.make_policy("ppo_switching", cfg), swarm_env.make_policy("ppo", cfg)
    assert a.checkpoint.name == "ppo_switching.zip" and b.checkpoint.name == "ppo.zip"
    assert a.metadata["policy"]["class"] == "switching" and b.metadata["policy"]["class"] == "memory"
    assert a.metadata["eval"] and all(name in {"precision", "scale", "resilience", "realism", "bodies"}
                                      for name in a.metadata["eval"])
    for pol, name in ((a, "ppo_switching"), (b, "ppo")):
        code = _policy_provenance(name)["code"]
        assert code["checkpoint_sha256"] == hashlib.sha256(pol.checkpoint.read_bytes()).hexdigest()


def test_the_registered_memory_policy_acts_on_one_and_two_hop_layouts():
    import swarm_env

    for k in (1, 2):
        cfg = EnvConfig(n_robots=9, k_hops=k)
        pol = swarm_env.make_policy("ppo_memory", cfg)
        rows = rollout_rows(cfg, 1)[0]
        act, _ = pol.predict(rows, episode_start=np.ones(len(rows), bool))
        assert act.shape == (len(rows), 1) and np.all(np.abs(act) <= 1)


def test_with_power_two_the_env_sends_the_signed_square_of_the_action_and_a_stop_stays_exact():
    from swarm_env.agents.memory import from_command, to_command
    from swarm_env.train.vec_env import SwarmVecEnv

    a = np.array([-1.0, -0.5, 0.0, 0.1, 0.7], np.float32)
    np.testing.assert_allclose(to_command(a, 2), [-1.0, -0.25, 0.0, 0.01, 0.49], rtol=1e-6)
    np.testing.assert_allclose(from_command(to_command(a, 2), 2), a, rtol=1e-6)
    assert to_command(np.float32(0.0), 2) == 0.0 and np.all(to_command(-a, 2) == -to_command(a, 2))
    spec = validate_memory({**SPEC, "power": 2})
    venv = SwarmVecEnv([EnvConfig(n_robots=5, period_ticks=1)], [1], stagger=False, memory=spec)
    venv.seed(0)
    venv.reset()
    act = np.array([[0.5], [0.0], [-0.3], [0.2], [1.0]], np.float32)
    venv.step(act)
    core = venv.cores[0]
    np.testing.assert_allclose(core.cmd_radps[0], [0.25 * core.tau_radps, 0.0, -0.09 * core.tau_radps,
                                                   0.04 * core.tau_radps, core.tau_radps], rtol=1e-5)
    assert core.cmd_radps[0, 1] == 0.0


def test_with_a_sensing_range_the_masks_are_the_robots_seen_flags_and_unseen_gaps_are_zeros():
    import math

    cfg = EnvConfig(n_robots=10, k_hops=2, sensing_range_rad=1.2 * 2 * math.pi / 10)
    lay = task.layout_for(cfg)
    assert lay.sensing
    rows = rollout_rows(cfg, 1, seed=5)[0]
    enc = MemoryEncoder(SPEC, cfg)
    out = enc.encode(rows)
    live = ~task.idle_rows(rows, lay)
    seen = rows[:, lay.seen] > 0.5
    assert (~seen[live]).any() and seen[live].any()  # the range hides some gaps, not all
    m = MemoryLayout(SPEC)
    np.testing.assert_array_equal(out[live][:, m.gap_mask], seen[live].astype(np.float32))
    assert np.all(out[live][:, m.padded.gaps][~seen[live]] == 0.0)
    # a neighbour's speed is masked with the gap whose far end it is; the robot's own speed is always seen
    sp = out[live][:, m.speed_mask]
    np.testing.assert_array_equal(sp[:, 3:], seen[live][:, 3:5])
    np.testing.assert_array_equal(sp[:, :2], seen[live][:, 1:3])
    assert np.all(sp[:, 2] == 1.0)
    # the mirror still holds with per-row masks
    perm, sign = m.mirror()
    mirrored_out = MemoryEncoder(SPEC, cfg).encode(mirrored(rows, cfg))
    np.testing.assert_allclose(mirrored_out, out[:, perm] * sign, atol=1e-6)
