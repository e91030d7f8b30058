"""A stable-baselines3 ``VecEnv`` over the batched core: one slot per (environment, robot), one shared policy.

``SwarmVecEnv`` holds one or more cores (``swarm_env.core.make_core``, so any ``backend``) as *groups* side by side,
each with its own config (number of robots, body, faults) and batch size: a Core has a fixed number of robot slots N, so
a curriculum over n and bodies is several cores stepped together, and one policy sees them all (observations do not
depend on n). Group g with B_g environments of N_g slots owns ``B_g * N_g`` consecutive slots; ``num_envs`` is the sum.
Slot ``offset_g + b * N_g + i`` is robot i of environment b of group g.

It behaves like SB3's ``DummyVecEnv``:

* **Auto-reset.** When an environment's episode ends (its time limit), every slot of it reports ``done = True``,
  ``infos[i]["terminal_observation"]`` (the observation after the last step), and the returned observation is the
  first one of the next episode. Slots that were live at the end also get ``infos[i]["TimeLimit.truncated"] =
  True``, so SB3 bootstraps their return with ``gamma * V(terminal_observation)``: a time-out is not a failure.
* **Staggered time limits.** The first episode of every environment is cut at a random tick in
  ``[1, max_ticks]`` (later ones at ``max_ticks``), so that one rollout mixes early and late phases of episodes
  instead of holding the same phase in every slot. Truncation earlier than the task's own time limit is harmless:
  it is a time-out like any other, and bootstrapped.
* **Slots of robots that are not live** (crashed, stuck, or spare and not yet joined). A slot's "episode" is a
  stretch of ticks with the same liveness: a robot that crashes or gets stuck reports ``done = True`` once, on the
  tick it left, with its terminal observation (all zeros: the core shows nothing to a robot that is not live) and
  without ``TimeLimit.truncated`` (its own episode is over, no bootstrap); a spare robot that joins reports
  ``done = True`` on the tick it arrives, so its first live step is an episode start. In between, the slot
  observes zeros and gets reward 0 with ``done = False``. Those rows must not reach the loss: SB3's plain
  ``RolloutBuffer`` would give them advantage ``-V(0)`` and feed them to the policy and value losses.
  ``MaskedRolloutBuffer`` (below, the ``rollout_buffer_class`` of ``swarm_env.train.ppo``) drops every idle row
  (all zeros: ``swarm_env.task.idle_rows``) before the minibatches are drawn, and sets its advantage, return and value
  to exactly 0. The done flags above make sure that no live row's GAE ever reads a dead row (a live stretch ends
  with ``done``).
* **Rows whose action has no effect.** A robot only takes a new command on ticks where it plans (observation
  ``plans`` = 1); on other ticks the core ignores its action, so the true advantage of that action is exactly 0.
  ``MaskedRolloutBuffer`` sets those advantages to 0 (the GAE estimate there is pure noise) and normalises the
  others over the rollout, while the value loss still uses every live row. Use it with ``normalize_advantage=False``
  in PPO (``swarm_env.train.ppo`` does), or the per-minibatch normalisation would shift the zeros.
* **Seeding.** ``seed(s)`` (which ``PPO(..., seed=s)`` calls) makes the next ``reset()`` reseed every environment
  from ``np.random.SeedSequence([s, g])`` and the staggering from ``s``: the same seed gives the same run.

``infos[i]["episode"] = {"r", "l", "t"}`` (like SB3's ``Monitor``) closes each live stretch of a slot: the robot's
own return and length in ticks; SB3 logs their means as ``rollout/ep_rew_mean`` and ``rollout/ep_len_mean``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.vec_env import VecEnv

from swarm_env import task
from swarm_env.config import EnvConfig, as_config
from swarm_env.core import make_core


def policy_view(config: Any) -> Any:
    """What the policy side of a training env reads of ``config``: its public view (the nominal values) where
    fields are drawn per episode, else the config itself."""
    return config.public() if config.draw else config


class SwarmVecEnv(VecEnv):
    """One SB3 vec-env slot per robot of every environment of every group (see the module docstring).

    Parameters
    ----------
    configs : sequence of EnvConfig or mappings
        One per group. They must agree on what the policy sees and does: ``k_hops``, ``action_type`` and
        ``privileged_obs`` (which must be False unless every group has the same number of slots).
    batch_sizes : sequence of int
        Environments per group.
    stagger : bool
        Cut the first episode of each environment at a random tick (see the module docstring).
    features : sequence of str
        The policy's own input features (``swarm_env.agents.residual.FEATURES``, e.g. ``["reach"]``), appended to
        every observation row with its group's values (zeros on idle rows).
    experts : sequence of mappings
        Scripted rules whose commands are appended after the features (``swarm_env.agents.experts``), one bank per
        group with that group's config; each rule's state restarts with its environment's episode.
    switch : bool
        The action is the choice of an expert rule (``Discrete(len(experts))``,
        ``agents.symmetric.RuleSwitchingPolicy``): each slot sends the command of the rule it chose on the current
        observation.
    memory : mapping or None
        A memory policy's description (``swarm_env.agents.memory.validate_memory``): every row is encoded with the
        robot's window (padded to ``max_hops``, so the groups may observe different ``k_hops``); the action is the
        command (``agents.memory.StopOrMovePolicy``: exactly 0 is a stop), or, with the description's ``rules``,
        the choice of one of its rules (``Discrete(K)``, ``agents.rule_choice``), whose command the env receives
        exactly. Not with ``features`` or ``experts`` (the description has its own features).
    rest_reward : float
        Added to every live robot's reward on each tick its environment ends in G(delta) with every live robot at
        rest (command and speed exactly 0): the event the formation score rewards. 0: none.
    draw_seeds : sequence of int or None
        For a config with ``draw`` (fields drawn per episode, ``EnvConfig.draw``): its group's core simulates the one
        draw ``config.resolve(draw_seeds[g])`` (default: the group's index g), while the policy side (the features,
        the experts, the memory encoding and its rules) reads the config's public view, the nominal values, as a
        policy does at evaluation. ``configs`` then holds the drawn configs (what the cores simulate). Ignored for
        configs without ``draw``.
    """

    def __init__(
        self,
        configs: Sequence[EnvConfig | Mapping[str, Any]],
        batch_sizes: Sequence[int],
        stagger: bool = True,
        features: Sequence[str] = (),
        experts: Sequence[Mapping[str, Any]] = (),
        switch: bool = False,
        memory: Mapping[str, Any] | None = None,
        rest_reward: float = 0.0,
        draw_seeds: Sequence[int] | None = None,
    ) -> None:
        from swarm_env.agents.experts import ExpertBank
        from swarm_env.agents.residual import feature_values, validate_features

        cfgs = [as_config(c) for c in configs]
        if not cfgs:
            raise ValueError("SwarmVecEnv needs at least one config")
        if len(batch_sizes) != len(cfgs):
            raise ValueError(f"got {len(batch_sizes)} batch sizes for {len(cfgs)} configs; give one per config")
        if draw_seeds is not None and len(draw_seeds) != len(cfgs):
            raise ValueError(f"got {len(draw_seeds)} draw seeds for {len(cfgs)} configs; give one per config")
        seeds = list(range(len(cfgs))) if draw_seeds is None else [int(x) for x in draw_seeds]
        views = [policy_view(c) for c in cfgs]
        cfgs = [c.resolve(s) for c, s in zip(cfgs, seeds, strict=True)]  # what the cores simulate
        first = cfgs[0]
        for c in cfgs[1:]:
            for name in ("k_hops", "action_type", "privileged_obs"):
                if name == "k_hops" and memory is not None:
                    continue  # the memory encoding pads every layout to max_hops
                if getattr(c, name) != getattr(first, name):
                    raise ValueError(
                        f"every group must have the same {name} (one policy sees them all): got "
                        f"{getattr(first, name)!r} and {getattr(c, name)!r}"
                    )
            if c.privileged_obs and c.n_slots != first.n_slots:
                raise ValueError("privileged_obs grows with the number of slots: give every group the same n_slots")
        self.configs = cfgs
        self.cores = [make_core(c, batch_size=int(b)) for c, b in zip(cfgs, batch_sizes)]
        self.stagger = stagger
        sizes = [core.B * core.N for core in self.cores]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.layout = self.cores[0].layout
        self.render_mode = None
        self.features = validate_features(list(features), "SwarmVecEnv")
        self._feature_values = [feature_values(c, self.features) for c in views]
        self.banks = [ExpertBank(list(experts), c) for c in views] if experts else None
        n_extra = len(self.features) + len(experts)
        space = task.observation_space(first)
        if n_extra:
            from gymnasium import spaces

            low = np.concatenate([space.low, np.zeros(len(self.features), np.float32),
                                  -np.ones(len(experts), np.float32)])
            high = np.concatenate([space.high, np.full(len(self.features), np.inf, np.float32),
                                   np.ones(len(experts), np.float32)])
            space = spaces.Box(low, high, dtype=np.float32)
        self.memory = None
        self.encoders = None
        self.rules: slice | None = None
        """With a memory description that has rules (``agents.rule_choice``): their columns of the encoded row; the
        action is then the choice of a rule (``Discrete(K)``) and the env receives its command."""
        self.net_layout = self.layout
        if memory is not None:
            from gymnasium import spaces

            from swarm_env.agents.memory import MemoryEncoder, validate_memory

            if features or experts or switch:
                raise ValueError("memory=... encodes its own features: give no features, experts or switch with it")
            self.memory = validate_memory(memory, "SwarmVecEnv")
            self.encoders = [MemoryEncoder(self.memory, c) for c in views]
            self.net_layout = self.encoders[0].out.padded
            space = spaces.Box(-np.inf, np.inf, (self.encoders[0].dim,), dtype=np.float32)
            self.rules = self.encoders[0].out.rules if self.memory.get("rules") else None
        if not (isinstance(rest_reward, int | float) and np.isfinite(rest_reward)):
            raise ValueError(f"rest_reward must be a finite number, got {rest_reward!r}")
        self.rest_reward = float(rest_reward)
        if switch and (not experts or first.action_type != "continuous"):
            raise ValueError("switch=True chooses among experts: give experts and continuous actions")
        self.switch = bool(switch)
        if switch:
            from gymnasium import spaces

            action_space = spaces.Discrete(len(experts))
        elif self.rules is not None:
            from gymnasium import spaces

            action_space = spaces.Discrete(self.rules.stop - self.rules.start)
        else:
            action_space = task.action_space(first)
        super().__init__(int(self.offsets[-1]), space, action_space)
        self._pending_seed: int | None = None
        self._actions: np.ndarray | None = None
        self._limits = [np.full(core.B, core.config.max_ticks, dtype=np.int64) for core in self.cores]
        self._ret = np.zeros(self.num_envs)
        self._len = np.zeros(self.num_envs, dtype=np.int64)
        self._t0 = time.perf_counter()
        self._obs = np.zeros((self.num_envs, int(space.shape[0])), dtype=np.float32)

    def _observe(self, g: int, start: np.ndarray | bool | None = None, select: np.ndarray | None = None) -> np.ndarray:
        """Group g's observation rows (B * N, dim), with the policy features and the experts' commands appended.
        Each call is one tick of the experts' rules (``start``: rows whose episode starts; ``select``: the only
        rows whose rules take the tick)."""
        from swarm_env.agents.residual import append_features

        core = self.cores[g]
        if self.encoders is not None:
            return self.encoders[g].encode(core.observe().reshape(core.B * core.N, -1), start, select)
        rows = append_features(core.observe().reshape(core.B * core.N, -1), self._feature_values[g], self.layout)
        if self.banks is None:
            return rows
        cmds = self.banks[g].commands(rows, start, select)
        return np.concatenate([rows, cmds], axis=-1)

    @classmethod
    def from_groups(
        cls, base: EnvConfig | Mapping[str, Any] | None, groups: Sequence[Mapping[str, Any]], stagger: bool = True,
        features: Sequence[str] = (), experts: Sequence[Mapping[str, Any]] = (), switch: bool = False,
        memory: Mapping[str, Any] | None = None, rest_reward: float = 0.0,
    ) -> SwarmVecEnv:
        """Build from a base config and groups ``{"envs": B, **config overrides}`` (the training curriculum), each
        optionally with ``draw_seed`` (the seed of its one draw when the config has ``draw``; default its index)."""
        configs, sizes, seeds = [], [], []
        for i, g in enumerate(groups):
            g = dict(g)
            if "envs" not in g:
                raise ValueError(f"curriculum group {g} needs 'envs' (how many environments of that config)")
            sizes.append(int(g.pop("envs")))
            seeds.append(g.pop("draw_seed", i))
            configs.append(as_config(base, **g))
        return cls(configs, sizes, stagger=stagger, features=features, experts=experts, switch=switch, memory=memory,
                   rest_reward=rest_reward, draw_seeds=seeds)

    # ------------------------------------------------------------------ SB3 VecEnv API
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next ``reset()`` (every environment and the staggering); returns ``[seed] * num_envs``."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._pending_seed = int(seed)
        return [int(seed)] * self.num_envs

    def reset(self) -> np.ndarray:
        seed = self._pending_seed
        self._pending_seed = None
        stagger_rng = np.random.default_rng(None if seed is None else np.random.SeedSequence([seed, 2**31]))
        for g, core in enumerate(self.cores):
            seeds = None if seed is None else [int(s) for s in np.random.SeedSequence([seed, g]).generate_state(core.B)]
            core.reset(seed=seeds)
            limit = core.config.max_ticks
            if self.stagger:
                self._limits[g] = stagger_rng.integers(1, limit + 1, core.B)
            else:
                self._limits[g][:] = limit
            lo, hi = self.offsets[g], self.offsets[g + 1]
            self._obs[lo:hi] = self._observe(g, start=True)
        self._ret[:] = 0.0
        self._len[:] = 0
        self._reset_seeds()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        assert self._actions is not None, "step_wait() without step_async()"
        acts = self._actions
        self._actions = None
        if self.switch:  # each slot's chosen rule's command on the observation it chose on
            from swarm_env.agents.experts import chosen_commands

            acts = chosen_commands(self._obs, acts, len(self.banks[0]))
        if self.memory is not None:  # the windows hold what each robot sent
            from swarm_env.agents.memory import to_command

            if self.rules is not None:  # each slot's chosen rule's command, exactly (a stop stays 0)
                from swarm_env.agents.rule_choice import chosen

                acts = chosen(self._obs, acts, self.rules)
            else:
                acts = to_command(np.asarray(acts, dtype=np.float32).reshape(-1), int(self.memory["power"]))
            acts = np.where(task.idle_rows(self._obs, self.net_layout), np.float32(0.0), acts)
            for g, enc in enumerate(self.encoders):
                enc.record(acts[self.offsets[g] : self.offsets[g + 1]])
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for g, core in enumerate(self.cores):
            lo, hi = int(self.offsets[g]), int(self.offsets[g + 1])
            B, N = core.B, core.N
            live_before = core.live.copy()
            core.step(acts[lo:hi].reshape(B, N))
            r = core.rewards()
            if self.rest_reward:
                live = core.live
                rest = np.all(~live | ((core.cmd_radps == 0.0) & (core.speed_radps == 0.0)), axis=1)
                r = r + np.where(live & (core.metrics.goal & rest)[:, None], np.float32(self.rest_reward),
                                 np.float32(0.0))
            obs = self._observe(g)
            ended = core.tick >= self._limits[g]
            d = (live_before != core.live) | ended[:, None]
            rewards[lo:hi] = r.reshape(-1)
            dones[lo:hi] = d.reshape(-1)
            self._ret[lo:hi] += r.reshape(-1)
            self._len[lo:hi] += live_before.reshape(-1)
            if d.any():
                truncated = (ended[:, None] & core.live).reshape(-1)
                was_live = live_before.reshape(-1)
                t = round(time.perf_counter() - self._t0, 6)
                for j in np.flatnonzero(d.reshape(-1)):
                    info = infos[lo + j]
                    info["terminal_observation"] = obs[j].copy()
                    info["TimeLimit.truncated"] = bool(truncated[j])
                    if was_live[j]:
                        info["episode"] = {"r": float(self._ret[lo + j]), "l": int(self._len[lo + j]), "t": t}
                    self._ret[lo + j] = 0.0
                    self._len[lo + j] = 0
                ids = np.flatnonzero(ended)
                if ids.size:
                    core.reset(env_ids=ids)
                    self._limits[g][ids] = core.config.max_ticks
                    # the new episodes' first rows; the other rows' experts took this tick's step already
                    rows = np.repeat(ended, N)
                    obs = np.where(rows[:, None], self._observe(g, start=rows, select=rows), obs)
            self._obs[lo:hi] = obs
        return self._obs.copy(), rewards, dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":
            return [None] * len(list(self._get_indices(indices)))
        raise AttributeError(f"SwarmVecEnv slots have no attribute {attr_name!r}; the cores are in .cores")

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError("SwarmVecEnv slots share their cores: set attributes on .cores instead")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise AttributeError("SwarmVecEnv slots are not separate envs: call methods on .cores instead")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))

    # ------------------------------------------------------------------ helpers
    def group_of_slot(self, slot: int) -> tuple[int, int, int]:
        """(group, environment, robot) of a slot index."""
        g = int(np.searchsorted(self.offsets, slot, side="right") - 1)
        b, i = divmod(int(slot - self.offsets[g]), self.cores[g].N)
        return g, b, i


class MaskedRolloutBuffer(RolloutBuffer):
    """SB3's rollout buffer, with the rows that carry no learning signal taken out (see the module docstring).

    - A row whose observation is all zeros is a slot without a live robot: its advantage, return and value are set
      to 0 and ``get()`` never yields it, so it adds nothing to the policy, value or entropy loss.
    - A live row whose robot does not plan this tick (``observation[plans_index] == 0``) keeps its return (value
      loss) but gets advantage 0: its action was ignored by the core.
    - ``keep_idle`` (a fraction in (0, 1]) of those non-planning rows is kept for the value loss, drawn at random
      each rollout (from the buffer's own generator, ``seed``); the rest are left out of the
      minibatches. They are 4 in 5 of the live rows at Table 1 values and carry no policy gradient, so keeping a
      quarter of them cuts the cost of an epoch by more than half while the value net still sees every kind of
      state. 1.0 keeps them all.
    - With ``normalize`` (default) the remaining advantages are normalised to mean 0, std 1 over the rollout; set
      ``normalize_advantage=False`` in PPO so it does not normalise again per minibatch.

    Parameters (besides ``RolloutBuffer``'s)
    ----------------------------------------
    plans_index : int or None
        Index of the ``plans`` feature (``ObsLayout.plans``); None treats every live row as planning.
    layout : ObsLayout or None
        The observation layout (``SwarmVecEnv.layout``): makes the idle-row test cheap (``swarm_env.task``).
    keep_idle : float
        Fraction of the live, non-planning rows used for the value loss (default 1.0: all).
    seed : int or None
        Seed of the buffer's generator (which rows are kept, the minibatch order); pass PPO's seed.
    """

    def __init__(
        self,
        *args: Any,
        plans_index: int | None = None,
        layout: task.ObsLayout | None = None,
        keep_idle: float = 1.0,
        normalize: bool = True,
        seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        if not 0.0 < keep_idle <= 1.0:
            raise ValueError(f"keep_idle must lie in (0, 1], got {keep_idle!r}")
        self.plans_index = plans_index
        self.layout = layout
        self.keep_idle = keep_idle
        self.normalize = normalize
        self.rng = np.random.default_rng(seed)
        super().__init__(*args, **kwargs)

    def reset(self) -> None:
        super().reset()
        self.live = np.zeros((self.buffer_size, self.n_envs), dtype=bool)
        self.acting = np.zeros((self.buffer_size, self.n_envs), dtype=bool)

    def compute_returns_and_advantage(self, last_values, dones: np.ndarray) -> None:
        super().compute_returns_and_advantage(last_values, dones)
        obs = self.observations.reshape(self.buffer_size, self.n_envs, -1)
        self.live = ~task.idle_rows(obs, self.layout)
        self.acting = self.live.copy()
        if self.plans_index is not None:
            self.acting &= obs[..., self.plans_index] > 0.5
        dead = ~self.live
        self.values[dead] = 0.0
        self.returns[dead] = 0.0
        adv = np.where(self.acting, self.advantages, 0.0).astype(np.float32)
        if self.normalize and self.acting.any():
            a = adv[self.acting]
            adv[self.acting] = (a - a.mean()) / (a.std() + 1e-8)
        self.advantages = adv

    def get(self, batch_size: int | None = None):
        assert self.full, "get() before the buffer is full"
        if not self.generator_ready:
            for name in ("observations", "actions", "values", "log_probs", "advantages", "returns"):
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
            used = self.acting.copy()
            idle = self.live & ~self.acting
            if self.keep_idle < 1.0:
                idle &= self.rng.random(idle.shape) < self.keep_idle
            used |= idle
            self.used = used
            self._live_flat = np.flatnonzero(used.T.reshape(-1))
            self.generator_ready = True
        indices = self.rng.permutation(self._live_flat)
        if batch_size is None:
            batch_size = max(len(indices), 1)
        for start in range(0, len(indices), batch_size):
            yield self._get_samples(indices[start : start + batch_size])
