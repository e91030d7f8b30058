"""Training saves a checkpoint and its sidecar as one set: a SIGKILL at any moment leaves the previous set or the
new one, complete, and never new weights described by old metadata.

Two kinds of real kills of real processes: a child that saves generation 2 over generation 1 and kills itself with
SIGKILL at each write step in turn (while the zip is written, before its rename, while the sidecar is written,
before its rename); and, expensive, the training script killed at random moments while it saves ``latest`` again
and again.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from swarm_env.agents.checkpoint import EMBEDDED, read_metadata  # noqa: E402
from swarm_env.agents.learned import DEFAULT_CHECKPOINT, LearnedPolicy  # noqa: E402
from swarm_env.config import EnvConfig  # noqa: E402

SAVER = textwrap.dedent(
    """
    import json, os, signal, sys
    from swarm_env.agents.checkpoint import save_checkpoint
    blob, meta_file, dest, kill_at = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    steps = [0]
    def counted(real):
        def f(*a, **k):
            steps[0] += 1
            if steps[0] == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
            return real(*a, **k)
        return f
    os.fsync, os.replace = counted(os.fsync), counted(os.replace)
    class Model:  # SB3's save(file), with the bytes of a real PPO zip
        def save(self, f):
            f.write(open(blob, "rb").read())
    save_checkpoint(Model(), dest, json.load(open(meta_file)))
    print("steps", steps[0])
    """
)


def _generation(tmp: Path, k: int) -> tuple[Path, Path]:
    """A PPO zip whose weights are the shipped ones times k, and its metadata with training_steps = k."""
    with zipfile.ZipFile(DEFAULT_CHECKPOINT) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    state = LearnedPolicy(EnvConfig(n_robots=12)).policy.state_dict()
    buf = io.BytesIO()
    torch.save({n: v * k for n, v in state.items()}, buf)
    entries["policy.pth"] = buf.getvalue()
    blob = tmp / f"gen{k}.bin"
    with zipfile.ZipFile(blob, "w") as zf:
        for n, b in entries.items():
            zf.writestr(n, b)
    meta = json.loads(DEFAULT_CHECKPOINT.with_suffix(".json").read_text())
    meta["training_steps"] = k
    meta_file = tmp / f"gen{k}.json"
    meta_file.write_text(json.dumps(meta))
    return blob, meta_file


def _loaded_generation(path: Path) -> int:
    """Which generation the set at ``path`` loads as; asserts the weights agree with the metadata."""
    pol = LearnedPolicy(EnvConfig(n_robots=12), checkpoint=path)
    steps = pol.metadata["training_steps"]
    w = pol.policy.state_dict()["action_net.weight"]
    ref = LearnedPolicy(EnvConfig(n_robots=12)).policy.state_dict()["action_net.weight"]
    assert torch.allclose(w, ref * steps), f"weights of another generation than the metadata's ({steps})"
    return steps


def _save(blob: Path, meta: Path, dest: Path, kill_at: int) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", SAVER, str(blob), str(meta), str(dest), str(kill_at)],
                          capture_output=True, text=True, timeout=120)


def test_a_sigkill_at_every_write_step_leaves_the_old_set_or_the_new_one(tmp_path):
    gens = {k: _generation(tmp_path, k) for k in (1, 2)}
    out = tmp_path / "run"
    out.mkdir()
    dest = out / "latest.zip"
    done = _save(*gens[1], dest, 0)
    total = int(done.stdout.split()[-1])
    assert done.returncode == 0 and total == 4, done.stderr  # fsync + rename of the zip, then of the sidecar
    seen = []
    for kill_at in range(1, total + 1):
        shutil.rmtree(out)
        out.mkdir()
        assert _save(*gens[1], dest, 0).returncode == 0
        done = _save(*gens[2], dest, kill_at)
        assert done.returncode == -signal.SIGKILL, done.stderr
        seen.append(_loaded_generation(dest))
        assert sorted(p.name for p in out.iterdir() if not p.name.endswith(".tmp")) == ["latest.json", "latest.zip"]
    assert seen == [1, 1, 2, 2]  # the kill before the zip's rename keeps the old set, after it the new one
    # a kill between the zip and the sidecar: the stale sidecar is not paired with the new weights
    with zipfile.ZipFile(dest) as zf:
        assert json.loads(zf.read(EMBEDDED))["training_steps"] == 2
    assert json.loads(dest.with_suffix(".json").read_text())["training_steps"] == 1
    assert read_metadata(dest)["training_steps"] == 2


@pytest.mark.expensive
def test_sigkill_of_training_at_random_moments_leaves_a_loadable_latest_set(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(
        "n_steps = 8\nbatch_size = 256\nn_epochs = 1\neval_every_steps = 64\neval_episodes = 1\n"
        "[env]\nepisode_s = 1.0\n[[curriculum]]\nenvs = 4\nn_robots = 4\n"
        '[[eval]]\nname = "tiny"\nn_robots = 4\nepisode_s = 1.0\n'
    )
    rng = np.random.default_rng(0)
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "OMP_NUM_THREADS": "1"}
    kills = 0
    for attempt in range(3):
        runs = tmp_path / f"runs{attempt}"
        proc = subprocess.Popen([sys.executable, "-m", "swarm_env.train.ppo", "--config", str(cfg), "--total-steps",
                                 "100000", "--out", str(runs), "--seed", "1"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env)
        deadline = time.monotonic() + 900  # a loaded machine: imports and the first evaluation take minutes
        while time.monotonic() < deadline and not list(runs.glob("*/latest.json")):
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 3.0))  # saves come every fraction of a second: land anywhere among them
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        (run,) = runs.iterdir()
        latest = run / "latest.zip"
        assert latest.is_file(), "no latest set was written before the kill"
        meta = read_metadata(latest)
        LearnedPolicy(EnvConfig(n_robots=4), checkpoint=latest)  # complete, and its tensors fit its metadata
        with zipfile.ZipFile(latest) as zf:
            assert json.loads(zf.read(EMBEDDED))["training_steps"] == meta["training_steps"]
        kills += 1
    assert kills == 3
