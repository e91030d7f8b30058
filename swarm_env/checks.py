"""What counts as a number at a public entry point: one rule, one message style.

A *real* is a Python or numpy real number: ``3``, ``0.5``, ``np.float32(0.5)``, ``np.int64(3)``, a
``fractions.Fraction``, or a 0-d numeric numpy array (what a parameter sweep hands over). A bool is not a number
here (``True`` is an ``int`` to Python, never a length or a rate to us), nor is a string, nor is a value that does
not fit a float (``10**400``). An *integer* is a Python or numpy integer, not a bool.

Every entry that takes a number checks it with these helpers (``EnvConfig``, ``PhysicsParams``, ``run_transport``,
``start_transport``, the fault events, the lower bound), so a numpy scalar that one accepts the others accept too.
A refusal is a ``ValueError`` of the form ``"<name> must be a finite number > 0 (seconds), got 'abc'"``: what the
value must be, in what unit, and what came in. This module imports nothing of the package.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

__all__ = ["finite", "finite_or_none", "integer", "is_int", "is_plain", "is_real", "positive", "shown"]


def is_int(x: Any) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def is_real(x: Any) -> bool:
    """A Python or numpy real number (a ``Fraction`` too), not a bool."""
    return isinstance(x, (numbers.Real, np.floating, np.integer)) and not isinstance(x, (bool, np.bool_))


def is_plain(x: Any) -> bool:
    """A Python ``int`` or ``float`` itself (what JSON holds), not a numpy scalar, a Fraction or a bool."""
    return type(x) in (int, float)


def finite_or_none(x: Any) -> float | None:
    """``float(x)`` for a finite real (a 0-d numeric array too); None for anything else, a value that does not fit a
    float (a huge int or Fraction) included."""
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x[()]
    if not is_real(x):
        return None
    try:
        v = float(x)
    except (OverflowError, ValueError, TypeError):
        return None
    return v if math.isfinite(v) else None


def shown(x: Any) -> str:
    """A value for an error message, cut to one short line (a huge int or a long list stays readable)."""
    try:
        text = repr(x)
    except Exception:  # noqa: BLE001 - a value whose repr fails is still shown by its type
        text = f"<{type(x).__name__}>"
    return text if len(text) <= 80 else text[:77] + "..."


def _bound(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    return (" " + " and ".join(parts)) if parts else ""


def finite(
    x: Any,
    name: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
    hint: str = "",
) -> float:
    """``x`` as a float when it is a finite real within the bounds given; else ``ValueError``.

    The message reads ``"<name> must be a finite number <bounds> (<unit>), got <x>"``, then ``"; <hint>"``.
    """
    v = finite_or_none(x)
    ok = (
        v is not None
        and (lo is None or (v > lo if lo_open else v >= lo))
        and (hi is None or (v < hi if hi_open else v <= hi))
    )
    if not ok:
        unit_text = f" ({unit})" if unit else ""
        hint_text = f"; {hint}" if hint else ""
        raise ValueError(
            f"{name} must be a finite number{_bound(lo, hi, lo_open, hi_open)}{unit_text}, got {shown(x)}{hint_text}"
        )
    assert v is not None
    return v


def positive(x: Any, name: str, *, unit: str = "", hint: str = "") -> float:
    """``x`` as a float when it is a finite real > 0; else ``ValueError`` (see ``finite``)."""
    return finite(x, name, lo=0.0, lo_open=True, unit=unit, hint=hint)


def integer(x: Any, name: str, *, lo: int | None = None, hi: int | None = None) -> int:
    """``x`` as an int when it is an integer (Python or numpy, not a bool) within ``lo..hi``; else ``ValueError``."""
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x[()]
    ok = is_int(x) and (lo is None or x >= lo) and (hi is None or x <= hi)
    if not ok:
        if lo is not None and hi is not None:
            bound = f" in [{lo}, {hi}]"
        else:
            bound = f" >= {lo}" if lo is not None else (f" <= {hi}" if hi is not None else "")
        raise ValueError(f"{name} must be an integer{bound}, got {shown(x)}")
    return int(x)


def exact_keys(d: Any, names: set[str], where: str, what: str) -> None:
    """ValueError, naming ``where``, unless ``d`` is a dict whose keys are exactly ``names`` (a set of ``what``)."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a mapping of {what}, got {type(d).__name__}")
    missing, extra = sorted(names - set(d)), sorted(set(d) - names)
    if missing or extra:
        raise ValueError(f"{where}: missing {missing or 'nothing'}, unknown {extra or 'nothing'}; a {what[:-1]} set "
                         f"names exactly {sorted(names)}")


def row_flags(flags: Any, m: int, name: str = "episode_start") -> np.ndarray:
    """``flags`` as (m,) contiguous bools, one per row: None is False for every row, a single flag holds for every
    row; any other count raises ValueError naming ``name``."""
    if flags is None:
        return np.zeros(m, dtype=np.bool_)
    out = np.asarray(flags, dtype=np.bool_).reshape(-1)
    if out.size == 1:
        return np.full(m, bool(out[0]))
    if out.shape != (m,):
        raise ValueError(f"{name} must have one flag per row ({m}), got {np.shape(flags)}")
    return np.ascontiguousarray(out)
