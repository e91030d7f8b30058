"""Checkpoint metadata: the sidecar JSON written beside every checkpoint, and the check made when one is loaded.

A checkpoint ``NAME.zip`` (stable-baselines3's ``PPO.save``) has a sidecar ``NAME.json``::

    {"format": 1, "env_id": "swarm_env/StructureForming-v0", "env_version": "0.1.0",
     "observation": {"obs_dim": 16, "k_hops": 2, "privileged_obs": false, "layout": {"gaps": [0, 6], ...}},
     "action": {"action_type": "continuous", "shape": [1], "low": -1.0, "high": 1.0},
     "config": {... the base EnvConfig ...}, "curriculum": [...], "train": {...}, "training_steps": 40000000,
     "git_commit": "abc123...", "created": "2025-01-01T12:00:00Z", "versions": {"torch": ..., ...}}

``"policy"`` describes the network's architecture (``{"class": "symmetric" | "switching" | "mlp", "net_arch": [64, 64],
"log_std_init": -1.0, "gap_scale": 8.0}``; sidecars written before it existed carry the same fields under
``"train"``). That is what makes loading safe: ``load_policy_network`` builds the network from this description and
reads only the ``policy.pth`` tensors of the zip, with ``torch.load(weights_only=True)``. It never unpickles the
zip's ``data`` entry, where SB3 keeps cloudpickled objects that could run any code when loaded. A checkpoint that
cannot be loaded this way is refused with a one-line ``ValueError``.

A policy trained for one observation layout is meaningless on another, so loading checks what the policy sees and
does (``obs_dim``, ``k_hops``, ``privileged_obs``, ``action_type``) against the ``EnvConfig`` it is made for, and
raises ``ValueError`` naming the field and what to do. The number of robots, the body and the faults may differ: the
local observation does not depend on them.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import io
import json
import math
import os
import struct
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env import task
from swarm_env.config import EnvConfig
from swarm_env.task import ENV_ID

FORMAT = 1
MAX_LAYERS, MAX_WIDTH = 8, 4096  # bounds on a described architecture, so a sidecar cannot ask for a huge network
MAX_PARAMS = 1 << 21
"""Most parameters of a described network (8 MiB of float32; the shipped one has about 10 000): counted from the
sidecar before anything is built."""
MAX_ZIP_BYTES = 64 << 20
"""Largest checkpoint zip read (the shipped one is about 300 kB)."""
MAX_ZIP_ENTRIES = 64
"""Most entries of a checkpoint zip (SB3 writes six)."""
MAX_SIDECAR_BYTES = 1 << 20
"""Largest metadata read, as a sidecar file or as the zip's embedded copy (the shipped ones are about 16 kB): checked
from the file's ``fstat`` or the zip entry's header before a byte is read, and again while it inflates."""
MAX_METADATA_DEPTH = 64
"""Deepest nesting of the metadata JSON (the shipped sidecars nest 5 deep): checked before it is parsed."""


def sidecar_path(checkpoint: str | os.PathLike) -> Path:
    """``NAME.json`` beside ``NAME.zip`` (or beside ``NAME`` when given without the suffix)."""
    p = Path(checkpoint)
    return p.with_suffix(".json") if p.suffix == ".zip" else p.with_name(p.name + ".json")


def zip_path(checkpoint: str | os.PathLike) -> Path:
    p = Path(checkpoint)
    return p if p.suffix == ".zip" else p.with_name(p.name + ".zip")


def spec_of(config: EnvConfig) -> dict[str, dict[str, Any]]:
    """The observation and action spec a policy for ``config`` must match."""
    layout = task.layout_for(config)
    return {
        "observation": {
            "obs_dim": layout.dim,
            "k_hops": config.k_hops,
            "privileged_obs": config.privileged_obs,
            "layout": layout.to_dict(),
        },
        "action": task.action_spec(config),
    }


def git_commit(start: str | os.PathLike | None = None) -> str | None:
    """The commit checked out in the repository around ``start`` (read from ``.git``, no git process), or None."""
    here = Path(start or Path(__file__).resolve().parent).resolve()
    for d in (here, *here.parents):
        git = d / ".git"
        if git.is_dir():
            try:
                head = (git / "HEAD").read_text().strip()
                if not head.startswith("ref:"):
                    return head or None
                ref = head.split(None, 1)[1]
                f = git / ref
                if f.is_file():
                    return f.read_text().strip() or None
                packed = git / "packed-refs"
                if packed.is_file():
                    for line in packed.read_text().splitlines():
                        parts = line.split()
                        if len(parts) == 2 and parts[1] == ref:
                            return parts[0]
            except OSError:
                return None
            return None
    return None


def make_metadata(
    config: EnvConfig,
    *,
    training_steps: int,
    curriculum: list[dict[str, Any]] | None = None,
    train_args: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The sidecar of a checkpoint trained on ``config`` (the base config of the curriculum)."""
    import swarm_env

    versions: dict[str, str] = {}
    for mod in ("torch", "stable_baselines3", "numpy"):
        try:
            versions[mod] = __import__(mod).__version__
        except ImportError:
            pass
    meta: dict[str, Any] = {
        "format": FORMAT,
        "env_id": ENV_ID,
        "env_version": swarm_env.__version__,
        **spec_of(config),
        "config": config.to_dict(),
        "curriculum": list(curriculum or []),
        "train": dict(train_args or {}),
        "training_steps": int(training_steps),
        **({"policy": architecture(train_args["policy"], train_args["net_arch"], train_args.get("log_std_init", 0.0),
                                   train_args.get("gap_scale", 1.0), train_args.get("gap_norm", False),
                                   train_args.get("features"), train_args.get("base"),
                                   train_args.get("experts"), train_args.get("memory"))}
           if train_args and "policy" in train_args else {}),
        "git_commit": git_commit(),
        "created": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "versions": versions,
    }
    if extra:
        meta.update(extra)
    return meta


def architecture(
    policy: str, net_arch: str | list[int], log_std_init: float, gap_scale: float, gap_norm: bool = False,
    features: str | list[str] | None = None, base: Mapping[str, Any] | None = None,
    experts: list[Mapping[str, Any]] | None = None, memory: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``"policy"`` entry of a sidecar: what ``load_policy_network`` needs to rebuild the network. ``features``,
    ``base`` (``swarm_env.agents.residual``) and ``experts`` (``swarm_env.agents.experts``: each rule's name and
    parameters) appear only when used, so older sidecars read the same."""
    from swarm_env.agents.residual import validate_features

    widths = net_arch.split(",") if isinstance(net_arch, str) else net_arch
    arch = [int(x) for x in widths if str(x).strip()]
    out = {"class": policy, "net_arch": arch, "log_std_init": float(log_std_init), "gap_scale": float(gap_scale),
           "gap_norm": bool(gap_norm)}
    feats = validate_features(features)
    if feats:
        out["features"] = feats
    if base is not None:
        out["base"] = dict(base)
    if experts:
        out["experts"] = [{"name": e["name"], "params": dict(e["params"])} for e in experts]
    if policy == "memory":
        from swarm_env.agents.memory import validate_memory

        out["memory"] = validate_memory(memory or {"features": feats}, "memory policy")
        out.pop("features", None)  # the memory description holds the features
    return out


def architecture_of(meta: Mapping[str, Any], source: str = "checkpoint") -> dict[str, Any]:
    """The validated architecture a sidecar describes (its ``"policy"`` entry, or the older ``"train"`` fields);
    ValueError, one line, for anything it cannot be (a value of the wrong type or too large for a number too)."""
    try:
        return _architecture_of(meta, source)
    except (TypeError, OverflowError, AttributeError, KeyError) as err:
        raise ValueError(f"{source}: the sidecar's policy description is malformed ({_one_line(err)})") from None


def _architecture_of(meta: Mapping[str, Any], source: str) -> dict[str, Any]:
    desc = meta.get("policy")
    if desc is None:
        train = meta.get("train") if isinstance(meta.get("train"), Mapping) else {}
        try:
            desc = architecture(train.get("policy", "mlp"), train.get("net_arch", "64,64"),
                                train.get("log_std_init", 0.0), train.get("gap_scale", 1.0))
        except (TypeError, ValueError, AttributeError) as err:
            raise ValueError(f"{source}: the sidecar's train arguments do not describe a network ({err})") from None
    if not isinstance(desc, Mapping):
        raise ValueError(f"{source}: the sidecar's 'policy' entry must be an object, got {type(desc).__name__}")
    cls, arch = desc.get("class"), desc.get("net_arch")
    if cls not in ("symmetric", "switching", "mlp", "memory"):
        raise ValueError(f"{source}: unknown policy class {cls!r} in the sidecar (known: 'symmetric', 'switching', "
                         "'mlp', 'memory')")
    if (not isinstance(arch, list) or not 1 <= len(arch) <= MAX_LAYERS
            or not all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= MAX_WIDTH for w in arch)):
        raise ValueError(f"{source}: net_arch must be 1-{MAX_LAYERS} layer widths in 1..{MAX_WIDTH}, got {arch!r}")
    out = {"class": cls, "net_arch": list(arch)}
    for key, default in (("log_std_init", 0.0), ("gap_scale", 1.0)):
        v = desc.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{source}: {key} must be a finite number, got {v!r}")
        out[key] = float(v)
    if cls == "memory":
        from swarm_env.agents.memory import validate_memory

        extra = sorted(set(desc) - {"class", "net_arch", "log_std_init", "gap_scale", "gap_norm", "memory"})
        if extra:
            raise ValueError(f"{source}: the 'memory' policy class takes no {extra} (its inputs are in 'memory')")
        out["memory"] = validate_memory(desc.get("memory"), source)
        out["gap_norm"] = False
        return out
    norm = desc.get("gap_norm", False)
    if not isinstance(norm, bool):
        raise ValueError(f"{source}: gap_norm must be true or false, got {norm!r}")
    if norm and cls == "mlp":
        raise ValueError(f"{source}: gap_norm needs the 'symmetric' policy class, got {cls!r}")
    out["gap_norm"] = norm
    from swarm_env.agents.residual import validate_base, validate_features

    feats = validate_features(desc.get("features"), source)
    base = validate_base(desc.get("base"), None, feats, source)
    if (feats or base is not None) and cls == "mlp":
        raise ValueError(f"{source}: features and a base rule need the 'symmetric' policy class, got {cls!r}")
    from swarm_env.agents.experts import validate_experts

    experts = validate_experts(desc.get("experts"), None, source)
    if experts and (cls == "mlp" or base is not None):
        raise ValueError(f"{source}: experts need the 'symmetric' or 'switching' policy class and no base rule")
    if cls == "switching" and (not experts or base is not None):
        raise ValueError(f"{source}: the 'switching' policy class chooses among experts: give experts, no base rule")
    if feats:
        out["features"] = feats
    if base is not None:
        out["base"] = base
    if experts:
        out["experts"] = experts
    return out


def param_count(desc: Mapping[str, Any], obs_dim: int, action_type: str) -> int:
    """Parameters of the SB3 actor-critic ``desc`` describes (``architecture_of``), counted without building it:
    two MLPs (policy and value) of widths ``net_arch`` on ``obs_dim`` inputs, the action head (1 output and a
    log-std for continuous actions, 3 logits for discrete ones) and the value head."""
    widths = [int(obs_dim), *[int(w) for w in desc["net_arch"]]]
    mlp = sum(a * b + b for a, b in zip(widths[:-1], widths[1:], strict=True))
    last = widths[-1]
    k = len(desc.get("experts", []))
    if desc["class"] == "memory" and desc["memory"].get("rules"):  # K logits over the rules, the value head
        k = len(desc["memory"]["rules"])
        return 2 * mlp + (last * k + k) + last + 1
    if desc["class"] == "memory":  # a stop logit and a command, the command's log-std, the value head
        return 2 * mlp + (last * 2 + 2) + 1 + last + 1
    if desc["class"] == "switching":  # K logits, no log-std and no gate
        return 2 * mlp + (last * k + k) + last + 1
    head = (last + 1 + 1) if action_type == "continuous" else (last * 3 + 3)
    gate = (last + 1) * k
    return 2 * mlp + head + last + 1 + gate


def _spaces_of(meta: Mapping[str, Any], source: str, n_features: int = 0) -> tuple[Any, Any]:
    from gymnasium import spaces

    obs, act = meta.get("observation", {}), meta.get("action", {})
    dim = obs.get("obs_dim") if isinstance(obs, Mapping) else None
    if isinstance(dim, bool) or not isinstance(dim, int) or not 1 <= dim <= 1 << 16:
        raise ValueError(f"{source}: the sidecar's observation.obs_dim must be a positive integer, got {dim!r}")
    kind = act.get("action_type") if isinstance(act, Mapping) else None
    if kind not in ("continuous", "discrete"):
        raise ValueError(f"{source}: the sidecar's action.action_type must be 'continuous' or 'discrete', got {kind!r}")
    # The network does not read the observation bounds; the sidecar records the layout, not the bounds.
    # the network's input: the observation, then the policy's own features (swarm_env.agents.residual)
    return spaces.Box(-np.inf, np.inf, shape=(dim + n_features,), dtype=np.float32), task.action_space_for(kind)


def sb3_policy(desc: Mapping[str, Any]) -> tuple[Any, dict[str, Any]]:
    """(policy class, policy_kwargs) for SB3 from an architecture description: training and loading share it."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    kwargs: dict[str, Any] = {"net_arch": {"pi": list(desc["net_arch"]), "vf": list(desc["net_arch"])},
                              "log_std_init": float(desc["log_std_init"])}
    cls: Any = ActorCriticPolicy
    if desc["class"] == "memory" and desc["memory"].get("rules"):
        from swarm_env.agents.rule_choice import RuleChoicePolicy

        return RuleChoicePolicy, {"net_arch": kwargs["net_arch"], "memory": dict(desc["memory"]),
                                  "gap_scale": float(desc["gap_scale"])}
    if desc["class"] == "memory":
        from swarm_env.agents.memory import StopOrMovePolicy

        return StopOrMovePolicy, {**kwargs, "memory": dict(desc["memory"]), "gap_scale": float(desc["gap_scale"])}
    if desc["class"] in ("symmetric", "switching"):
        from swarm_env.agents.symmetric import RuleSwitchingPolicy, SymmetricActorCriticPolicy

        cls = RuleSwitchingPolicy if desc["class"] == "switching" else SymmetricActorCriticPolicy
        kwargs["gap_scale"] = float(desc["gap_scale"])
        kwargs["gap_norm"] = bool(desc.get("gap_norm", False))
        if desc.get("features"):
            kwargs["features"] = list(desc["features"])
        if desc.get("base") is not None:
            kwargs["base"] = dict(desc["base"])
        if desc.get("experts"):
            kwargs["experts"] = [dict(e) for e in desc["experts"]]
    return cls, kwargs


def build_policy_network(meta: Mapping[str, Any], source: str = "checkpoint") -> Any:
    """An untrained SB3 actor-critic with the architecture and spaces ``meta`` describes (CPU). Its parameter
    count is computed first (``param_count``): a network of more than ``MAX_PARAMS`` is refused unbuilt."""
    desc = architecture_of(meta, source)
    obs_space, act_space = _spaces_of(meta, source, len(desc.get("features", [])) + len(desc.get("experts", [])))
    if desc["class"] == "memory":
        from gymnasium import spaces

        from swarm_env.agents.memory import MemoryLayout

        # the network reads encoded rows (any k_hops up to max_hops) and sends a command (0: stop)
        obs_space = spaces.Box(-np.inf, np.inf, (MemoryLayout(desc["memory"]).dim,), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        if desc["memory"].get("rules"):  # a choice among the rules; the env gets the chosen rule's command
            act_space = spaces.Discrete(len(desc["memory"]["rules"]))
    if desc["class"] == "switching":
        from gymnasium import spaces

        act_space = spaces.Discrete(len(desc["experts"]))  # the network chooses a rule; the env gets its command
    n = param_count(desc, obs_space.shape[0], meta["action"]["action_type"])
    if n > MAX_PARAMS:
        raise ValueError(f"{source}: the sidecar describes a network of {n} parameters ({4 * n / 2**20:.0f} MiB), "
                         f"more than {MAX_PARAMS}; it is not loaded")
    cls, kwargs = sb3_policy(desc)
    try:  # no orthogonal initialisation: the weights are overwritten, and its QR costs seconds per layer
        return cls(obs_space, act_space, lambda _: 0.0, **kwargs, ortho_init=False)
    except ValueError as err:
        raise ValueError(f"{source}: the sidecar describes a network that cannot be built ({_one_line(err)})") from None


_CACHE: dict[tuple, Any] = {}


def _file_key(path: Path) -> tuple:
    st = path.stat()
    return (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns)


def load_policy_network(checkpoint: str | os.PathLike, meta: Mapping[str, Any] | None = None) -> Any:
    """The trained network of ``checkpoint``, rebuilt from its sidecar and loaded without unpickling any object.

    Only the zip's ``policy.pth`` entry is read, as float32 tensors (``swarm_env.agents.state_file``: a bounded
    reader, no pickle machinery), and it must match the described network exactly. The cost is bounded before
    anything is read or built: the zip's size and entries (``MAX_ZIP_BYTES``, ``MAX_ZIP_ENTRIES``), policy.pth's
    size (the described network's tensors plus 1 MiB), the network's parameters (``MAX_PARAMS``). Every failure
    raises ``ValueError`` with a one-line reason.

    A process loads each checkpoint once: the network is kept, keyed by the zip's and the sidecar's identity,
    size and modification time, and shared (it is only used for inference).
    """
    path = zip_path(checkpoint)
    source = f"checkpoint {path}"
    meta = read_metadata(path) if meta is None else meta
    try:
        described = json.dumps([architecture_of(meta, source), meta.get("observation"), meta.get("action")],
                               sort_keys=True, default=str)
        side = sidecar_path(path)
        key: tuple | None = (_file_key(path), _file_key(side) if side.exists() else None, described)
    except (OSError, TypeError, ValueError):
        key = None
    if key is not None and key in _CACHE:
        return _CACHE[key]
    net = build_policy_network(meta, source)
    import torch

    shapes = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    budget = sum(4 * int(np.prod(s, dtype=np.int64)) for s in shapes.values()) + (1 << 20)
    raw = _required_entry(path, "policy.pth", budget, source)
    from swarm_env.agents.state_file import read_state

    arrays = read_state(raw, shapes, source)
    if not all(np.isfinite(a).all() for a in arrays.values()):
        raise ValueError(f"{source}: policy.pth holds non-finite weights")
    with torch.no_grad():
        net.load_state_dict({k: torch.from_numpy(a) for k, a in arrays.items()}, strict=True)
    net.set_training_mode(False)
    if key is not None:
        if len(_CACHE) >= 8:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = net
    return net


@contextlib.contextmanager
def _checked_zip(path: Path, source: str) -> Iterator[zipfile.ZipFile]:
    """The checkpoint zip, opened only after it passed every check that needs no parsing: opened with
    ``O_NOFOLLOW | O_NONBLOCK`` (a symbolic link is refused, a FIFO cannot block), ``fstat`` on that descriptor
    (a regular file of at most ``MAX_ZIP_BYTES``), then the end records (at most ``MAX_ZIP_ENTRIES`` entries and a
    bounded central directory, ``state_file.check_zip_directory``) before ``zipfile`` reads the directory.
    ValueError, one line, for anything else."""
    from swarm_env.agents.state_file import check_zip_directory
    from swarm_env.io import open_regular_file

    fd = open_regular_file(path, MAX_ZIP_BYTES, source)
    with os.fdopen(fd, "rb") as f:
        try:
            check_zip_directory(f, os.fstat(fd).st_size, MAX_ZIP_ENTRIES, source)
            zf = zipfile.ZipFile(f)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, NotImplementedError, RuntimeError,
                UnicodeDecodeError, struct.error) as err:
            raise ValueError(f"{source} is not a readable zip file ({_one_line(err)})") from None
        with zf:
            if len(zf.infolist()) > MAX_ZIP_ENTRIES:
                raise ValueError(f"{source} has {len(zf.infolist())} entries, more than {MAX_ZIP_ENTRIES}")
            yield zf


def _read_entry(path: Path, name: str, budget: int, source: str) -> bytes | None:
    """One entry of the checkpoint zip, read within ``budget`` bytes (``_checked_zip`` first; the entry's header
    sizes before it is read, and its inflated size while it is); None when the zip has no such entry. ValueError,
    one line, for anything else."""
    with _checked_zip(path, source) as zf:
        try:
            info = zf.getinfo(name)
        except KeyError:
            return None
        if info.flag_bits & 0x1:
            raise ValueError(f"{source}: {name} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise ValueError(f"{source}: {name} is compressed with method {info.compress_type}; "
                             "stable-baselines3 writes stored or deflated entries")
        if info.file_size > budget or info.compress_size > max(budget, 1 << 16):
            raise ValueError(f"{source}: {name} is {info.file_size} bytes, more than the {budget} accepted")
        try:
            with zf.open(info) as f:
                raw = f.read(budget + 1)
        except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, RuntimeError, UnicodeDecodeError,
                struct.error) as err:
            raise ValueError(f"{source} is not a readable zip file ({_one_line(err)})") from None
        if len(raw) > budget:
            raise ValueError(f"{source}: {name} inflates past the {budget} bytes accepted")
        return raw


def _required_entry(path: Path, name: str, budget: int, source: str) -> bytes:
    raw = _read_entry(path, name, budget, source)
    if raw is None:
        raise ValueError(f"{source} has no {name} entry: it is not a stable-baselines3 checkpoint")
    return raw


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text if len(text) <= 200 else text[:197] + "..."


EMBEDDED = "swarm_env_metadata.json"
"""The zip entry that holds a copy of the sidecar, written in the same file as the weights (``save_checkpoint``)."""


def save_checkpoint(model: Any, checkpoint: str | os.PathLike, meta: Mapping[str, Any]) -> Path:
    """Write ``model`` (anything with SB3's ``save(file)``) and its sidecar ``meta`` as one set; returns the zip.

    The zip is built in memory, with ``meta`` as its entry ``swarm_env_metadata.json``, and renamed into place
    (``swarm_env.io.atomic_write_bytes``); the sidecar beside it is written after, the same way. A kill at any
    moment leaves a complete zip, the old one or the new one, and the zip carries its own metadata:
    ``read_metadata`` prefers that copy, so a sidecar left behind by a kill between the two renames cannot pair old
    metadata with new weights."""
    from swarm_env.io import atomic_write_bytes, atomic_write_text, json_text

    path = zip_path(checkpoint)
    text = json_text(meta, indent=2)
    buf = io.BytesIO()
    model.save(buf)
    with zipfile.ZipFile(buf, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(EMBEDDED, text)
    atomic_write_bytes(path, buf.getvalue())
    atomic_write_text(sidecar_path(path), text)
    return path


def _embedded_metadata(checkpoint: str | os.PathLike) -> str | None:
    """The metadata copy inside the zip (``save_checkpoint``), or None when there is no zip or it has no copy. A zip
    that is not a regular file, too large or a malformed zip is refused here (ValueError), before any parsing."""
    path = zip_path(checkpoint)
    source = f"checkpoint {path}"
    try:
        os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as err:
        raise ValueError(f"{source} cannot be read ({_one_line(err)})") from None
    raw = _read_entry(path, EMBEDDED, MAX_SIDECAR_BYTES, source)
    return None if raw is None else raw.decode("utf-8", "replace")


def read_metadata(checkpoint: str | os.PathLike) -> dict[str, Any]:
    """The metadata of ``checkpoint``: the copy inside its zip when it has one (written with the weights, see
    ``save_checkpoint``), else the sidecar; ValueError if it is missing or not one of ours.

    Both are checked before they are parsed: the zip as ``_checked_zip`` does, the sidecar opened with
    ``O_NOFOLLOW | O_NONBLOCK`` and ``fstat`` (a regular file), each at most ``MAX_SIDECAR_BYTES`` and nested at
    most ``MAX_METADATA_DEPTH`` deep."""
    from swarm_env.io import parse_json, read_regular_file

    side = sidecar_path(checkpoint)
    embedded = _embedded_metadata(checkpoint)
    where = f"the metadata inside {zip_path(checkpoint)}" if embedded is not None else f"metadata sidecar {side}"
    if embedded is not None:
        text = embedded
    else:
        try:
            os.lstat(side)
        except FileNotFoundError:
            raise ValueError(
                f"checkpoint {checkpoint} has no metadata sidecar {side}; checkpoints written by "
                "`python -m swarm_env.train.ppo` have one: retrain, or write one with "
                "swarm_env.agents.checkpoint.make_metadata"
            ) from None
        except OSError as err:
            raise ValueError(f"{where} cannot be read ({_one_line(err)})") from None
        raw = read_regular_file(side, MAX_SIDECAR_BYTES, where)
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as err:
            raise ValueError(f"{where} is not UTF-8 text ({_one_line(err)})") from None
    meta = parse_json(text, where, max_depth=MAX_METADATA_DEPTH)
    if not isinstance(meta, dict) or meta.get("env_id") != ENV_ID:
        got = meta.get("env_id") if isinstance(meta, dict) else None
        raise ValueError(f"checkpoint {checkpoint} was trained for env {got!r}, not {ENV_ID!r}")
    for key in ("observation", "action", "config", "train", "policy"):
        if key in meta and not isinstance(meta[key], dict) and not (key == "policy" and meta[key] is None):
            raise ValueError(f"{where}: {key!r} must be an object, got {type(meta[key]).__name__}")
    for key in ("observation", "action"):
        if key not in meta:
            raise ValueError(f"{where} has no {key!r} object: it does not describe a policy")
    return meta


def check_metadata(meta: Mapping[str, Any], config: EnvConfig, source: str = "checkpoint") -> None:
    """Raise ValueError if a policy with metadata ``meta`` cannot act in an env of ``config``."""
    want = spec_of(config)
    have_obs = meta.get("observation", {})
    have_act = meta.get("action", {})
    if not isinstance(have_obs, Mapping) or not isinstance(have_act, Mapping):
        raise ValueError(f"{source}: the sidecar's observation and action must be objects")
    problems = []
    desc = meta.get("policy")
    if isinstance(desc, Mapping) and desc.get("class") == "memory":
        # a memory policy pads every layout to its max_hops: any k_hops up to it, the local observation, commands
        memory = desc.get("memory") if isinstance(desc.get("memory"), Mapping) else {}
        kmax = memory.get("max_hops")
        if not isinstance(kmax, int) or config.k_hops > kmax:
            problems.append(f"k_hops: the policy pads layouts up to max_hops={kmax!r}, the env has {config.k_hops}")
        if config.privileged_obs:
            problems.append("privileged_obs: the policy acts on the local observation, the env has privileged_obs=True")
        if config.action_type != "continuous":
            problems.append(f"action_type: the policy sends commands ('continuous'), the env has "
                            f"{config.action_type!r}")
        if problems:
            raise ValueError(f"{source} does not fit this env ({'; '.join(problems)}). Build the env with "
                             f"k_hops <= {kmax}, privileged_obs=False and action_type='continuous'")
        return
    for key in ("k_hops", "privileged_obs", "obs_dim"):
        if have_obs.get(key) != want["observation"][key]:
            problems.append(f"{key}: the policy was trained with {have_obs.get(key)!r}, the env has "
                            f"{want['observation'][key]!r}")
    if have_act.get("action_type") != want["action"]["action_type"]:
        problems.append(
            f"action_type: the policy was trained with {have_act.get('action_type')!r}, the env has "
            f"{want['action']['action_type']!r}"
        )
    if problems:
        trained = meta.get("config", {})
        trained = trained if isinstance(trained, Mapping) else {}
        hint = ", ".join(f"{k}={trained.get(k)!r}" for k in ("k_hops", "action_type", "privileged_obs") if k in trained)
        raise ValueError(
            f"{source} does not fit this env ({'; '.join(problems)}). Build the env with {hint}, "
            "or train a policy for this config with `python -m swarm_env.train.ppo`"
        )
