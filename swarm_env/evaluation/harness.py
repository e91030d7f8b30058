"""The evaluation harness: episodes of a policy on a scenario, driven on the batched core, one record each.

Every episode has its own seed (derived from the scenario's seed and the episode's index), every env its own
generator, and the shipped policies are per-robot functions of the observation, so a record depends only on
(policy, scenario, seed, episode index): the same whatever the batch size, the number of workers or the engine
(``local`` processes or a Ray cluster).

The records follow the schema of ``swarm_env.records``.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm_env.config import EnvConfig
from swarm_env.core import Core, make_core
from swarm_env.evaluation.scenarios import Scenario, episode_seed, get_scenario
from swarm_env.policies import Policy, is_checkpoint_name, make_policy, policy_spec
from swarm_env.records import EpisodeRecord, label_records
from swarm_env.rollout import EpisodePlan, rollout
from swarm_env.snapshot import is_privileged, wants_state

MAX_ROBOTS_PER_BATCH = 1 << 16  # keeps one batch's arrays around 10 MB


def resolve_policy(policy: str, config: EnvConfig, **kwargs: Any) -> Policy:
    """A registered policy by name, ``package.module:Attr``, or a checkpoint file (loaded by the learned-policy
    loader; ``swarm_env.policies.is_checkpoint_name`` says which names are files)."""
    if is_checkpoint_name(policy):
        if not Path(policy).is_file() and not Path(policy + ".zip").is_file():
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
    """The config a policy runs with: its registered env overrides (e.g. Algorithm 1's privileged view)."""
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

    ``policy`` is a name/checkpoint (resolved for ``config``) or a policy object. ``plan`` gives the episode's
    phases (default: the policy acts until the time limit); a plan that needs one environment per core (transport)
    runs the seeds one by one. ``on_tick(core)`` is called after every tick.
    """
    cfg = policy_config(policy, config) if isinstance(policy, str) else config
    # The policy's own copy of the config: what its factory does to it cannot reach the cores built below.
    pol = resolve_policy(policy, copy.deepcopy(cfg), **(policy_kwargs or {})) if isinstance(policy, str) else policy
    plan = EpisodePlan() if plan is None else plan
    seeds = [int(s) for s in seeds]
    records: list[EpisodeRecord] = []
    for batch in [[s] for s in seeds] if plan.single_env else [seeds]:
        core = make_core(cfg, batch_size=len(batch))
        core.reset(seed=batch)
        rollout(core, pol, plan.phases(), on_tick=on_tick)
        records += core.records(batch, transport=plan.record_fields())
    return records


@dataclass(frozen=True)
class _Task:
    """One batch of episodes, picklable for worker processes and Ray."""

    policy: str
    scenario: str
    variant: str
    config: dict[str, Any]
    seeds: tuple[int, ...]
    first_episode: int
    transport: dict[str, Any] | None = None
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the policy's factory, on top of its registered ones."""


def _run_task(task: _Task) -> list[EpisodeRecord]:
    cfg = EnvConfig.from_kwargs(task.config)
    recs = run_episodes(task.policy, cfg, task.seeds, plan=episode_plan(task.transport),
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
        per = max(1, min(math.ceil(eps / max(workers, 1)), MAX_ROBOTS_PER_BATCH // cfg.n_slots))
        for s in range(0, eps, per):
            chunk = tuple(seeds[s : s + per])
            tasks.append(_Task(policy, scenario.id, label, cfg.to_dict(), chunk, index + s, scenario.transport,
                               dict(policy_kwargs or {})))
        index += eps
    return tasks


def run_tasks(
    tasks: Sequence[_Task], *, workers: int = 1, engine: str = "local", progress: bool = True, desc: str = "eval"
) -> list[EpisodeRecord]:
    """Run tasks with ``workers`` local processes or on Ray; records come back in task order."""
    if engine not in ("local", "ray"):
        raise ValueError(f"engine must be 'local' or 'ray', got {engine!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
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
            with ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
            ) as pool:
                for r in pool.map(_run_task, tasks):
                    results.append(r)
                    bar.update()
    finally:
        bar.close()
    return [r for batch in results for r in batch]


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
    dies with the process that started the pool (``_die_with``)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if parent_pid is not None:
        _die_with(parent_pid)


def _die_with(pid: int) -> None:
    """End this worker as soon as process ``pid`` ends, even by SIGKILL, instead of computing for nobody.

    Two mechanisms: on Linux ``PR_SET_PDEATHSIG`` kills the worker when its direct parent (the fork server) dies;
    and a daemon thread waits on a pidfd of ``pid`` (or polls it each second where pidfds do not exist) and exits
    the process when ``pid`` is gone. A worker blocked on the pool's queue sees the parent's pipe close as well."""
    import signal
    import sys
    import threading

    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    try:
        fd: int | None = os.pidfd_open(pid)
    except (AttributeError, OSError):
        fd = None
    if not _alive(pid):
        os._exit(1)

    def watch() -> None:
        if fd is not None:
            import select

            select.select([fd], [], [])
        else:
            import time

            while _alive(pid):
                time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _run_on_ray(tasks: Sequence[_Task], bar: Any) -> list[list[EpisodeRecord]]:
    try:
        import ray
    except ImportError:
        raise ValueError('the ray engine needs the optional extra: pip install "swarm_env[ray]"') from None
    if not ray.is_initialized():
        # Picks up RAY_ADDRESS (a cluster) when it is set, else starts a local instance.
        ray.init(ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(_run_task)
    refs = [remote.remote(t) for t in tasks]
    out = []
    for ref in refs:
        out.append(ray.get(ref))
        bar.update()
    return out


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
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if episodes is not None and (not isinstance(episodes, int) or episodes < 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    labels = [label for label, _ in sc.configs(**(overrides or {}))]
    if variant is not None and variant not in labels:
        raise ValueError(f"--variant: {sc.id} has no variant {variant!r}; its variants: {', '.join(labels)}")
    for label, cfg in sc.configs(**(overrides or {})):  # validate the policy against every variant before running
        if variant is not None and label != variant:
            continue
        # refuses bind(), an undeclared state hook, keyword arguments the factory does not take
        wants_state(resolve_policy(policy, policy_config(policy, cfg), **(policy_kwargs or {})))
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
