"""The observation layout: where each feature sits in a robot's observation, and the scales that undo its
normalisation. ``swarm_env.task`` documents the observation table and builds the layout of a config
(``task.layout_for``); the kernel that fills it is ``swarm_env.observations.observe_kernel``. This module imports
nothing else of the package, so that the config can size its observations with the one formula (``ObsLayout.dim``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

GAP_SCALE_RAD = math.pi
"""Multiply a gap feature by this to get radians."""


@dataclass(frozen=True)
class ObsLayout:
    """Index ranges of the observation vector, and the scales that undo its normalisation (module docstring)."""

    k_hops: int
    n_slots: int
    privileged: bool
    tau_radps: float
    sensing: bool = False
    """The local observation ends with the ``seen`` flags (a sensing range is set)."""

    @property
    def gaps(self) -> slice:
        return slice(0, 2 * self.k_hops + 2)

    @property
    def own_gap_behind(self) -> int:
        return self.k_hops

    @property
    def own_gap_ahead(self) -> int:
        return self.k_hops + 1

    @property
    def speeds(self) -> slice:
        s = 2 * self.k_hops + 2
        return slice(s, s + 2 * self.k_hops + 1)

    @property
    def own_speed(self) -> int:
        return 2 * self.k_hops + 2 + self.k_hops

    @property
    def neighbour_live(self) -> slice:
        s = 4 * self.k_hops + 3
        return slice(s, s + 2 * self.k_hops)

    @property
    def plans(self) -> int:
        return 6 * self.k_hops + 3

    @property
    def seen(self) -> slice:
        """The ``seen`` flags (empty without a sensing range)."""
        s = 6 * self.k_hops + 4
        return slice(s, s + (2 * self.k_hops + 2 if self.sensing else 0))

    @property
    def local_dim(self) -> int:
        return 6 * self.k_hops + 4 + (2 * self.k_hops + 2 if self.sensing else 0)

    @property
    def ring_gaps(self) -> slice:
        return slice(self.local_dim, self.local_dim + self.n_slots)

    @property
    def ring_speeds(self) -> slice:
        return slice(self.local_dim + self.n_slots, self.local_dim + 2 * self.n_slots)

    @property
    def dim(self) -> int:
        """Features of one robot's observation: the one observation-size formula."""
        return self.local_dim + (2 * self.n_slots if self.privileged else 0)

    @property
    def floats(self) -> int:
        """Observation floats of one environment: slots x ``dim``."""
        return self.n_slots * self.dim

    @classmethod
    def of(cls, config: Any, tau_radps: float | None = None) -> ObsLayout:
        """The layout of an ``EnvConfig`` (its k_hops, slots, privileged_obs and sensing range); ``tau_radps``
        replaces the config's speed scale (the config's own validation sizes observations before it has one)."""
        return cls(config.k_hops, config.n_slots, config.privileged_obs,
                   config.tau_radps if tau_radps is None else tau_radps, config.sensing_range_rad is not None)

    def bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """(low, high) arrays of the observation space."""
        low = np.zeros(self.dim, dtype=np.float32)
        high = np.ones(self.dim, dtype=np.float32)
        low[self.gaps], high[self.gaps] = 0.0, 2.0
        low[self.speeds] = -1.0
        if self.privileged:
            low[self.ring_gaps], high[self.ring_gaps] = -1.0, 2.0
            low[self.ring_speeds] = -1.0
        return low, high

    def to_dict(self) -> dict[str, list[int] | int]:
        """The index ranges as [start, stop) pairs (``plans`` as its index): what a checkpoint sidecar records."""
        out: dict[str, list[int] | int] = {
            "gaps": [self.gaps.start, self.gaps.stop],
            "speeds": [self.speeds.start, self.speeds.stop],
            "neighbour_live": [self.neighbour_live.start, self.neighbour_live.stop],
            "plans": self.plans,
        }
        if self.sensing:
            out["seen"] = [self.seen.start, self.seen.stop]
        if self.privileged:
            out["ring_gaps"] = [self.ring_gaps.start, self.ring_gaps.stop]
            out["ring_speeds"] = [self.ring_speeds.start, self.ring_speeds.stop]
        return out

    def mirror(self) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
        """(perm, sign) with ``o[..., perm] * sign`` the local observation of the mirrored ring.

        Reflecting the ring (clockwise <-> counter-clockwise) reverses the order of the gaps, of the speeds, of
        the neighbour flags and of the ``seen`` flags, negates every speed and keeps ``plans``. Local observation
        only: ValueError with ``privileged`` (the ring part would have to be re-read backwards with a data-dependent
        length).
        """
        if self.privileged:
            raise ValueError("the mirror image is defined for the local observation only (privileged_obs=False)")

        def rev(s: slice) -> NDArray[np.int64]:
            return np.arange(s.start, s.stop)[::-1]

        perm = np.concatenate([rev(self.gaps), rev(self.speeds), rev(self.neighbour_live), [self.plans],
                               rev(self.seen)])
        sign = np.ones(self.local_dim, dtype=np.float32)
        sign[self.speeds] = -1.0
        return perm.astype(np.int64), sign

    @classmethod
    def local(cls, dim: int, tau_radps: float = 1.0) -> ObsLayout:
        """The local layout (no privileged part) of an observation of ``dim`` features; ValueError if no k_hops
        gives that size (6 k + 4, k >= 1)."""
        if not (isinstance(dim, (int, np.integer)) and dim >= 10 and (dim - 4) % 6 == 0):
            raise ValueError(
                f"a local observation has 6 k + 4 features (k = k_hops >= 1, no privileged_obs), got {dim}"
            )
        return cls(int(dim - 4) // 6, 1, False, tau_radps)
