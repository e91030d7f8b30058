"""docs/submit.md followed literally, in a fresh folder: every block shown with a file name is written there, every
command and script is run there in the page's order, in a virtual environment of its own (so ``pip install -e``
installs the user's package for real). The environment sees this checkout's swarm_env and the test venv's
packages; pip works offline (no index, no build isolation: setuptools is already there).

The default test leaves out the blocks the page marks slow (the full board); the expensive one runs them too."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "submit.md"
BLOCK = re.compile(r"(?:<!-- (?:file: (?P<file>\S+)|(?P<slow>slow)) -->\n)?```(?P<lang>\w+)\n(?P<body>.*?)```", re.S)


def doc_steps() -> list[dict[str, str | bool | None]]:
    """The page's code blocks in order: language, body, the file it is (or None) and whether it is marked slow."""
    return [{"lang": m["lang"], "body": m["body"], "file": m["file"], "slow": bool(m["slow"])}
            for m in BLOCK.finditer(DOC.read_text())]


CHECKOUT_FINDER = """import importlib.util
import sys

MAPPING = {mapping!r}


class CheckoutFinder:
    \"\"\"swarm_env and its subpackages from the checkout's folders, as its wheel lays them out.\"\"\"

    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        folder = MAPPING.get(fullname)
        if folder is None:
            return None
        return importlib.util.spec_from_file_location(fullname, folder + "/__init__.py",
                                                      submodule_search_locations=[folder])


sys.meta_path.insert(0, CheckoutFinder)
"""


def make_venv(where: Path) -> dict[str, str]:
    """A virtual environment whose ``pip``, ``python`` and ``swarm-env`` see this checkout's swarm_env and the
    packages of the running interpreter; returns the environment variables that put it first."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(where)], check=True, timeout=120)
    bindir = where / "bin"
    purelib = Path(subprocess.run([str(bindir / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()"
                                   "['purelib'])"], capture_output=True, text=True, check=True).stdout.strip())
    # this checkout's packages where its wheel puts them (pyproject's package-dir), then the running interpreter's
    # packages as plain path lines (their .pth files, such as an editable install of another checkout, not run)
    dirs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    mapping = {name: str(ROOT / folder) for name, folder in dirs.items()}
    (purelib / "_checkout_finder.py").write_text(CHECKOUT_FINDER.format(mapping=mapping))
    (purelib / "_checkout.pth").write_text(f"import _checkout_finder\n{sysconfig.get_paths()['purelib']}\n")
    scripts = {"swarm-env": "from swarm_env.cli import main", "pip": "from pip._internal.cli.main import main"}
    for name, line in scripts.items():
        path = bindir / name
        # as pip writes a console script (the guard keeps spawned workers from running the command again)
        path.write_text(f"#!{bindir / 'python'}\nimport sys\n{line}\n"
                        "if __name__ == '__main__':\n    sys.exit(main())\n")
        path.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SWARM_ENV_TRUST_CWD", "PYTHONHOME")}
    return {**env, "PATH": f"{bindir}{os.pathsep}{env.get('PATH', '')}", "VIRTUAL_ENV": str(where),
            "PIP_NO_INDEX": "1", "PIP_NO_BUILD_ISOLATION": "0", "PIP_NO_DEPS": "1",
            "PIP_DISABLE_PIP_VERSION_CHECK": "1", "MPLBACKEND": "Agg"}


def follow(work: Path, env: dict[str, str], slow: bool, stop_after: str | None = None) -> list[tuple[str, str]]:
    """Do what the page says, in ``work`` (up to the command that starts with ``stop_after``); returns (command, its
    output) per command run."""
    ran = []
    for step in doc_steps():
        if step["file"]:
            path = work / str(step["file"])
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(str(step["body"]))
            continue
        assert step["lang"] == "bash", f"a {step['lang']} block of the page has no file name: {step['body']!r}"
        if step["slow"] and not slow:
            continue
        for line in str(step["body"]).splitlines():
            command = line.split("  #", 1)[0].strip()
            if not command or command.startswith("#"):
                continue
            res = subprocess.run(["bash", "-c", command], cwd=work, env=env, capture_output=True, text=True,
                                 timeout=1800)
            assert res.returncode == 0, f"`{command}` failed:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
            ran.append((command, res.stdout))
            if stop_after is not None and command.startswith(stop_after):
                return ran
    return ran


@pytest.fixture
def fresh(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    return work, make_venv(tmp_path / "venv")


def _check(work: Path, ran: list[tuple[str, str]]) -> None:
    out = dict(ran)
    ttg, bound = out["python try_spread.py"].split()
    assert float(bound) > 0
    assert "spread" in out["swarm-env policies"].split()
    eval_json = json.loads((work / "spread_failures.json").read_text())
    assert eval_json["provenance"]["policy"] == "mypolicies:Spread" and eval_json["records"]
    smoke = json.loads((work / "spread_smoke" / "leaderboard.json").read_text())
    assert {r["policy"] for r in smoke["rows"]} == {"spread", "midpoint"}
    assert smoke["provenance"]["policies"]["spread"]["entry_point"] == "mypolicies:Spread"


def test_submit_md_runs_as_written_in_a_fresh_folder(fresh):
    work, env = fresh
    ran = follow(work, env, slow=False)
    _check(work, ran)
    assert not (work / "spread_board").exists()  # the slow block was left out


def test_a_module_only_in_the_current_folder_is_refused_and_the_message_names_the_switch(fresh):
    # what the page warns of: a module that is not installed, only beside where the command runs, is refused,
    # pointing at the switch; the installed package runs from anywhere
    work, env = fresh
    follow(work, env, slow=False, stop_after="pip install")
    (work / "stray.py").write_text((work / "spread" / "mypolicies" / "__init__.py").read_text())
    args = ["eval", "--policy", "stray:Spread", "--scenario", "paper-n5", "--episodes", "1"]
    res = subprocess.run(["swarm-env", *args], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "is its package installed?" in res.stderr
    # under python -m the current folder is sys.path[0]: refused all the same, and the message names the switch
    res = subprocess.run(["python", "-m", "swarm_env", *args], cwd=work, env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 2 and "SWARM_ENV_TRUST_CWD=1" in res.stderr


@pytest.mark.expensive
def test_submit_md_runs_as_written_including_the_full_board(fresh):
    work, env = fresh
    ran = follow(work, env, slow=True)
    _check(work, ran)
    board = json.loads((work / "spread_board" / "leaderboard.json").read_text())
    assert "spread" in board["provenance"]["policies"]
    assert "spread" in (work / "spread_site" / "index.html").read_text()
