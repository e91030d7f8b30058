"""Every backticked ``swarm_env.*`` name in the docs and the README names something that exists.

A name resolves when its longest importable module prefix imports and each remaining part is an attribute (or a
dataclass field) of what came before. A module whose import needs an optional extra that is not installed (BenchMARL
lives in its own venv) is read with ``ast`` instead: its top-level definitions and their class bodies.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NAME = re.compile(r"`(swarm_env(?:\.[A-Za-z_][A-Za-z0-9_]*)+)(?:\([^`]*\))?`")
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]


def _names_in_source(module: str) -> dict[str, set[str]]:
    """Top-level names of a module's source -> the names defined in their bodies (classes)."""
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None
    tree = ast.parse(Path(spec.origin).read_text())
    out: dict[str, set[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            out[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef | ast.ClassDef)} | {
                t.id for n in node.body if isinstance(n, ast.Assign | ast.AnnAssign)
                for t in (n.targets if isinstance(n, ast.Assign) else [n.target]) if isinstance(t, ast.Name)}
        elif isinstance(node, ast.FunctionDef):
            out[node.name] = set()
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                if isinstance(t, ast.Name):
                    out[t.id] = set()
    return out


def _findable(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ImportError:  # its parent package needs the missing extra: the name is the module's attribute
        return False


def resolves(name: str) -> bool:
    """Whether a dotted ``swarm_env`` name names a module, an attribute or dataclass field of one, or an entry-point
    group the package reads."""
    from swarm_env.evaluation.versions import ENTRY_POINT_GROUP

    if name == ENTRY_POINT_GROUP:
        return True
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        module = ".".join(parts[:i])
        try:
            obj = importlib.import_module(module)
        except ModuleNotFoundError as err:
            if err.name is not None and err.name.split(".")[0] != "swarm_env" and _findable(module):
                rest = parts[i:]  # the module exists but needs an extra that is not installed
                defined = _names_in_source(module)
                return not rest or (rest[0] in defined and (len(rest) == 1 or
                                                            (len(rest) == 2 and rest[1] in defined[rest[0]])))
            continue
        break
    else:
        return False
    for part in parts[i:]:
        if hasattr(obj, part):
            obj = getattr(obj, part)
        elif dataclasses.is_dataclass(obj) and part in {f.name for f in dataclasses.fields(obj)}:
            obj = None  # a field of a dataclass type: nothing below it to follow
        else:
            return False
    return True


def test_the_resolver_tells_real_names_from_made_up_ones():
    assert resolves("swarm_env.metrics.TickMetrics.safe")  # a dataclass field
    assert resolves("swarm_env.evaluation.scenarios.get_scenario")
    assert resolves("swarm_env.evaluation.versions.v2")
    assert not resolves("swarm_env.core.path_advance")  # lives in swarm_env.dynamics
    assert not resolves("swarm_env.metrics.TickMetrics.nonsense")
    assert not resolves("swarm_env.no_such_module.thing")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_backticked_swarm_env_name_resolves(doc):
    unresolved = sorted({m.group(1) for m in NAME.finditer(doc.read_text()) if not resolves(m.group(1))})
    assert not unresolved, f"{doc.name} names what does not exist: {', '.join(unresolved)}"
