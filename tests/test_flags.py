"""The training scripts' flags, built from a dataclass of arguments (swarm_env.train.flags)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import pytest

from swarm_env.train.flags import add_field_flags, field_docs


@dataclass
class _Args:
    steps: int = 3
    """steps per round"""
    rate: float | None = None
    """a rate, 1/s"""
    name: str = "run"
    """what the run is called"""
    quiet: bool = False
    """print nothing"""
    table: str = "x"
    """set from a file only"""


def _parser(**kw) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="t")
    add_field_flags(p, _Args, **kw)
    return p


def test_each_field_is_a_flag_of_its_type_with_its_docstring_as_help():
    assert field_docs(_Args)["rate"] == "a rate, 1/s"
    ns = _parser().parse_args(["--steps", "5", "--rate", "0.5", "--quiet"])
    assert vars(ns) == {"steps": 5, "rate": 0.5, "name": "run", "quiet": True, "table": "x"}
    assert vars(_parser().parse_args([])) == {"steps": 3, "rate": None, "name": "run", "quiet": False, "table": "x"}
    text = _parser(none_default_text=False).format_help()
    assert "steps per round (default 3)" in text and "print nothing" in text
    assert "a rate, 1/s (default" not in text  # a field without a default says none
    assert "a rate, 1/s (default None)" in _parser().format_help()
    with pytest.raises(SystemExit):
        _parser().parse_args(["--steps", "many"])  # an int flag takes whole numbers only


def test_unset_flags_leave_every_value_to_a_file_and_switch_both_ways():
    p = _parser(skip=("table",), unset=True, default_text=" (default: {})", bool_default_text=True)
    assert vars(p.parse_args([])) == {"steps": None, "rate": None, "name": None, "quiet": None}
    assert p.parse_args(["--no-quiet"]).quiet is False and p.parse_args(["--quiet"]).quiet is True
    assert "print nothing (default: False)" in p.format_help() and "--table" not in p.format_help()
