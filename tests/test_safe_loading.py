"""Loading a checkpoint runs none of its code: the network is rebuilt from the sidecar and only tensors are read.

The malicious checkpoints here are real SB3 zips with a payload that creates a marker file when unpickled. The
control test shows that SB3's own ``PPO.load`` does run it, so the payload is live and the loader's refusal to run
it is what the other tests measure.
"""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import swarm_env  # noqa: E402
from swarm_env.agents.checkpoint import EMBEDDED, load_policy_network  # noqa: E402
from swarm_env.agents.learned import CHECKPOINT_DIR, DEFAULT_CHECKPOINT, LearnedPolicy  # noqa: E402
from swarm_env.config import EnvConfig  # noqa: E402


class _Payload:
    """Unpickling this object creates the file ``path`` (what an attacker's checkpoint would do)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


SWITCHING = CHECKPOINT_DIR / "ppo_switching.zip"
"""A shipped checkpoint whose network reads the env's observation as it is (a fixed layout, ``ppo_switching``); the
shipped ``ppo`` reads its memory encoding of any layout up to two hops."""


def _copy_shipped(tmp_path: Path, name: str = "evil", source: Path = DEFAULT_CHECKPOINT) -> Path:
    dst = tmp_path / f"{name}.zip"
    shutil.copy(source, dst)
    shutil.copy(source.with_suffix(".json"), dst.with_suffix(".json"))
    return dst


def _rewrite(zip_file: Path, entries: dict[str, bytes]) -> None:
    """Replace entries of a zip (others kept)."""
    with zipfile.ZipFile(zip_file) as zf:
        keep = {n: zf.read(n) for n in zf.namelist() if n not in entries}
    with zipfile.ZipFile(zip_file, "w") as zf:
        for n, b in {**keep, **entries}.items():
            zf.writestr(n, b)


def _evil_data_zip(tmp_path: Path, marker: Path) -> Path:
    """The shipped checkpoint with a code-running object in SB3's ``data`` entry (as its ``policy_class``)."""
    path = _copy_shipped(tmp_path)
    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data"))
    blob = base64.b64encode(pickle.dumps(_Payload(str(marker)))).decode()
    data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": blob}
    _rewrite(path, {"data": json.dumps(data).encode()})
    return path


def test_control_sb3_load_runs_the_payload(tmp_path):
    marker = tmp_path / "ran"
    path = _evil_data_zip(tmp_path, marker)
    from stable_baselines3 import PPO

    with pytest.raises(Exception):  # noqa: B017 - the payload returns None, so SB3 fails after running it
        PPO.load(path, device="cpu")
    assert marker.exists(), "the payload must be live, or the tests below prove nothing"


def test_learned_policy_never_unpickles_the_data_entry(tmp_path):
    marker = tmp_path / "ran"
    path = _evil_data_zip(tmp_path, marker)
    policy = LearnedPolicy(EnvConfig(n_robots=12), checkpoint=path)
    assert not marker.exists()
    obs = np.random.default_rng(0).random((7, policy.obs_dim)).astype(np.float32)
    shipped = LearnedPolicy(EnvConfig(n_robots=12))
    np.testing.assert_array_equal(policy.predict(obs)[0], shipped.predict(obs)[0])


def test_cli_eval_of_a_malicious_checkpoint_runs_nothing(tmp_path):
    marker = tmp_path / "ran"
    path = _evil_data_zip(tmp_path, marker)
    out = subprocess.run(
        [sys.executable, "-m", "swarm_env", "eval", "--policy", str(path), "--scenario", "paper-n10",
         "--episodes", "1", "--episode-seconds", "1"],
        capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert not marker.exists()


def test_a_pickle_inside_policy_pth_is_refused_and_not_run(tmp_path):
    marker = tmp_path / "ran"
    path = _copy_shipped(tmp_path)
    import io

    buf = io.BytesIO()
    torch.save({"action_net.weight": _Payload(str(marker))}, buf)
    _rewrite(path, {"policy.pth": buf.getvalue()})
    with pytest.raises(ValueError, match="plain tensors"):
        LearnedPolicy(EnvConfig(n_robots=12), checkpoint=path)
    assert not marker.exists()


def _corrupt(tmp_path: Path, how: str) -> Path:
    path = _copy_shipped(tmp_path, how, SWITCHING if how == "obs_dim" else DEFAULT_CHECKPOINT)
    if how == "truncated":
        raw = path.read_bytes()
        path.write_bytes(raw[: len(raw) // 2])
    elif how == "flipped":
        with zipfile.ZipFile(path) as zf:
            pth = bytearray(zf.read("policy.pth"))
        for i in range(100, len(pth), 97):
            pth[i] ^= 0xFF
        _rewrite(path, {"policy.pth": bytes(pth)})
    elif how == "no_policy":
        with zipfile.ZipFile(path) as zf:
            keep = {n: zf.read(n) for n in zf.namelist() if n != "policy.pth"}
        with zipfile.ZipFile(path, "w") as zf:
            for n, b in keep.items():
                zf.writestr(n, b)
    elif how == "not_a_zip":
        path.write_bytes(b"hello")
    elif how in ("obs_dim", "history", "net_arch", "huge_net", "bad_json", "class"):
        side = path.with_suffix(".json")
        meta = json.loads(side.read_text())
        if how == "obs_dim":  # the network's first layer no longer fits the sidecar's observation
            meta["observation"]["obs_dim"] = 22
            meta["observation"]["k_hops"] = 3
            meta["config"]["k_hops"] = 3
        elif how == "history":  # the memory network's first layer no longer fits the sidecar's window of past frames
            meta["policy"]["memory"]["history"] += 1
        elif how == "net_arch":  # the architecture is read from "policy" (older sidecars: from "train")
            if "policy" in meta:
                meta["policy"]["net_arch"] = [32, 32]
            else:
                meta["train"]["net_arch"] = "32,32"
        elif how == "huge_net":
            meta["policy"] = {"class": "mlp", "net_arch": [10**9], "log_std_init": 0.0, "gap_scale": 1.0}
        elif how == "class":
            meta["policy"] = {"class": "os.system", "net_arch": [64, 64]}
        text = "{not json" if how == "bad_json" else json.dumps(meta)
        side.write_text(text)
        with zipfile.ZipFile(path) as zf:
            embedded = EMBEDDED in zf.namelist()
        if embedded:  # the zip's own copy of the metadata is what the loader reads first: corrupt it alike
            _rewrite(path, {EMBEDDED: text.encode()})
    return path


CORRUPTIONS = ["truncated", "flipped", "no_policy", "not_a_zip", "obs_dim", "history", "net_arch", "huge_net",
               "bad_json", "class"]


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_a_broken_checkpoint_is_refused_with_a_value_error(tmp_path, how):
    path = _corrupt(tmp_path, how)
    meta_cfg = EnvConfig(n_robots=12, k_hops=3) if how == "obs_dim" else EnvConfig(n_robots=12)
    with pytest.raises(ValueError) as err:
        LearnedPolicy(meta_cfg, checkpoint=path)
    assert "\n" not in str(err.value) and path.stem in str(err.value)


@pytest.mark.parametrize("how", ["truncated", "flipped", "obs_dim", "history"])
def test_cli_refuses_a_broken_checkpoint_with_exit_2_and_one_line(tmp_path, how):
    path = _corrupt(tmp_path, how)
    extra = ["--k-hops", "3"] if how == "obs_dim" else []
    cmd = [sys.executable, "-m", "swarm_env", "eval", "--policy", str(path), "--scenario", "paper-n10",
           "--episodes", "1", "--episode-seconds", "1", *extra]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if how == "obs_dim" and "unrecognized arguments" in out.stderr:
        cmd = cmd[: -2]  # no --k-hops flag: the sidecar then disagrees with the env, which is refused too
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarm-env: error:"), out.stderr


def test_the_sb3_zip_still_loads_in_sb3():
    """The shipped ``ppo`` zip is an SB3 checkpoint: ``PPO.load`` reads the network our loader rebuilds from the
    sidecar; on the same input (the memory encoding of the observation, with its rules' commands) SB3's action is
    the chosen rule, ours that rule's command."""
    from stable_baselines3 import PPO

    model = PPO.load(DEFAULT_CHECKPOINT, device="cpu")
    net = load_policy_network(DEFAULT_CHECKPOINT)
    obs = np.random.default_rng(1).random((9, 16)).astype(np.float32) * 0.3
    pol = swarm_env.make_policy("ppo", EnvConfig(n_robots=9))
    ours = pol.predict(obs, episode_start=np.ones(9, dtype=bool))[0]
    assert ours.shape == (9, 1)
    net_in = pol.inputs.encoder.last
    theirs = model.predict(net_in, deterministic=True)[0]
    np.testing.assert_array_equal(ours.reshape(-1), net_in[np.arange(9), pol.inputs.encoder.out.rules.start + theirs])
    assert type(net) is type(model.policy)


def test_the_switching_sb3_zip_still_loads_in_sb3():
    from stable_baselines3 import PPO

    model = PPO.load(SWITCHING, device="cpu")
    net = load_policy_network(SWITCHING)
    obs = np.random.default_rng(1).random((9, 16)).astype(np.float32) * 0.3
    cfg = EnvConfig(n_robots=9)
    pol = swarm_env.make_policy("ppo_switching", cfg)
    start = np.ones(9, dtype=bool)
    ours = pol.predict(obs, episode_start=start)[0]
    assert ours.shape == (9, 1)
    from swarm_env.agents.experts import ExpertBank, append_experts, chosen_commands
    from swarm_env.agents.residual import append_features

    # the network's input is the observation, the policy's own features and its rules' commands, for SB3 as for
    # ours; SB3's action is the chosen rule, ours that rule's command
    net_in = append_experts(append_features(obs, pol.feature_values, pol.layout),
                            ExpertBank(pol.metadata["policy"]["experts"], cfg), start)
    theirs = model.predict(net_in, deterministic=True)[0]
    np.testing.assert_allclose(ours.reshape(-1), chosen_commands(net_in, theirs, len(pol.experts)), atol=1e-6)
    assert type(net) is type(model.policy)
