"""Command-line flags from a dataclass of arguments: one ``--field-name`` per field, its docstring the help.

The training scripts declare their arguments as a dataclass with a docstring under each field (what ``--help``
shows) and build their parser with :func:`add_field_flags`.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
from collections.abc import Collection

_TYPES = {"int": int, "float": float, "str": str}


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of the dataclass ``cls``, by field name (fields without one: absent)."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs = {}
    for a, b in zip(body, body[1:]):
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
            docs[a.target.id] = str(b.value.value)  # type: ignore[union-attr]
    return docs


def add_field_flags(parser: argparse.ArgumentParser, cls: type, *, skip: Collection[str] = (), unset: bool = False,
                    default_text: str = " (default {})", bool_default_text: bool = False,
                    none_default_text: bool = True) -> None:
    """Add ``--name-with-dashes`` for every field of the dataclass ``cls`` not in ``skip``, help from its docstring.

    A ``bool`` field is a switch; another field takes a value of its annotation's first type (``int``, ``float``
    or ``str``: ``float | None`` takes a float). ``unset``: every flag defaults to None (so that a value from a file
    stands unless the flag is given) and a switch is ``--name``/``--no-name``; otherwise each flag defaults to its
    field's default and a switch only turns on. ``default_text`` (formatted with the field's default) follows the
    help of every field that takes a value, of a switch too with ``bool_default_text``, of a field whose default
    is None only with ``none_default_text``.
    """
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        doc = docs.get(f.name, "").strip()
        default = f.default
        shown = (f.type != "bool" or bool_default_text) and (default is not None or none_default_text)
        text = doc + (default_text.format(default) if shown else "")
        if f.type == "bool":
            action = argparse.BooleanOptionalAction if unset else "store_true"
            parser.add_argument(flag, action=action, help=text, **({"default": None} if unset else {}))
        else:
            kind = _TYPES[str(f.type).split(" ")[0]]
            parser.add_argument(flag, type=kind, default=None if unset else default, help=text)
