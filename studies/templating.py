"""Markdown reports from template files: ``render("reproduction.md", **values)``.

A template is a text file in ``studies/templates/`` with ``str.format`` fields (``{name}``, ``{table[key]:.1f}``;
a literal brace is doubled). The study computes every value; the template holds the words.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

TEMPLATES = Path(__file__).resolve().parent / "templates"


def render(name: str, /, **values: Any) -> str:
    """The template ``name`` with its fields filled from ``values`` (KeyError names a field left unset)."""
    return (TEMPLATES / name).read_text(encoding="utf-8").format_map(values)
