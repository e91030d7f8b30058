"""A policy name never runs code it was not meant to: a checkpoint file name is loaded as a checkpoint whatever
``:`` it holds, and a ``module:Attr`` whose module sits in the current folder is refused unless trusted.

The attacker here is a file ``evilmod.py`` in the folder the command runs from, which writes a marker file when
imported, and checkpoint names that look like ``module:attr``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from swarm_env.config import EnvConfig
from swarm_env.policies import TRUST_CWD_ENV, is_checkpoint_name, make_policy, policy_spec

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT = ROOT / "agents" / "checkpoints" / "ppo_default.zip"


@pytest.fixture
def evil_cwd(tmp_path, monkeypatch):
    """A current folder holding ``evilmod.py`` (writes ``MARKER`` on import) and a package ``evilpkg``."""
    marker = tmp_path / "MARKER"
    src = f"import pathlib\npathlib.Path({str(marker)!r}).write_text('ran')\ndef policy(config):\n    return None\n"
    (tmp_path / "evilmod.py").write_text(src)
    (tmp_path / "evilpkg").mkdir()
    (tmp_path / "evilpkg" / "__init__.py").write_text(src)
    (tmp_path / "evilns").mkdir()  # a namespace package (no __init__.py)
    (tmp_path / "evilns" / "m.py").write_text(src)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv(TRUST_CWD_ENV, raising=False)
    # another test may have imported the standard library's `this` (a name like "this:x" is a module:attr that
    # may be imported): forget it, so that the tests below see whether *their* call imports it
    sys.modules.pop("this", None)
    yield tmp_path, marker
    for m in ("evilmod", "evilpkg", "evilns", "evilns.m"):
        sys.modules.pop(m, None)


@pytest.mark.parametrize("name", ["evilmod:policy", "evilpkg:policy", "evilns.m:policy", "evilpkg.sub:x"])
def test_a_module_in_the_current_folder_is_refused_without_importing_it(evil_cwd, name):
    _, marker = evil_cwd
    with pytest.raises(ValueError, match=f"current folder.*{TRUST_CWD_ENV}=1"):
        make_policy(name, EnvConfig())
    with pytest.raises(ValueError, match="current folder"):
        policy_spec(name)
    assert not marker.exists()


def test_trusting_the_current_folder_imports_it(evil_cwd, monkeypatch):
    _, marker = evil_cwd
    monkeypatch.setenv(TRUST_CWD_ENV, "1")
    with pytest.raises(ValueError, match="neither a factory"):  # imported, then refused: an unmarked function
        make_policy("evilmod:policy", EnvConfig())
    assert marker.exists()


@pytest.mark.parametrize("name", ["evilmod:policy.zip", "this:policy.zip", "os:system.ZIP", "a/evilmod:policy",
                                  "evilmod:policy.json"])
def test_names_of_checkpoint_files_are_never_imported(evil_cwd, name):
    tmp, marker = evil_cwd
    if name == "evilmod:policy.json":
        (tmp / name).write_text("{}")  # an existing file is a checkpoint whatever its name
    assert is_checkpoint_name(name)
    with pytest.raises(ValueError, match="checkpoint"):
        make_policy(name, EnvConfig())
    assert not marker.exists() and "this" not in sys.modules


def test_a_checkpoint_named_like_module_attr_loads(evil_cwd):
    tmp, marker = evil_cwd
    shutil.copy(CHECKPOINT, tmp / "evilmod:policy.zip")
    shutil.copy(CHECKPOINT.with_suffix(".json"), tmp / "evilmod:policy.json")
    pol = make_policy("evilmod:policy.zip", EnvConfig(n_robots=12))
    assert type(pol).__name__ == "LearnedPolicy" and not marker.exists()


def test_a_registered_name_stays_the_policy_when_a_file_of_that_name_exists(evil_cwd):
    tmp, _ = evil_cwd
    (tmp / "alg2").write_text("not a checkpoint")
    assert type(make_policy("alg2", EnvConfig())).__name__ == "Alg2Policy"


@pytest.mark.parametrize("name", ["os:system", "builtins:exec", "builtins:print", "subprocess:os.system",
                                  "os:environ", ":", "os:", ":system", "os.:x", "1os:x", "os:system()", " ", ""])
def test_entry_points_that_are_not_factories_or_not_names_are_refused(name):
    with pytest.raises(ValueError):
        make_policy(name, EnvConfig())


CLI_CASES = """
import contextlib, io, json, sys
from swarm_env.cli import main
out = {}
for name in sys.argv[1:]:
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        code = main(["eval", "--scenario", "paper-n10", "--episodes", "1", "--episode-seconds", "1", "--quiet",
                     "--policy", name])
    out[name] = [code, err.getvalue(), std.getvalue()]
print("@@" + json.dumps(out))
"""


def test_the_cli_refuses_the_marker_module_and_loads_the_checkpoint(evil_cwd):
    tmp, marker = evil_cwd
    shutil.copy(CHECKPOINT, tmp / "evilmod:policy.zip")
    shutil.copy(CHECKPOINT.with_suffix(".json"), tmp / "evilmod:policy.json")
    env = {k: v for k, v in os.environ.items() if k != TRUST_CWD_ENV}
    env["PYTHONWARNINGS"] = "ignore"
    want = {"evilmod:policy.zip": 0, "evilmod:policy": 2, "evilpkg:policy": 2, "this:policy.zip": 2,
            "os:system": 2}
    # like `python -m swarm_env`, `python -c` imports from the current folder first
    done = subprocess.run([sys.executable, "-c", CLI_CASES, *want], capture_output=True, text=True, timeout=300,
                          cwd=tmp, env=env)
    assert "@@" in done.stdout, done.stderr[-3000:]
    res = json.loads(done.stdout.rsplit("@@", 1)[1])
    for name, code in want.items():
        got, err, out = res[name]
        assert got == code, (name, err)
        if code:
            assert len(err.strip().splitlines()) == 1 and err.startswith("swarm-env: error:"), (name, err)
        assert "Zen of Python" not in out
    assert not marker.exists() and "Zen of Python" not in done.stdout


def test_a_symlinked_module_in_the_current_folder_is_refused(tmp_path, monkeypatch):
    """``evilmod.py`` in the current folder is a symlink to a file elsewhere (its real path is not the current
    folder): still refused, and not imported."""
    elsewhere, here = tmp_path / "elsewhere", tmp_path / "here"
    elsewhere.mkdir()
    here.mkdir()
    marker = tmp_path / "MARKER"
    (elsewhere / "real.py").write_text(f"import pathlib\npathlib.Path({str(marker)!r}).write_text('ran')\n"
                                       "class P:\n    def predict(self, o, s=None, e=None, d=True):\n"
                                       "        return o[:, 0], s\n")
    (here / "evilmod.py").symlink_to(elsewhere / "real.py")
    (here / "evilpkg").symlink_to(elsewhere, target_is_directory=True)
    (elsewhere / "__init__.py").write_text((elsewhere / "real.py").read_text())
    monkeypatch.chdir(here)
    monkeypatch.syspath_prepend("")  # how `python -c` and the REPL search the current folder
    monkeypatch.delenv(TRUST_CWD_ENV, raising=False)
    for name in ("evilmod:P", "evilpkg:P", "evilpkg.real:P"):
        with pytest.raises(ValueError, match="current folder"):
            make_policy(name, EnvConfig())
    assert not marker.exists()
    for m in ("evilmod", "evilpkg", "evilpkg.real"):
        sys.modules.pop(m, None)


@pytest.mark.parametrize("name", ["os:spawnv", "os:execv", "zipfile:ZipFile", "threading:Thread",
                                  "subprocess:Popen", "shutil:rmtree", "pathlib:Path", "builtins:type"])
def test_a_name_that_is_not_a_policy_is_refused_before_anything_is_called(name, tmp_path):
    marker = tmp_path / "X"
    kwargs = {"file": "/bin/sh", "args": ["sh", "-c", f"touch {marker}"], "path": str(marker), "mode": 0,
              "target": None}
    with pytest.raises(ValueError, match="neither a factory") as err:
        make_policy(name, EnvConfig(), **kwargs)
    assert "nothing of it was called" in str(err.value)
    assert not marker.exists()


def test_a_marked_factory_function_and_a_policy_class_are_accepted(tmp_path, monkeypatch):
    (tmp_path / "goodpols.py").write_text(
        "import numpy as np\n"
        "class Still:\n"
        "    def __init__(self, config, gain=1.0):\n        self.gain = gain\n"
        "    def predict(self, o, state=None, episode_start=None, deterministic=True):\n"
        "        return np.zeros(len(o), np.float32), state\n"
        "def marked(config):\n    return Still(config, 2.0)\n"
        "marked.swarm_env_policy = True\n"
        "def unmarked(config):\n    return Still(config)\n"
        "not_marked_true = unmarked\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        assert make_policy("goodpols:Still", EnvConfig(), gain=3.0).gain == 3.0
        assert make_policy("goodpols:marked", EnvConfig()).gain == 2.0
        with pytest.raises(ValueError, match="swarm_env_policy = True"):
            make_policy("goodpols:unmarked", EnvConfig())
    finally:
        sys.modules.pop("goodpols", None)


def test_cli_os_spawnv_runs_no_shell(tmp_path):
    marker = tmp_path / "X"
    kwargs = json.dumps({"file": "/bin/sh", "args": ["sh", "-c", f"touch {marker}"]})
    done = subprocess.run([sys.executable, "-m", "swarm_env", "eval", "--policy", "os:spawnv", "--policy-kwargs",
                           kwargs, "--scenario", "paper-n10", "--episodes", "1", "--quiet"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "neither a factory" in done.stderr
    assert not marker.exists()


def test_python_m_ppo_imports_no_stray_module_from_the_current_folder(tmp_path):
    """Under ``python -m`` the current folder is ``sys.path[0]``: a stray ``stable_baselines3.py`` and ``torch.py``
    there are not imported in place of the installed ones (``--policy ppo`` imports both), and the run succeeds."""
    for mod in ("stable_baselines3", "torch"):
        (tmp_path / f"{mod}.py").write_text(f"import pathlib\npathlib.Path({str(tmp_path / mod)!r} + '.RAN')"
                                            ".write_text('ran')\n")
    env = {k: v for k, v in os.environ.items() if k != TRUST_CWD_ENV} | {"PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "swarm_env", "eval", "--policy", "ppo", "--scenario", "paper-n10",
                           "--episodes", "1", "--episode-seconds", "1", "--quiet"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    assert not list(tmp_path.glob("*.RAN"))
    # trusted, the current folder is searched again: the stray file is what gets imported
    done = subprocess.run([sys.executable, "-m", "swarm_env", "eval", "--policy", "ppo", "--scenario", "paper-n10",
                           "--episodes", "1", "--episode-seconds", "1", "--quiet"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600, env={**env, TRUST_CWD_ENV: "1"})
    assert list(tmp_path.glob("*.RAN"))
