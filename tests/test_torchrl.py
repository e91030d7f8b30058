"""TorchRL with the mask of absent robots: check_env_specs, a collector through a crash, a stuck robot and a join,
and a PPO loss step in which the absent robots' rows do not count (TorchRL's MAPPO pattern, with
``loss.loss_mask_key``)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from tensordict.nn import TensorDictModule  # noqa: E402
from tensordict.nn.distributions import NormalParamExtractor  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal  # noqa: E402
from torchrl.objectives import ClipPPOLoss, ValueEstimators  # noqa: E402

from swarm_env.integrations.torchrl import MASK_KEY, torchrl_env  # noqa: E402

N, SLOTS = 4, 5
# robot 1 crashes at 1 s (tick 10), robot 2 gets stuck at 1.5 s, the spare slot 4 joins at 2 s (tick 20)
FAULTS = ((1.0, "crash", 1), (1.5, "stuck", 2), (2.0, "join", 4))


def make_env(**kw):
    return torchrl_env(n_robots=N, n_spare=1, fault_events=FAULTS, max_cycles=40, seed=0, **kw)


def mappo(env):
    """TorchRL's multi-agent PPO tutorial pattern: a shared decentralised actor and a centralised critic."""
    torch.manual_seed(0)
    obs_dim = env.observation_spec["robot", "observation"].shape[-1]
    actor = nn_seq(MultiAgentMLP(obs_dim, 2, n_agents=SLOTS, centralised=False, share_params=True, depth=1,
                                 num_cells=16), NormalParamExtractor())
    policy = ProbabilisticActor(
        TensorDictModule(actor, in_keys=[("robot", "observation")], out_keys=[("robot", "loc"), ("robot", "scale")]),
        spec=env.full_action_spec["robot", "action"], in_keys=[("robot", "loc"), ("robot", "scale")],
        out_keys=[("robot", "action")], distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
    )
    critic = TensorDictModule(
        MultiAgentMLP(obs_dim, 1, n_agents=SLOTS, centralised=True, share_params=True, depth=1, num_cells=16),
        in_keys=[("robot", "observation")], out_keys=[("robot", "state_value")],
    )
    loss = ClipPPOLoss(actor_network=policy, critic_network=critic, entropy_coeff=0.01)
    loss.set_keys(reward=("robot", "reward"), action=("robot", "action"), value=("robot", "state_value"),
                  done=("robot", "done"), terminated=("robot", "terminated"),
                  sample_log_prob=("robot", "action_log_prob"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    return policy, loss


def nn_seq(*mods):
    return torch.nn.Sequential(*mods)


def test_the_mask_follows_crashes_stuck_robots_and_joins_and_the_specs_check():
    env = make_env()
    check_env_specs(env)
    td = env.rollout(40, break_when_any_done=False)
    mask = td[MASK_KEY]
    assert mask.dtype == torch.bool and mask.shape == (40, SLOTS)
    # the root of step t holds the mask of the robots that took its action: live since the previous tick
    assert mask[:10].all(dim=0).tolist() == [True, True, True, True, False]  # spare slot 4 not joined yet
    assert mask[12].tolist() == [True, False, True, True, False]  # robot 1 crashed at tick 10
    assert mask[17].tolist() == [True, False, False, True, False]  # robot 2 stuck at tick 15
    assert mask[22].tolist() == [True, False, False, True, True]  # robot 4 joined at tick 20
    # the mask is the observation's own active flag
    assert torch.equal(mask, td["robot", "observation"][..., -1].bool())
    assert td["next", "done"][-1].item() and not td["next", "done"][:-1].any()


def test_a_collector_and_a_ppo_loss_step_leave_the_absent_robots_out():
    from torchrl.collectors import Collector

    env = make_env()
    policy, loss = mappo(env)
    batch = next(iter(Collector(env, policy, frames_per_batch=40, total_frames=40)))
    assert batch.batch_size == (40,) and batch[MASK_KEY].shape == (40, SLOTS)
    with torch.no_grad():
        loss.value_estimator(batch, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
    absent = ~batch[MASK_KEY]
    assert absent.any() and (~absent).any()

    def losses(td):
        torch.manual_seed(1)  # TanhNormal's entropy is a sampled estimate
        out = loss(td)
        return {k: out[k].item() for k in ("loss_objective", "loss_critic", "loss_entropy")}

    def scrambled(td):
        # change what the absent rows hold (their actions, log-probs, advantages and targets): nothing the live rows
        # see; the centralised critic reads observations, which stay as they are
        td = td.clone()
        for key, value in ((("robot", "action"), 0.9), (("robot", "action_log_prob"), -30.0),
                           ("advantage", 1e3), ("value_target", -1e3)):
            x = td[key]
            m = absent.reshape(absent.shape + (1,) * (x.ndim - absent.ndim)).expand_as(x)
            td[key] = torch.where(m, torch.full_like(x, value), x)
        return td

    loss.loss_mask_key = MASK_KEY
    base = losses(batch)
    assert losses(scrambled(batch)) == pytest.approx(base, rel=1e-6)
    loss.loss_mask_key = None  # without the mask the absent rows' values reach the loss
    unmasked = losses(scrambled(batch))
    assert unmasked["loss_objective"] != pytest.approx(base["loss_objective"], rel=1e-3)
    assert unmasked["loss_critic"] != pytest.approx(base["loss_critic"], rel=1e-3)
    # and one optimiser step on the masked loss runs and moves the parameters
    loss.loss_mask_key = MASK_KEY
    params = [p for p in loss.parameters() if p.requires_grad]
    before = [p.detach().clone() for p in params]
    opt = torch.optim.Adam(params, lr=1e-2)
    out = loss(batch)
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    opt.step()
    assert any(not torch.equal(a, p) for a, p in zip(before, params))


def test_full_infos_are_still_available_and_the_dynamic_roster_is_refused():
    env = make_env(infos="full")
    td = env.rollout(3)
    assert td["next", "robot", "info", "time_to_goal_s"].shape == (3, SLOTS)
    assert td[MASK_KEY].all(dim=0).tolist() == [True, True, True, True, False]
    with pytest.raises(ValueError, match="fixed_roster"):
        torchrl_env(n_robots=4, fixed_roster=False)


# ------------------------------------------------------------------------------------ SwarmTorchEnv (batched)
from swarm_env.integrations.torchrl import SwarmTorchEnv, terminate_departures  # noqa: E402

# crashes, stuck robots and joins at rates that hit every short episode of a small batch
FAULTY = {"n_robots": 5, "n_spare": 3, "crash_rate_hz": 0.4, "stuck_rate_hz": 0.2, "join_rate_hz": 0.6,
          "min_live_robots": 2, "max_cycles": 40}


def drive(env, actions):
    """Step ``env`` with ``actions[t]`` (B, N, 1) through TorchRL's step_and_maybe_reset, as a collector does;
    returns the stacked steps."""
    td = env.reset()
    out = []
    for a in actions:
        td.set(("robot", "action"), torch.as_tensor(a))
        step, td = env.step_and_maybe_reset(td)
        out.append(step.clone())
    return torch.stack(out, dim=1)


def test_batched_env_specs_check_and_reject_bad_arguments():
    check_env_specs(SwarmTorchEnv(batch_size=3, seed=0, **FAULTY))
    check_env_specs(SwarmTorchEnv(batch_size=2, seed=0, return_state=True, action_type="discrete", **FAULTY))
    with pytest.raises(ValueError, match="batch_size"):
        SwarmTorchEnv(batch_size=0)
    with pytest.raises(ValueError, match="n_robot"):
        SwarmTorchEnv(batch_size=2, n_robot=4)
    with pytest.raises(ValueError, match="seed"):
        SwarmTorchEnv(batch_size=2, seed=-1)


def same(step, obs, agents):
    """One step of SwarmTorchEnv's environment equals the PettingZoo env's observations; the fixed roster's last
    entry, `active`, is the mask."""
    pz_obs = np.stack([obs[a] for a in agents])
    assert np.array_equal(step["robot", "observation"].numpy(), pz_obs[:, :-1])
    assert step["robot", "mask"].tolist() == (pz_obs[:, -1] == 1).tolist()


def test_batched_env_matches_the_pettingzoo_env_step_for_step_with_its_records():
    """Environment b of SwarmTorchEnv(seed=s) runs the episodes of the fixed-roster PettingZoo env seeded s + b:
    the same observations, rewards and episode records, through two episodes (the second one unseeded), with
    crashes, stuck robots, joins, sensor noise and message loss."""
    import swarm_env

    cfg = {**FAULTY, "sensor_noise_rad": 0.01, "message_loss_prob": 0.2}
    B, T, seed = 3, 2 * cfg["max_cycles"], 10
    env = SwarmTorchEnv(batch_size=B, seed=seed, **cfg)
    N = env.n_slots
    actions = np.random.default_rng(0).uniform(-1.2, 1.2, (T, B, N, 1)).astype(np.float32)
    td = drive(env, actions)
    records = env.pop_records()
    assert len(records) == 2 * B
    for b in range(B):
        pz = swarm_env.make(swarm_env.ENV_ID, fixed_roster=True, **cfg)
        obs, _ = pz.reset(seed=seed + b)
        agents = pz.possible_agents
        same(td[b, 0], obs, agents)
        pz_records = []
        for t in range(T):
            obs, rew, term, trunc, _ = pz.step({a: actions[t, b, i] for i, a in enumerate(agents)})
            same(td["next"][b, t], obs, agents)
            assert np.array_equal(td["next", "robot", "reward"][b, t, :, 0].numpy(), np.array([rew[a] for a in agents]))
            assert td["next", "done"][b, t].item() == trunc[agents[0]]
            if not pz.agents:
                pz_records.append(pz.episode_record())
                obs, _ = pz.reset()
                if t + 1 < T:  # the next step starts from the new episode's first observation
                    same(td[b, t + 1], obs, agents)
        assert [records[b], records[B + b]] == pz_records
    assert {records[b]["seed"] for b in range(B)} == {seed, seed + 1, seed + 2}
    assert all(r["seed"] is None for r in records[B:])


def test_batched_env_mask_follows_crashes_stuck_robots_and_joins():
    B = 6
    env = SwarmTorchEnv(batch_size=B, seed=3, **FAULTY)
    T = env.config.max_ticks - 1  # the last episode step would reset the core
    td = drive(env, np.zeros((T, B, env.n_slots, 1), np.float32))
    mask, after = td["robot", "mask"], td["next", "robot", "mask"]
    obs = td["next", "robot", "observation"]
    # the mask is the core's live flag after each step; the next step starts from it
    assert torch.equal(after[:, -1], torch.from_numpy(env.core.live))
    assert torch.equal(mask[:, 1:], after[:, :-1])
    left, joined = mask & ~after, ~mask & after
    assert left.any() and joined.any()
    assert joined[..., : FAULTY["n_robots"]].sum() == 0  # only spare slots join
    assert (mask[:, 0, : FAULTY["n_robots"]]).all() and not mask[:, 0, FAULTY["n_robots"]:].any()
    # a slot without a live robot observes zeros and gets reward 0; the per-env count matches
    dead = ~after
    assert (obs[dead] == 0).all() and (td["next", "robot", "reward"][dead] == 0).all()
    assert torch.equal(td["next", "info", "n_alive"], after.sum(-1))
    # terminate_departures makes exactly the departures terminal for GAE
    terminate_departures(td)
    assert torch.equal(td["next", "robot", "terminated"][..., 0], left)
    assert torch.equal(td["next", "robot", "done"][..., 0], left | td["next", "done"].expand_as(left))


def test_batched_env_resets_only_the_environments_it_is_told_to():
    from tensordict import TensorDict

    env = SwarmTorchEnv(batch_size=3, seed=0, n_robots=4, max_cycles=50)
    td = env.reset()
    for _ in range(5):
        td.set(("robot", "action"), torch.zeros(3, 4, 1))
        td = env.step(td)["next"]
    before = env.core.angle_rad.copy()
    flags = TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, batch_size=[3])
    out = env.reset(flags)
    assert env.core.tick.tolist() == [5, 0, 5]
    assert np.array_equal(env.core.angle_rad[[0, 2]], before[[0, 2]])
    assert not np.array_equal(env.core.angle_rad[1], before[1])
    assert out["robot", "observation"].shape == (3, 4, 16)


def test_batched_env_runs_a_collector_and_a_masked_ppo_step():
    from torchrl.collectors import Collector

    env = SwarmTorchEnv(batch_size=4, seed=0, n_robots=N, n_spare=1, fault_events=FAULTS, max_cycles=40)
    policy, loss = mappo(env)
    batch = next(iter(Collector(env, policy, frames_per_batch=4 * 30, total_frames=4 * 30)))
    assert batch.batch_size == (4, 30) and batch[MASK_KEY].shape == (4, 30, SLOTS)
    terminate_departures(batch)
    with torch.no_grad():
        loss.value_estimator(batch, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
    absent = ~batch[MASK_KEY]
    assert absent.any() and (~absent).any()
    loss.loss_mask_key = MASK_KEY
    torch.manual_seed(1)
    base = loss(batch)
    scrambled = batch.clone()
    for key in (("robot", "action_log_prob"), "advantage", "value_target"):
        x = scrambled[key]
        m = absent.reshape(absent.shape + (1,) * (x.ndim - absent.ndim)).expand_as(x)
        scrambled[key] = torch.where(m, torch.full_like(x, 1e3), x)
    torch.manual_seed(1)
    again = loss(scrambled)
    for k in ("loss_objective", "loss_critic"):
        assert again[k].item() == pytest.approx(base[k].item(), rel=1e-6)
    params = [p for p in loss.parameters() if p.requires_grad]
    before = [p.detach().clone() for p in params]
    opt = torch.optim.Adam(params, lr=1e-2)
    (base["loss_objective"] + base["loss_critic"] + base["loss_entropy"]).backward()
    opt.step()
    assert any(not torch.equal(a, p) for a, p in zip(before, params))


def test_the_mappo_recipe_trains_on_a_train_split(tmp_path):
    import json

    from swarm_env.train.torchrl_mappo import Args, Trainer, train

    args = Args(scenario="precision-train-v2", envs=2, steps=4, iterations=2, epochs=1, minibatch=64,
                out=str(tmp_path))
    trainer = Trainer(args)
    actor = [p.detach().clone() for p in trainer.actor.parameters()]
    row = trainer.iteration()
    trainer.close()
    assert row["agent_steps"] == 2 * 4 * (10 + 20 + 40)
    assert row["collect_per_s"] > 0 and row["update_per_s"] > 0
    assert any(not torch.equal(a, p) for a, p in zip(actor, trainer.actor.parameters()))
    summary = train(args, log=lambda line: None)
    assert json.loads((tmp_path / "summary.json").read_text())["variants"] == summary["variants"] == ["n10", "n20",
                                                                                                      "n40"]
    assert (tmp_path / "actor.pt").stat().st_size > 0
    with pytest.raises(ValueError, match="test split"):
        Trainer(Args(scenario="precision-test-v2", envs=1, steps=1))


@pytest.mark.parametrize("state", [False, True], ids=["no-state", "state"])
def test_batched_env_step_mdp_gives_torchrls_result(state):
    """SwarmTorchEnv's own step_mdp (what collectors call between steps) gives what TorchRL's generic one gives:
    the same keys and tensors, through episode ends and resets, with a policy's extra entries and a collector's."""
    from torchrl.envs.utils import _StepMDP

    env = SwarmTorchEnv(batch_size=3, seed=0, n_robots=4, n_spare=1, max_cycles=5, return_state=state)
    generic = _StepMDP(env, exclude_action=False)
    td = env.reset()
    for _ in range(12):
        td.set(("robot", "action"), torch.rand(3, 5, 1))
        td.set(("robot", "loc"), torch.rand(3, 5, 1))
        td.set("collector", {"traj_ids": torch.arange(3)})
        stepped = env.step(td)
        ours, theirs = env._step_mdp(stepped), generic(stepped)
        keys = set(theirs.keys(True, True))
        assert set(ours.keys(True, True)) == keys and ("robot", "reward") not in keys and ("robot", "loc") in keys
        assert all(torch.equal(ours[k], theirs[k]) for k in keys)
        assert ours["info"] is not stepped["next", "info"] and ours["robot"] is not stepped["next", "robot"]
        td = env.maybe_reset(ours)


def test_batched_env_without_records_keeps_none():
    env = SwarmTorchEnv(batch_size=2, seed=0, n_robots=4, max_cycles=3, records=False)
    env.rollout(7, break_when_any_done=False)
    assert env.pop_records() == []
    kept = SwarmTorchEnv(batch_size=2, seed=0, n_robots=4, max_cycles=3)
    kept.rollout(7, break_when_any_done=False)
    assert len(kept.pop_records()) == 4
    with pytest.raises(ValueError, match="records"):
        SwarmTorchEnv(batch_size=2, records="yes")


def short_trainer(**kw):
    """The recipe on precision-train-v2 with 0.5 s episodes: episodes end inside every 8-step batch."""
    from swarm_env.train.torchrl_mappo import Args, Trainer

    return Trainer(Args(scenario="precision-train-v2", envs=3, steps=8, episode_s=0.5, minibatch=50, **kw))


def test_mappo_next_values_are_the_critics_on_the_next_observations_through_resets():
    """The next values reuse the following step's root values, except at the batch's last step and where an episode
    ended (the root then holds the reset observation): they equal the critic applied to every next observation.
    A plain shift (no recomputation at episode ends) fails here."""
    from swarm_env.train.torchrl_mappo import next_values, team_mean, values

    trainer = short_trainer()
    try:
        for batches in trainer._batches:
            batch = next(batches)
            assert batch["next", "done"].any()  # an episode ends inside the batch
            net = trainer.critic.module
            value = values(net, batch["robot", "observation"], team_mean(batch["robot", "observation"],
                                                                        batch["robot", "mask"]))
            nobs = batch["next", "robot", "observation"]
            want = values(net, nobs, team_mean(nobs, batch["next", "robot", "mask"]))
            assert torch.allclose(next_values(batch, net, value), want, atol=1e-6)
            shifted = want.clone()
            shifted[:, :-1] = value[:, 1:]
            assert not torch.allclose(shifted, want, atol=1e-6)  # the reset rows differ
    finally:
        trainer.close()


def test_mappo_minibatches_cover_every_row_once_with_the_planning_rows_first():
    from tensordict import TensorDict

    from swarm_env.train.torchrl_mappo import minibatches

    gen = torch.Generator().manual_seed(0)
    acting = torch.rand(1000, generator=gen) < 0.3
    flat = TensorDict({"robot": TensorDict({"id": torch.arange(1000), "acting": acting}, batch_size=[1000])},
                      batch_size=[1000])
    rows, bounds = minibatches(flat, 128, gen)
    assert len(bounds) == 8 and bounds[0][0] == 0 and bounds[-1][2] == 1000
    assert sorted(rows["robot", "id"].tolist()) == list(range(1000))
    for (start, n_acting, end), nxt in zip(bounds, bounds[1:] + [(1000,)]):
        assert end == nxt[0] and 100 <= end - start <= 140  # contiguous, even sizes
        assert rows["robot", "acting"][start : start + n_acting].all()
        assert not rows["robot", "acting"][start + n_acting : end].any()
    assert sum(b[1] for b in bounds) == int(acting.sum())


def test_mappo_episode_reward_is_the_mean_over_each_episode_across_batches():
    """``episode_reward/`` is the mean reward per live robot-step of each episode that ended in the batch (averaged),
    counting the steps of earlier batches and none of the next episode's (a 0.5 s episode is 5 steps; batches are
    8). Charging a batch's steps to the episode that ends in it fails here."""
    trainer = short_trainer(records=True)
    try:
        label, env = trainer.envs[0]
        batches = trainer._batches[0]
        steps = []
        for _ in range(2):
            batch = next(batches)
            stats = trainer._stats(label, env, batch)
            mask = batch["robot", "mask"]
            r = (batch["next", "robot", "reward"].squeeze(-1) * mask).sum((0, 2))
            steps += list(zip(r.tolist(), mask.sum((0, 2)).tolist()))
        assert len(steps) == 16 and "episode_reward/" + label in stats and "score/" + label in stats
        # episodes are steps 0-4, 5-9, 10-14: the second batch (steps 8-15) ends the second and the third
        want = [sum(s for s, _ in steps[a:b]) / sum(n for _, n in steps[a:b]) for a, b in ((5, 10), (10, 15))]
        assert stats["episode_reward/" + label] == pytest.approx(sum(want) / 2, rel=1e-5)
    finally:
        trainer.close()


def test_mappo_arguments_are_checked_and_the_curve_is_drawn(tmp_path):
    from swarm_env.train.torchrl_mappo import Args, parse_args, train

    assert parse_args(["--records"]).records and not parse_args([]).records
    with pytest.raises(ValueError, match="activation"):
        parse_args(["--activation", "gelu"])
    with pytest.raises(ValueError, match="epochs"):
        parse_args(["--epochs", "0"])
    png = tmp_path / "curve.png"
    summary = train(Args(scenario="precision-train-v2", envs=2, steps=8, iterations=2, episode_s=0.5, minibatch=64,
                         records=True, plot=str(png)), log=lambda line: None)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert summary["score_kind"] == "formation"
    assert all(f"score/{v}" in summary["iterations"][-1] for v in summary["variants"])
