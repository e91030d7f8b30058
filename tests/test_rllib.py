"""RLlib (new API stack): shared-policy PPO from ``swarm_env.train.rllib`` with 2 env runners on a local Ray,
through crashes and joins (the fixed roster), and the env under RLlib's own wrapper."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

import swarm_env  # noqa: E402


def test_parallel_pettingzoo_env_wraps_the_fixed_roster_through_joins_and_renders():
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    env = ParallelPettingZooEnv(
        swarm_env.make(swarm_env.ENV_ID, n_robots=3, n_spare=1, fault_events=((0.5, "join", 3), (1.0, "crash", 0)),
                       fixed_roster=True, max_cycles=20, render_mode="rgb_array")
    )
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"robot_0", "robot_1", "robot_2", "robot_3"}
    for t in range(1, 21):
        obs, rew, term, trunc, _ = env.step({a: np.zeros(1, np.float32) for a in obs})
        assert set(obs) == set(env.possible_agents)  # nobody appears or vanishes
        assert term["__all__"] is False and trunc["__all__"] == (t == 20)
    assert obs["robot_3"][-1] == 1 and obs["robot_0"][-1] == 0
    assert env.render().ndim == 3  # RLlib calls par_env.render(render_mode)


def test_rllib_cli_takes_the_env_flags_and_checks_them_before_ray_starts():
    from swarm_env.train.rllib import parse_args, train

    args = parse_args(["--body", "triangle", "--stuck-rate-hz", "0.1", "--sensor-noise-rad", "0.02",
                       "--message-loss-prob", "0.25", "--crash-rate-hz", "0.0"])
    cfg = swarm_env.EnvConfig.from_kwargs(args.env_config())
    assert (cfg.body, cfg.stuck_rate_hz, cfg.sensor_noise_rad, cfg.message_loss_prob, cfg.crash_rate_hz) == (
        "triangle", 0.1, 0.02, 0.25, 0.0)
    import ray

    ray.shutdown()  # a Ray that an earlier test on this worker started (the ray engine keeps its Ray up) is not ours
    for bad, match in ((["--body", "blob"], "body"), (["--message-loss-prob", "1.5"], "message_loss_prob")):
        with pytest.raises(ValueError, match=match):
            train(parse_args(bad))
        assert not ray.is_initialized()


@pytest.mark.expensive
def test_shared_policy_ppo_trains_with_two_env_runners_on_a_local_ray(tmp_path: Path):
    from swarm_env.train.rllib import Args, train

    # High fault rates: robots crash and join in most episodes of 5 s (50 ticks)
    args = Args(env_runners=2, iterations=2, train_batch=400, minibatch=200, epochs=1, n_robots=6, n_spare=2,
                episode_s=5.0, crash_rate_hz=0.4, join_rate_hz=0.4, stuck_rate_hz=0.2, body="square",
                sensor_noise_rad=0.01, message_loss_prob=0.1, out=str(tmp_path), quiet=True)
    summary = train(args)
    assert summary["env_runners_healthy"] == 2
    steps = [it["agent_steps"] for it in summary["iterations"]]
    # every env step is one tick of all 8 slots; each iteration samples at least train_batch env steps
    assert steps[0] >= 400 * 8 and steps[1] > steps[0]
    assert summary["iterations"][-1]["episodes"] >= 8  # 800 env steps of 50-tick episodes: faults hit many
    last = summary["iterations"][-1]
    assert isinstance(last["episode_return_mean"], float)  # episodes ended: their returns are in the summary
    assert last["episode_return_min"] <= last["episode_return_mean"] <= last["episode_return_max"]
    on_disk = json.loads((Path(summary["run_dir"]) / "summary.json").read_text())
    assert on_disk["env_config"]["body"] == "square" and on_disk["env_config"]["message_loss_prob"] == 0.1
    assert on_disk["provenance"]["package_version"] == swarm_env.__version__
    assert on_disk["provenance"]["seeds"] == [0]
    assert (Path(summary["checkpoint"]) / "learner_group").is_dir()
