"""Shared by the reproducibility tests of the learned policies: one tiny training run from a config template."""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path


def train_tiny(tmp_path: Path, template: str, name: str, seed: int) -> tuple[str, list]:
    """Train ``template`` (a ``train.ppo`` config with a ``{seed}`` field) into ``tmp_path / name``; the SHA-256 of the
    final weights and the run's distillation summary."""
    from swarm_env.train import ppo

    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(template.format(seed=seed))
    out = tmp_path / name
    assert ppo.main(["--config", str(cfg), "--out", str(out)]) == 0
    (run,) = out.iterdir()
    with zipfile.ZipFile(run / "final.zip") as zf:
        digest = hashlib.sha256(zf.read("policy.pth")).hexdigest()
    meta = json.loads((run / "final.json").read_text())
    return digest, meta["distillation"]



def trained_twice_alike(tmp_path: Path, template: str) -> list:
    """Train ``template`` with seed 1 twice and with seed 2 once; assert that seed 1 gives the same weights and the
    same distillation summary both times and seed 2 other weights. Returns seed 1's distillation summary."""
    a, da = train_tiny(tmp_path, template, "a", 1)
    b, db = train_tiny(tmp_path, template, "b", 1)
    c, _ = train_tiny(tmp_path, template, "c", 2)
    assert a == b and da == db
    assert a != c
    return da

_TINY_MEMORY = """
total_steps = {total_steps}
seed = {{seed}}
threads = 1
n_steps = 8
batch_size = 256
n_epochs = 2
policy = "memory"
{rules}net_arch = "16"
features = "reach,tolerance"
distill_rounds = 2
distill_ticks = {distill_ticks}
distill_epochs = 1
eval_every_steps = 0
eval = []
rest_reward = 0.2
exp_name = "tiny"
[env]
episode_s = {episode_s}
[[curriculum]]
envs = 2
n_robots = 6
teacher = "{teacher}"
[[curriculum]]
envs = 1
n_robots = 5
k_hops = 1
teacher = "faultaware"
"""


def tiny_memory_template(*, total_steps: int, distill_ticks: int, episode_s: float, teacher: str,
                         memory_rules: str | None = None) -> str:
    """A tiny memory-policy config for ``train_tiny``: two curriculum groups (6 robots taught by ``teacher``, 5
    robots with k = 1 taught by faultaware), two distillation rounds, then ``total_steps`` of PPO; ``memory_rules``:
    the rules a rule-choice policy chooses among (none: the policy sends its own command)."""
    rules = "" if memory_rules is None else f'memory_rules = "{memory_rules}"\n'
    return _TINY_MEMORY.format(total_steps=total_steps, rules=rules, distill_ticks=distill_ticks, episode_s=episode_s,
                               teacher=teacher)
