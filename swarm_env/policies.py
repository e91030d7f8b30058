"""The policy protocol and the policy registry.

A policy maps a batch of observations (M, obs_dim), M = B * N robots, to a batch of actions, with the shape of
stable-baselines3's ``predict`` so that one evaluator serves scripted and learned policies alike. Policies are
registered by name with a lazy ``"module:attr"`` entry point (as Gymnasium's registry does), so ``swarm_env``
never imports ``baselines``, ``agents`` or ``train`` until a policy is asked for by name.

The factory behind an entry point is called as ``factory(config, **kwargs)`` with the public view of the env's
``EnvConfig`` (``EnvConfig.public()``: the hidden fields of the levers raise when read).

Three ways to name a policy wherever one is asked for (``make_policy``, ``swarm-env eval --policy``, the
leaderboard):

- a registered name (``"alg2"``; ``swarm-env policies`` lists them);
- ``"package.module:Attr"``: ``Attr`` is imported from the module on first use. It must be a policy class (a class
  with ``predict``, called as ``Attr(config, **kwargs)``), a factory function that its module marks as one
  (``Attr.swarm_env_policy = True``: ``POLICY_FACTORY_MARK``), or an object that already has ``predict``; anything
  else (``os:spawnv``, ``zipfile:ZipFile``) is refused before anything is called. A factory may carry an
  ``env_overrides`` dict (config fields the env must have for it, e.g. ``{"privileged_obs": True}``);
- a name that an installed package registers through the entry-point group ``swarm_env.policies``, in its
  ``pyproject.toml`` (an entry point, like a registered name, may name any factory)::

      [project.entry-points."swarm_env.policies"]
      my_policy = "my_package.policy:MyPolicy"

A checkpoint file is a fourth: a name that ends in ``.zip``, holds a path separator, or names an existing file is
always a checkpoint (loaded by ``swarm_env.agents.learned.LearnedPolicy``, which runs none of its code) and never
imported, whatever ``:`` it holds.

Where modules are looked for: never in the current folder. A ``module:Attr`` name whose module would be found
there (a file ``evilmod.py``, or a symlink to one, beside where the command runs) is refused: a stray file there
must not run because its name was typed. And while a policy's module is imported and its factory runs (a
registered name included: ``ppo`` imports torch and stable-baselines3), the entries of ``sys.path`` that are the
current folder (``''``, ``.``, ``python -m``'s first entry, a symlink to it) are left out, so that a stray
``./stable_baselines3.py`` is not imported in their place. Set the environment variable ``SWARM_ENV_TRUST_CWD=1`` to
allow both (a module already imported is always allowed: importing it again runs nothing).

The evaluation harness runs every policy that is not built into this package in a process of its own
(``swarm_env.evaluation.isolation``); these checks come first, in the process that names the policy.
"""

from __future__ import annotations

import contextlib
import difflib
import importlib
import importlib.metadata
import importlib.util
import inspect
import os
import re
from collections.abc import Callable, Iterator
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


def _cwd_entries() -> list[str]:
    """The entries of ``sys.path`` that are the current folder: ``''``, relative entries such as ``.``, and any
    entry whose real path (symlinks resolved) is the current folder's (under ``python -m``, ``sys.path[0]``)."""
    import sys

    try:
        cwd = os.path.realpath(os.getcwd())
    except OSError:
        return [e for e in sys.path if isinstance(e, str) and not os.path.isabs(e)]
    out = []
    for entry in sys.path:
        if not isinstance(entry, str):
            continue
        if not os.path.isabs(entry):
            out.append(entry)
            continue
        try:
            if os.path.realpath(entry) == cwd:
                out.append(entry)
        except (OSError, ValueError):
            continue
    return out


def trusts_cwd() -> bool:
    """Whether the current folder may be searched for policy modules (``SWARM_ENV_TRUST_CWD=1``)."""
    return os.environ.get(TRUST_CWD_ENV) == "1"


def import_path() -> list[str]:
    """``sys.path`` as a policy's modules are imported with: without the current folder's entries unless
    ``SWARM_ENV_TRUST_CWD=1``."""
    import sys

    if trusts_cwd():
        return list(sys.path)
    here = set(_cwd_entries())
    return [e for e in sys.path if not (isinstance(e, str) and e in here)]


@contextlib.contextmanager
def guarded_imports() -> Iterator[None]:
    """Leave the current folder's entries out of ``sys.path`` for the block (unless ``SWARM_ENV_TRUST_CWD=1``):
    what a policy's module and its factory import comes from the package and the installed distributions. The
    entries are put back, in place, afterwards (the block's own changes to ``sys.path`` are kept)."""
    import sys

    if trusts_cwd():
        yield
        return
    removed = [(i, e) for i, e in enumerate(sys.path) if isinstance(e, str) and e in set(_cwd_entries())]
    for i, _ in reversed(removed):
        del sys.path[i]
    try:
        yield
    finally:
        for i, e in removed:
            sys.path.insert(min(i, len(sys.path)), e)


def _module_in_cwd(module: str) -> str | None:
    """Where the top-level package of ``module`` would be found in the current folder (a module file, a package or
    a namespace portion, found under its own name: a symlink there counts as being there), else None. Runs no
    code: the path finder only looks at the folder's entries."""
    from importlib.machinery import PathFinder

    top = module.split(".", 1)[0]
    if top in _sys_modules():
        return None
    for entry in _cwd_entries():
        try:
            spec = PathFinder.find_spec(top, [entry or "."])
        except (ImportError, ValueError, OSError):
            continue
        if spec is None:
            continue
        places = list(spec.submodule_search_locations or []) or ([spec.origin] if spec.origin else [])
        return places[0] if places else os.path.join(entry or ".", top)
    return None


def _sys_modules() -> dict[str, Any]:
    import sys

    return sys.modules


def check_entry_point(entry_point: str, what: str) -> tuple[str, str]:
    """``(module, attribute)`` of ``"package.module:Attr"``, or ValueError, without importing anything: the name
    must be a dotted module and attribute, and the module must not be found in the current folder (unless
    ``SWARM_ENV_TRUST_CWD=1``)."""
    m = ENTRY_POINT_RE.fullmatch(entry_point) if isinstance(entry_point, str) else None
    if m is None:
        raise ValueError(f"{what}: expected 'package.module:Attr' (dotted Python names), got {entry_point!r}")
    module, attr = m.group(1), m.group(2)
    if not trusts_cwd():
        place = _module_in_cwd(module)
        if place is not None:
            raise ValueError(
                f"{what}: module {module!r} would be imported from the current folder ({place}); a file there is "
                f"not run because its name was typed. Install it as a package, or set {TRUST_CWD_ENV}=1 to allow it"
            )
    return module, attr


def _import_attr(entry_point: str, what: str) -> Any:
    """``"package.module:Attr"`` -> the object (ValueError that says what is missing).

    Refuses, without importing anything, what ``check_entry_point`` refuses; imports with ``guarded_imports``."""
    module, attr = check_entry_point(entry_point, what)
    try:
        with guarded_imports():
            obj: Any = importlib.import_module(module)
    except ImportError as err:
        raise ValueError(f"{what}: cannot import module {module!r} ({err}); is its package installed?") from err
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"{what}: module {module!r} has no attribute {attr!r}") from None
    return obj


def is_builtin_entry_point(entry_point: str) -> bool:
    """Whether an entry point names a module of this package (``swarm_env`` or below it)."""
    return isinstance(entry_point, str) and entry_point.partition(":")[0].split(".", 1)[0] == "swarm_env"


POLICY_FACTORY_MARK = "swarm_env_policy"
"""The attribute that marks a function as a policy factory: ``def my_policy(config): ...`` then
``my_policy.swarm_env_policy = True``; a ``module:Attr`` name may name such a function."""


def check_policy_object(obj: Any, name: str, *, factory_ok: bool) -> None:
    """Refuse (ValueError), before anything is called, what a ``module:Attr`` name may not name: anything but a
    class with ``predict``, a function marked ``POLICY_FACTORY_MARK``, or an object that already has ``predict``.
    ``factory_ok``: a registered name or an entry point, whose registration marks any class or function."""
    if inspect.isclass(obj):
        if factory_ok or callable(inspect.getattr_static(obj, "predict", None)):
            return
    elif inspect.isfunction(obj) or inspect.ismethod(obj):
        if factory_ok or getattr(obj, POLICY_FACTORY_MARK, False) is True:
            return
    elif callable(getattr(type(obj), "predict", None)):
        return  # a ready policy object: nothing of it is called here
    what = type(obj).__name__ if not inspect.isclass(obj) else f"the class {obj.__name__}"
    raise ValueError(
        f"policy {name!r} is neither a factory (a class with predict(), or a function its module marks with "
        f"{POLICY_FACTORY_MARK} = True) nor an object with predict(); got {what}, and nothing of it was called"
    )


def check_imported_object(entry_point: str, name: str) -> None:
    """Refuse (ValueError) a ``module:Attr`` name whose module is already imported here and whose attribute is not a
    policy (``check_policy_object``), without importing or calling anything: the attribute is read from the
    module's namespace as it stands (``inspect.getattr_static``: no module ``__getattr__``, no descriptor runs).
    Names it cannot decide that way (a module not imported yet, an attribute it does not find) pass."""
    module, _, attr = entry_point.partition(":")
    obj: Any = _sys_modules().get(module)
    if obj is None:
        return
    for part in attr.split("."):
        try:
            obj = inspect.getattr_static(obj, part)
        except AttributeError:
            return
    if isinstance(obj, (staticmethod, classmethod, property)):
        return
    check_policy_object(obj, name, factory_ok=False)


def build_policy(obj: Any, name: str, entry_point: str, config: EnvConfig, kwargs: dict[str, Any]) -> Policy:
    """The policy that ``obj`` (the object of ``entry_point``, checked by ``check_policy_object``) gives for
    ``config`` and ``kwargs``; ``name`` is the policy's name in messages."""
    if not inspect.isclass(obj) and not inspect.isfunction(obj) and not inspect.ismethod(obj):
        if kwargs:
            raise ValueError(f"policy {name!r} is an object, not a factory: it takes no arguments")
        return obj
    public = getattr(config, "public", None)  # what a policy may read of the config (swarm_env.config.PublicConfig)
    if callable(public):
        config = public()
    try:
        with guarded_imports():
            policy = obj(config, **kwargs)
    except (TypeError, OverflowError) as err:  # an argument of the wrong type, or a number too large for a float
        raise ValueError(f"policy {name!r}: {entry_point}(config, **kwargs) failed: {err}") from None
    if not hasattr(policy, "predict"):
        raise ValueError(
            f"policy {name!r}: {entry_point}(config) returned {type(policy).__name__}, which has no "
            "predict(observation, state, episode_start, deterministic) method"
        )
    return policy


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

    For ``"package.module:Attr"`` nothing is imported: the spec has no ``env_overrides`` (what the factory declares
    is read where it is imported: ``swarm_env.evaluation.harness.policy_config``)."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"a policy name must be a non-empty string, got {name!r}")
    if name not in _REGISTRY and is_checkpoint_name(name):
        return PolicySpec(name, "swarm_env.agents.learned:LearnedPolicy", {"checkpoint": name},
                          summary=f"the checkpoint {name}")
    spec = _REGISTRY.get(name)
    if spec is None and ":" in name:
        check_entry_point(name, f"policy {name!r}")
        return PolicySpec(name, name)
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
            f"unknown policy {name!r}{hint} (`swarm-env policies` lists the {len(_REGISTRY)} registered ones); or "
            "name your own as 'package.module:Attr'"
        )
    obj = spec.load()
    check_policy_object(obj, name, factory_ok=name in _REGISTRY)
    return build_policy(obj, name, spec.entry_point, config, {**spec.kwargs, **kwargs})


register_policy("hold", "swarm_env.baselines.simple:HoldPolicy", summary="never moves (the do-nothing floor)")
register_policy("random", "swarm_env.baselines.simple:RandomPolicy", summary="uniformly random actions every tick")
register_policy(
    "alg1",
    "swarm_env.baselines.paper:Alg1Policy",
    summary="paper's Algorithm 1 with idealised global information (privileged observation)",
    env_overrides={"privileged_obs": True},
)
_LOCAL = (SCRIPTED_LOCAL_TAG,)
_C = "swarm_env.baselines.consensus"
_A = "swarm_env.baselines.adaptive"
_V3_TRACKS = ("sparse", "hidden", "adversarial", "bias", "heterogeneous", "resilience")
"""The v3 tracks with a tuned adaptive and a tuned consensus rule each (``baselines.adaptive.TUNED_TRACKS``, kept
here as a literal so that registering imports no baseline)."""
_LOCAL_RULES: tuple[tuple[str, str, str], ...] = (
    ("alg2", "swarm_env.baselines.paper:Alg2Policy", "paper's Algorithm 2: +/-tau if a gap wins by > psi"),
    ("midpoint", "swarm_env.baselines.paper:MidpointPolicy", "naive move to the neighbours' midpoint"),
    ("window", f"{_C}:wide_window", "wide-window averaging: head for the mean position of every neighbour in view"),
    ("heavyball", f"{_C}:heavy_ball",
     "wide window + heavy-ball momentum on the robot's own speed (accelerated consensus)"),
    ("feedforward", f"{_C}:feed_forward", "wide window + feed-forward of the neighbours' broadcast speeds"),
    ("filtered", f"{_C}:filtered",
     "feed-forward with Kalman-filtered gaps and the robot's own measured period (noise)"),
    ("faultaware", f"{_C}:fault_aware",
     "feed-forward that skips stuck neighbours, detects lost ones and closes their hole fast"),
    *((f"tuned_{t}", f"{_C}:ConsensusPolicy",
       f"every consensus idea, parameters tuned on the {t} train split (optuna TPE)")
      for t in ("precision", "scale", "resilience", "realism", "bodies")),
    ("adaptive_heavyball", f"{_A}:AdaptiveHeavyBall",
     "heavy-ball consensus whose momentum follows the ring size and period it estimates online"),
    ("wmsr", f"{_A}:wmsr",
     "W-MSR trimmed-mean consensus that also leaves out neighbours caught lying about their speed"),
    ("bias_filter", f"{_A}:BiasFilter",
     "consensus that estimates its sensor bias from the drift it causes and cancels it"),
    ("heavyball_rest", f"{_A}:RestingHeavyBall",
     "adaptive heavy-ball that rests wherever its own gaps are within the tolerance of the ideal gap it expects"),
    *((f"adaptive_tuned_{t}", f"{_A}:tuned_rule",
       f"the adaptive rule that scored highest on the v3 {t} train split, with its parameters tuned there (TPE)")
      for t in _V3_TRACKS),
    *((f"consensus_tuned_{t}", f"{_C}:ConsensusPolicy",
       f"every consensus idea, parameters tuned on the v3 {t} train split (optuna TPE)")
      for t in _V3_TRACKS),
)
"""The scripted local rules (tag ``SCRIPTED_LOCAL_TAG``) in registration order: (name, entry point, summary). A
``tuned_<track>`` rule reads the consensus parameters tuned on that track of v2 (``tuned=<track>``), a
``consensus_tuned_<track>`` rule those tuned on that track of v3 (``tuned=<track>, tuned_suite="v3"``); an
``adaptive_tuned_<track>`` rule is the adaptive rule that scored highest on that v3 track after tuning there
(``swarm_env.baselines.adaptive.tuned_rule``)."""


def _tuned_kwargs(name: str) -> dict[str, str]:
    """The keyword arguments that pick a ``_LOCAL_RULES`` entry's tuned parameters."""
    for prefix, kwargs in (("tuned_", {}), ("consensus_tuned_", {"tuned_suite": "v3"})):
        if name.startswith(prefix):
            return {"tuned": name.removeprefix(prefix), **kwargs}
    if name.startswith("adaptive_tuned_"):
        return {"track": name.removeprefix("adaptive_tuned_")}
    return {}


for _name, _entry, _summary in _LOCAL_RULES:
    register_policy(_name, _entry, tags=_LOCAL, summary=_summary, **_tuned_kwargs(_name))

register_policy(
    "oracle", "swarm_env.baselines.oracle:OraclePolicy", summary="centralised full-information minimax-time plan"
)
register_policy(
    "oracle_hold", "swarm_env.baselines.oracle:OraclePolicy", hold=True,
    summary="the oracle with every leg ending on a planning tick: reaches G a little later and holds it",
)
register_policy(
    "oracle_rest", "swarm_env.baselines.oracle:OraclePolicy", rest=True,
    summary="the oracle that comes to rest in G on the formation bound's targets (meets the proved v3 ceilings)",
)
register_policy(
    "ppo", "swarm_env.agents.learned:LearnedPolicy",
    summary="learned per-robot choice among adaptive local rules with memory, any layout up to k = 2: DAgger from a "
            "privileged teacher, then PPO",
)
register_policy("ppo_switching", "swarm_env.agents.learned:ppo_switching",
                summary="learned choice among five local consensus rules per robot and tick, two-hop layouts (the v2 "
                        "policy)")
register_policy("ppo_memory", "swarm_env.agents.learned:ppo_memory",
                summary="learned command with memory, any layout up to k = 2: DAgger from oracle and rules, then PPO")
