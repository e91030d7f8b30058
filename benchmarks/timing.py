"""What the side-by-side benchmark scripts share: a workload to time, its calibration, one timed run, and the
versions of the packages measured."""

from __future__ import annotations

import importlib.metadata
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field


@dataclass
class Workload:
    """A loop to time: ``run(n)`` advances n steps and returns how many units (agent-, robot- or env-steps) it did.

    ``unit``: what a rate counts per second; ``group``: the column the script shows it in (a backend), if any;
    ``rates``: one rate per timed run; ``steps``: the steps of a timed run (``calibrate``)."""

    name: str
    unit: str
    run: Callable[[int], int]
    rates: list[float] = field(default_factory=list)
    steps: int = 0
    group: str = ""


def calibrate(w: Workload, chunk_s: float, *, warmup: int, first: int, factor: int, long_s: float,
              most: int) -> None:
    """Warm ``w`` up (numba compilation, first resets) with ``warmup`` steps, then time ``first``, ``first *
    factor``, ... steps until a run lasts ``long_s`` seconds or reaches ``most`` steps, and set ``w.steps`` so
    that a timed run lasts about ``chunk_s`` seconds."""
    w.run(warmup)
    n = first
    while True:
        t0 = time.perf_counter()
        w.run(n)
        dt = time.perf_counter() - t0
        if dt >= long_s or n >= most:
            break
        n *= factor
    w.steps = max(1, math.ceil(n * chunk_s / max(dt, 1e-9)))


def measure(w: Workload) -> None:
    """Time one run of ``w.steps`` steps and append its rate (units per second) to ``w.rates``."""
    t0 = time.perf_counter()
    units = w.run(w.steps)
    w.rates.append(units / (time.perf_counter() - t0))


def package_versions(packages: Iterable[str], missing: str = "not installed") -> dict[str, str]:
    """The installed version of each package, by name (``missing`` where it is not installed)."""
    out = {}
    for pkg in packages:
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = missing
    return out
