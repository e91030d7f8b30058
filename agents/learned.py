"""A learned policy: a stable-baselines3 PPO checkpoint behind the Policy protocol.

>>> import swarm_env
>>> from swarm_env.config import EnvConfig
>>> policy = swarm_env.make_policy("ppo", EnvConfig(n_robots=12))  # the shipped checkpoint
>>> policy.metadata["env_id"]
'swarm_env/StructureForming-v0'

``LearnedPolicy(config, checkpoint=None)`` loads ``checkpoint`` (default: ``agents/checkpoints/ppo.zip``,
the one shipped with the package) and its metadata sidecar (``swarm_env.agents.checkpoint``), checks that the policy
fits the env of ``config`` and raises ``ValueError`` if not: a policy with memory (the shipped ``ppo``,
``ppo_memory``) pads every layout up to its ``max_hops`` and needs the local observation and commands; any other needs
the ``k_hops``, ``privileged_obs`` and ``action_type`` it was trained with, hence its ``obs_dim``. n, the body and the
faults may differ.

``predict`` has the shape of SB3's ``PPO.load(...).predict``: observations ``(M, obs_dim)`` (or ``(obs_dim,)``, or
core-shaped ``(B, N, obs_dim)``) -> actions with the observation's leading shape followed by the action's, i.e.
``(M, 1)`` float32 in [-1, 1] (continuous), or ``(M,)`` int64 in {0, 1, 2} (discrete). A policy that chooses among
rules sends the chosen rule's command. Rows of absent robots (all zeros) get the stop action, as with the scripted
policies.

Loading never unpickles: the network is rebuilt from the sidecar's architecture and only the ``policy.pth`` tensors
are read (``swarm_env.agents.checkpoint.load_policy_network``), so a checkpoint file from anyone can be evaluated
without running its code. The zip stays a normal SB3 checkpoint: SB3 users can ``PPO.load`` it as usual.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env import task
from swarm_env.agents.checkpoint import check_metadata, load_policy_network, read_metadata, zip_path
from swarm_env.agents.residual import FeaturedPolicy
from swarm_env.config import EnvConfig

CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
DEFAULT_CHECKPOINT = CHECKPOINT_DIR / "ppo.zip"
"""The shipped policy ``ppo``: a learned per-robot choice among adaptive local rules with memory
(``agents.rule_choice``), for every layout up to two hops, taught by DAgger from a privileged teacher, then
fine-tuned by PPO on the v3 train splits (docs/training.md). The rule-switching policy of v2 stays registered as
``ppo_switching``; the earlier checkpoints ``ppo_residual.zip``, ``ppo_default.zip`` (trained on v0) and
``ppo_v1.zip`` stay beside it, loadable by path."""


MAX_THREADS = 256
"""Most torch threads a learned policy may ask for."""
PARAMETERS = {
    "checkpoint": "a path to NAME.zip (or NAME) with NAME.json beside it, or null for the shipped policy",
    "deterministic": "true (the mean action) or false (a sample)",
    "threads": f"a whole number of torch threads in 1..{MAX_THREADS}, or null (torch's own setting)",
}
"""The keyword arguments of ``LearnedPolicy`` (and the ``ppo`` policy), with what each accepts."""


def check_parameters(**kwargs: Any) -> None:
    """ValueError, one line, unless every keyword argument is one of ``PARAMETERS`` and of the kind it accepts; the
    same check for values given on the command line, in Python or read from a file."""
    unknown = sorted(set(kwargs) - set(PARAMETERS))
    if unknown:
        raise ValueError(f"LearnedPolicy has no parameter {unknown[0]!r}; its parameters: {', '.join(PARAMETERS)}")
    ckpt = kwargs.get("checkpoint")
    if ckpt is not None and (not isinstance(ckpt, str | os.PathLike) or not os.fspath(ckpt).strip()
                             or "\x00" in os.fspath(ckpt)):
        raise ValueError(f"LearnedPolicy: checkpoint must be {PARAMETERS['checkpoint']}, got {ckpt!r}")
    det = kwargs.get("deterministic", True)
    if not isinstance(det, bool | np.bool_):
        raise ValueError(f"LearnedPolicy: deterministic must be {PARAMETERS['deterministic']}, got {det!r}")
    threads = kwargs.get("threads")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int | np.integer)
                                or not 1 <= threads <= MAX_THREADS):
        raise ValueError(f"LearnedPolicy: threads must be {PARAMETERS['threads']}, got {threads!r}")


class LearnedPolicy:
    """A PPO checkpoint (``PPO.save`` zip + sidecar JSON) as a batched policy for ``config``.

    Parameters
    ----------
    config : EnvConfig
        The env the policy will act in; checked against the checkpoint's metadata.
    checkpoint : path, optional
        ``NAME.zip`` (or ``NAME``) with ``NAME.json`` beside it; default: the shipped ``ppo``.
    deterministic : bool
        Default of ``predict``'s ``deterministic``: the mean action (True) or a sample of the Gaussian.
    threads : int or None
        torch threads to use, 1 .. ``MAX_THREADS``; None leaves torch's setting alone.

    Every argument is checked (``check_parameters``) before the checkpoint is opened.
    """

    def __init__(
        self,
        config: EnvConfig,
        checkpoint: str | os.PathLike | None = None,
        deterministic: bool = True,
        threads: int | None = None,
    ) -> None:
        if not isinstance(config, EnvConfig):
            raise ValueError(f"LearnedPolicy needs an EnvConfig, got {type(config).__name__}")
        check_parameters(checkpoint=checkpoint, deterministic=deterministic, threads=threads)
        path = zip_path(DEFAULT_CHECKPOINT if checkpoint is None else checkpoint)
        self.metadata = read_metadata(path)
        check_metadata(self.metadata, config, source=f"checkpoint {path}")
        if not path.is_file():
            raise ValueError(
                f"checkpoint {path} is missing (its sidecar exists); retrain with `python -m swarm_env.train.ppo`"
            )
        try:
            import stable_baselines3  # noqa: F401 - the network classes come from it
            import torch
        except ImportError as err:
            raise ValueError(
                f"LearnedPolicy needs torch and stable-baselines3: pip install 'swarm_env[train]' ({err})"
            ) from err
        if threads is not None:
            torch.set_num_threads(int(threads))
        # Safe loading: the network is rebuilt from the sidecar and only its tensors are read from the zip. SB3's
        # PPO.load would unpickle the zip's `data` entry, which can run arbitrary code.
        self.policy = load_policy_network(path, self.metadata)
        self.config = config
        self.checkpoint = path
        self.obs_dim = int(self.metadata["observation"]["obs_dim"])
        self.layout = task.layout_for(config)
        # the network's input: the observation, the policy's own features (agents.residual: e.g. the robot's reach)
        # and the commands of the scripted rules it chooses among (agents.experts; they keep state per row)
        self.features = list(getattr(self.policy, "features", []))
        if getattr(self.policy, "MEMORY", False):
            # a memory policy: its own encoding of any layout up to max_hops, the robot's window, a stop or a command
            from swarm_env.agents.memory import MemoryInputs

            self.inputs = MemoryInputs(self.policy, config)
            self.obs_dim = self.layout.dim
            self.feature_values, self.experts = self.inputs.encoder.feature_values, None
        else:
            self.inputs = FeaturedPolicy(self.policy, self.features, config)
            self.feature_values, self.experts = self.inputs.values, self.inputs.experts
        self.discrete = config.action_type == "discrete"
        self.deterministic = bool(deterministic)
        self._torch = torch

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool | None = None,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        if obs.ndim == 0 or obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"LearnedPolicy.predict: observations must be (M, {self.obs_dim}), got shape {obs.shape}; build the "
                "env and the policy from the same config"
            )
        lead = obs.shape[:-1]
        rows = obs.reshape(-1, self.obs_dim)
        det = self.deterministic if deterministic is None else deterministic
        absent = task.idle_rows(rows, self.layout)
        net_in = self.inputs.net_input(rows, episode_start)
        with self._torch.no_grad():
            raw = self.policy._predict(self._torch.as_tensor(net_in), deterministic=det).numpy()
        act = self.inputs.sent(net_in, raw)
        if self.discrete:
            out = np.where(absent, 1, act.reshape(-1)).astype(np.int64)
        else:
            out = np.where(absent, 0.0, np.clip(act.reshape(-1), -1.0, 1.0)).astype(np.float32)
        # SB3's PPO.predict shape: the observation's leading shape, then the action space's shape ((1,) for Box)
        return out.reshape(lead if self.discrete else (*lead, 1)), state

    def __repr__(self) -> str:
        return f"LearnedPolicy(checkpoint={str(self.checkpoint)!r}, steps={self.metadata.get('training_steps')})"


# The checkpoint the factory loads when given none (what a board's provenance hashes).
LearnedPolicy.default_checkpoint = DEFAULT_CHECKPOINT  # type: ignore[attr-defined]


def _shipped(name: str, doc: str) -> Any:
    """A factory ``factory(config, **kwargs)`` of the shipped checkpoint ``agents/checkpoints/{name}.zip`` (a
    ``checkpoint`` kwarg still overrides it), with its ``default_checkpoint`` for a board's provenance."""
    path = CHECKPOINT_DIR / f"{name}.zip"

    def factory(config: EnvConfig, **kwargs: Any) -> LearnedPolicy:
        return LearnedPolicy(config, **{"checkpoint": path, **kwargs})

    factory.__name__ = factory.__qualname__ = name
    factory.__doc__ = doc
    factory.default_checkpoint = path  # type: ignore[attr-defined]
    return factory


ppo_switching = _shipped("ppo_switching", "The rule-switching policy over five local consensus rules, trained on the "
                         "v2 train splits, for two-hop layouts (``agents/checkpoints/ppo_switching.zip``).")
ppo_memory = _shipped("ppo_memory", "The memory policy for every layout up to two hops (``agents.memory``), distilled "
                      "from the oracle and rules, then PPO (``agents/checkpoints/ppo_memory.zip``).")
