"""The policy protocol and the policy registry.

A policy maps a batch of observations (M, obs_dim), M = B * N robots, to a batch of actions, with the shape of
stable-baselines3's ``predict`` so that one evaluator serves scripted and learned policies alike. Policies are
registered by name with a lazy ``"module:attr"`` entry point (as Gymnasium's registry does), so ``swarm_env``
never imports ``baselines``, ``agents`` or ``train`` until a policy is asked for by name.

The factory behind an entry point is called as ``factory(config, **kwargs)`` with the env's ``EnvConfig``.

Three ways to name a policy wherever one is asked for (``make_policy``, ``swarm-env eval --policy``, the
leaderboard):

- a registered name (``"alg2"``; ``swarm-env policies`` lists them);
- ``"package.module:Attr"``: ``Attr`` is imported from the module on first use; a factory (a class or function
  called as ``Attr(config, **kwargs)``) or an object that already has ``predict``. A factory may carry an
  ``env_overrides`` dict (config fields the env must have for it, e.g. ``{"privileged_obs": True}``);
- a name that an installed package registers through the entry-point group ``swarm_env.policies``, in its
  ``pyproject.toml``::

      [project.entry-points."swarm_env.policies"]
      my_policy = "my_package.policy:MyPolicy"

A checkpoint file is a fourth: a name that ends in ``.zip``, holds a path separator, or names an existing file is
always a checkpoint (loaded by ``swarm_env.agents.learned.LearnedPolicy``, which runs none of its code) and never
imported, whatever ``:`` it holds. A ``module:Attr`` name whose module would be imported from the current folder
(a file ``evilmod.py`` beside where the command runs) is refused: a stray file there must not run because its name
was typed. Set the environment variable ``SWARM_ENV_TRUST_CWD=1`` to allow it (a module already imported is
always allowed: importing it again runs nothing).
"""

from __future__ import annotations

import difflib
import importlib
import importlib.metadata
import importlib.util
import inspect
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from swarm_env.config import EnvConfig


@runtime_checkable
class Policy(Protocol):
    """Anything with SB3's ``predict``: observations (M, obs_dim) -> (actions (M,) or (M, 1), state)."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


@dataclass(frozen=True)
class PolicySpec:
    """A registered policy: its name, entry point ``"module:attr"``, default kwargs, a one-line summary, the
    config fields the env must have for it (``env_overrides``: e.g. Algorithm 1's privileged observation), and
    ``tags`` (``SCRIPTED_LOCAL_TAG``: a scripted rule on the local observation, what the boards' headroom lines
    measure against)."""

    name: str
    entry_point: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    summary: str = ""
    env_overrides: dict[str, Any] = field(default_factory=dict)
    tags: tuple[str, ...] = ()

    @property
    def scripted_local(self) -> bool:
        """A scripted (not learned) rule that reads the local observation only."""
        return SCRIPTED_LOCAL_TAG in self.tags

    def load(self) -> Callable[..., Policy]:
        return _import_attr(self.entry_point, f"policy {self.name!r}")


ENTRY_POINT_GROUP = "swarm_env.policies"
SCRIPTED_LOCAL_TAG = "scripted-local"
"""The tag of a registered scripted rule that reads the local observation only (no learning, no privileged view)."""


TRUST_CWD_ENV = "SWARM_ENV_TRUST_CWD"
"""Environment variable: ``1`` allows ``module:Attr`` policies whose module sits in the current folder."""
_DOTTED = r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*"
ENTRY_POINT_RE = re.compile(rf"({_DOTTED}):({_DOTTED})")
"""What an entry point looks like: a dotted module name, ``:``, a dotted attribute name."""


def is_checkpoint_name(name: str) -> bool:
    """True when ``name`` names a checkpoint file: it ends in ``.zip``, holds a path separator, or is an existing
    file. Such a name is never imported as ``module:Attr`` (a registered name such as ``alg2`` stays that policy
    even when a file of that name sits in the current folder)."""
    if not isinstance(name, str):
        return False
    if name.lower().endswith(".zip") or "/" in name or os.sep in name or (os.altsep or "/") in name:
        return True
    try:
        return os.path.isfile(name)
    except (OSError, ValueError):
        return False


def _module_in_cwd(module: str) -> str | None:
    """Where the top-level package of ``module`` would be imported from when that is the current folder, else
    None. Finds the module's spec without running it (a top-level name imports nothing to be found)."""
    top = module.split(".", 1)[0]
    if top in _sys_modules():
        return None
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    # a package's folder, or a module file's folder, is what sits in the folder the module is imported from
    places = list(spec.submodule_search_locations or [])
    if not places and spec.origin and spec.has_location:
        places = [spec.origin]
    try:
        cwd = os.path.realpath(os.getcwd())
    except OSError:
        return None
    for place in places:
        if os.path.dirname(os.path.realpath(place)) == cwd:
            return place
    return None


def _sys_modules() -> dict[str, Any]:
    import sys

    return sys.modules


def _import_attr(entry_point: str, what: str) -> Any:
    """``"package.module:Attr"`` -> the object (ValueError that says what is missing).

    Refuses, without importing anything, a name that is not a dotted module and attribute, and a module that
    would be imported from the current folder (unless ``SWARM_ENV_TRUST_CWD=1``)."""
    m = ENTRY_POINT_RE.fullmatch(entry_point) if isinstance(entry_point, str) else None
    if m is None:
        raise ValueError(f"{what}: expected 'package.module:Attr' (dotted Python names), got {entry_point!r}")
    module, attr = m.group(1), m.group(2)
    if os.environ.get(TRUST_CWD_ENV) != "1":
        place = _module_in_cwd(module)
        if place is not None:
            raise ValueError(
                f"{what}: module {module!r} would be imported from the current folder ({place}); a file there is "
                f"not run because its name was typed. Install it as a package, or set {TRUST_CWD_ENV}=1 to allow it"
            )
    try:
        obj: Any = importlib.import_module(module)
    except ImportError as err:
        raise ValueError(f"{what}: cannot import module {module!r} ({err}); is its package installed?") from err
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"{what}: module {module!r} has no attribute {attr!r}") from None
    return obj


_REGISTRY: dict[str, PolicySpec] = {}
_entry_points_loaded = False


def _load_entry_points() -> None:
    """Register the policies of installed packages (group ``swarm_env.policies``), once; names registered in code
    win over entry points of the same name."""
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in _REGISTRY and ":" in ep.value:
            dist = getattr(ep, "dist", None)
            origin = f" (from the package {dist.name})" if dist is not None else ""
            _REGISTRY[ep.name] = PolicySpec(ep.name, ep.value, summary=f"entry point {ep.value}{origin}")


def register_policy(
    name: str, entry_point: str, *, summary: str = "", env_overrides: dict[str, Any] | None = None,
    tags: tuple[str, ...] = (), **kwargs: Any
) -> None:
    """Register a policy factory under ``name`` (re-registering replaces it); ``tags`` e.g.
    ``(SCRIPTED_LOCAL_TAG,)``."""
    if ":" not in entry_point:
        raise ValueError(f"entry_point must look like 'package.module:attr', got {entry_point!r}")
    if isinstance(tags, str) or not all(isinstance(t, str) for t in tags):
        raise ValueError(f"tags must be a tuple of strings, got {tags!r}")
    _REGISTRY[name] = PolicySpec(name, entry_point, dict(kwargs), summary, dict(env_overrides or {}), tuple(tags))


def scripted_local_policies() -> list[str]:
    """The names of every registered scripted local rule (tag ``SCRIPTED_LOCAL_TAG``), sorted."""
    return [s.name for s in registered_policies() if s.scripted_local]


def policy_spec(name: str) -> PolicySpec | None:
    """The registration of ``name`` (a registered or entry-point name, or ``"package.module:Attr"``), or None.

    For ``"package.module:Attr"`` this imports the module, to read the factory's ``env_overrides``."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"a policy name must be a non-empty string, got {name!r}")
    if name not in _REGISTRY and is_checkpoint_name(name):
        return PolicySpec(name, "swarm_env.agents.learned:LearnedPolicy", {"checkpoint": name},
                          summary=f"the checkpoint {name}")
    spec = _REGISTRY.get(name)
    if spec is None and ":" in name:
        obj = _import_attr(name, f"policy {name!r}")
        return PolicySpec(name, name, env_overrides=dict(getattr(obj, "env_overrides", None) or {}))
    if spec is None:
        _load_entry_points()
        spec = _REGISTRY.get(name)
    return spec


def registered_policies() -> list[PolicySpec]:
    """Every registered policy (entry points of installed packages included), sorted by name."""
    _load_entry_points()
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


def make_policy(name: str, config: EnvConfig, **kwargs: Any) -> Policy:
    """Build the policy ``name`` for ``config`` (a registered name, an entry-point name or
    ``"package.module:Attr"``); kwargs override the registered defaults."""
    spec = policy_spec(name)
    if spec is None:
        close = difflib.get_close_matches(name, list(_REGISTRY), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(
            f"unknown policy {name!r}{hint} Registered: {', '.join(sorted(_REGISTRY))}; or name your own as "
            "'package.module:Attr'"
        )
    obj = spec.load()
    if not isinstance(obj, type) and hasattr(obj, "predict"):  # a ready policy object
        if kwargs or spec.kwargs:
            raise ValueError(f"policy {name!r} is an object, not a factory: it takes no arguments")
        return obj
    if not (inspect.isclass(obj) or inspect.isfunction(obj) or inspect.ismethod(obj)):
        raise ValueError(f"policy {name!r}: {spec.entry_point} is neither a factory (a class or a Python function "
                         f"called as factory(config, **kwargs)) nor an object with predict(); got {type(obj).__name__}")
    try:
        policy = obj(config, **{**spec.kwargs, **kwargs})
    except (TypeError, OverflowError) as err:  # an argument of the wrong type, or a number too large for a float
        raise ValueError(f"policy {name!r}: {spec.entry_point}(config, **kwargs) failed: {err}") from None
    if not hasattr(policy, "predict"):
        raise ValueError(
            f"policy {name!r}: {spec.entry_point}(config) returned {type(policy).__name__}, which has no "
            "predict(observation, state, episode_start, deterministic) method"
        )
    return policy


register_policy("hold", "swarm_env.baselines.simple:HoldPolicy", summary="never moves (the do-nothing floor)")
register_policy("random", "swarm_env.baselines.simple:RandomPolicy", summary="uniformly random actions every tick")
register_policy(
    "alg1",
    "swarm_env.baselines.paper:Alg1Policy",
    summary="paper's Algorithm 1 with idealised global information (privileged observation)",
    env_overrides={"privileged_obs": True},
)
_LOCAL = (SCRIPTED_LOCAL_TAG,)
register_policy(
    "alg2", "swarm_env.baselines.paper:Alg2Policy", summary="paper's Algorithm 2: +/-tau if a gap wins by > psi",
    tags=_LOCAL,
)
register_policy(
    "midpoint", "swarm_env.baselines.paper:MidpointPolicy", summary="naive move to the neighbours' midpoint",
    tags=_LOCAL,
)
_C = "swarm_env.baselines.consensus"
register_policy("window", f"{_C}:wide_window", tags=_LOCAL,
                summary="wide-window averaging: head for the mean position of every neighbour in view")
register_policy("heavyball", f"{_C}:heavy_ball", tags=_LOCAL,
                summary="wide window + heavy-ball momentum on the robot's own speed (accelerated consensus)")
register_policy("feedforward", f"{_C}:feed_forward", tags=_LOCAL,
                summary="wide window + feed-forward of the neighbours' broadcast speeds")
register_policy("filtered", f"{_C}:filtered", tags=_LOCAL,
                summary="feed-forward with Kalman-filtered gaps and the robot's own measured period (noise)")
register_policy("faultaware", f"{_C}:fault_aware", tags=_LOCAL,
                summary="feed-forward that skips stuck neighbours, detects lost ones and closes their hole fast")
for _track in ("precision", "scale", "resilience", "realism", "bodies"):
    register_policy(f"tuned_{_track}", f"{_C}:ConsensusPolicy", tags=_LOCAL, tuned=_track,
                    summary=f"every consensus idea, parameters tuned on the {_track} train split (optuna TPE)")

register_policy(
    "oracle", "swarm_env.baselines.oracle:OraclePolicy", summary="centralised full-information minimax-time plan"
)
register_policy(
    "oracle_hold", "swarm_env.baselines.oracle:OraclePolicy", hold=True,
    summary="the oracle with every leg ending on a planning tick: reaches G a little later and holds it",
)
register_policy(
    "ppo", "swarm_env.agents.learned:LearnedPolicy",
    summary="learned choice among five local consensus rules per robot and tick (distilled, then PPO)",
)
register_policy("ppo_switching", "swarm_env.agents.learned:ppo_switching",
                summary="learned choice among five local consensus rules per robot and tick (the v2 policy, kept)")
register_policy("ppo_memory", "swarm_env.agents.learned:ppo_memory",
                summary="learned command with memory, any layout up to k = 2: DAgger from oracle and rules, then PPO")
