"""# StructureForming

| | |
|---|---|
| Import | `swarm_env.make("swarm_env/StructureForming-v0", **config)`; `swarm_env.parallel_env(**config)` |
| Actions | Continuous (default) or discrete |
| Parallel API | Yes |
| Manual control | No |
| Agents | `["robot_0", ..., "robot_{n-1}"]` + spare slots in `possible_agents`; `fixed_roster=True`: all of them |
| Action shape | (1,) continuous, or Discrete(3) |
| Action values | [-1, 1] x tau rad/s; or {0: -tau, 1: stop, 2: +tau} |
| Observation shape | (6 k + 4,), k = `k_hops` (+ 2 k + 2 `seen`, + 2 N `privileged_obs`, + 1 `active` `fixed_roster`) |
| State shape | (4 N,) |

This module is a thin view of the batched core (`swarm_env.core.Core` with one environment): it converts arrays
to per-agent dicts and back, and nothing else. The class docstring is the documentation page.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from swarm_env.config import EnvConfig, as_config
from swarm_env.core import Core, make_core
from swarm_env.state import RESET_OPTIONS
from swarm_env.task import ENV_ID, METADATA_NAME, action_space

__all__ = ["ENV_ID", "NOT_YET", "StructureFormingEnv", "env", "parallel_env", "raw_env"]
NOT_YET = -1.0
INFO_SETS = ("full", "lean")
"""The values of the env's ``infos`` argument: every metric, or ``active`` only."""
ENV_ARGUMENTS = ("config", "seed", "render_mode", "max_cycles", "fixed_roster", "infos", "task")
"""The env's own keyword arguments, besides the ``EnvConfig`` fields."""
"""The value of a time info that is not defined yet (``time_to_goal_s`` before the goal, ...): a negative time, never
NaN, so that infos compare equal with ``==`` (PettingZoo's seed tests) and stack into tensors. The episode record
keeps None for the same cases."""



class UnknownAgentError(KeyError, ValueError):
    """An agent name the env does not have: a ValueError that says which names it has (and a KeyError, as a dict
    lookup of the name would raise)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""

class StructureFormingEnv(ParallelEnv):
    """Robots spread around a convex body so that it can be lifted safely, each seeing only its neighbours.

    ## Description
    The task of "Self-Stabilizing Structure Forming Algorithms for Distributed Multi-Robot Systems": n robots on
    the boundary of a convex body O move along it, never passing each other, until every gap between neighbours
    (angles around the centre of gravity gc) is at most 2*pi/n + delta (the goal state G) and, above all, no gap
    exceeds theta (the safe state S: every window of angle theta holds a robot). A robot sees only its k nearest
    neighbours on each side and plans at its own period, with its own phase (the paper's Algorithm 2 model).

    ## Action Space
    Continuous (``action_type="continuous"``): ``Box(-1, 1, (1,), float32)``, the commanded angular speed as a
    fraction of tau = omega / rad (positive = counter-clockwise, towards the next robot). Finite values outside
    [-1, 1] are clipped; NaN or inf raises ``ValueError``. Discrete: ``Discrete(3)``, 0 = -tau, 1 = stop,
    2 = +tau. A robot only takes a new command on ticks where it plans (observation ``plans`` = 1); at other ticks
    its action is ignored and it keeps its last command.

    ## Observation Space
    ``Box(low, high, (6k+4,), float32)``, k = ``k_hops``; the layout (see ``swarm_env.observations``):

    | index | meaning | min | max |
    |---|---|---|---|
    | 0 .. 2k+1 | gaps between consecutive robots r_m, r_m+1 for m = -k-1 .. k, rad / pi | 0 | 2 |
    | k, k+1 | of which the robot's own gap behind (clockwise) and ahead (counter-clockwise) | 0 | 2 |
    | 2k+2 .. 4k+2 | angular speeds of r_-k .. r_k (own at 3k+2), / tau | -1 | 1 |
    | 4k+3 .. 6k+2 | 1 if neighbour r_m (m != 0) is live, 0 if it is a stuck obstacle | 0 | 1 |
    | 6k+3 | 1 if the robot takes a new command this tick | 0 | 1 |
    | 6k+4 .. 8k+5 | with ``sensing_range_rad`` only: ``seen``, 1 if gap m (as above) is within range | 0 | 1 |

    With a sensing range, a gap out of range reads as the range (rad / pi) and a speed or live flag of a neighbour
    out of range reads 0, their ``seen`` flag 0.

    With ``privileged_obs=True`` 2N entries follow (N = slots): the gap ahead of each robot around the ring starting
    at this one (rad / pi, -1 past the last robot) and their speeds (/ tau), for the paper's Algorithm 1.
    With ``fixed_roster=True`` one last entry follows: ``active``, 1 for a live robot, 0 for an absent one (whose
    other entries are then all 0).

    ## Rosters: dynamic (default) and fixed
    By default ``agents`` holds the live robots: a robot that crashes or gets stuck is terminated and leaves
    ``agents``, a robot that joins (fault ``join``) appears in ``agents`` and in the dicts from its first tick,
    as PettingZoo's API allows. Frameworks that need one fixed set of agents per episode (SuperSuit's
    vectorisation, TorchRL's ``PettingZooWrapper``, RLlib's new API stack) get ``fixed_roster=True``:
    ``agents == possible_agents`` from reset to the time limit, and an absent robot (a spare slot not yet joined,
    crashed, stuck) stays in every dict, observes zeros with ``active`` = 0, gets reward 0 and has its action
    ignored. Nobody is terminated in that mode; every agent is truncated together at the time limit.

    ## Rewards
    Every live robot gets, each tick: ``- reward_var * gap_var_rel - reward_unsafe * (not safe) + reward_goal *
    goal - reward_local * ((gap_ahead - gap_behind) / (2*pi/n))**2``, where gap_var_rel = mean((gap / (2*pi/n) -
    1)**2) is the paper's Lemma 2 variance relative to the ideal gap. Always finite. With adversaries
    (``adversary_share``) n, the gaps, S and G are the honest robots', and an adversary gets 0.

    ## Starting State
    n robots at angles drawn uniformly among configurations with every gap >= the least separation; robot index
    increases counter-clockwise. Planning periods drawn in [kappa_min, kappa_max] ticks and phases in [0, period)
    (all 0 with ``synchronous``). ``reset(options={"angles": [...], "phases": [...], "periods": [...]})`` pins any
    of them exactly (angles in radians around gc, any order: robot i starts at angles[i]).

    ## Episode End
    Truncation: after ``episode_s`` seconds of simulated time (``round(episode_s / tick_s)`` steps; or give
    ``max_cycles`` steps, as MPE does) every agent is truncated. Termination (dynamic roster only): a robot that
    leaves the structure (crash or stuck failures, see ``swarm_env.faults``) is terminated. The episode
    does not end at the goal: a self-stabilising structure has to stay there.

    ## Arguments
    Every field of ``swarm_env.EnvConfig`` as a keyword (unknown keys raise ``ValueError``), plus:

    | argument | meaning |
    |---|---|
    | ``config`` | an ``EnvConfig`` (or dict) to start from |
    | ``seed`` | seed of the first ``reset()`` when it gets none |
    | ``render_mode`` | None, ``"rgb_array"`` or ``"human"`` |
    | ``max_cycles`` | episode length in steps (ticks), instead of ``episode_s`` (not both) |
    | ``fixed_roster`` | False (default: ``agents`` = live robots) or True (``agents`` = ``possible_agents``) |
    | ``infos`` | ``"full"`` (default: every metric, see Infos) or ``"lean"`` (``active`` only) |
    | ``task`` | a ``swarm_env.task.Task`` class: what the robots observe and earn (default: this page's task) |

    The levers (fields of ``EnvConfig``, all off by default; docs/benchmark.md, "Levers for v3 tracks"). A policy
    built by name gets ``config.public()``, in which the fields marked hidden raise when read.

    | field | meaning | default |
    |---|---|---|
    | ``sensing_range_rad`` | a neighbour farther than this arc (radians around gc) is not seen (``seen``) | None |
    | ``sensing_windows_s`` | ``(start_s, end_s)`` windows in which the range applies; () all episode | () |
    | ``draw`` (hidden) | ``{field: (low, high)}`` drawn per episode by ``resolve(seed)``; an env refuses it | () |
    | ``drawn`` (hidden) | the values ``resolve`` drew (one episode's config) | () |
    | ``sensor_bias_rad`` (hidden) | largest per-robot bias: gaps ahead read b more, behind b less, radians | 0.0 |
    | ``adversary_share`` (hidden) | (low, high) share of the robots that are adversaries, drawn per episode | (0, 0) |
    | ``adversary_behaviours`` (hidden) | drawn per episode among ``lie_speed``, ``lie_gaps``, ``split`` | all three |
    | ``adversary_lie`` (hidden) | size of a lie: +/- this x tau broadcast, or gaps x (1 + this)^(+/-1) | 1.0 |
    | ``speed_factor_range`` (hidden) | (low, high) in (0, 1]: each robot's share of ``max_speed_mps`` | (1, 1) |

    ## Infos
    ``infos[agent]`` holds finite numbers and booleans only, the same keys at every step (so that TorchRL, RLlib and
    SuperSuit can stack them, and PettingZoo's seed tests compare them with ``==``), ``NOT_YET`` = -1.0 where a time
    is not defined yet. With ``infos="full"`` (the default): the robot's ``active`` (live), ``angle_rad``,
    ``distance_rad`` (travelled since reset) and ``reversals`` (direction changes), and the env-wide ``time_s``,
    ``max_gap_rad``, ``min_gap_rad``, ``gap_var``, ``n_alive``, ``safe``, ``goal``, ``fault_margin``,
    ``time_to_goal_s`` (-1.0 until the goal is first reached), ``settle_time_s`` (-1.0 while not in the goal),
    ``lower_bound_s`` (-1.0 with no live robot), ``n_events`` (fault events so far) and ``order_violations`` (ticks
    on which robots passed each other: always 0 on the kinematic core, see docs/physics.md); definitions in
    ``swarm_env.metrics``. With ``infos="lean"``: ``active`` only, which TorchRL turns into the mask its losses take
    (docs/frameworks.md) and which costs a wrapper that makes a tensor of every info a fraction of the full set.
    The structured episode data (the list of fault events with each one's ``recovery_time_s`` and
    ``safe_during_recovery``, and the episode record that the evaluation harness writes) comes from
    ``env.episode_record()``, at any step, with either setting.

    ## Version History
    * v0: initial release. The ``lower_bound_s`` info now counts each robot's first planning tick and the
      acceleration limit (the clock-aware bound, ``swarm_env.lower_bound.Clock``); dynamics, observations and
      rewards are unchanged.

    >>> import swarm_env
    >>> env = swarm_env.parallel_env(n_robots=4, seed=0)
    >>> obs, infos = env.reset(seed=0)
    >>> sorted(obs)[:2], obs["robot_0"].shape
    (['robot_0', 'robot_1'], (16,))
    """

    metadata = {
        "name": METADATA_NAME,
        "render_modes": ["rgb_array", "human"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: EnvConfig | Mapping[str, Any] | None = None,
        *,
        seed: int | None = None,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        fixed_roster: bool = False,
        infos: str = "full",
        task: Any = None,
        **overrides: Any,
    ) -> None:
        _check_keys(overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if render_mode == "human":
            from swarm_env.render import check_display

            check_display()
        if not isinstance(fixed_roster, bool):
            raise ValueError(f"fixed_roster must be True or False, got {fixed_roster!r}")
        if infos not in INFO_SETS:
            raise ValueError(f"infos must be one of {', '.join(map(repr, INFO_SETS))}, got {infos!r}")
        self.infos = infos
        self.config = as_config(config, **overrides)
        if max_cycles is not None:
            self.config = _with_max_cycles(self.config, max_cycles, "episode_s" in overrides)
        self.fixed_roster = fixed_roster
        self.render_mode = render_mode
        self.core = make_core(self.config, batch_size=1, task=task)
        self._default_seed = seed
        self._seeded = False
        self.possible_agents = [f"robot_{i}" for i in range(self.config.n_slots)]
        self.agent_name_mapping = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._obs_space = self.core.task.observation_space(active_flag=fixed_roster)
        self._act_space = action_space(self.config)
        self.observation_spaces = {a: self._obs_space for a in self.possible_agents}
        self.action_spaces = {a: self._act_space for a in self.possible_agents}
        self.state_space = self.core.task.state_space()
        self._renderer: Any = None
        self._has_reset = False
        self._episode_seed: int | None = None

    def observation_space(self, agent: str) -> Any:
        return self.observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> Any:
        return self.action_spaces[self._known(agent)]

    def _known(self, agent: Any) -> str:
        if isinstance(agent, str) and agent in self.observation_spaces:
            return agent
        raise UnknownAgentError(f"unknown agent {agent!r}: this env's agents are {self.possible_agents[0]!r} .. "
                                f"{self.possible_agents[-1]!r} (possible_agents)")

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is None and not self._seeded:
            seed = self._default_seed
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"reset(options=...) takes a dict of reset options ({', '.join(RESET_OPTIONS)}) or None, "
                            f"got {type(options).__name__}")
        if seed is not None and not (isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_))):
            raise TypeError(f"reset(seed=...) takes an integer or None, got {type(seed).__name__}")
        self._episode_seed = seed
        self._has_reset = True
        if seed is not None:
            self._seeded = True
        if options:
            # Gymnasium and PettingZoo envs ignore options they do not know (PettingZoo's API test passes some);
            # we say so instead of failing, and the batched core itself stays strict.
            unknown = sorted(set(options) - set(RESET_OPTIONS))
            if unknown:
                warnings.warn(
                    f"reset(): ignoring unknown option(s) {unknown}; known: {', '.join(RESET_OPTIONS)}", stacklevel=2
                )
                options = {k: v for k, v in options.items() if k in RESET_OPTIONS}
        self.core.reset(seed=seed, options=options)
        if self.fixed_roster:
            self.agents = list(self.possible_agents)
        else:
            self.agents = [a for a in self.possible_agents if self.core.live[0, self.agent_name_mapping[a]]]
        obs = self._observations(self.agents)
        infos = self._infos(self.agents)
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not isinstance(actions, Mapping):
            raise TypeError(f"step() takes a dict of agent name -> action, got {type(actions).__name__}")
        if not self.agents:
            if actions:
                raise ValueError("step() got actions but every agent is done; call reset() first")
            return {}, {}, {}, {}, {}
        a = np.zeros((1, self.core.N), dtype=np.float64 if self.config.action_type == "continuous" else np.int64)
        if self.config.action_type == "discrete":
            a[:] = 1  # stop
        live_before = set(self.agents)  # a set: membership tests keep the step O(N)
        for agent, act in actions.items():
            idx = self.agent_name_mapping.get(agent) if isinstance(agent, str) else None
            if idx is None:
                raise ValueError(
                    f"unknown agent {agent!r} in actions; agents are named like {self.possible_agents[0]!r}"
                )
            if agent not in live_before:
                continue  # a robot that left the episode: its action is ignored
            a[0, idx] = one_action(self.config.action_type, agent, act)
        if self.fixed_roster:
            a[0, ~self.core.live[0]] = a.dtype.type(0 if self.config.action_type == "continuous" else 1)
            return self._step_fixed(a)
        self.core.step(a)
        truncated = bool(self.core.truncated[0])
        live = self.core.live[0]
        # Agents that were live, and robots that joined this tick: every dict covers exactly these.
        shown = [ag for ag in self.possible_agents if ag in live_before or live[self.agent_name_mapping[ag]]]
        obs = self._observations(shown)
        r = self.core.rewards()[0]
        rewards = {ag: float(r[self.agent_name_mapping[ag]]) for ag in shown}
        terminations = {ag: not bool(live[self.agent_name_mapping[ag]]) for ag in shown}
        truncations = {ag: truncated for ag in shown}
        infos = self._infos(shown)
        self.agents = [ag for ag in shown if live[self.agent_name_mapping[ag]] and not truncated]
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _step_fixed(self, a: np.ndarray) -> tuple[dict, dict, dict, dict, dict]:
        """A step with the fixed roster: every agent in every dict, nobody terminated, all truncated together."""
        self.core.step(a)
        truncated = bool(self.core.truncated[0])
        shown = self.possible_agents
        obs = self._observations(shown)
        r = self.core.rewards()[0]  # 0 for robots that are not live
        rewards = {ag: float(r[i]) for i, ag in enumerate(shown)}
        terminations = dict.fromkeys(shown, False)
        truncations = dict.fromkeys(shown, truncated)
        infos = self._infos(shown)
        self.agents = [] if truncated else list(shown)
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _observations(self, agents: list[str]) -> dict[str, np.ndarray]:
        o = self.core.observe()[0]
        if self.fixed_roster:
            live = self.core.live[0]
            o[~live] = 0.0  # an absent robot observes zeros (a stuck one would still see its neighbours)
            o = np.concatenate([o, live[:, None].astype(np.float32)], axis=1)
        return {ag: o[self.agent_name_mapping[ag]] for ag in agents}

    def _infos(self, agents: list[str]) -> dict[str, dict[str, Any]]:
        core = self.core
        if self.infos == "lean":
            live = core.live[0]
            return {ag: {"active": bool(live[self.agent_name_mapping[ag]])} for ag in agents}
        shared = episode_metrics(core, 0)
        idx = [self.agent_name_mapping[ag] for ag in agents]
        live = core.live[0]
        return {
            ag: {
                "active": bool(live[i]),
                "angle_rad": float(core.angle_rad[0, i]),
                "distance_rad": float(core.distance_rad[0, i]),
                "reversals": int(core.reversals[0, i]),
                **shared,
            }
            for ag, i in zip(agents, idx)
        }

    def episode_record(self) -> dict[str, Any]:
        """The episode so far as the evaluation harness records it (schema: ``swarm_env.records``):
        time to goal, settle time, lower bound, safe rate, failures with their recovery times, ... (None where
        undefined), plus ``events``: every fault event as a dict with its ``recovery_time_s`` and
        ``safe_during_recovery``. Call it at any step, typically after the last one."""
        if not self._has_reset:
            raise ValueError("episode_record() needs an episode: call reset() first")
        rec = self.core.records([0])[0]
        rec["seed"] = self._episode_seed
        rec["events"] = self.core.episode.event_records(self.core, 0)
        return rec

    def state(self) -> np.ndarray:
        return self.core.state()[0]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """Gymnasium's ``render()``: draws in the ``render_mode`` given at construction (an RGB array for
        ``"rgb_array"``, a window for ``"human"``). ``mode`` is accepted for wrappers that pass the mode along
        (RLlib's ``ParallelPettingZooEnv`` calls ``render(render_mode)``); it must be None or the env's own."""
        if mode is not None and mode != self.render_mode:
            raise ValueError(
                f"render({mode!r}): this env was made with render_mode={self.render_mode!r}; choose the mode when "
                "making the env, e.g. swarm_env.make(ENV_ID, render_mode='rgb_array'), and call render()"
            )
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from swarm_env.render import Renderer

            self._renderer = Renderer(self.core, mode=self.render_mode, fps=self.metadata["render_fps"])
        return self._renderer.draw(0)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def episode_metrics(core: Core, b: int) -> dict[str, float | int | bool]:
    """The env-wide metrics of env b at this tick (definitions in ``swarm_env.metrics``): finite numbers and
    booleans only, ``NOT_YET`` (-1.0) where a time is undefined (time to goal before the goal, settle time outside
    the goal, lower bound with no live robot)."""
    m, ep = core.metrics, core.episode
    return {
        "time_s": float(core.tick[b] * core.config.tick_s),
        "max_gap_rad": float(m.max_gap_rad[b]),
        "min_gap_rad": float(m.min_gap_rad[b]),
        "gap_var": float(m.gap_var[b]),
        "n_alive": int(m.n_alive[b]),
        "safe": bool(m.safe[b]),
        "goal": bool(m.goal[b]),
        "fault_margin": int(m.fault_margin[b]),
        "time_to_goal_s": _or_not_yet(ep.time_to_goal_s[b]),
        "settle_time_s": _or_not_yet(ep.goal_since_s[b]),
        "lower_bound_s": _or_not_yet(core.monitor.lower_bound_s(core, [b])[b]),
        "n_events": len(ep.events[b]),
        "order_violations": int(core.order_violations[b]),
    }


def one_action(action_type: str, agent: str, act: Any) -> float | int:
    """One agent's action as the core takes it: a finite float (continuous) or 0, 1, 2 (discrete); TypeError for
    what is not a number, ValueError for a wrong shape or value."""
    if type(act) is np.ndarray and act.shape == (1,) and act.dtype.kind == "f":  # the common case, fast
        v = float(act[0])
        if math.isfinite(v) and action_type == "continuous":
            return v
    if isinstance(act, (str, bytes, bool, np.bool_)):
        raise TypeError(f"action of {agent!r} must be a number or a numeric array, got {type(act).__name__}")
    try:
        arr = np.asarray(act)
    except (ValueError, TypeError, OverflowError):
        raise TypeError(
            f"action of {agent!r} must be a number or a numeric array, got {type(act).__name__}"
        ) from None
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"action of {agent!r} must be a number or a numeric array, got {type(act).__name__} "
                        f"(dtype {arr.dtype})")
    if action_type == "continuous":
        arr = arr.astype(np.float64)
        if arr.size != 1 or arr.ndim > 1:
            raise ValueError(f"action of {agent!r} must be a number or shape (1,), got shape {arr.shape}")
        v = float(arr.reshape(()))
        if not math.isfinite(v):
            raise ValueError(f"action of {agent!r} is {v}; actions must be finite numbers in [-1, 1]")
        return v
    if arr.size != 1 or arr.ndim > 1:
        raise ValueError(f"action of {agent!r} must be one integer in {{0, 1, 2}}, got shape {arr.shape}")
    v = arr.reshape(()).item()
    if not (isinstance(v, (int, np.integer)) or (isinstance(v, float) and v.is_integer())) or not 0 <= v <= 2:
        raise ValueError(f"action of {agent!r} must be 0 (-tau), 1 (stop) or 2 (+tau), got {v!r}")
    return int(v)


def _check_keys(overrides: Mapping[str, Any]) -> None:
    """Unknown keyword arguments raise with a suggestion among the config's fields and the env's own arguments."""
    import dataclasses
    import difflib

    known = {f.name for f in dataclasses.fields(EnvConfig)} | set(ENV_ARGUMENTS)
    for key in overrides:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            fields = ", ".join(sorted(known - set(ENV_ARGUMENTS)))
            raise ValueError(
                f"unknown env argument {key!r}{hint} Known keys: the env's own arguments ({', '.join(ENV_ARGUMENTS)}) "
                f"and the EnvConfig fields ({fields})"
            )


def _or_not_yet(t_s: float) -> float:
    t = float(t_s)
    return t if math.isfinite(t) else NOT_YET


def _with_max_cycles(config: EnvConfig, max_cycles: Any, episode_s_given: bool) -> EnvConfig:
    """``config`` with ``episode_s = max_cycles * tick_s`` (MPE's argument: the episode length in steps)."""
    if episode_s_given:
        raise ValueError("give the episode length once: max_cycles (steps) or episode_s (seconds), not both")
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1:
        raise ValueError(f"max_cycles must be an integer >= 1 (steps of tick_s seconds), got {max_cycles!r}")
    cfg = config.replace(episode_s=int(max_cycles) * config.tick_s)
    assert cfg.max_ticks == max_cycles
    return cfg


def parallel_env(config: EnvConfig | Mapping[str, Any] | None = None, **kwargs: Any) -> StructureFormingEnv:
    """The PettingZoo parallel env; keyword arguments are ``EnvConfig`` fields, ``seed`` and ``render_mode``."""
    return StructureFormingEnv(config, **kwargs)


def env(config: EnvConfig | Mapping[str, Any] | None = None, **kwargs: Any):
    """The AEC version (``parallel_to_aec``, which adds PettingZoo's order-enforcing checks)."""
    return parallel_to_aec(parallel_env(config, **kwargs))


raw_env = parallel_env
