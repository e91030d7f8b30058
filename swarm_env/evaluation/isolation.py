"""The process boundary of submitted policies: a policy that is not built into this package runs in a worker process
of its own, and the evaluating process never imports its code.

*Built in* are the policies whose entry point is a module of this package (every registered name, e.g. ``midpoint``,
``oracle``, ``ppo``) and checkpoint files (the loader rebuilds one of the package's own networks from the sidecar
and reads only tensors, ``swarm_env.agents.checkpoint``): they run in the evaluating process. *Submitted* is
everything else: a ``package.module:Attr`` name, another distribution's entry point (``swarm_env.policies``), a
name registered in code whose module is not this package's. ``is_submitted`` decides.

A submitted policy runs in a worker (``PolicyWorker``): a fresh interpreter (``python -I``: no environment
variables, no user site, no current folder on its path) started with the evaluating process's ``sys.path`` less the
current folder's entries (``swarm_env.policies.import_path``), which imports the policy's module, checks what it
names (``swarm_env.policies.check_policy_object``) and reports the policy's declared metadata (``env_overrides``,
``privileged``, its code's provenance) as JSON. The evaluating process reads nothing else from it: every answer is a
JSON object of at most ``MAX_ANSWER_BYTES`` (never a pickle, which would run code when read), and actions come back
as numbers in shared memory, copied out and checked before they are used.

In the evaluating process a submitted policy is an ``IsolatedPolicy``: a Policy like any other, which
``swarm_env.rollout`` calls once per tick for the whole batch of environments. Each call writes the batch's
observations (B * N, obs_dim) float32 and a header of numbers (the batch's shape, its episode starts) into a
shared-memory block (``multiprocessing.shared_memory``), rings the worker with one byte on a socket of its own (the
*bell*) and waits for one byte back; the worker writes its (B * N,) actions and their shape into the same block. A
tick's exchange is thus two one-byte writes and reads, with nothing to serialise. A message that needs more (the
block's name when it is new or grows, a privileged policy's ``StateSnapshot`` of the tick, building the policy)
goes as a pickle on the control channel, announced by its own byte; the worker's answers other than actions are
JSON objects on that channel. Limits:

- every call has a time limit (``call_timeout_s``: ``SWARM_ENV_POLICY_TIMEOUT_S``, default ``CALL_TIMEOUT_S``; the
  import and each build of the policy ``START_TIMEOUT_S``);
- every worker has a memory limit (``resource.setrlimit(RLIMIT_AS)`` in the worker: ``SWARM_ENV_POLICY_MEMORY_MB``,
  default ``MEMORY_LIMIT_MB``) and writes no core file.

A policy that does not answer in time, whose process dies, that raises, or that returns actions that are not
``B * N`` finite numbers, raises ``PolicyFailed`` with the reason. The harness then ends that batch's episodes as
failed and says why in their records (``swarm_env.records.policy_failed``); the worker is ended, and the next batch
starts a new one.

A refusal (a name that is not a policy, a factory that rejects its arguments, a state hook without the privileged
declaration) is a ``ValueError`` with the worker's message, before anything runs.
"""

from __future__ import annotations

import atexit
import json
import math
import os
import pickle
import select
import signal
import socket
import struct
import subprocess
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm_env import checks
from swarm_env import policies as _policies

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

    from swarm_env.config import EnvConfig
    from swarm_env.snapshot import StateSnapshot

__all__ = [
    "CALL_TIMEOUT_S", "MEMORY_LIMIT_MB", "START_TIMEOUT_S", "Declared", "IsolatedPolicy", "PolicyFailed",
    "PolicyWorker", "declared", "is_submitted", "isolated_policy", "shutdown_workers",
]

CALL_TIMEOUT_S = 60.0
"""Default time limit of one ``predict`` call of a submitted policy, seconds (``SWARM_ENV_POLICY_TIMEOUT_S``)."""
START_TIMEOUT_S = 300.0
"""Time limit of a worker's start (importing the policy's module) and of each build of the policy, seconds (torch
alone can take tens of seconds to import on a loaded machine)."""
MEMORY_LIMIT_MB = 8192
"""Default address-space limit of a worker, MiB (``SWARM_ENV_POLICY_MEMORY_MB``). Address space, not resident
memory: an interpreter with numpy, numba and torch reserves a few GiB it never touches."""
TIMEOUT_ENV = "SWARM_ENV_POLICY_TIMEOUT_S"
MEMORY_ENV = "SWARM_ENV_POLICY_MEMORY_MB"
MAX_ANSWER_BYTES = 1 << 20
"""Largest answer the evaluating process reads from a worker (a JSON object)."""
HEADER_BYTES = 64
"""The shared block's header (int64 numbers): [0] rows M, [1] obs_dim, [2] episode starts (0: none, 1: all False, 2:
all True, 3: per row, in the block), [3] deterministic, [4] the answer's status (0: numbers; 1: not), [5] its dtype
(an index of the accepted action dtypes, -1: another), [6] its size; the observations follow it."""
_BELL_PREDICT, _BELL_CONTROL, _BELL_ACTIONS, _BELL_JSON = b"P", b"C", b"A", b"J"
"""The bell's bytes: predict with the block as it is, a control message follows; actions are in the block, a JSON
answer follows."""
_ACTION_DTYPES = ("float32", "float64", "int64", "int32", "int16", "int8", "uint8")


class PolicyFailed(RuntimeError):
    """A submitted policy failed while its episodes ran: ``reason`` says how (timed out, its process died, it
    raised, its actions were not numbers)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def _env_number(name: str, default: float) -> float:
    raw = os.environ.get(name)
    if raw is None:
        return default
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{name} must be a positive number, got {raw!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number, got {raw!r}")
    return value


def call_timeout_s() -> float:
    """The time limit of one call, seconds: ``SWARM_ENV_POLICY_TIMEOUT_S`` or ``CALL_TIMEOUT_S``."""
    return _env_number(TIMEOUT_ENV, CALL_TIMEOUT_S)


def memory_limit_bytes() -> int:
    """A worker's address-space limit, bytes: ``SWARM_ENV_POLICY_MEMORY_MB`` or ``MEMORY_LIMIT_MB``."""
    return int(_env_number(MEMORY_ENV, MEMORY_LIMIT_MB) * (1 << 20))


def is_submitted(name: str) -> bool:
    """Whether the policy named ``name`` runs in a worker: not a checkpoint file, and its entry point is not a module
    of this package (a ``module:Attr`` outside it, another distribution's entry point, a name registered in code
    with an outside module)."""
    if not isinstance(name, str) or _policies.is_checkpoint_name(name):
        return False
    spec = _policies._REGISTRY.get(name)
    if spec is None and ":" in name:
        return not _policies.is_builtin_entry_point(name)
    if spec is None:
        spec = _policies.policy_spec(name)  # an installed distribution's entry point, or unknown
    return spec is not None and not _policies.is_builtin_entry_point(spec.entry_point)


@dataclass(frozen=True)
class Declared:
    """What a submitted policy's worker reports of it after importing it, before building it."""

    entry_point: str
    env_overrides: dict[str, Any] = field(default_factory=dict)
    """Config fields the env must have for it: the registration's, else the factory's ``env_overrides``."""
    privileged: bool = False
    """The factory declares ``privileged = True``."""
    code: dict[str, Any] = field(default_factory=dict)
    """``swarm_env.provenance.code_provenance`` of its module, as the worker found it."""


_WORKERS: dict[str, PolicyWorker] = {}


def _spec_of(name: str) -> tuple[str, dict[str, Any], dict[str, Any], bool]:
    """(entry point, registered kwargs, registered env overrides, registered) of a submitted name; checks the name
    (``swarm_env.policies.check_entry_point``: nothing imported, nothing found in the current folder)."""
    spec = _policies._REGISTRY.get(name) or (None if ":" in name else _policies.policy_spec(name))
    if spec is None:
        if ":" not in name:
            raise ValueError(f"unknown policy {name!r}; see `swarm-env policies`")
        _policies.check_entry_point(name, f"policy {name!r}")
        _policies.check_imported_object(name, name)  # os:spawnv is refused here, without a worker
        return name, {}, {}, False
    _policies.check_entry_point(spec.entry_point, f"policy {name!r}")
    return spec.entry_point, dict(spec.kwargs), dict(spec.env_overrides), True


def worker_for(name: str) -> PolicyWorker:
    """The live worker of the submitted policy ``name`` in this process, started when there is none."""
    w = _WORKERS.get(name)
    if w is None or not w.alive():
        entry, kwargs, overrides, registered = _spec_of(name)
        w = _WORKERS[name] = PolicyWorker(name, entry, registered=registered, kwargs=kwargs, env_overrides=overrides)
    return w


def declared(name: str) -> Declared:
    """The declared metadata of the submitted policy ``name``, as its worker reports it (ValueError if the worker
    refuses the name, or cannot be started)."""
    try:
        return worker_for(name).declared
    except PolicyFailed as err:
        raise ValueError(f"policy {name!r} could not be started in its own process: {err.reason}") from None


def isolated_policy(name: str, config: EnvConfig, **kwargs: Any) -> IsolatedPolicy:
    """The submitted policy ``name`` built for ``config`` in its worker, as a Policy of this process (PolicyFailed
    when the worker does not start or build it in time, or dies; ValueError when it refuses)."""
    return IsolatedPolicy.build(worker_for(name), config, kwargs)


def shutdown_workers() -> None:
    """End every worker of this process."""
    for w in list(_WORKERS.values()):
        w.close()
    _WORKERS.clear()


atexit.register(shutdown_workers)

# A worker's first lines, run by ``python -I -c``: read the start message, take the evaluating process's path and
# package, then serve. Nothing in it comes from the current folder or the environment.
_BOOT = (
    "import os, pickle, sys\n"
    "from multiprocessing.connection import Connection\n"
    "conn = Connection(int(sys.argv[1]))\n"
    "init = pickle.loads(conn.recv_bytes())\n"
    "os.chdir(init['cwd'])\n"
    "sys.path[:] = init['path']\n"
    "import importlib.util\n"
    "root = init['package_dir']\n"
    "spec = importlib.util.spec_from_file_location('swarm_env', os.path.join(root, '__init__.py'),"
    " submodule_search_locations=[root])\n"
    "mod = importlib.util.module_from_spec(spec)\n"
    "sys.modules['swarm_env'] = mod\n"
    "spec.loader.exec_module(mod)\n"
    "from swarm_env.evaluation.isolation import _serve\n"
    "_serve(conn, init)\n"
)


class PolicyWorker:
    """The worker process of one submitted policy and the channel to it (a socket pair, and a shared-memory block
    that grows with the largest batch).

    Parameters
    ----------
    name : str
        The policy's name (messages).
    entry_point : str
        ``"package.module:Attr"`` that the worker imports.
    registered : bool
        Registered or an entry point (any factory allowed), else a ``module:Attr`` name (a policy class or a
        marked factory only).
    kwargs, env_overrides : dict
        The registration's default keyword arguments and env overrides.
    """

    def __init__(self, name: str, entry_point: str, *, registered: bool = False,
                 kwargs: dict[str, Any] | None = None, env_overrides: dict[str, Any] | None = None) -> None:
        import swarm_env

        self.name, self.entry_point = name, entry_point
        self.kwargs = dict(kwargs or {})
        self._shm: Any = None
        self._worker_has: str | None = None  # the name of the block the worker has mapped
        self._linked = False
        self._closed = False
        mine, theirs = socket.socketpair()
        bell, their_bell = socket.socketpair()
        from multiprocessing.connection import Connection

        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-I", "-c", _BOOT, str(theirs.fileno())],
                pass_fds=(theirs.fileno(), their_bell.fileno()), stdin=subprocess.DEVNULL, stdout=2, close_fds=True,
            )
        finally:
            theirs.close()
            bell_fd = their_bell.fileno()
            their_bell.close()
        self.conn: Connection = Connection(mine.detach())
        self.bell = bell.detach()  # a raw file descriptor: one os.write / os.read of a byte per exchange
        self._poll = select.poll()
        self._poll.register(self.bell, select.POLLIN)
        init = {
            "cwd": os.getcwd(), "path": _policies.import_path(),
            "package_dir": os.path.dirname(os.path.abspath(swarm_env.__file__)),
            "trust_cwd": _policies.trusts_cwd(), "memory_bytes": memory_limit_bytes(), "parent": os.getpid(),
            "name": name, "entry_point": entry_point, "registered": bool(registered), "bell": bell_fd,
        }
        try:
            self.conn.send_bytes(pickle.dumps(init))
            meta = self.json_answer(self._answer(START_TIMEOUT_S, "starting"), "starting")
        except (PolicyFailed, ValueError):
            self.close()
            raise
        overrides = {**_checked_overrides(name, meta.get("env_overrides")), **dict(env_overrides or {})}
        code = meta.get("code") if isinstance(meta.get("code"), dict) else {}
        self.declared = Declared(entry_point, overrides, meta.get("privileged") is True, code)

    # -- the channel -------------------------------------------------------------------------------------------
    def alive(self) -> bool:
        return not self._closed and self.proc.poll() is None

    def request(self, message: tuple[Any, ...], timeout_s: float, doing: str) -> dict[str, Any] | None:
        """Send ``message`` (a pickle: the worker trusts this process) and read the answer within ``timeout_s``
        (None: actions are in the block)."""
        if not self.alive():
            raise PolicyFailed(self._death(doing))
        try:
            os.write(self.bell, _BELL_CONTROL)
            self.conn.send_bytes(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))
        except OSError:
            raise PolicyFailed(self._death(doing)) from None
        return self._answer(timeout_s, doing)

    def ring(self, timeout_s: float, doing: str) -> dict[str, Any] | None:
        """Ask for actions on the block as it is (header and observations written) and wait for the answer."""
        if self._closed:
            raise PolicyFailed(self._death(doing))
        try:
            os.write(self.bell, _BELL_PREDICT)
        except OSError:
            raise PolicyFailed(self._death(doing)) from None
        return self._answer(timeout_s, doing)

    def _answer(self, timeout_s: float, doing: str) -> dict[str, Any] | None:
        """The worker's next answer: None when its actions are in the block, else a JSON object; PolicyFailed when
        none comes in time or the worker died or failed; ValueError when it refused."""
        try:
            ready = bool(self._poll.poll(max(0, math.ceil(timeout_s * 1000.0))))
        except OSError:
            ready = True  # the socket closed: read to find out
        if not ready:
            self.close()
            raise PolicyFailed(f"no answer within the {timeout_s:g} s time limit while {doing} (the policy hung or "
                               "was too slow); its process was ended")
        try:
            rung = os.read(self.bell, 1)
        except OSError:
            rung = b""
        if rung == _BELL_ACTIONS:
            return None
        if rung != _BELL_JSON:
            if not rung:
                raise PolicyFailed(self._death(doing))
            self.close()
            raise PolicyFailed(f"its process sent an unknown signal while {doing}")
        try:
            if not self.conn.poll(timeout_s):
                self.close()
                raise PolicyFailed(f"no answer within the {timeout_s:g} s time limit while {doing} (the policy hung "
                                   "or was too slow); its process was ended")
            raw = self.conn.recv_bytes(MAX_ANSWER_BYTES)
        except (EOFError, OSError):
            raise PolicyFailed(self._death(doing)) from None
        try:
            ans = json.loads(raw.decode("utf-8"))
        except (ValueError, UnicodeDecodeError, RecursionError):
            ans = None
        if not isinstance(ans, dict):
            self.close()
            raise PolicyFailed(f"its process sent an answer that is not a JSON object while {doing}")
        if "refused" in ans:
            raise ValueError(str(ans["refused"])[:2000])
        if "failed" in ans:
            self.close()
            raise PolicyFailed(f"{str(ans['failed'])[:1000]} (while {doing})")
        return ans

    def json_answer(self, ans: dict[str, Any] | None, doing: str) -> dict[str, Any]:
        """``ans``, which must be a JSON answer (not actions), or PolicyFailed."""
        if ans is None:
            self.close()
            raise PolicyFailed(f"its process sent actions while {doing}")
        return ans

    def _death(self, doing: str) -> str:
        """Why the worker is gone, once it is (ended if it is not)."""
        try:
            code = self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.close()
            code = self.proc.returncode
        self.close()
        if code is not None and code < 0:
            try:
                how = f"killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"killed by signal {-code}"
        else:
            how = f"exit code {code}"
        return f"the policy's process died while {doing} ({how})"

    def shared(self, nbytes: int) -> Any:
        """A shared-memory block of at least ``nbytes`` (a new, larger one when the batch grows)."""
        from multiprocessing import shared_memory

        if self._shm is None or self._shm.size < nbytes:
            self._release_shm()
            self._shm = shared_memory.SharedMemory(create=True, size=max(nbytes, 1 << 16))
            self._linked = True
        return self._shm

    def mapped(self) -> None:
        """The worker has mapped the block: remove its name (both mappings stay), so that nothing is left behind
        however this process ends (a pool worker ends without running ``atexit``)."""
        if self._shm is not None and self._linked:
            self._linked = False
            try:
                self._shm.unlink()
            except (FileNotFoundError, OSError):
                pass

    def _release_shm(self) -> None:
        self._worker_has = None
        if self._shm is not None:
            try:
                self._shm.close()
            except (BufferError, OSError):
                pass
            self.mapped()
            self._shm = None

    def close(self) -> None:
        """End the worker and free its block (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self.proc.poll() is None:
            try:
                self.proc.kill()
            except OSError:
                pass
        try:
            self.proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            pass
        for close in (self.conn.close, lambda: os.close(self.bell)):
            try:
                close()
            except OSError:
                pass
        self._release_shm()
        if _WORKERS.get(self.name) is self:
            del _WORKERS[self.name]


def _checked_overrides(name: str, value: Any) -> dict[str, Any]:
    """A worker's report of ``env_overrides``: a dict of config field names to plain values, or ValueError."""
    from swarm_env.config import EnvConfig

    if value is None:
        return {}
    fields = set(EnvConfig.__dataclass_fields__)
    if not isinstance(value, dict) or not all(isinstance(k, str) and k in fields for k in value) or not all(
            v is None or isinstance(v, bool | str) or checks.is_plain(v) for v in value.values()):
        raise ValueError(f"policy {name!r}: env_overrides must be a dict of EnvConfig fields to numbers, strings or "
                         f"booleans, got {value!r:.200}")
    return dict(value)


class IsolatedPolicy:
    """A submitted policy built in its worker, as a Policy of the evaluating process (``predict`` trades the batch's
    observations for its actions through shared memory). Made by ``IsolatedPolicy.build``."""

    privileged = False

    def __init__(self, worker: PolicyWorker, config: EnvConfig) -> None:
        self.worker, self.config = worker, config
        self._snapshot: StateSnapshot | None = None

    @staticmethod
    def build(worker: PolicyWorker, config: EnvConfig, kwargs: dict[str, Any]) -> IsolatedPolicy:
        """Build the policy for ``config`` in ``worker``; a ``IsolatedStatePolicy`` when it gets the state."""
        # only the public view of the config crosses (swarm_env.config.PublicConfig): the hidden fields are not
        # held by it, so the worker's process never has them
        public = config.public() if callable(getattr(config, "public", None)) else config
        ans = worker.json_answer(worker.request(("build", public, {**worker.kwargs, **kwargs}), START_TIMEOUT_S,
                                                "building the policy"), "building the policy")
        cls = IsolatedStatePolicy if ans.get("wants_state") is True else IsolatedPolicy
        pol = cls(worker, config)
        if ans.get("privileged") is True:
            pol.privileged = True
        return pol

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.ascontiguousarray(observation, dtype=np.float32)
        if obs.ndim != 2:
            raise ValueError(f"observations must be (M, obs_dim), got shape {obs.shape}")
        m, d = obs.shape
        flags_at, act_at = _layout(m, d)
        worker = self.worker
        shm = worker.shared(act_at + 8 * m)
        buf = shm.buf
        np.frombuffer(buf, np.float32, m * d, HEADER_BYTES)[:] = obs.reshape(-1)
        start = 0
        if episode_start is not None:
            flags = np.asarray(episode_start, dtype=bool).reshape(-1)
            start = (2 if flags[0] else 1) if flags.size == m and (flags.all() or not flags.any()) else 3
            if start == 3:
                np.frombuffer(buf, np.bool_, m, flags_at)[:] = flags
        _HEAD.pack_into(buf, 0, m, d, start, bool(deterministic), -1, -1, -1)
        timeout = call_timeout_s()
        doing = "computing actions"
        if self._snapshot is not None or worker._worker_has != shm.name:
            snap = None
            if self._snapshot is not None:
                snap, self._snapshot = _snapshot_message(self._snapshot), None
            ans = worker.request(("predict", shm.name, shm.size, snap), timeout, doing)
            worker._worker_has = shm.name
        else:
            ans = worker.ring(timeout, doing)
        worker.mapped()
        status, code, size = _HEAD.unpack_from(buf, 0)[4:]
        if ans is not None or status != 0 or size != m or not 0 <= code < len(_ACTION_DTYPES):
            worker.close()
            got = _ACTION_DTYPES[code] if 0 <= code < len(_ACTION_DTYPES) else "another dtype"
            raise PolicyFailed(f"its actions were not {m} numbers (got {size!r} of {got})")
        actions = np.array(np.frombuffer(buf, np.float64, m, act_at))  # a copy: the worker cannot change it later
        if not np.all(np.isfinite(actions)):
            worker.close()
            raise PolicyFailed("it returned NaN or infinite actions")
        if _ACTION_DTYPES[code].startswith(("int", "uint")):
            actions = actions.astype(np.int64)
        return actions, state

    def __repr__(self) -> str:
        return f"IsolatedPolicy({self.worker.name!r}, pid={self.worker.proc.pid})"


class IsolatedStatePolicy(IsolatedPolicy):
    """A submitted privileged policy with ``observe_state``: the tick's snapshot goes with its next ``predict``."""

    privileged = True

    def observe_state(self, state: StateSnapshot) -> None:
        self._snapshot = state


def _aligned(n: int) -> int:
    return (n + 7) // 8 * 8


_HEAD = struct.Struct("<7q")
"""The header's numbers as packed in the block (``HEADER_BYTES``): no array view of the block outlives a call."""


def _layout(m: int, d: int) -> tuple[int, int]:
    """Byte offsets in the block of the per-row episode starts and of the actions, for (m, d) observations."""
    flags_at = HEADER_BYTES + m * d * 4
    return flags_at, _aligned(flags_at + m)


_SNAP_STATIC = ("config", "body", "travel", "bounds", "tau_radps", "min_sep_rad")
_SNAP_ARRAYS = ("tick", "angle_rad", "live", "present", "cmd_radps", "speed_radps", "countdown_ticks",
                "period_ticks", "n_events")
_SNAP_OPTIONAL = ("speed_factor", "honest")
"""Snapshot arrays that a config's levers may leave out (None): sent only when present."""


def _snapshot_message(s: StateSnapshot) -> dict[str, Any]:
    """A snapshot as the worker rebuilds it: its arrays every tick, its config, body and bounds on the first."""
    out: dict[str, Any] = {k: np.asarray(getattr(s, k)) for k in _SNAP_ARRAYS}
    out.update({k: np.asarray(getattr(s, k)) for k in _SNAP_OPTIONAL if getattr(s, k) is not None})
    out["first"] = bool(s.first)
    if s.first:
        out["static"] = {k: getattr(s, k) for k in _SNAP_STATIC}
    return out


# -- the worker's side ---------------------------------------------------------------------------------------------
def _serve(conn: Connection, init: dict[str, Any]) -> None:
    """The worker's loop (run in the worker process by ``_BOOT``): import the policy, report its metadata, then
    build it and answer ``predict`` calls until told to stop or the evaluating process goes."""
    import resource

    mem = int(init["memory_bytes"])
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if init["trust_cwd"]:
        os.environ[_policies.TRUST_CWD_ENV] = "1"
    else:
        os.environ.pop(_policies.TRUST_CWD_ENV, None)
    from swarm_env.evaluation.workers import die_with

    die_with(int(init["parent"]))

    bell = int(init["bell"])

    def send(obj: dict[str, Any]) -> None:
        os.write(bell, _BELL_JSON)
        conn.send_bytes(json.dumps(obj, default=str).encode("utf-8"))

    name, entry = init["name"], init["entry_point"]
    try:
        factory = _policies._import_attr(entry, f"policy {name!r}")
        _policies.check_policy_object(factory, name, factory_ok=bool(init["registered"]))
        overrides = getattr(factory, "env_overrides", None)
        json.dumps(overrides)
    except ValueError as err:
        send({"refused": str(err)})
        return
    except (TypeError, RecursionError) as err:
        send({"refused": f"policy {name!r}: env_overrides is not a plain dict ({err})"})
        return
    except BaseException as err:  # importing the module failed in its own code
        send({"refused": f"policy {name!r}: importing {entry} raised {type(err).__name__}: {err}"})
        return
    from swarm_env.provenance import code_provenance
    from swarm_env.snapshot import is_privileged

    try:
        code = code_provenance(entry, None)
    except Exception:  # noqa: BLE001 - provenance is best effort
        code = {}
    send({"env_overrides": overrides, "privileged": is_privileged(factory), "code": code})
    policy: Any = None
    static: dict[str, Any] | None = None
    shm: tuple[str, Any, Any] | None = None  # name, mmap, memoryview
    while True:
        try:
            rung = os.read(bell, 1)
        except OSError:
            return
        if rung == _BELL_PREDICT and shm is not None and policy is not None:
            if not _serve_predict(policy, shm[2], bell, send):
                return
            continue
        if rung != _BELL_CONTROL:
            return
        try:
            msg = pickle.loads(conn.recv_bytes())
        except (EOFError, OSError):
            return
        kind = msg[0]
        if kind == "build":
            _, config, kwargs = msg
            try:
                from swarm_env.snapshot import wants_state

                policy = _policies.build_policy(factory, name, entry, config, kwargs)
                send({"wants_state": wants_state(policy), "privileged": is_privileged(policy)})
            except ValueError as err:
                send({"refused": str(err)})
            except BaseException as err:  # noqa: BLE001 - the factory's own failure ends this worker
                send({"failed": f"building it raised {type(err).__name__}: {err}"})
                return
        elif kind == "predict":
            _, shm_name, size, snap = msg
            try:
                if shm is None or shm[0] != shm_name:
                    shm = (shm_name, *_attach(shm_name, size))
                if snap is not None:
                    static = snap.pop("static", static)
                    policy.observe_state(_rebuild_snapshot(static, snap))
            except BaseException as err:  # noqa: BLE001 - reported, and the episodes fail
                send({"failed": f"predict raised {type(err).__name__}: {err}"})
                return
            if not _serve_predict(policy, shm[2], bell, send):
                return
        else:
            return


def _serve_predict(policy: Any, buf: Any, bell: int, send: Any) -> bool:
    """In the worker: the policy's actions for the observations in the block (shape and starts in its header),
    written to the block, and the bell rung; False when the policy raised (reported: the worker ends)."""
    try:
        m, d, start, det = _HEAD.unpack_from(buf, 0)[:4]
        flags_at, act_at = _layout(m, d)
        obs = np.array(np.frombuffer(buf, np.float32, m * d, HEADER_BYTES).reshape(m, d))
        if start == 3:
            flags = np.array(np.frombuffer(buf, np.bool_, m, flags_at))
        else:
            flags = None if start == 0 else np.full(m, start == 2)
        actions, _ = policy.predict(obs, episode_start=flags, deterministic=bool(det))
        a = np.asarray(actions)
        code = _ACTION_DTYPES.index(str(a.dtype)) if str(a.dtype) in _ACTION_DTYPES else -1
        ok = a.dtype.kind in "iuf" and a.size == m
        if ok:
            np.frombuffer(buf, np.float64, m, act_at)[:] = a.reshape(-1)
        struct.pack_into("<3q", buf, 32, 0 if ok else 1, code, int(a.size))
        os.write(bell, _BELL_ACTIONS)
        return True
    except BaseException as err:  # noqa: BLE001 - reported, and the episodes fail
        send({"failed": f"predict raised {type(err).__name__}: {err}"})
        return False


def _attach(name: str, size: int) -> tuple[Any, Any]:
    """Map the evaluating process's block by name (without registering it with a resource tracker, which would
    unlink it when this process ends)."""
    import mmap

    fd = os.open(f"/dev/shm/{name.lstrip('/')}", os.O_RDWR)
    try:
        mm = mmap.mmap(fd, size)
    finally:
        os.close(fd)
    return mm, memoryview(mm)


def _rebuild_snapshot(static: dict[str, Any] | None, arrays: dict[str, Any]) -> StateSnapshot:
    from swarm_env.snapshot import StateSnapshot

    assert static is not None, "the first snapshot carries the config"
    parts = {k: v for k, v in arrays.items() if k in _SNAP_ARRAYS or k in _SNAP_OPTIONAL}
    for v in parts.values():
        v.flags.writeable = False
    return StateSnapshot(**static, **parts, first=bool(arrays["first"]))
