"""The wheel claims the swarm_env name only: built from this repository and installed into a clean venv next to a
package called ``baselines`` (OpenAI's well-known name), both import, and the wheel's baselines/, agents/ and train/
are swarm_env.baselines, swarm_env.agents and swarm_env.train.

Offline: the wheel is built with this environment's setuptools (no build isolation), installed without its
dependencies, which the clean venv finds in this environment's site-packages (added as a plain path, so the
editable install's import hook is not loaded there)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_installs_next_to_a_package_named_baselines(tmp_path):
    pytest.importorskip("setuptools")
    # Build from a copy of the tracked sources: an in-tree build would leave build/ and *.egg-info behind.
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, check=True, capture_output=True, text=True).stdout.split()
    if not files:
        pytest.skip("not a git checkout")
    src = tmp_path / "src"
    for f in files:
        if (ROOT / f).is_file():
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, src / f)
    dist = tmp_path / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q", "-w",
         str(dist), str(src)],
        check=True, cwd=tmp_path, timeout=600,
    )
    (wheel,) = dist.glob("swarm_env-*.whl")
    with zipfile.ZipFile(wheel) as z:
        tops = {n.split("/", 1)[0] for n in z.namelist() if not n.split("/", 1)[0].endswith((".dist-info", ".data"))}
        assert tops == {"swarm_env"}, tops
        names = set(z.namelist())
    for sub in ("baselines/paper.py", "agents/learned.py", "train/ppo.py", "agents/checkpoints/ppo_default.zip",
                "baselines/tuned/v1.json", "baselines/tuned/v2.json"):
        assert f"swarm_env/{sub}" in names, sub
    # The studies and doc generators stay in the source checkout.
    study_modules = {p.name for p in (ROOT / "studies").glob("*.py")} - {"__init__.py"}
    assert study_modules, "no studies found"
    shipped = {n.rsplit("/", 1)[-1] for n in names} - {"transport.py"}  # swarm_env/physics/transport.py is library
    assert not (study_modules & shipped), study_modules & shipped
    assert not any("/templates/" in n or n.startswith("studies/") for n in names)

    venv = tmp_path / "clean"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True,
                   timeout=600)
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               check=True, capture_output=True, text=True).stdout.strip())
    other = site / "baselines"  # someone else's package of that name, installed beside ours
    other.mkdir()
    (other / "__init__.py").write_text('WHO = "not swarm_env"\n')
    (site / "zz_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")  # numpy, torch, ... from this env
    code = (
        "import baselines, swarm_env, swarm_env.baselines.paper as paper, swarm_env.agents.learned as learned, "
        "swarm_env.train.evaluate as ev\n"
        "from swarm_env.config import EnvConfig\n"
        "assert baselines.WHO == 'not swarm_env', baselines.__file__\n"
        f"assert swarm_env.__file__.startswith({str(site)!r}), swarm_env.__file__\n"
        "assert paper.__file__.startswith(swarm_env.__path__[0]) and learned.DEFAULT_CHECKPOINT.is_file()\n"
        "pol = swarm_env.make_policy('midpoint', EnvConfig(n_robots=4))\n"
        "print('ok', type(pol).__module__)\n"
    )
    out = subprocess.run([str(py), "-c", code], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ok", "swarm_env.baselines.paper"]
