"""User-facing text speaks of the project, not of how it was made: no issue numbers, no ownership, no scratch paths.

Scanned: the README, docs/, benchmarks/, everything that ships in the package (code, docstrings, data files) and
every ``--help`` of the ``swarm-env`` command. Links to third-party trackers (``github.com/<org>/<repo>/issues/<n>``)
are citations and are allowed.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from swarm_env.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = re.compile(
    r"\bissues? ?#?\d+|\bissue-\d+|\bthe issue'?s?\b|\bengineers?\b|\bthe lead\b|\bowners?\b|\bnot ours\b"
    r"|/tmp/(?!pytest)|/work/|\.\./shared\b|\bNOTES\.md\b",
    re.IGNORECASE,
)
CITATION = re.compile(r"github\.com/[\w.-]+/[\w.-]+/issues/\d+")


def _shipped_and_docs() -> list[Path]:
    try:
        files = subprocess.run(["git", "ls-files"], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    roots = ("swarm_env/", "baselines/", "agents/", "train/", "docs/", "benchmarks/", "studies/templates/")
    keep = [ROOT / f for f in files.split() if f == "README.md" or f.startswith(roots)]
    return [p for p in keep if p.suffix in {".py", ".md", ".toml", ".txt", ".json"} and p.is_file()]


def _offences(text: str) -> list[str]:
    return [m.group(0) for m in FORBIDDEN.finditer(CITATION.sub("", text))]


def test_the_scanner_finds_what_it_looks_for():
    assert _offences("the targets of issue 6") == ["issue 6"]
    assert _offences("another engineer's file") == ["engineer"]
    assert _offences("reported to the core's owners") == ["owners"]
    assert _offences("--out /tmp/final2") == ["/tmp/"]
    assert _offences("the model (../shared/paper/NOTES.md)") == ["../shared", "NOTES.md"]
    assert _offences("see [SuperSuit #71](https://github.com/Farama-Foundation/SuperSuit/issues/71)") == []


def test_the_scan_covers_the_docs_the_benchmarks_and_the_package():
    scanned = {p.relative_to(ROOT).parts[0] for p in _shipped_and_docs()}
    assert {"README.md", "docs", "benchmarks", "swarm_env", "baselines", "agents", "train"} <= scanned


def test_no_file_users_read_speaks_of_our_process():
    bad = {str(p.relative_to(ROOT)): found for p in _shipped_and_docs() if (found := _offences(p.read_text()))}
    assert not bad, bad


def test_no_help_text_speaks_of_our_process():
    parser = build_parser()
    texts = [parser.format_help()]
    for action in parser._subparsers._group_actions:  # every subcommand's own --help
        texts += [sub.format_help() for sub in action.choices.values()]
    assert len(texts) > 3
    bad = [found for t in texts if (found := _offences(t))]
    assert not bad, bad
