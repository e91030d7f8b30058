"""A user's own policy: by ``package.module:Attr``, through the ``swarm_env.policies`` entry-point group, and from
the command line (``swarm-env eval --policy ...``), with provenance in the JSON it writes."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import swarm_env
from swarm_env.config import EnvConfig
from swarm_env.policies import registered_policies

DOCS = Path(__file__).resolve().parents[1] / "docs" / "submit.md"


def doc_blocks(lang: str = "python") -> list[str]:
    """The code blocks of docs/submit.md, so that the page's code is what these tests run."""
    return re.findall(rf"```{lang}\n(.*?)```", DOCS.read_text(), flags=re.S)


POLICY_SRC = doc_blocks()[0] + textwrap.dedent(
    '''

    class NeedsPrivileged(Spread):
        env_overrides = {"privileged_obs": True}

    not_a_policy = 3
    '''
)


@pytest.fixture
def user_package(tmp_path, monkeypatch):
    """A package ``mypolicies`` on sys.path, registering ``spread_ep`` through an installed entry point."""
    (tmp_path / "mypolicies").mkdir()
    (tmp_path / "mypolicies" / "__init__.py").write_text(POLICY_SRC)
    dist = tmp_path / "mypolicies-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mypolicies\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[swarm_env.policies]\nspread_ep = mypolicies:Spread\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr("swarm_env.policies._entry_points_loaded", False)
    yield tmp_path
    from swarm_env import policies

    policies._REGISTRY.pop("spread_ep", None)
    sys.modules.pop("mypolicies", None)


def test_module_attr_names_a_policy_factory_with_its_env_overrides(user_package):
    cfg = EnvConfig(n_robots=5)
    pol = swarm_env.make_policy("mypolicies:Spread", cfg, gain=2.0)
    assert pol.gain == 2.0
    act, _ = pol.predict(np.zeros((5, 16), np.float32))
    assert act.shape == (5, 1)
    from swarm_env.evaluation.harness import policy_config

    assert policy_config("mypolicies:NeedsPrivileged", cfg).privileged_obs is True
    assert policy_config("mypolicies:Spread", cfg).privileged_obs is False


def test_bad_module_attr_names_say_what_is_wrong(user_package):
    cfg = EnvConfig(n_robots=5)
    with pytest.raises(ValueError, match="cannot import module 'nosuchpkg.mod'"):
        swarm_env.make_policy("nosuchpkg.mod:X", cfg)
    with pytest.raises(ValueError, match="no attribute 'Nope'"):
        swarm_env.make_policy("mypolicies:Nope", cfg)
    with pytest.raises(ValueError, match="neither a factory"):
        swarm_env.make_policy("mypolicies:not_a_policy", cfg)
    with pytest.raises(ValueError, match="did you mean 'alg2'.*package.module:Attr"):
        swarm_env.make_policy("alg3", cfg)


def test_entry_point_group_registers_an_installed_packages_policy(user_package):
    names = [s.name for s in registered_policies()]
    assert "spread_ep" in names and "alg2" in names
    pol = swarm_env.make_policy("spread_ep", EnvConfig(n_robots=4))
    assert type(pol).__name__ == "Spread"


def test_cli_eval_runs_a_module_attr_policy_and_writes_provenance(user_package, tmp_path):
    out = tmp_path / "res.json"
    env = {**os.environ, "PYTHONPATH": str(user_package)}
    cmd = [sys.executable, "-m", "swarm_env", "eval", "--policy", "mypolicies:Spread", "--scenario", "paper-n5-v0",
           "--episodes", "2", "--seed", "3", "--json", str(out), "--quiet"]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "mypolicies:Spread on paper-n5-v0" in res.stdout
    data = json.loads(out.read_text())
    prov = data["provenance"]
    assert prov["package_version"] == swarm_env.__version__
    assert prov["python_version"].count(".") == 2 and prov["numpy_version"] == np.__version__
    assert prov["scenario"] == {"id": "paper-n5-v0", "name": "paper-n5", "version": 0}
    assert prov["seeds"] == [r["seed"] for r in data["records"]] and len(prov["seeds"]) == 2
    (variant,) = prov["variants"].values()
    assert variant["n_robots"] == 5 and "tick_s" in variant  # the full config, not only the overrides
    assert prov["policy"] == "mypolicies:Spread"
    # the entry-point name works from the command line too
    cmd[cmd.index("mypolicies:Spread")] = "spread_ep"
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr


def test_the_pages_single_env_loop_runs(user_package, capsys):
    exec(compile(doc_blocks()[1], "docs/submit.md", "exec"), {})
    ttg, bound = capsys.readouterr().out.split()
    assert float(bound) > 0


def test_leaderboard_takes_module_attr_policies(user_package, tmp_path, suite_episodes):
    from swarm_env.evaluation import suites as lb

    suite_episodes("quick", {"paper-n10-v0": 1, "paper-n20-v0": 1, "failures-v0": 1, "polygons-v0": 1})
    res = lb.run_leaderboard("quick", tmp_path / "lb", policies=["mypolicies:Spread", "hold"], progress=False)
    assert {r["policy"] for r in res["rows"]} == {"mypolicies:Spread", "hold"}
    assert res["provenance"]["policies"]["mypolicies:Spread"]["entry_point"] == "mypolicies:Spread"
    with pytest.raises(ValueError, match="unknown policy"):
        lb.run_leaderboard("quick", tmp_path / "lb2", policies=["nope"], progress=False)
