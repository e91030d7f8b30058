"""The training stack: the SB3 VecEnv adapter over the batched core, the masked rollout buffer, seeding,
checkpoints and their metadata, and the training script's arguments."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv  # noqa: E402

from swarm_env.agents.checkpoint import check_metadata, make_metadata, read_metadata, sidecar_path  # noqa: E402
from swarm_env.config import EnvConfig  # noqa: E402
from swarm_env.core import Core  # noqa: E402
from swarm_env.train.evaluate import evaluate  # noqa: E402
from swarm_env.train.vec_env import MaskedRolloutBuffer, SwarmVecEnv  # noqa: E402

SHORT = EnvConfig(n_robots=4, episode_s=1.0)  # 10 ticks
# Our buffer draws minibatches from the rows that matter only, so SB3's advice on batch sizes does not apply.
pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")


def policy_vector(model: PPO) -> np.ndarray:
    return np.concatenate([p.detach().cpu().numpy().ravel() for p in model.policy.parameters()])


def make_ppo(venv: SwarmVecEnv, seed: int | None = 0, n_steps: int = 16, **kwargs) -> PPO:
    return PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=256,
        n_epochs=2,
        normalize_advantage=False,
        rollout_buffer_class=MaskedRolloutBuffer,
        rollout_buffer_kwargs={"plans_index": venv.layout.plans, "seed": seed, **kwargs},
        seed=seed,
        device="cpu",
        verbose=0,
    )


# ---------------------------------------------------------------------------------------------- the adapter
def test_adapter_has_one_slot_per_robot_of_every_group():
    venv = SwarmVecEnv([EnvConfig(n_robots=3), EnvConfig(n_robots=5, body="square")], [2, 4])
    assert isinstance(venv, VecEnv)
    assert venv.num_envs == 2 * 3 + 4 * 5
    assert venv.group_of_slot(0) == (0, 0, 0)
    assert venv.group_of_slot(5) == (0, 1, 2)
    assert venv.group_of_slot(6) == (1, 0, 0)
    assert venv.group_of_slot(25) == (1, 3, 4)
    obs = venv.reset()
    assert obs.shape == (26, 16) and obs.dtype == np.float32
    assert all(venv.observation_space.contains(o) for o in obs)
    # the slots are views of the cores, robot by robot
    np.testing.assert_array_equal(obs[6:26], venv.cores[1].observe().reshape(20, -1))


def test_groups_must_agree_on_what_the_policy_sees():
    with pytest.raises(ValueError, match="k_hops"):
        SwarmVecEnv([EnvConfig(k_hops=2), EnvConfig(k_hops=3)], [1, 1])
    with pytest.raises(ValueError, match="one per config"):
        SwarmVecEnv([EnvConfig()], [1, 2])
    with pytest.raises(ValueError, match="envs"):
        SwarmVecEnv.from_groups(None, [{"n_robots": 3}])


def test_actions_reach_the_right_robots():
    venv = SwarmVecEnv([EnvConfig(n_robots=3, period_ticks=1)], [2], stagger=False)
    venv.reset()
    core = venv.cores[0]
    before = core.angle_rad.copy()
    a = np.zeros((6, 1), dtype=np.float32)
    a[4] = 1.0  # env 1, robot 1: counter-clockwise at tau
    venv.step(a)
    moved = np.abs(core.angle_rad - before) > 1e-12
    assert moved.tolist() == [[False, False, False], [False, True, False]]


def test_auto_reset_at_the_time_limit_with_terminal_observation_and_truncation():
    venv = SwarmVecEnv([SHORT], [3], stagger=False)
    venv.seed(0)
    venv.reset()
    core = venv.cores[0]
    act = np.zeros((12, 1), dtype=np.float32)
    for _ in range(SHORT.max_ticks - 1):
        _, _, dones, infos = venv.step(act)
        assert not dones.any() and not any(infos)
    expected_terminal = None

    # Catch the observation just before the reset happens: step the core copy by hand.
    shadow = Core(SHORT, batch_size=3)
    shadow.reset(seed=[int(s) for s in np.random.SeedSequence([0, 0]).generate_state(3)])
    for _ in range(SHORT.max_ticks):
        shadow.step(np.zeros((3, 4)))
    expected_terminal = shadow.observe().reshape(12, -1)

    obs, rewards, dones, infos = venv.step(act)
    assert dones.all()
    assert all(info["TimeLimit.truncated"] for info in infos)
    term = np.stack([info["terminal_observation"] for info in infos])
    np.testing.assert_array_equal(term, expected_terminal)
    np.testing.assert_array_equal(rewards, shadow.rewards().reshape(-1))
    assert (core.tick == 0).all(), "the env was not reset"
    np.testing.assert_array_equal(obs, core.observe().reshape(12, -1))
    assert not np.array_equal(obs, term)
    assert all(info["episode"]["l"] == SHORT.max_ticks for info in infos)


def test_first_episodes_are_staggered_then_full_length():
    cfg = EnvConfig(n_robots=2, episode_s=2.0)
    venv = SwarmVecEnv([cfg], [16])
    venv.seed(3)
    venv.reset()
    ends = [[] for _ in range(16)]
    for t in range(1, 3 * cfg.max_ticks + 1):
        _, _, dones, _ = venv.step(np.zeros((32, 1), dtype=np.float32))
        for b in range(16):
            if dones[2 * b]:
                ends[b].append(t)
    firsts = {e[0] for e in ends}
    assert len(firsts) > 4, "first episodes should end at different ticks"
    for e in ends:
        assert 1 <= e[0] <= cfg.max_ticks
        assert np.all(np.diff(e) == cfg.max_ticks)


def crash_venv(n_envs: int = 4) -> SwarmVecEnv:
    # robot 1 of every env crashes at 0.35 s (tick 4); the episode lasts 2 s (20 ticks)
    cfg = EnvConfig(n_robots=4, episode_s=2.0, fault_events=((0.35, "crash", 1),))
    return SwarmVecEnv([cfg], [n_envs], stagger=False)


def test_a_crashed_robot_reports_done_once_then_zeros_until_the_reset():
    venv = crash_venv(1)
    venv.seed(0)
    venv.reset()
    act = np.ones((4, 1), dtype=np.float32)
    log = []
    for _ in range(20):
        obs, rewards, dones, infos = venv.step(act)
        log.append((obs.copy(), rewards.copy(), dones.copy(), infos))
    crash_tick = 4 - 1  # the 4th step
    for t, (obs, rewards, dones, infos) in enumerate(log):
        if t < crash_tick:
            assert not dones[1] and np.any(obs[1] != 0)
        elif t == crash_tick:
            assert dones[1] and not dones[[0, 2, 3]].any()
            assert infos[1]["TimeLimit.truncated"] is False, "a crash is a termination, not a time-out"
            np.testing.assert_array_equal(infos[1]["terminal_observation"], 0.0)
            assert rewards[1] == 0.0
            assert infos[1]["episode"]["l"] == crash_tick + 1
        elif t < 19:
            assert not dones[1], "the dead slot must not report a new episode every tick"
            np.testing.assert_array_equal(obs[1], 0.0)
            assert rewards[1] == 0.0
        else:  # time-out: every slot ends; the dead one is not bootstrapped
            assert dones.all()
            assert infos[1]["TimeLimit.truncated"] is False and "episode" not in infos[1]
            assert all(infos[i]["TimeLimit.truncated"] for i in (0, 2, 3))
    assert np.any(log[-1][0][1] != 0), "after the reset the slot holds a live robot again"


def test_a_joining_robot_starts_a_new_episode_in_its_slot():
    cfg = EnvConfig(n_robots=3, n_spare=1, episode_s=2.0, fault_events=((0.3, "join", 3),))
    venv = SwarmVecEnv([cfg], [1], stagger=False)
    venv.reset()
    for t in range(6):
        obs, _, dones, infos = venv.step(np.zeros((4, 1), dtype=np.float32))
        if t < 2:
            assert not dones[3] and not np.any(obs[3])
        elif t == 2:
            assert dones[3] and "episode" not in infos[3] and np.any(obs[3])
        else:
            assert not dones[3] and np.any(obs[3])


# ---------------------------------------------------------------------------------------------- the buffer
def test_dead_slots_contribute_nothing_to_the_loss():
    venv = crash_venv(4)
    model = make_ppo(venv, n_steps=16)
    model.learn(total_timesteps=16 * venv.num_envs)
    buf = model.rollout_buffer
    assert isinstance(buf, MaskedRolloutBuffer)
    # unflattened views of what the rollout held: (n_steps, n_envs)
    live = buf.live
    dead = ~live
    assert dead[:, 1::4].sum() > 0 and dead[:, [0, 2, 3]].sum() == 0 or dead.sum() > 0
    obs = buf.observations.reshape(buf.n_envs, buf.buffer_size, -1).swapaxes(0, 1)  # flattened by get()
    adv = buf.advantages.reshape(buf.n_envs, buf.buffer_size).T
    ret = buf.returns.reshape(buf.n_envs, buf.buffer_size).T
    assert np.all(obs[dead] == 0.0)
    assert np.all(adv[dead] == 0.0) and np.all(ret[dead] == 0.0)
    # and no minibatch ever contains a dead row
    rows = np.concatenate([d.observations.numpy() for d in buf.get(64)])
    assert rows.shape[0] == buf.used.sum()
    assert np.all(np.any(rows != 0.0, axis=1))


def test_dead_rows_cannot_change_the_update():
    """Fill a buffer from the adapter (a robot crashes mid-rollout), then again with garbage in every dead row's
    reward, value, action and log-probability: the minibatches, hence every loss, are identical."""
    import torch

    venv = crash_venv(3)
    n_steps = 12
    rng = np.random.default_rng(0)
    venv.seed(1)
    obs = venv.reset()
    starts = np.ones(venv.num_envs, dtype=np.float32)
    rollout = []
    for _ in range(n_steps):
        act = rng.uniform(-1, 1, (venv.num_envs, 1)).astype(np.float32)
        new_obs, rew, dones, _ = venv.step(act)
        val = rng.normal(size=venv.num_envs).astype(np.float32)
        logp = rng.normal(size=venv.num_envs).astype(np.float32)
        rollout.append((obs, act, rew, starts, val, logp))
        obs, starts = new_obs, dones.astype(np.float32)

    def minibatches(garbage: bool):
        buf = MaskedRolloutBuffer(
            n_steps, venv.observation_space, venv.action_space, n_envs=venv.num_envs, gamma=0.9, gae_lambda=0.8,
            plans_index=venv.layout.plans, keep_idle=0.5, seed=3,
        )
        for o, a, r, e, v, lp in rollout:
            dead = ~np.any(o != 0, axis=1)
            a, r, v, lp = a.copy(), r.copy(), v.copy(), lp.copy()
            if garbage:
                a[dead], r[dead], v[dead], lp[dead] = 0.77, 123.0, -55.0, 9.0
            buf.add(o, a, r, e, torch.as_tensor(v), torch.as_tensor(lp))
        buf.compute_returns_and_advantage(last_values=torch.zeros(venv.num_envs), dones=starts.astype(bool))
        return buf, [b for b in buf.get(16)]

    clean_buf, clean = minibatches(False)
    _, dirty = minibatches(True)
    assert (~clean_buf.live).sum() >= 3 * (n_steps - 4), "robot 1 of each env should be dead for most of the rollout"
    assert len(clean) == len(dirty)
    for a, b in zip(clean, dirty):
        for name in a._fields:
            np.testing.assert_array_equal(getattr(a, name).numpy(), getattr(b, name).numpy(), err_msg=name)


def test_rows_without_planning_get_zero_advantage_and_normalised_others():
    venv = SwarmVecEnv([EnvConfig(n_robots=5, episode_s=2.0)], [8], stagger=False)
    model = make_ppo(venv, n_steps=32)
    model.learn(total_timesteps=32 * venv.num_envs)
    buf = model.rollout_buffer
    adv = buf.advantages.reshape(buf.n_envs, buf.buffer_size).T
    acting, live = buf.acting, buf.live
    assert acting.sum() > 0 and (live & ~acting).sum() > 0
    assert np.all(adv[~acting] == 0.0)
    assert abs(adv[acting].mean()) < 1e-4 and abs(adv[acting].std() - 1.0) < 1e-3


def test_keep_idle_subsamples_the_rows_without_planning():
    venv = SwarmVecEnv([EnvConfig(n_robots=5, episode_s=2.0)], [8], stagger=False)
    model = make_ppo(venv, n_steps=32, keep_idle=0.25)
    model.learn(total_timesteps=32 * venv.num_envs)
    buf = model.rollout_buffer
    idle = buf.live & ~buf.acting
    kept = buf.used & idle
    assert np.all(buf.used[buf.acting])
    assert 0.15 < kept.sum() / idle.sum() < 0.35
    with pytest.raises(ValueError, match="keep_idle"):
        MaskedRolloutBuffer(8, venv.observation_space, venv.action_space, n_envs=2, keep_idle=0.0)


def test_time_outs_are_bootstrapped_by_ppo():
    """SB3 adds gamma * V(terminal observation) to the reward of every slot flagged TimeLimit.truncated."""
    import torch

    venv = SwarmVecEnv([SHORT], [2], stagger=False)
    model = make_ppo(venv, n_steps=SHORT.max_ticks)
    _, callback = model._setup_learn(SHORT.max_ticks * venv.num_envs)
    seen = {}
    step_wait = venv.step_wait

    def spy():
        obs, r, d, infos = step_wait()
        if d.all():
            seen["raw"] = r.copy()
            seen["terminal"] = np.stack([i["terminal_observation"] for i in infos])
        return obs, r, d, infos

    venv.step_wait = spy
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(venv, callback, model.rollout_buffer, n_rollout_steps=SHORT.max_ticks)
    assert "raw" in seen, "the episode should end on the rollout's last step"
    with torch.no_grad():
        v = model.policy.predict_values(torch.as_tensor(seen["terminal"])).numpy().ravel()
    np.testing.assert_allclose(model.rollout_buffer.rewards[-1], seen["raw"] + model.gamma * v, rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------------------------------------- seeding
def test_same_seed_same_run_different_seed_different_run():
    def run(seed: int) -> np.ndarray:
        venv = SwarmVecEnv([EnvConfig(n_robots=4, episode_s=3.0), EnvConfig(n_robots=6, crash_rate_hz=0.5)], [4, 2])
        model = make_ppo(venv, seed=seed, n_steps=16, keep_idle=0.5)
        model.learn(total_timesteps=3 * 16 * venv.num_envs)
        return policy_vector(model)

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_seed_fixes_every_env_start():
    venv = SwarmVecEnv([EnvConfig(n_robots=4), EnvConfig(n_robots=7)], [3, 2])
    venv.seed(11)
    o1 = venv.reset()
    o2 = venv.reset()  # no new seed: generators run on
    venv.seed(11)
    o3 = venv.reset()
    np.testing.assert_array_equal(o1, o3)
    assert not np.array_equal(o1, o2)


# ---------------------------------------------------------------------------------------------- evaluation
def test_evaluate_reads_the_core_statistics():
    class Hold:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros(len(obs), dtype=np.float32), state

    cfg = EnvConfig(n_robots=6, episode_s=2.0)
    m = evaluate(Hold(), cfg, seeds=[0, 1, 2, 3])
    core = Core(cfg, batch_size=4)
    core.reset(seed=[0, 1, 2, 3])
    assert m["success_rate"] == float(np.mean(core.metrics.goal))  # holding: in G from the start or never
    assert m["episodes"] == 4.0
    with pytest.raises(ValueError, match="seed"):
        evaluate(Hold(), cfg, seeds=[])


# ---------------------------------------------------------------------------------------------- checkpoints
def test_checkpoint_round_trip_and_mismatch_error(tmp_path):
    from swarm_env.agents.learned import LearnedPolicy

    cfg = EnvConfig(n_robots=4, episode_s=1.0)
    venv = SwarmVecEnv([cfg], [2])
    model = make_ppo(venv, n_steps=8)
    model.learn(total_timesteps=8 * venv.num_envs)
    path = tmp_path / "ck.zip"
    model.save(path)
    from swarm_env.io import atomic_write_json

    atomic_write_json(sidecar_path(path), make_metadata(cfg, training_steps=model.num_timesteps))
    meta = read_metadata(path)
    assert meta["env_id"] == "swarm_env/StructureForming-v0"
    assert meta["observation"]["obs_dim"] == 16 and meta["action"]["action_type"] == "continuous"
    assert meta["training_steps"] == model.num_timesteps
    json.dumps(meta)

    # the same actions as the trained model, on another n and body (the observation does not depend on them)
    other = EnvConfig(n_robots=9, body="triangle")
    pol = LearnedPolicy(other, checkpoint=path)
    core = Core(other, batch_size=2)
    core.reset(seed=0)
    obs = core.observe().reshape(18, -1)
    want, _ = model.predict(obs, deterministic=True)
    got, _ = pol.predict(obs)
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert got.shape == want.shape == (18, 1)
    assert np.all(got[~np.any(obs != 0, axis=1)] == 0.0)

    with pytest.raises(ValueError, match="k_hops"):
        LearnedPolicy(EnvConfig(k_hops=3), checkpoint=path)
    with pytest.raises(ValueError, match="action_type"):
        LearnedPolicy(EnvConfig(action_type="discrete"), checkpoint=path)
    with pytest.raises(ValueError, match="privileged_obs"):
        LearnedPolicy(EnvConfig(privileged_obs=True), checkpoint=path)
    with pytest.raises(ValueError, match="sidecar"):
        LearnedPolicy(cfg, checkpoint=tmp_path / "nothing.zip")
    bad = dict(meta, env_id="other/Env-v0")
    atomic_write_json(sidecar_path(path), bad)
    with pytest.raises(ValueError, match="other/Env-v0"):
        read_metadata(path)


def test_check_metadata_names_the_field_and_the_fix():
    meta = make_metadata(EnvConfig(k_hops=1), training_steps=0)
    with pytest.raises(ValueError) as err:
        check_metadata(meta, EnvConfig(k_hops=2))
    msg = str(err.value)
    assert "k_hops" in msg and "obs_dim" in msg and "k_hops=1" in msg and "train.ppo" in msg
    check_metadata(meta, EnvConfig(k_hops=1, n_robots=30, body="square"))  # n and body may differ


# ---------------------------------------------------------------------------------------------- the script
def test_arguments_have_help_from_the_field_docstrings(capsys):
    from swarm_env.train.ppo import main

    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "--total-steps" in out and "agent-steps to train for" in out
    assert "--seed" in out and "--out" in out and "--config" in out


def test_config_file_sets_arguments_and_tables(tmp_path):
    from swarm_env.train.ppo import parse_args

    f = tmp_path / "c.toml"
    f.write_text('total_steps = 123\nseed = 4\n[env]\nreward_goal = 2.0\n[[curriculum]]\nenvs = 3\nn_robots = 7\n')
    args = parse_args(["--config", str(f), "--seed", "9"])
    assert args.total_steps == 123 and args.seed == 9
    assert args.env == {"reward_goal": 2.0} and args.curriculum == [{"envs": 3, "n_robots": 7}]
    f.write_text("totl_steps = 1\n")
    with pytest.raises(ValueError, match="totl_steps"):
        parse_args(["--config", str(f)])


def test_training_script_runs_end_to_end(tmp_path):
    from swarm_env.train.ppo import main

    f = tmp_path / "tiny.toml"
    f.write_text(
        "n_steps = 8\nbatch_size = 256\nn_epochs = 1\neval_every_steps = 0\neval_episodes = 2\n"
        "[env]\nepisode_s = 1.0\n[[curriculum]]\nenvs = 4\nn_robots = 4\n"
        '[[eval]]\nname = "tiny"\nn_robots = 4\nepisode_s = 1.0\n'
    )
    assert main(["--config", str(f), "--total-steps", "256", "--out", str(tmp_path / "runs"), "--seed", "2"]) == 0
    (run,) = (tmp_path / "runs").iterdir()
    for name in ("final.zip", "final.json", "best.zip", "best.json", "args.json", "eval.jsonl"):
        assert (run / name).is_file(), name
    meta = json.loads((run / "final.json").read_text())
    assert meta["training_steps"] >= 256 and meta["curriculum"] == [{"envs": 4, "n_robots": 4}]
    assert math.isfinite(meta["eval"]["tiny"]["safe_rate"])
    assert list((run / "tb").glob("events.out.tfevents.*"))


def test_the_learning_rate_schedule_never_goes_negative():
    from swarm_env.train.ppo import linear_schedule

    lr = linear_schedule(0.0015)
    assert lr(1.0) == 0.0015 and lr(0.5) == pytest.approx(0.00075)
    # SB3 calls the schedule with 1 - num_timesteps / total_timesteps, below 0 once the last rollout overshoots
    assert lr(1 - 43_904 / 30_000) == 0.0


def test_curriculum_names_train_split_scenarios_by_id_and_refuses_test_ids():
    from swarm_env.evaluation.scenarios import PAPER, get_scenario
    from swarm_env.train.ppo import resolve_curriculum

    groups = resolve_curriculum([{"envs": 3, "scenario": "precision-train-v1", "episode_s": 5.0},
                                 {"envs": 2, "scenario": "scale-train-v1", "variant": "n100"},
                                 {"envs": 1, "n_robots": 4}])
    prec = get_scenario("precision-train-v1")
    assert [g["n_robots"] for g in groups] == [10, 20, 40, 100, 4]
    for g, (_, cfg) in zip(groups, prec.variants):
        assert g == {"envs": 3, **PAPER, **cfg, "episode_s": 5.0, "path_motion": "euler"}  # the variant's own
        # delta, the override on top, and the motion a v1 scenario pins
    assert groups[3]["delta_rad"] == pytest.approx(0.5 * 2 * math.pi / 100) and groups[4] == {"envs": 1, "n_robots": 4}
    for bad in ("precision-test-v1", "scale-test-v1", "bodies-test"):
        with pytest.raises(ValueError, match="test split"):
            resolve_curriculum([{"envs": 1, "scenario": bad}])
    with pytest.raises(ValueError, match="no variant 'n15'"):
        resolve_curriculum([{"envs": 1, "scenario": "precision-train-v1", "variant": "n15"}])


def test_evaluation_refuses_test_split_scenarios():
    from swarm_env.train.evaluate import eval_configs, evaluate_scenario

    with pytest.raises(ValueError, match="test split"):
        eval_configs([{"name": "x", "scenario": "transport-test-hexagon9-v1"}])
    with pytest.raises(ValueError, match="test split"):
        evaluate_scenario(None, "precision-test-v1")


def test_scenario_score_is_the_boards_score_on_the_scenarios_own_seeds():
    import swarm_env
    from swarm_env.evaluation.harness import plan_tasks, run_tasks
    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.evaluation.scores import episode_score
    from swarm_env.train.evaluate import evaluate_scenario

    sc = get_scenario("precision-train-v1")
    recs = run_tasks(plan_tasks("midpoint", sc, episodes=3), progress=False)
    by = {}
    for r in recs:
        by.setdefault(r["variant"], []).append(episode_score(r, "formation"))
    pol = swarm_env.make_policy("midpoint", sc.configs()[0][1])
    m = evaluate_scenario(pol, "precision-train-v1", episodes=3)
    assert m["episodes"] == 9
    for label, scores in by.items():
        assert m[f"score/{label}"] == pytest.approx(np.mean(scores))
    assert len(set(np.round([m[f"score/{v}"] for v in by], 6))) > 1  # the variants differ: not one seed for all


def test_the_v1_training_config_uses_train_splits_only():
    from pathlib import Path

    from swarm_env.evaluation.scenarios import get_scenario
    from swarm_env.train.ppo import parse_args, resolve_curriculum

    path = Path(__file__).resolve().parents[1] / "agents" / "checkpoints" / "ppo_v1.toml"
    args = parse_args(["--config", str(path)])
    named = [g["scenario"] for g in args.curriculum + args.eval if "scenario" in g]
    assert named and all(get_scenario(s).split == "train" for s in named)
    sizes = {g["n_robots"] for g in resolve_curriculum(args.curriculum)}
    assert {100, 1000, 40} <= sizes  # the scale track's train sizes, the precision track's largest ring
    from swarm_env.evaluation.scenarios import track_scenarios

    assert {e["scenario"] for e in args.eval} == {s.id for s in track_scenarios(1, "train") if s.transport is None}


def test_the_shipped_training_config_uses_v3_train_splits_only_and_teachers_among_its_rules():
    from pathlib import Path

    from swarm_env.evaluation.scenarios import get_scenario, track_scenarios
    from swarm_env.train.ppo import parse_args, resolve_curriculum

    path = Path(__file__).resolve().parents[1] / "agents" / "checkpoints" / "ppo.toml"
    args = parse_args(["--config", str(path)])
    assert args.exp_name == "ppo"
    named = [g["scenario"] for g in args.curriculum + args.eval if "scenario" in g]
    assert named and all(get_scenario(s).split == "train" and s.endswith("-train-v3") for s in named)
    assert {e["scenario"] for e in args.eval} == {s.id for s in track_scenarios(3, "train")}
    # the rule-choice policy with memory, for both layouts; every teacher ends in one of its rules
    rules = {n.strip() for n in args.memory_rules.split(";")}
    assert args.policy == "memory" and args.memory_hops == 2 and {"stop", "adaptive_heavyball"} <= rules
    assert {g.get("k_hops", 2) for g in resolve_curriculum(args.curriculum)} == {1, 2}
    assert args.distill_rounds >= 1 and all(g["teacher"].split(":")[-1] in rules for g in args.curriculum)


def test_the_switching_training_config_uses_v2_train_splits_only_and_teachers_among_its_rules():
    from pathlib import Path

    from swarm_env.evaluation.scenarios import get_scenario, track_scenarios
    from swarm_env.train.ppo import parse_args, resolve_curriculum

    path = Path(__file__).resolve().parents[1] / "agents" / "checkpoints" / "ppo_switching.toml"
    args = parse_args(["--config", str(path)])
    named = [g["scenario"] for g in args.curriculum + args.eval if "scenario" in g]
    assert named and all(get_scenario(s).split == "train" and s.endswith("-train-v2") for s in named)
    assert {e["scenario"] for e in args.eval} == {s.id for s in track_scenarios(2, "train") if s.transport is None}
    assert {100, 1000, 40} <= {g["n_robots"] for g in resolve_curriculum(args.curriculum)}
    experts = {n.strip() for n in args.experts.split(",")}
    assert args.policy == "switching" and args.base is None and "reach" in args.features
    assert args.distill_rounds >= 1 and all(g["teacher"] in experts for g in args.curriculum)


def test_the_targets_check_names_the_policy_it_checks(tmp_path, monkeypatch):
    """``python -m swarm_env.train.targets --policy NAME`` measures that registered policy (its rows carry its name)
    and refuses a name it cannot set against the references."""
    from swarm_env.train import targets

    monkeypatch.setattr(targets, "SCENARIOS", [{"name": "n10", "n_robots": 6, "episode_s": 3.0}])
    monkeypatch.setattr(targets, "TARGETS", [("n10", "safe_rate", "alg2", "ge")])
    out = tmp_path / "t.json"
    status = targets.main(["--policy", "ppo_switching", "--seeds", "2", "--json", str(out)])
    rows = json.loads(out.read_text())["results"]["n10"]
    assert set(rows) == {"ppo_switching", "alg2", "midpoint"} and status in (0, 1)
    assert status == (0 if rows["ppo_switching"]["safe_rate"] >= rows["alg2"]["safe_rate"] else 1)
    for bad in ("midpoint", "no_such_policy"):
        with pytest.raises(SystemExit) as err:
            targets.main(["--policy", bad, "--seeds", "1"])
        assert err.value.code == 2
