"""The evaluation harness: episodes of a policy on a scenario, driven on the batched core, one record each.

Every episode has its own seed (derived from the scenario's seed and the episode's index), every env its own
generator, and the shipped policies are per-robot functions of the observation, so a record depends only on
(policy, scenario, seed, episode index): the same whatever the batch size, the number of workers or the engine
(``local`` processes or a Ray cluster).

The records follow the schema of ``swarm_env.records``.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm_env.config import EnvConfig
from swarm_env.core import Core, make_core
from swarm_env.evaluation import isolation
from swarm_env.evaluation.scenarios import Scenario, episode_seed, get_scenario
from swarm_env.evaluation.workers import die_with
from swarm_env.policies import Policy, is_checkpoint_name, make_policy, policy_spec
from swarm_env.records import EpisodeRecord, label_records, policy_failed
from swarm_env.rollout import EpisodePlan, rollout
from swarm_env.snapshot import is_privileged, wants_state

MAX_ROBOTS_PER_BATCH = 1 << 16  # keeps one batch's arrays around 10 MB
MAX_BATCH_OBS_FLOATS = 1 << 25
"""Most observation floats (envs x slots x obs_dim) of one batch: 128 MiB of float32 (a privileged view is O(n^2))."""
MAX_EPISODES = 10**6
"""Most episodes per variant of one run."""
MAX_RUN_ROBOT_TICKS = 10**10
"""Most robot-ticks (episodes x slots x ticks, summed over variants) of one run: about 6 hours at the 500 000
robot-ticks per second of Algorithm 2 on the kinematic core on one core of the shared machine. A run that costs more
is refused before it starts, with its estimate."""
ROBOT_TICKS_PER_S = 5e5
"""The rate the estimate in a refusal uses."""
MAX_WORKERS = 256
"""Most worker processes; also at most 4 per CPU this process may use."""
RAY_CONNECT_TIMEOUT_S = 10.0
"""How long ``engine="ray"`` waits for the cluster named by ``RAY_ADDRESS`` to answer before giving up."""


def obs_floats(config: EnvConfig) -> int:
    """Observation floats of one env: slots x obs_dim."""
    from swarm_env.layout import ObsLayout

    return ObsLayout.of(config).floats


def max_workers() -> int:
    """The largest ``workers`` a run accepts: 4 per CPU this process may use, at most ``MAX_WORKERS``."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(MAX_WORKERS, 4 * cpus))


def check_run_cost(
    configs: Sequence[EnvConfig], episodes: int, what: str = "this run", episodes_of: Sequence[int] | None = None
) -> int:
    """Raise ValueError, with the estimate, when ``episodes`` of every config (or ``episodes_of[i]`` of config i)
    cost more than ``MAX_RUN_ROBOT_TICKS`` robot-ticks; returns the robot-ticks."""
    counts = [int(episodes)] * len(configs) if episodes_of is None else [int(e) for e in episodes_of]
    cost = sum(e * cfg.n_slots * cfg.max_ticks for e, cfg in zip(counts, configs, strict=True))
    if cost > MAX_RUN_ROBOT_TICKS:
        hours = cost / ROBOT_TICKS_PER_S / 3600
        raise ValueError(
            f"{what} would simulate {cost:.3g} robot-ticks (episodes x robots x ticks), about {hours:,.0f} hours at "
            f"{ROBOT_TICKS_PER_S:.0e} robot-ticks/s; the limit is {MAX_RUN_ROBOT_TICKS:.0e}: fewer episodes, robots "
            "or a shorter episode_s"
        )
    return cost


def resolve_policy(policy: str, config: EnvConfig, **kwargs: Any) -> Policy:
    """A registered policy by name, ``package.module:Attr``, or a checkpoint file (loaded by the learned-policy
    loader; ``swarm_env.policies.is_checkpoint_name`` says which names are files). A policy that is not built into
    the package (``isolation.is_submitted``) is built in a worker process of its own and comes back as an
    ``isolation.IsolatedPolicy``: this process never imports its code."""
    if isolation.is_submitted(policy):
        try:
            return isolation.isolated_policy(policy, config, **kwargs)
        except isolation.PolicyFailed as err:
            raise ValueError(f"policy {policy!r} could not be built in its own process: {err.reason}") from None
    if is_checkpoint_name(policy):
        if not os.path.lexists(policy) and not os.path.lexists(policy + ".zip"):  # the loader says what it is
            raise ValueError(f"checkpoint {policy!r} does not exist")
        return make_policy("ppo", config, checkpoint=policy, **kwargs)
    return make_policy(policy, config, **kwargs)


def is_privileged_policy(policy: str) -> bool:
    """Whether a policy (a name, ``package.module:Attr`` or a checkpoint) sees more than a robot could: its factory
    asks for the whole-ring observation (``env_overrides = {"privileged_obs": True}``), or it declares itself
    privileged (``privileged = True``: it gets the state's snapshot, ``swarm_env.snapshot``). Checkpoints are
    local policies."""
    if Path(policy).suffix == ".zip" or os.sep in policy:
        return False
    if isolation.is_submitted(policy):
        meta = isolation.declared(policy)
        if meta.env_overrides.get("privileged_obs") or meta.privileged:
            return True
        return is_privileged(resolve_policy(policy, policy_config(policy, EnvConfig())))
    spec = policy_spec(policy)
    if spec is None:
        raise ValueError(f"unknown policy {policy!r}; see `swarm-env policies`")
    if spec.env_overrides.get("privileged_obs") or is_privileged(spec.load()):
        return True
    # A factory may return a privileged object without saying so on itself: ask the object.
    import warnings

    cfg = policy_config(policy, EnvConfig())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a factory's warnings about its parameters were shown where it runs
        return is_privileged(resolve_policy(policy, cfg)) or bool(cfg.privileged_obs)


def policy_config(policy: str, config: EnvConfig) -> EnvConfig:
    """The config a policy runs with: its registered env overrides (e.g. Algorithm 1's privileged view), or for a
    submitted policy what its worker reports that it declares (``isolation.declared``)."""
    if isolation.is_submitted(policy):
        overrides = isolation.declared(policy).env_overrides
        return config.replace(**overrides) if overrides else config
    spec = policy_spec(policy)
    if spec is None or not spec.env_overrides:
        return config
    return config.replace(**spec.env_overrides)


def episode_plan(transport: Mapping[str, Any] | None = None) -> EpisodePlan:
    """The plan of a scenario's episodes: the default one, or the transport plan with ``transport`` as the keyword
    arguments of ``swarm_env.physics.transport.TransportPlan`` (form, grip, carry; pymunk backend)."""
    if transport is None:
        return EpisodePlan()
    from swarm_env.physics.transport import TransportPlan

    return TransportPlan(**transport)


def run_episodes(
    policy: str | Policy,
    config: EnvConfig,
    seeds: Sequence[int],
    *,
    on_tick: Callable[[Core], None] | None = None,
    plan: EpisodePlan | None = None,
    policy_kwargs: Mapping[str, Any] | None = None,
) -> list[EpisodeRecord]:
    """Run one batch of episodes (one per seed) through ``swarm_env.rollout``; returns their records (unlabelled).

    ``policy`` is a name/checkpoint (resolved for ``config``) or a policy object (trusted: it runs in this process,
    beside the core; a submitted name runs in its own). ``plan`` gives the episode's
    phases (default: the policy acts until the time limit); a plan that needs one environment per core (transport)
    runs the seeds one by one. ``on_tick(core)`` is called after every tick.

    A submitted policy runs in its own process (``swarm_env.evaluation.isolation``); when it fails there (no answer
    in time, its process died, it raised), the episodes of that batch end as failed, with the reason in their
    records (``swarm_env.records.policy_failed``), and the next batch builds the policy again in a new process.
    """
    cfg = policy_config(policy, config) if isinstance(policy, str) else config

    def build() -> Policy:
        if not isinstance(policy, str):
            return policy
        # The policy's own copy of the config: what its factory does to it cannot reach the cores built below.
        own = copy.deepcopy(cfg)
        if isolation.is_submitted(policy):
            return isolation.isolated_policy(policy, own, **(policy_kwargs or {}))  # PolicyFailed: caught below
        return resolve_policy(policy, own, **(policy_kwargs or {}))

    pol: Policy | None = None if isinstance(policy, str) and isolation.is_submitted(policy) else build()
    plan = EpisodePlan() if plan is None else plan
    seeds = [int(s) for s in seeds]
    records: list[EpisodeRecord] = []
    for episode_cfg, batch in episode_batches(cfg, seeds, single_env=plan.single_env):
        core = make_core(episode_cfg, batch_size=len(batch))
        core.reset(seed=batch)
        try:
            if pol is None:
                pol = build()
            rollout(core, pol, plan.phases(), on_tick=on_tick)
        except isolation.PolicyFailed as err:
            pol = None
            transport = plan.record_fields() is not None
            records += [policy_failed(r, err.reason, transport=transport) for r in core.records(batch)]
            continue
        records += core.records(batch, transport=plan.record_fields())
    return records


def episode_batches(
    config: EnvConfig, seeds: Sequence[int], *, single_env: bool = False
) -> list[tuple[EnvConfig, list[int]]]:
    """The cores that run ``seeds``: (config, seeds) pairs, in seed order. One batch of every seed, or one per seed
    for a plan of single-environment cores. A config that draws fields per episode (``EnvConfig.draw``) gives each
    episode its own config, ``config.resolve(seed)``; consecutive seeds whose configs are equal share a core."""
    if not config.draw:
        return [(config, [s]) for s in seeds] if single_env else [(config, list(seeds))]
    out: list[tuple[EnvConfig, list[int]]] = []
    for s in seeds:
        episode = config.resolve(s)
        if out and not single_env and out[-1][0] == episode:
            out[-1][1].append(s)
        else:
            out.append((episode, [s]))
    return out


@dataclass(frozen=True)
class _Task:
    """One batch of episodes, picklable for worker processes and Ray."""

    policy: str
    scenario: str
    variant: str
    config: EnvConfig
    """The variant's config itself (it pickles to worker processes and Ray as it is)."""
    seeds: tuple[int, ...]
    first_episode: int
    transport: dict[str, Any] | None = None
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the policy's factory, on top of its registered ones."""


def _run_task(task: _Task) -> list[EpisodeRecord]:
    recs = run_episodes(task.policy, task.config, task.seeds, plan=episode_plan(task.transport),
                        policy_kwargs=task.policy_kwargs)
    return label_records(
        recs, policy=task.policy, scenario=task.scenario, variant=task.variant, first_episode=task.first_episode
    )


def plan_tasks(
    policy: str,
    scenario: Scenario,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    overrides: dict[str, Any] | None = None,
    workers: int = 1,
    policy_kwargs: Mapping[str, Any] | None = None,
    variants: Sequence[str] | None = None,
) -> list[_Task]:
    """Split a scenario's episodes into batches: at most ``MAX_ROBOTS_PER_BATCH`` robots, and at least one batch
    per worker so that every worker has work. ``variants``: only these (each keeps the seeds it has in the whole
    scenario)."""
    eps = scenario.episodes if episodes is None else int(episodes)
    base = scenario.seed if seed is None else int(seed)
    tasks = []
    index = 0
    for label, cfg in scenario.configs(**(overrides or {})):
        if variants is not None and label not in variants:
            index += eps
            continue
        seeds = [episode_seed(base, index + i) for i in range(eps)]
        per = max(1, min(math.ceil(eps / max(workers, 1)), MAX_ROBOTS_PER_BATCH // cfg.n_slots,
                         MAX_BATCH_OBS_FLOATS // obs_floats(cfg)))
        for s in range(0, eps, per):
            chunk = tuple(seeds[s : s + per])
            tasks.append(_Task(policy, scenario.id, label, cfg, chunk, index + s, scenario.transport,
                               dict(policy_kwargs or {})))
        index += eps
    return tasks


def run_tasks(
    tasks: Sequence[_Task], *, workers: int = 1, engine: str = "local", progress: bool = True, desc: str = "eval"
) -> list[EpisodeRecord]:
    """Run tasks with ``workers`` local processes or on Ray; records come back in task order."""
    if engine not in ("local", "ray"):
        raise ValueError(f"engine must be 'local' or 'ray', got {engine!r}")
    if not (isinstance(workers, int) and not isinstance(workers, bool) and 1 <= workers <= max_workers()):
        raise ValueError(f"workers must be an integer in 1..{max_workers()} (4 per CPU this process may use), got "
                         f"{workers!r}")
    workers = min(workers, max(1, len(tasks)))
    from tqdm.auto import tqdm

    bar = tqdm(total=len(tasks), desc=desc, unit="batch", disable=not progress, leave=False)
    results: list[list[EpisodeRecord]] = []
    try:
        if engine == "ray":
            results = _run_on_ray(tasks, bar)
        elif workers == 1 or len(tasks) == 1:
            for t in tasks:
                results.append(_run_task(t))
                bar.update()
        else:
            ctx = _worker_context()
            pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
            )
            try:
                # Ctrl-C waits until the workers are started (map starts them as it submits): one stopped midway
                # would outlive this process and print a traceback of its own.
                with _sigint_held():
                    results_iter = pool.map(_run_task, tasks)
                for r in results_iter:
                    results.append(r)
                    bar.update()
            except BaseException:
                # Ctrl-C or a failure: do not wait for the running batches (the executor's exit would), end them.
                _quiet_cancelled_futures()
                procs = list((getattr(pool, "_processes", None) or {}).values())
                for proc in procs:
                    proc.terminate()
                for proc in procs:  # gone before this process exits: none of them prints into its last line
                    proc.join(timeout=5)
                # not cancel_futures: the pool's own thread marks the pending ones broken, and a cancelled one would
                # make it raise (InvalidStateError) into stderr
                manager = getattr(pool, "_executor_manager_thread", None)  # shutdown drops the reference
                pool.shutdown(wait=False)
                # and the pool's own thread gone too: interpreter exit wakes that thread without the pool's lock, and
                # a wake-up that races the thread closing its pipe prints a traceback (EBADF) after the one line
                if manager is not None:
                    manager.join(timeout=5)
                raise
            pool.shutdown(wait=True)
    finally:
        bar.close()
    return [r for batch in results for r in batch]


def _quiet_cancelled_futures() -> None:
    """Python 3.11's pool thread raises InvalidStateError when it marks a future broken that ``map`` cancelled as
    it unwound (Ctrl-C): that thread's traceback would follow the command's one line. Drop exactly that one."""
    import threading
    from concurrent.futures import InvalidStateError

    previous = threading.excepthook

    def hook(args: Any) -> None:
        if not isinstance(args.exc_value, InvalidStateError):
            previous(args)

    threading.excepthook = hook


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold SIGINT for the block (delivered when it ends, to the handler in place before it); a no-op where signal
    masks do not exist."""
    import signal
    import threading

    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    # The mask holds SIGINT for this thread only; another thread of the process may still take it, and Python then
    # raises in this thread all the same: so the handler only notes it, and it is delivered again, to the handler
    # that was in place, when the block ends.
    noted: list[int] = []
    handler = signal.signal(signal.SIGINT, lambda signum, frame: noted.append(signum))
    old = mask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, old)
        signal.signal(signal.SIGINT, handler)
    if noted:
        signal.raise_signal(signal.SIGINT)


def _worker_context() -> Any:
    """The start method of local workers: forkserver.

    A plain fork copies the parent as it is, and a parent that has already started torch's (or OpenMP's) thread
    pools hands each child locks held by threads that do not exist there: the child blocks for ever on its first
    torch call (``eval --policy ppo --workers 2`` did). A fork server is started from a fresh interpreter that has
    imported only this module (numba's compiled kernels come from its cache), so the workers it forks own every
    thread they use, and start much faster than with spawn.
    """
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload([__name__])
    return ctx


def _worker_init(parent_pid: int | None = None) -> None:
    """Each worker runs one batch at a time: one thread for torch/OpenMP (workers share the cores already); and it
    dies with the process that started the pool (``workers.die_with``)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if parent_pid is not None:
        die_with(parent_pid)


def _run_on_ray(tasks: Sequence[_Task], bar: Any) -> list[list[EpisodeRecord]]:
    try:
        import ray
    except ImportError:
        raise ValueError('the ray engine needs the optional extra: pip install "swarm_env[ray]"') from None
    if not ray.is_initialized():
        # Picks up RAY_ADDRESS (a cluster) when it is set, else starts a local instance.
        _check_ray_address(os.environ.get("RAY_ADDRESS"))
        try:
            ray.init(ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, TimeoutError) as err:
            raise ValueError(f"cannot start or join Ray ({' '.join(str(err).split())[:200]})") from None
    remote = ray.remote(_run_task)
    refs = [remote.remote(t) for t in tasks]
    out = []
    for ref in refs:
        out.append(ray.get(ref))
        bar.update()
    return out


def _check_ray_address(address: str | None) -> None:
    """ValueError (one line) when ``address`` (``RAY_ADDRESS``: ``host:port`` or ``ray://host:port``) does not
    accept a connection within ``RAY_CONNECT_TIMEOUT_S``: ``ray.init`` would otherwise wait for minutes."""
    import socket

    if not address or address in ("auto", "local"):
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise ValueError(f"RAY_ADDRESS {address!r} is not host:port, ray://host:port, auto or local")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=RAY_CONNECT_TIMEOUT_S):
            pass
    except (OSError, ValueError, OverflowError) as err:
        raise ValueError(
            f"the Ray cluster at RAY_ADDRESS={address} does not answer within {RAY_CONNECT_TIMEOUT_S:g} s "
            f"({getattr(err, 'strerror', None) or err}); start it, or unset RAY_ADDRESS for a local instance"
        ) from None


def evaluate(
    policy: str,
    scenario: str | Scenario,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    workers: int = 1,
    engine: str = "local",
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    policy_kwargs: Mapping[str, Any] | None = None,
    variant: str | None = None,
) -> list[EpisodeRecord]:
    """Every episode record of ``policy`` on ``scenario`` (a name or a Scenario).

    ``overrides`` replace config fields of every variant (e.g. ``{"n_robots": 39}``); ``policy_kwargs`` go to the
    policy's factory (on top of its registered ones); ``variant``: only that variant of the scenario (with the
    seeds it has in the whole scenario). Bad names, overrides, variants or keyword arguments raise ValueError before
    anything runs.
    """
    if not isinstance(scenario, (str, Scenario)):
        raise TypeError(f"scenario must be a scenario id or name, or a Scenario, got {type(scenario).__name__}")
    if not isinstance(policy, str):
        raise TypeError(f"policy must be a policy name or a checkpoint path, got {type(policy).__name__}")
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if episodes is not None and (not isinstance(episodes, int) or isinstance(episodes, bool)
                                 or not 1 <= episodes <= MAX_EPISODES):
        raise ValueError(f"episodes must be an integer in 1..{MAX_EPISODES}, got {episodes!r}")
    if engine not in ("local", "ray"):
        raise ValueError(f"engine must be 'local' or 'ray', got {engine!r}")
    if not (isinstance(workers, int) and not isinstance(workers, bool) and 1 <= workers <= max_workers()):
        raise ValueError(f"workers must be an integer in 1..{max_workers()} (4 per CPU this process may use), got "
                         f"{workers!r}")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**128):
        raise ValueError(f"seed must be an integer in [0, 2**128) or None, got {seed!r}")
    if overrides is not None and not isinstance(overrides, dict):
        raise TypeError(f"overrides must be a dict of config fields, got {type(overrides).__name__}")
    labels = [label for label, _ in sc.configs(**(overrides or {}))]
    if variant is not None and variant not in labels:
        raise ValueError(f"--variant: {sc.id} has no variant {variant!r}; its variants: {', '.join(labels)}")
    chosen = [(label, policy_config(policy, cfg)) for label, cfg in sc.configs(**(overrides or {}))
              if variant is None or label == variant]
    check_run_cost([cfg for _, cfg in chosen], sc.episodes if episodes is None else episodes, f"{policy} on {sc.id}")
    for _, cfg in chosen:  # validate the policy against every variant before running
        # refuses bind(), an undeclared state hook, keyword arguments the factory does not take
        wants_state(resolve_policy(policy, cfg, **(policy_kwargs or {})))
    tasks = plan_tasks(policy, sc, episodes=episodes, seed=seed, overrides=overrides, workers=workers,
                       policy_kwargs=policy_kwargs, variants=None if variant is None else [variant])
    return run_tasks(tasks, workers=workers, engine=engine, progress=progress, desc=f"{policy} on {sc.id}")


def trace_episode(
    policy: str, config: EnvConfig, seed: int, policy_kwargs: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """One episode with its max gap at every tick and its fault events (for plots)."""
    times, gaps = [], []
    holder: dict[str, Any] = {}

    def tick(core: Core) -> None:
        holder["core"] = core
        times.append(float(core.time_s[0]))
        gaps.append(float(core.metrics.max_gap_rad[0]))

    rec = run_episodes(policy, config, [seed], on_tick=tick, policy_kwargs=policy_kwargs)[0]
    core = holder["core"]
    return {"time_s": times, "max_gap_rad": gaps, "events": core.episode.event_records(core, 0), "record": rec}
