"""Shared by the checkpoint tests: a checkpoint written by hand, as the safe loader reads it."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any


def write_checkpoint(path: Path, policy: Any, config: Any, train_args: dict[str, Any]) -> Path:
    """``path`` (a .zip holding ``policy.pth``, the policy's state dict) and its metadata beside it (``.json``, from
    ``agents.checkpoint.make_metadata``, one training step); returns ``path``."""
    import torch

    from swarm_env.agents.checkpoint import make_metadata

    buf = io.BytesIO()
    torch.save(policy.state_dict(), buf)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("policy.pth", buf.getvalue())
    path.with_suffix(".json").write_text(json.dumps(make_metadata(config, training_steps=1, train_args=train_args)))
    return path
