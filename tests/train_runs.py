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
