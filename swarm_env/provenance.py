"""Where a result came from: package version, git commit, Python and numpy versions (stored in every result JSON).

``provenance(...)`` is called by whatever writes a result file (``swarm-env eval``, ``swarm-env leaderboard``,
the training scripts); the caller adds what only it knows: the scenario id and version, each variant's full
config, the seeds.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import os
import platform
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

_SOURCE_DIR = Path(__file__).resolve().parent


def git_commit(path: Path = _SOURCE_DIR) -> dict[str, Any] | None:
    """``{"commit": sha, "dirty": bool}`` of the git checkout that holds ``path``, or None (an installed wheel, or
    no git on the machine)."""
    try:
        sha = subprocess.run(
            ["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(path), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": sha, "dirty": bool(status.strip())} if sha else None


def provenance(
    *,
    scenario: Mapping[str, Any] | None = None,
    variants: Mapping[str, Mapping[str, Any]] | None = None,
    seeds: Iterable[int] | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """The provenance block of a result file.

    Parameters
    ----------
    scenario : ``{"id": ..., "version": ...}`` of the scenario (or suite) that ran, if any.
    variants : variant name -> its full ``EnvConfig.to_dict()``.
    seeds : every episode seed, in the order they ran.
    extra : anything else the writer knows (e.g. the policy's entry point), stored as given.
    """
    import numpy

    import swarm_env

    git = git_commit()
    out: dict[str, Any] = {
        "package": "swarm_env",
        "package_version": swarm_env.__version__,
        "git_commit": None if git is None else git["commit"],
        "git_dirty": None if git is None else git["dirty"],
        "python_version": platform.python_version(),
        "numpy_version": numpy.__version__,
        "platform": sys.platform,
    }
    if scenario is not None:
        out["scenario"] = dict(scenario)
    if variants is not None:
        out["variants"] = {k: dict(v) for k, v in variants.items()}
    if seeds is not None:
        out["seeds"] = [int(s) for s in seeds]
    out.update(extra)
    return out


def scenario_provenance(scenario: Any, records: Iterable[Mapping[str, Any]], **overrides: Any) -> dict[str, Any]:
    """What a scenario run needs to be repeated: ``{"scenario": {id, name, version}, "variants": {label: full
    config}, "seeds": [...]}`` (``overrides`` as given to ``scenario.configs``; seeds in the records' order)."""
    return {
        "scenario": {"id": scenario.id, "name": scenario.name, "version": scenario.version},
        "variants": {label: cfg.to_dict() for label, cfg in scenario.configs(**overrides)},
        "seeds": [int(r["seed"]) for r in records],
    }


def canonical_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments in their one canonical form: every mapping's keys sorted, at every depth (lists keep their
    order). The recorded command and the provenance both store this form, so kwargs typed in any order give the
    same board, byte for byte."""
    def canon(v: Any) -> Any:
        if isinstance(v, Mapping):
            return {str(k): canon(v[k]) for k in sorted(v, key=str)}
        if isinstance(v, list | tuple):
            return [canon(x) for x in v]
        return v

    return canon(dict(kwargs))


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def code_provenance(entry_point: str, checkpoint: str | os.PathLike | None = None) -> dict[str, Any]:
    """Which code a policy ran: ``{"distribution", "version", "module", "source_sha256"}`` of the module of its
    ``"module:attr"`` entry point (the installed distribution that provides the module's top-level package, by
    ``importlib.metadata``, None for a module outside any; the hash of the module's source file), and with a
    ``checkpoint`` its path and ``checkpoint_sha256`` (the file's bytes). A value that cannot be found is None."""
    module = entry_point.partition(":")[0]
    top = module.split(".", 1)[0]
    dists = importlib.metadata.packages_distributions().get(top) or []
    dist = dists[0] if dists else None
    try:
        version = importlib.metadata.version(dist) if dist else None
    except importlib.metadata.PackageNotFoundError:
        version = None
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        spec = None
    origin = spec.origin if spec is not None and spec.has_location else None
    source = origin if origin and os.path.isfile(origin) else None
    out: dict[str, Any] = {
        "distribution": dist,
        "version": version,
        "module": module,
        "source_sha256": file_sha256(source) if source else None,
    }
    if checkpoint is not None:
        path = Path(checkpoint)
        if not path.is_file() and path.with_name(path.name + ".zip").is_file():
            path = path.with_name(path.name + ".zip")  # the learned-policy loader's convention: .zip optional
        out["checkpoint"] = str(checkpoint)
        out["checkpoint_sha256"] = file_sha256(path) if path.is_file() else None
    return out
