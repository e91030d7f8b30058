"""docs/design.md's layer list matches the imports: each module imports only the modules listed below it.

The list is read from the page's code block (one entry a line, a folder such as ``evaluation/`` standing for every
module in it); each module's imports, lazy ones inside functions included, are read with ``ast``. The exceptions
the page names in prose are the only ones allowed.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "swarm_env"
ALLOWED = {("core", "physics")}
"""(importer, imported) pairs the page names as exceptions: the core builds the pymunk backend only when a config
asks for it."""


def layers() -> list[str]:
    """The entries of the swarm_env/ block of docs/design.md, top (imports most) to bottom: ``core``,
    ``evaluation`` (a folder), ..."""
    text = (ROOT / "docs" / "design.md").read_text()
    block = text.split("## Layers", 1)[1].split("```", 2)[1]
    below = block.split("swarm_env/", 1)[1]
    return [m.group(1) for m in re.finditer(r"^  ([a-z_]+)(?:\.py|/)\s", below, re.M)]


def unit_of(path: Path) -> str:
    """The layer entry a module file belongs to: its folder under swarm_env, or its own name."""
    rel = path.relative_to(PKG)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported_units(path: Path) -> set[str]:
    """The swarm_env layer entries a module imports (lazy imports inside functions included)."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for n in names:
            parts = n.split(".")
            if parts[0] == "swarm_env" and len(parts) > 1 and ((PKG / parts[1]).is_dir()
                                                               or (PKG / f"{parts[1]}.py").exists()):
                out.add(parts[1])
    return out


def test_the_layer_list_names_every_module_once():
    listed = layers()
    assert len(listed) == len(set(listed)), "an entry is listed twice"
    present = {unit_of(p) for p in PKG.rglob("*.py")} - {"__init__", "__main__"}
    assert present <= set(listed), f"modules missing from docs/design.md's layer list: {sorted(present - set(listed))}"


def test_each_module_imports_only_what_is_listed_below_it():
    order = {name: k for k, name in enumerate(layers())}
    wrong = []
    for path in sorted(PKG.rglob("*.py")):
        me = unit_of(path)
        if me not in order:
            continue
        for other in imported_units(path) - {me}:
            if other in order and order[other] <= order[me] and (me, other) not in ALLOWED:
                wrong.append(f"{path.relative_to(ROOT)} imports swarm_env.{other}, listed above it")
    assert not wrong, "docs/design.md's layers do not match the imports:\n" + "\n".join(wrong)


def test_the_check_reads_lazy_imports_and_the_page_order():
    order = layers()
    assert order.index("core") < order.index("metrics") and "metrics" in imported_units(PKG / "core.py")
    # make_core's import of the pymunk backend sits inside a function: it is read, and allowed by name only
    assert "physics" in imported_units(PKG / "core.py") and ("core", "physics") in ALLOWED


def test_no_package_test_imports_the_studies():
    """The studies (not installed) import the package, never the other way round, and the package's tests
    (tests/) do not lean on them either: a study's own tests live in studies/tests/."""
    wrong = []
    for path in sorted((ROOT / "tests").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            wrong += [f"{path.name} imports {n}" for n in names if n.split(".")[0] == "studies"]
    assert not wrong, wrong
