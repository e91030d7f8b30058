"""The task: what a robot observes, what it earns, when the goal is reached and what bounds its scores; and the
contract every view of the env, every policy and every checkpoint agrees on.

- ``Task``: the structure-forming task as one object a ``swarm_env.core.Core`` has (its observation layout and
  kernel, its reward, its goal and score hooks). A new observation or reward is a subclass in a file of its own,
  given to ``make_core(config, task=...)`` or the env (``parallel_env(task=...)``); core and config stay as they are.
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

import numba
import numpy as np
from numpy.typing import NDArray

from swarm_env import faults
from swarm_env.bounds import Bounds
from swarm_env.layout import GAP_SCALE_RAD, ObsLayout
from swarm_env.metrics import TickMetrics
from swarm_env.observations import observe_kernel
from swarm_env.ring import TWO_PI, ring_gap

__all__ = [
    "ENV_ID", "ENV_NAME", "GAP_SCALE_RAD", "METADATA_NAME", "HonestView", "ObsLayout", "Task", "action_space",
    "action_spec", "idle_rows", "action_space_for", "layout_for", "observation_space", "reward_kernel", "state_space",
]

if TYPE_CHECKING:
    from gymnasium import spaces

    from swarm_env.config import EnvConfig
    from swarm_env.state import State

ENV_ID = "swarm_env/StructureForming-v0"
"""The env's id in PettingZoo's registry and in checkpoint sidecars."""
ENV_NAME = ENV_ID.split("/", 1)[1]
"""The id without its namespace (``StructureForming-v0``): training run names start with it."""
METADATA_NAME = "swarm_env_structure_forming_v0"
"""``metadata["name"]`` of the PettingZoo env (PettingZoo's naming: lower case, version suffix)."""


def layout_for(config: EnvConfig) -> ObsLayout:
    """The observation layout of ``config`` (``ObsLayout.of``)."""
    return ObsLayout.of(config)


def observation_space(config: EnvConfig, *, active_flag: bool = False) -> spaces.Box:
    """One robot's observation space (float32, bounds from ``ObsLayout.bounds``); with ``active_flag`` one more
    entry, last, in [0, 1]: the PettingZoo env's fixed roster marks live robots with 1 there."""
    return box_of(layout_for(config), active_flag=active_flag)


def box_of(layout: ObsLayout, *, active_flag: bool = False) -> spaces.Box:
    """The observation space of ``layout`` (with ``active_flag``, the fixed roster's last entry in [0, 1])."""
    from gymnasium import spaces

    low, high = layout.bounds()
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


@numba.njit(cache=True)
def reward_kernel(angle, live, lnxt, var_rel, safe, goal, n_alive, w_var, w_unsafe, w_goal, w_local, out):
    """Fill ``out`` (B, N) with each live robot's reward (formula in ``Task.rewards``)."""
    B, N = angle.shape
    ahead = np.zeros(N)
    behind = np.zeros(N)
    for b in range(B):
        n = max(n_alive[b], 1)
        ideal = TWO_PI / n
        team = -w_var * var_rel[b] + w_goal * goal[b] - w_unsafe * (not safe[b])
        for i in range(N):
            if live[b, i]:
                j = lnxt[b, i]
                g = ring_gap(angle, b, i, j)
                ahead[i] = g
                behind[j] = g
        for i in range(N):
            if live[b, i]:
                x = (ahead[i] - behind[i]) / ideal
                out[b, i] = team - w_local * x * x


class Task:
    """The structure-forming task of ``config``: what the robots of a core observe and earn, when they are in the
    goal, and the bounds their scores are normalised by. A ``swarm_env.core.Core`` has one (``core.task``).

    Hooks (each takes the core's ``State``; a subclass overrides the ones it changes):

    - ``layout``: the observation layout (``ObsLayout``); ``observation_space`` / ``state_space`` follow it.
    - ``observe(state)``: (B, N, layout.dim) float32, the observation kernel (module docstring's table).
    - ``rewards(state, metrics)``: (B, N) float32, the reward of the last tick.
    - ``global_state(state)``: (B, 4 N) float32, the centralised critic's state.
    - goal hooks: ``scored(state)``, the robots the goal, the rewards and the bounds count (with adversaries the
      honest ones, ``HonestView``), and ``measure(view, metrics, env_mask)``, the per-tick metrics with the goal
      G(delta) and the safe state S(theta) (``swarm_env.metrics``).
    - score hook: ``bounds()``, the proved lower bounds (``swarm_env.bounds.Bounds``) every record's time / bound
      and ceiling columns are normalised by.

    The core calls ``bind(state)`` once, before its first reset, so that the task sizes its buffers.
    """

    def __init__(self, config: EnvConfig) -> None:
        self.config = config
        self.layout: ObsLayout = layout_for(config)

    # ------------------------------------------------------------------ spaces
    def observation_space(self, *, active_flag: bool = False) -> spaces.Box:
        """One robot's observation space (``box_of(self.layout)``)."""
        return box_of(self.layout, active_flag=active_flag)

    def state_space(self) -> spaces.Box:
        """The global state's space (``global_state``)."""
        return state_space(self.config)

    # ------------------------------------------------------------------ hooks
    def bind(self, state: State) -> None:
        """Size the per-env buffers for ``state`` (B environments of N slots) and choose who is scored."""
        cfg = self.config
        self._gaps = 2 * cfg.k_hops + 2
        self._noise = np.zeros((state.B, state.N, self._gaps)) if cfg.sensor_noise_rad > 0 else None
        self._no_noise = np.zeros((0, 0, 0))
        self._no_lever = np.zeros((0, 0))
        self._range = np.full(state.B, cfg.sensing_range_rad) if cfg.sensing_range_rad is not None else np.zeros(0)
        self.view: State = self.scored(state)

    def scored(self, state: State) -> State:
        """The goal hook of who counts: the state itself, or with adversaries the honest robots' view."""
        return HonestView(state) if state.has_adversaries else state  # type: ignore[return-value]

    def measure(self, view: State, metrics: TickMetrics, env_mask: NDArray[np.bool_]) -> None:
        """The goal hook of what is measured: the metrics of the envs in ``env_mask`` (gaps, S(theta), G(delta),
        fault margin) from the scored ``view``."""
        metrics.update(view, env_mask)

    def bounds(self) -> Bounds:
        """The score hook: the lower bounds of this task's goal (time to G(delta), formation, safe ceiling)."""
        return Bounds(self.config)

    def observe(self, state: State, gap_noise_rad: NDArray[np.float64] | None = None) -> NDArray[np.float32]:
        """A fresh (B, N, dim) float32 array of observations (the module docstring's table).

        Measured gaps carry the config's sensor noise (the same for a given env, tick and robot, however often
        this is called); ``gap_noise_rad`` (B, N, 2k + 2) replaces it.
        """
        cfg = self.config
        out = np.empty((state.B, state.N, self.layout.dim), dtype=np.float32)
        if gap_noise_rad is not None:
            noise = self._checked_noise(gap_noise_rad, (state.B, state.N, self._gaps))
        elif self._noise is not None:
            faults.gap_noise_kernel(state.key, state.tick, cfg.sensor_noise_rad, self._noise)
            noise = self._noise
        else:
            noise = self._no_noise
        observe_kernel(
            state.angle_rad, state.present, state.live, state.speed_radps, state.msg_speed_radps,
            state.countdown_ticks, state.nxt, state.prv, cfg.k_hops, 1.0 / state.tau_radps, noise,
            cfg.privileged_obs, self.sensing_range_now(state),
            state.bias_rad if cfg.sensor_bias_rad > 0 else self._no_lever,
            state.gap_factor if state.has_adversaries else self._no_lever, out,
        )
        return out

    @staticmethod
    def _checked_noise(gap_noise_rad: Any, shape: tuple[int, int, int]) -> NDArray[np.float64]:
        noise = np.asarray(gap_noise_rad)
        if noise.shape != shape or noise.dtype.kind not in "iuf":
            raise ValueError(
                f"gap_noise_rad must be a numeric array of shape (B, N, 2k + 2) = {shape}, got {noise.dtype} "
                f"{noise.shape}"
            )
        noise = np.ascontiguousarray(noise, dtype=np.float64)
        if not np.all(np.isfinite(noise)):
            raise ValueError("gap_noise_rad contains NaN or inf; give finite noise in radians")
        return noise

    def sensing_range_now(self, state: State) -> NDArray[np.float64]:
        """(B,) each env's sensing range this tick, radians (inf outside ``sensing_windows_s``); an empty array
        without a sensing range."""
        windows = self.config.sensing_windows_s
        if not windows or self._range.size == 0:
            return self._range
        t = state.time_s
        on = np.zeros(state.B, dtype=bool)
        for start, end in windows:
            on |= (t >= start) & (t < end)
        return np.where(on, self._range, np.inf)

    def rewards(self, state: State, metrics: TickMetrics) -> NDArray[np.float32]:
        """A fresh (B, N) float32 array of each robot's reward for the last tick (0 for robots not live).

        reward = - reward_var * gap_var_rel - reward_unsafe * (not safe) + reward_goal * goal
                 - reward_local * ((gap_ahead - gap_behind) / (2*pi/n))**2,
        with gap_var_rel = mean((gap / (2*pi/n) - 1)**2) over live robots and gaps measured between live robots
        (with adversaries: the honest robots' ring, and 0 for the adversaries).
        """
        cfg, m, view = self.config, metrics, self.view
        out = np.zeros((state.B, state.N), dtype=np.float32)
        reward_kernel(
            state.angle_rad, view.live, view.lnxt, m.gap_var_rel, m.safe, m.goal, m.n_alive, cfg.reward_var,
            cfg.reward_unsafe, cfg.reward_goal, cfg.reward_local, out,
        )
        return out

    def global_state(self, state: State) -> NDArray[np.float32]:
        """(B, 4N) float32 global state for centralised critics: per slot cos, sin of the angle, live, speed/tau."""
        s = np.stack(
            [
                np.where(state.present, np.cos(state.angle_rad), 0.0),
                np.where(state.present, np.sin(state.angle_rad), 0.0),
                state.live.astype(np.float64),
                state.speed_radps / state.tau_radps,
            ],
            axis=2,
        )
        return s.reshape(state.B, 4 * state.N).astype(np.float32)


class HonestView:
    """The state as the metrics, the rewards and the lower bounds see it when the config has adversaries: only the
    honest robots are live or present, linked by ``hnxt``. An adversary counts neither for the goal G(delta) nor
    for the safe state S(theta) (n is the honest live robots, the gaps are between consecutive honest ones), gets
    reward 0, and is no obstacle of an event's lower bound (a bound that leaves it out stays a lower bound). Every
    other attribute is the state's."""

    def __init__(self, state: State) -> None:
        self._state = state

    def __getattr__(self, name: str) -> Any:
        return getattr(self._state, name)

    @property
    def live(self) -> NDArray[np.bool_]:
        return self._state.live & self._state.honest

    @property
    def present(self) -> NDArray[np.bool_]:
        return self._state.present & self._state.honest

    @property
    def lnxt(self) -> NDArray[np.int64]:
        return self._state.hnxt
