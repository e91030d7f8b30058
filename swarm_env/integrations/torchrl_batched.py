"""``SwarmTorchEnv``: a TorchRL env over the batched core, B environments stepped as tensors (no per-agent loop).

Imported through ``swarm_env.integrations.torchrl`` (``from swarm_env.integrations.torchrl import SwarmTorchEnv``);
needs the ``torchrl`` extra.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from swarm_env import task
from swarm_env.config import EnvConfig, as_config
from swarm_env.core import make_core
from swarm_env.integrations.keys import GROUP, MASK_KEY
from swarm_env.structure_forming import NOT_YET, _with_max_cycles

INFO_KEYS = ("n_alive", "safe", "goal", "max_gap_rad", "time_to_goal_s")
"""The entries of the root ``"info"``: per environment, this tick (definitions in ``swarm_env.metrics``)."""


class SwarmTorchEnv(EnvBase):
    """The task as a TorchRL ``EnvBase`` over ``batch_size`` environments of one config, stepped together.

    ## Description
    The same env as ``swarm_env.make(ENV_ID, fixed_roster=True)`` (observations, rewards and episode records are
    equal on the same seeds; that env's last observation entry, ``active``, is the mask here), as one batched TorchRL
    env: every tensor has the batch dimension B first, and all robot slots of an environment sit in one group,
    ``"robot"``, for the whole episode (TorchRL's multi-agent layout, as ``torchrl.envs.libs.vmas.VmasEnv`` has it).
    A step is one ``Core.step`` of all B environments and one ``Core.observe``; no Python code runs per robot or per
    environment. The observation is the task's own (``swarm_env.task``), what the SB3 route and the shipped policies
    see.

    ## Layout
    With N = ``config.n_slots`` (robots + spare slots) and D = ``swarm_env.task.layout_for(config).dim``:

    | key | shape | dtype | meaning |
    |---|---|---|---|
    | ``("robot", "action")`` | (B, N, 1) / (B, N) | float32 / int64 | continuous in [-1, 1] x tau, or {0, 1, 2} |
    | ``("robot", "observation")`` | (B, N, D) | float32 | the ``swarm_env.task`` layout |
    | ``("robot", "mask")`` | (B, N) | bool | the slot holds a live robot (``MASK_KEY``; the ``active`` entry) |
    | ``("robot", "reward")`` | (B, N, 1) | float32 | each robot's reward, 0 for a slot that is not live |
    | ``("robot", "done" / "terminated" / "truncated")`` | (B, N, 1) | bool | the environment's, per slot |
    | ``"done"``, ``"terminated"``, ``"truncated"`` | (B, 1) | bool | per environment |
    | ``"state"`` | (B, 4 N) | float32 | global state (``Core.state``), with ``return_state`` |
    | ``("info", key)`` | (B,) | see ``INFO_KEYS`` | episode metrics of this tick |

    A slot that is not live (a spare slot nobody has joined yet, a crashed or a stuck robot) observes zeros (its
    mask False), gets reward 0, and its action is ignored. At the root of a collected step, ``("robot",
    "mask")`` says which robots were live when they took that step's action: what a loss averages over
    (``loss.loss_mask_key = MASK_KEY``). A robot that leaves (crash, stuck) does not end anything: its mask turns
    False; ``terminate_departures`` marks those steps terminal for a value estimator.

    ## Episode End
    Truncation at the config's time limit (``episode_s``, or ``max_cycles`` steps): ``truncated`` and ``done``
    become True for the environment and all its slots; ``terminated`` is always False (a self-stabilising structure
    has to stay formed). Done environments are reset by TorchRL through ``"_reset"`` (partial resets: only those
    environments start again; ``rollout(..., break_when_any_done=False)`` and the collectors do it).

    ## Seeding
    ``set_seed(s)`` (or ``seed=s``) seeds the next reset of environment b with ``s + b``: environment b then runs the
    episodes of ``swarm_env.make(ENV_ID, fixed_roster=True, seed=s + b)`` reset without a seed afterwards (later
    episodes continue each environment's own generator). Without a seed each environment draws fresh entropy.

    ## Records
    When an environment reaches its time limit, its episode record (``swarm_env.records``, with the ``seed`` of its
    reset, None for an unseeded one, and ``events``, as the PettingZoo env's ``episode_record()``) is kept;
    ``pop_records()`` returns the ones kept since its last call. A record costs several milliseconds per
    environment (its lower bounds); ``records=False`` keeps none (what a training loop that does not read them
    saves).

    ## Arguments
    | argument | meaning |
    |---|---|
    | ``batch_size`` | B, the number of environments (an int >= 1) |
    | ``config`` | an ``EnvConfig`` (or dict, e.g. a scenario's config) to start from; keywords override its fields |
    | ``seed`` | seed of the first reset (see Seeding) |
    | ``max_cycles`` | episode length in steps, instead of ``episode_s`` (not both) |
    | ``return_state`` | add the global ``"state"`` for a centralised critic (default False: it costs an observe) |
    | ``records`` | keep each finished episode's record for ``pop_records`` (default True) |
    | ``device`` | where the tensors go (the core runs on the CPU) |

    >>> env = SwarmTorchEnv(batch_size=4, n_robots=6, n_spare=2, max_cycles=50, seed=0)
    >>> td = env.rollout(3)
    >>> td["robot", "observation"].shape, td["robot", "mask"][0, 0].tolist()
    (torch.Size([4, 3, 8, 16]), [True, True, True, True, True, True, False, False])
    """

    batch_locked = True

    def __init__(
        self,
        batch_size: int = 1,
        *,
        config: EnvConfig | Mapping[str, Any] | None = None,
        seed: int | None = None,
        max_cycles: int | None = None,
        return_state: bool = False,
        records: bool = True,
        device: Any = "cpu",
        **overrides: Any,
    ) -> None:
        if isinstance(batch_size, (bool, np.bool_)) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be an integer >= 1 (the number of environments), got {batch_size!r}")
        if not isinstance(return_state, bool):
            raise ValueError(f"return_state must be True or False, got {return_state!r}")
        if not isinstance(records, bool):
            raise ValueError(f"records must be True or False, got {records!r}")
        cfg = as_config(config, **overrides)
        if max_cycles is not None:
            cfg = _with_max_cycles(cfg, max_cycles, "episode_s" in overrides)
        B = int(batch_size)
        super().__init__(device=device, batch_size=torch.Size([B]))
        self.core = make_core(cfg, batch_size=B)
        self.config = self.core.config
        self.return_state = return_state
        self.keep_records = records
        self.n_slots = N = self.core.N
        self.group_map = {GROUP: [f"robot_{i}" for i in range(N)]}
        self._pending: list[int | None] = [None] * B
        self._episode_seeds: list[int | None] = [None] * B
        self._records: list[dict[str, Any]] = []
        # the arrays are made on the CPU and moved once, at the end, when the env's device is another
        self._out_device = torch.device("cpu")
        self._size_slots = torch.Size([B, N])
        self._make_specs()
        if seed is not None:
            self._set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        B, N, dev = self.batch_size[0], self.n_slots, self.device
        obs_space = task.observation_space(self.config)
        low = torch.as_tensor(obs_space.low).expand(B, N, -1).clone()
        high = torch.as_tensor(obs_space.high).expand(B, N, -1).clone()
        flag = {"shape": (B, N, 1), "dtype": torch.bool, "device": dev}
        robot_obs = Composite(
            observation=Bounded(low, high, shape=low.shape, dtype=torch.float32, device=dev),
            mask=Categorical(2, shape=(B, N), dtype=torch.bool, device=dev),
            shape=(B, N), device=dev,
        )
        info = Composite(
            n_alive=Unbounded(shape=(B,), dtype=torch.int64, device=dev),
            safe=Categorical(2, shape=(B,), dtype=torch.bool, device=dev),
            goal=Categorical(2, shape=(B,), dtype=torch.bool, device=dev),
            max_gap_rad=Unbounded(shape=(B,), dtype=torch.float32, device=dev),
            time_to_goal_s=Unbounded(shape=(B,), dtype=torch.float32, device=dev),
            shape=(B,), device=dev,
        )
        obs = Composite({GROUP: robot_obs, "info": info}, shape=(B,), device=dev)
        if self.return_state:
            st = task.state_space(self.config)
            s_low = torch.as_tensor(st.low).expand(B, -1).clone()
            s_high = torch.as_tensor(st.high).expand(B, -1).clone()
            obs["state"] = Bounded(s_low, s_high, shape=s_low.shape, dtype=torch.float32, device=dev)
        self.full_observation_spec = obs
        if self.config.action_type == "continuous":
            action = Bounded(-1.0, 1.0, shape=(B, N, 1), dtype=torch.float32, device=dev)
        else:
            action = Categorical(3, shape=(B, N), dtype=torch.int64, device=dev)
        self.full_action_spec = Composite(
            {GROUP: Composite(action=action, shape=(B, N), device=dev)}, shape=(B,), device=dev
        )
        self.full_reward_spec = Composite(
            {GROUP: Composite(reward=Unbounded(shape=(B, N, 1), device=dev), shape=(B, N), device=dev)},
            shape=(B,), device=dev,
        )
        root_flag = {"shape": (B, 1), "dtype": torch.bool, "device": dev}
        self.full_done_spec = Composite(
            done=Categorical(2, **root_flag), terminated=Categorical(2, **root_flag),
            truncated=Categorical(2, **root_flag),
            **{GROUP: Composite(done=Categorical(2, **flag), terminated=Categorical(2, **flag),
                                truncated=Categorical(2, **flag), shape=(B, N), device=dev)},
            shape=(B,), device=dev,
        )

    # ------------------------------------------------------------------ EnvBase hooks
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            return
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")
        self._pending = [int(seed) + b for b in range(self.batch_size[0])]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        ids = self._ids_to_reset(tensordict)
        if ids.size:
            seeds = [self._pending[b] for b in ids]
            for b, s in zip(ids, seeds):
                self._episode_seeds[b] = s
                self._pending[b] = None
            self.core.reset(seed=seeds, env_ids=ids)
        return self._output(reward=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        core = self.core
        action = tensordict.get((GROUP, "action"))
        core.step(action.detach().cpu().numpy().reshape(core.B, core.N))
        ended = core.tick == core.config.max_ticks  # reached the time limit on this step
        if self.keep_records and ended.any():
            self._keep_records(np.flatnonzero(ended))
        return self._output(reward=True)

    def step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's ``EnvBase.step`` (the step's output under ``"next"`` of ``tensordict``, in place), without its
        generic checks for the common case; partial steps (``"_step"``), a preset ``"next"`` and type checks take
        TorchRL's own path."""
        if (self.run_type_checks or type(tensordict) is not TensorDict or tensordict.batch_size != self.batch_size
                or "_step" in tensordict.keys() or "next" in tensordict.keys()):
            return super().step(tensordict)
        tensordict._set_str("next", self._step(tensordict), validated=True, inplace=False)
        return tensordict

    def _step_proc_data(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's post-step checks, skipped unless ``run_type_checks``: ``_output`` already gives every reward and
        done entry of the specs, in their shapes and dtypes (what those checks reshape or fill in)."""
        if self.run_type_checks:
            return super()._step_proc_data(next_tensordict)
        return next_tensordict

    @property
    def _step_mdp(self) -> Any:
        """The move from a step's ``"next"`` to the next root, specialised to this env's fixed layout (what
        collectors and ``rollout`` call each step; TorchRL's generic one walks every key spec by spec)."""
        fast = self.__dict__.get("_fast_step_mdp")
        if fast is None:
            from torchrl.envs.utils import _StepMDP

            fast = self.__dict__["_fast_step_mdp"] = _FastStepMDP(_StepMDP(self, exclude_action=False),
                                                                   self.return_state)
        return fast

    # ------------------------------------------------------------------ helpers
    def _ids_to_reset(self, tensordict: TensorDictBase | None) -> np.ndarray:
        """The environments a reset applies to: those flagged by a ``"_reset"`` entry (root or group), else all."""
        B = self.batch_size[0]
        if tensordict is None:
            return np.arange(B)
        flags = None
        root = tensordict.get("_reset", None)
        if root is not None:
            flags = root.reshape(B)
        group = tensordict.get((GROUP, "_reset"), None)
        if group is not None:
            g = group.reshape(B, -1).any(dim=1)
            flags = g if flags is None else flags | g
        if flags is None:
            return np.arange(B)
        return np.flatnonzero(flags.cpu().numpy())

    def _output(self, reward: bool) -> TensorDictBase:
        """The tensordict of the current state of every environment (fresh arrays, shared with nothing)."""
        core = self.core
        B, N = core.B, core.N
        live = core.live
        obs = core.observe()  # a fresh array, zeros in the rows of slots that are not live
        # every done flag in one block: [root done, root truncated, slots' done, slots' truncated], then the
        # always-False terminated entries; only an episode's last step has any True
        k = 2 * B + 2 * B * N
        flags = np.zeros(k + B + B * N, dtype=bool)
        trunc = core.truncated
        if trunc.any():
            flags[:B] = flags[B : 2 * B] = trunc
            flags[2 * B : k] = np.tile(np.repeat(trunc, N), 2)
        t = torch.from_numpy
        robot = {
            "observation": t(obs),
            "mask": t(live.copy()),
            "done": t(flags[2 * B : 2 * B + B * N].reshape(B, N, 1)),
            "terminated": t(flags[k + B :].reshape(B, N, 1)),
            "truncated": t(flags[2 * B + B * N : k].reshape(B, N, 1)),
        }
        if reward:
            robot["reward"] = t(core.rewards().reshape(B, N, 1))
        m = core.metrics
        ttg = core.episode.time_to_goal_s
        info = {
            "n_alive": t(m.n_alive.astype(np.int64)),
            "safe": t(m.safe.copy()),
            "goal": t(m.goal.copy()),
            "max_gap_rad": t(m.max_gap_rad.astype(np.float32)),
            "time_to_goal_s": t(np.where(np.isnan(ttg), NOT_YET, ttg).astype(np.float32)),
        }
        dev = self._out_device
        out = {
            GROUP: TensorDict._new_unsafe(robot, batch_size=self._size_slots, device=dev),
            "info": TensorDict._new_unsafe(info, batch_size=self.batch_size, device=dev),
            "done": t(flags[:B].reshape(B, 1)),
            "terminated": t(flags[k : k + B].reshape(B, 1)),
            "truncated": t(flags[B : 2 * B].reshape(B, 1)),
        }
        if self.return_state:
            out["state"] = t(core.state())
        td = TensorDict._new_unsafe(out, batch_size=self.batch_size, device=dev)
        return td if dev == self.device else td.to(self.device)

    def _keep_records(self, ids: np.ndarray) -> None:
        core = self.core
        seeds = [-1 if s is None else s for s in self._episode_seeds]
        recs = core.records(seeds)
        for b in ids:
            rec = recs[b]
            rec["seed"] = self._episode_seeds[b]
            rec["events"] = core.episode.event_records(core, int(b))
            self._records.append(rec)

    def pop_records(self) -> list[dict[str, Any]]:
        """The episode records of the environments that reached their time limit since the last call, in the order
        they did (environments of one step in index order); see Records in the class docstring."""
        out, self._records = self._records, []
        return out

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(batch_size={self.batch_size[0]}, n_slots={self.n_slots}, "
                f"action_type={self.config.action_type!r}, device={self.device})")


_DONE = ("done", "terminated", "truncated")
_FROM_NEXT = (GROUP, "info", *_DONE)


class _FastStepMDP:
    """TorchRL's ``step_mdp`` (keep every other entry, drop rewards and ``_reset`` flags, take observations and done
    flags from ``"next"``: ``_StepMDP(env, exclude_action=False)``) for ``SwarmTorchEnv``'s layout, with the same
    result (tests/test_torchrl.py compares them); any other structure goes to the generic one."""

    def __init__(self, generic: Any, state: bool) -> None:
        self.generic = generic
        self.from_next = _FROM_NEXT + (("state",) if state else ())

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        nxt = tensordict._get_str("next", None)
        if type(tensordict) is not TensorDict or type(nxt) is not TensorDict:
            return self.generic(tensordict)
        robot_next = nxt._get_str(GROUP, None)
        robot_root = tensordict._get_str(GROUP, None)
        if type(robot_next) is not TensorDict or type(robot_root) is not TensorDict:
            return self.generic(tensordict)
        out = {}
        for key, value in tensordict.items():
            if key == "next" or key == "_reset" or key in self.from_next:
                continue
            out[key] = value.copy() if isinstance(value, TensorDictBase) else value
        robot = {k: v for k, v in robot_root.items() if k not in ("reward", "_reset") and k not in _DONE}
        for k, v in robot_next.items():
            if k != "reward":
                robot[k] = v
        out[GROUP] = TensorDict._new_unsafe(robot, batch_size=robot_next.batch_size, device=robot_next.device)
        info = nxt._get_str("info", None)
        if type(info) is TensorDict:  # flat: a new TensorDict of the same tensors (what ``copy()`` makes)
            out["info"] = TensorDict._new_unsafe(dict(info.items()), batch_size=info.batch_size, device=info.device)
        elif info is not None:
            out["info"] = info.copy()
        for key in self.from_next[2:]:
            value = nxt._get_str(key, None)
            if value is not None:
                out[key] = value
        return TensorDict._new_unsafe(out, batch_size=tensordict.batch_size, device=tensordict.device)


def terminate_departures(batch: TensorDictBase) -> TensorDictBase:
    """Mark, in a collected ``batch``, the steps on which a robot left (live at the step, not live after it: a crash
    or a stuck failure) as terminal for that robot: ``("next", "robot", "terminated")`` and ``"done"`` True there, so
    that a value estimator (GAE) neither bootstraps from the idle row that follows nor carries advantages across
    it. In place; returns ``batch``. For the ``SwarmTorchEnv`` layout (and ``torchrl_env``'s)."""
    left = batch.get(MASK_KEY) & ~batch.get(("next", *MASK_KEY))
    left = left.unsqueeze(-1)
    for key in ("terminated", "done"):
        k = ("next", GROUP, key)
        batch.set(k, batch.get(k) | left)
    return batch

