"""TorchRL with the mask of absent robots: check_env_specs, a collector through a crash, a stuck robot and a join,
and a PPO loss step in which the absent robots' rows do not count (TorchRL's MAPPO pattern, with
``loss.loss_mask_key``)."""

from __future__ import annotations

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
