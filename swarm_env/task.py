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

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.layout import GAP_SCALE_RAD, ObsLayout

__all__ = [
    "ENV_ID", "ENV_NAME", "GAP_SCALE_RAD", "METADATA_NAME", "ObsLayout", "action_space", "action_spec", "idle_rows",
    "action_space_for", "layout_for", "observation_space", "state_space",
]

if TYPE_CHECKING:
    from gymnasium import spaces

    from swarm_env.config import EnvConfig

ENV_ID = "swarm_env/StructureForming-v0"
"""The env's id in PettingZoo's registry and in checkpoint sidecars."""
ENV_NAME = ENV_ID.split("/", 1)[1]
"""The id without its namespace (``StructureForming-v0``): training run names start with it."""
METADATA_NAME = "swarm_env_structure_forming_v0"
"""``metadata["name"]`` of the PettingZoo env (PettingZoo's naming: lower case, version suffix)."""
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
