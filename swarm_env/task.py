"""The task's contract: what every view of the env, every policy and every checkpoint agrees on.

- ``ENV_ID``: the env's registered id (PettingZoo's registry, checkpoint sidecars, run names).
- ``ObsLayout``: where each feature sits in a robot's observation, and the scales that undo its normalisation
  (``layout_for(config)`` builds the one for a config); the kernel that fills it is
  ``swarm_env.observations.observe_kernel``.
- ``observation_space``, ``action_space``, ``state_space``: one robot's Gymnasium spaces, and the global state's.
- ``idle_rows``: which observation rows belong to a slot without a live robot.
- ``ObsLayout.mirror``: the observation of the mirrored ring (the task's reflection symmetry).

Words, used with these meanings everywhere: a *live* robot is controlled, moves and supports the body; a *stuck*
robot is *present* (an obstacle its neighbours see) but not live; an *absent* slot is not present (its robot
crashed, or it is a spare slot nobody has joined yet). A slot that is not live (absent or stuck) observes a row of
zeros, its *idle row*, and its action is ignored.

The local observation of robot i, with k = ``k_hops``, r_1 the next robot counter-clockwise, r_-1 the previous one
(neighbours are the present robots, stuck ones included):

========================  ==========  ===============================================  ====  ====
slice                     size        meaning                                          min   max
========================  ==========  ===============================================  ====  ====
``gaps``                  2k + 2      gaps (r_m, r_m+1) for m = -k-1 .. k, rad / pi    0     2
``speeds``                2k + 1      angular speeds of r_-k .. r_k, / tau             -1    1
``neighbour_live``        2k          1 if r_m (m != 0) is live, 0 if stuck            0     1
``plans``                 1           1 if robot i takes a new command this tick       0     1
``seen``                  2k + 2      with a sensing range only: 1 if gap m is seen    0     1
========================  ==========  ===============================================  ====  ====

so the robot's own gaps are ``gaps[k]`` (behind, clockwise) and ``gaps[k + 1]`` (ahead, counter-clockwise) and its
own speed is ``speeds[k]``. Gaps are scaled by 1/pi so that they lie in [0, 2]; speeds by 1/tau (tau = omega/rad).
With few robots the neighbourhood wraps around the ring (with one robot, every gap is the full turn).

With a sensing range (``EnvConfig.sensing_range_rad``) a robot perceives a neighbour only while the arc from it to
the neighbour is within range, and the local observation ends with ``seen``, aligned with ``gaps``: ``seen[m]`` is 1
when gap m is measured, that is when its far end (r_m+1 ahead, r_m behind) is within range (then so is everything
nearer). A gap that is not seen reads as the range itself (rad / pi: the value of a sensor with no return, never a
zero), a speed or a ``neighbour_live`` entry of a neighbour not seen reads 0; the ``seen`` flag tells these from real
values. Without a sensing range there is no ``seen`` slice and the observation is 6k + 4 long.

With ``privileged_obs`` the observation continues with the whole ring starting at robot i: the gap ahead of each
of the next N robots (rad / pi, -1 past the last robot) and their speeds (/ tau, 0 past the last robot), N being
the number of slots: the idealised global information of the paper's Algorithm 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from gymnasium import spaces

    from swarm_env.config import EnvConfig

ENV_ID = "swarm_env/StructureForming-v0"
"""The env's id in PettingZoo's registry and in checkpoint sidecars."""
ENV_NAME = ENV_ID.split("/", 1)[1]
"""The id without its namespace (``StructureForming-v0``): training run names start with it."""
METADATA_NAME = "swarm_env_structure_forming_v0"
"""``metadata["name"]`` of the PettingZoo env (PettingZoo's naming: lower case, version suffix)."""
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
        return self.local_dim + (2 * self.n_slots if self.privileged else 0)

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


def layout_for(config: EnvConfig) -> ObsLayout:
    """The observation layout of ``config``."""
    return ObsLayout(
        config.k_hops, config.n_slots, config.privileged_obs, config.tau_radps, config.sensing_range_rad is not None
    )


def observation_space(config: EnvConfig, *, active_flag: bool = False) -> spaces.Box:
    """One robot's observation space (float32, bounds from ``ObsLayout.bounds``); with ``active_flag`` one more
    entry, last, in [0, 1]: the PettingZoo env's fixed roster marks live robots with 1 there."""
    from gymnasium import spaces

    low, high = layout_for(config).bounds()
    if active_flag:
        low, high = np.append(low, np.float32(0.0)), np.append(high, np.float32(1.0))
    return spaces.Box(low, high, dtype=np.float32)


def action_space(config: EnvConfig) -> spaces.Space:
    """One robot's action space: ``Box(-1, 1, (1,))`` (a fraction of tau) or ``Discrete(3)`` (-tau, stop, +tau)."""
    return action_space_for(config.action_type)


def action_space_for(action_type: str) -> spaces.Space:
    """The action space of ``action_type`` (``"continuous"`` or ``"discrete"``; ValueError otherwise)."""
    from gymnasium import spaces

    if action_type == "continuous":
        return spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    if action_type == "discrete":
        return spaces.Discrete(3)
    raise ValueError(f"action_type must be 'continuous' or 'discrete', got {action_type!r}")


def state_space(config: EnvConfig) -> spaces.Box:
    """The global state's space, (4 N,): per slot cos, sin of its angle, live flag, speed / tau (``Core.state``)."""
    from gymnasium import spaces

    n = config.n_slots
    low = np.tile(np.array([-1, -1, 0, -1], dtype=np.float32), n)
    return spaces.Box(low, np.ones(4 * n, dtype=np.float32), dtype=np.float32)


def action_spec(config: EnvConfig) -> dict[str, Any]:
    """The action space as plain data (what a checkpoint sidecar records)."""
    if config.action_type == "continuous":
        return {"action_type": "continuous", "shape": [1], "low": -1.0, "high": 1.0}
    return {"action_type": "discrete", "n": 3}


def idle_rows(obs: NDArray[Any], layout: ObsLayout | None = None) -> NDArray[np.bool_]:
    """(...,) True for the rows of ``obs`` (..., dim) that belong to a slot without a live robot (all zeros).

    With the ``layout`` it is cheap and still exact: a live robot's own two gaps sum to more than 0 unless sensor
    noise clipped both to 0, so the full all-zeros check runs only on the rows where they do.
    """
    obs = np.asarray(obs)
    rows = obs.reshape(-1, obs.shape[-1])
    if layout is None:
        return ~np.any(rows != 0.0, axis=1).reshape(obs.shape[:-1])
    idle = (rows[:, layout.own_gap_ahead] + rows[:, layout.own_gap_behind]) == 0.0
    if idle.any():
        cand = np.flatnonzero(idle)
        idle[cand] = ~np.any(rows[cand] != 0.0, axis=1)
    return idle.reshape(obs.shape[:-1])
