"""Speed and memory of swarm_env against MPE2 and VMAS, measured side by side on one core.

    python benchmarks/bench_core.py            # 7 alternating rounds, ~0.4 s per measurement and round
    python benchmarks/bench_core.py --quick    # smoke run: 3 short rounds
    python benchmarks/bench_core.py --json out.json --profile

Every round runs every workload once, in an order that reverses from one round to the next, so that each pair
(ours, theirs) is measured seconds apart under the same machine load. A ratio is taken within each round and the
table reports the median over rounds (with the range): on a shared, noisy machine that is the number that means
something; the absolute rates are printed alongside for orientation only. What each row means is in
``benchmarks/README.md``.
"""

from __future__ import annotations

import os

# One core: the targets are per core, and a BLAS / OpenMP / numba pool would make the numbers depend on how many
# idle cores the shared machine happens to have. These must be set before numpy, numba or torch load.
os.environ.update({v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")})

import argparse
import cProfile
import dataclasses
import datetime
import gc
import platform
import pstats
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import timing  # noqa: E402
from benchmarks.timing import Workload  # noqa: E402

# The targets each row is checked against.
PZ_N_ROBOTS = 10
PZ_RATIO_TARGET = 25.0  # ours / mpe2 simple_spread_v3, agent-steps/s
CORE_B, CORE_N = 4096, 16
CORE_RATE_TARGET = 20e6  # robot-steps/s of Core.step
CORE_RATIO_TARGET = 10.0  # ours / VMAS transport, agent-steps/s
VMAS_NUM_ENVS = 1024
MEMORY_TARGET_MB = 100.0
MEMORY_STEPS = 100

ACTION_POOL = 256  # pre-drawn action sets cycled through, so that sampling is not timed
SEED = 0


def _pin_torch() -> Any:
    """Import torch limited to one thread (intra- and inter-op)."""
    import torch

    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set, or torch did parallel work before: the intra-op pin is what matters
        pass
    return torch


# --------------------------------------------------------------------------------------------------- workloads
def swarm_pettingzoo(n_robots: int = PZ_N_ROBOTS) -> Workload:
    """``swarm_env.parallel_env``: one env, per-agent dict actions, reset when every agent is done."""
    import swarm_env

    env = swarm_env.parallel_env(n_robots=n_robots, seed=SEED)
    env.reset(seed=SEED)
    slot = {a: i for i, a in enumerate(env.possible_agents)}
    pool = np.random.default_rng(SEED).uniform(-1.0, 1.0, (ACTION_POOL, len(slot), 1)).astype(np.float32)
    return Workload(f"swarm_env parallel_env n={n_robots}", "agent-steps/s", _parallel_loop(env, slot, pool))


def mpe2_simple_spread(max_cycles: int, n_agents: int = PZ_N_ROBOTS) -> Workload:
    """MPE2 ``simple_spread_v3.parallel_env`` with continuous actions, driven exactly like ours.

    ``max_cycles`` is set to our episode length so that both loops pay a reset equally often.
    """
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=n_agents, continuous_actions=True, max_cycles=max_cycles)
    env.reset(seed=SEED)
    slot = {a: i for i, a in enumerate(env.possible_agents)}
    space = env.action_space(env.possible_agents[0])
    rng = np.random.default_rng(SEED)
    pool = rng.uniform(space.low, space.high, (ACTION_POOL, len(slot), *space.shape)).astype(space.dtype)
    return Workload(f"mpe2 simple_spread_v3 N={n_agents}", "agent-steps/s", _parallel_loop(env, slot, pool))


def _parallel_loop(env: Any, slot: dict[str, int], pool: np.ndarray) -> Callable[[int], int]:
    """The one loop both PettingZoo envs are driven by: pre-drawn per-agent actions, reset when every agent is done."""
    k = 0

    def run(n: int) -> int:
        nonlocal k
        done = 0
        for _ in range(n):
            if not env.agents:
                env.reset()
            row = pool[k % ACTION_POOL]
            k += 1
            actions = {a: row[slot[a]] for a in env.agents}
            env.step(actions)
            done += len(actions)
        return done

    return run


FAULTS = dict(
    crash_rate_hz=0.01, stuck_rate_hz=0.01, join_rate_hz=0.01, corrupt_rate_hz=0.01, n_spare=4, min_live_robots=8,
    sensor_noise_rad=0.01, message_loss_prob=0.1, episode_s=1e4,
)
"""Every fault kind at once for the faults-vs-fault-free row: at B = 4096 about 16 events per tick in the batch."""


def swarm_core(observe: bool, batch_size: int = CORE_B, n_robots: int = CORE_N, faults: bool = False) -> Workload:
    """``Core.step`` with a fixed action array (and ``Core.observe()`` after it when ``observe``)."""
    from swarm_env.core import Core

    core = Core(n_robots=n_robots, batch_size=batch_size, **(FAULTS if faults else {}))
    core.reset(seed=SEED)
    actions = np.random.default_rng(SEED).uniform(-1.0, 1.0, (core.B, core.N))
    per_step = core.B * core.N

    if observe:

        def run(n: int) -> int:
            for _ in range(n):
                core.step(actions)
                core.observe()
            return n * per_step

        name = f"Core.step+observe B={batch_size} N={n_robots}"
    else:

        def run(n: int) -> int:
            for _ in range(n):
                core.step(actions)
            return n * per_step

        name = f"Core.step B={batch_size} N={n_robots}" + (" with faults" if faults else "")
    return Workload(name, "robot-steps/s", run)


def lower_bound_ms(n: int = 1000, repeats: int = 7, body: str = "circle") -> float:
    """Median milliseconds of the episode's (clock-aware) ``lower_bound_s`` for n random robots with random first
    planning ticks (issue target: under 1 s)."""
    from swarm_env.config import EnvConfig
    from swarm_env.core import Core

    # delta 0: random starts are not in G; robots small enough that 10000 fit.
    core = Core(EnvConfig(n_robots=n, robot_radius_m=min(0.002, 2.0 / n), delta_rad=0.0, body=body))
    core.reset(seed=SEED)
    times = []
    for _ in range(repeats):
        core.episode.lower_bound_s[:] = np.nan
        t0 = time.perf_counter()
        core.monitor.lower_bound_s(core)
        times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times)


def vmas_transport(num_envs: int = VMAS_NUM_ENVS) -> Workload:
    """VMAS ``transport`` on CPU, continuous actions pre-drawn as tensors; envs that finish are reset."""
    torch = _pin_torch()
    import vmas

    env = vmas.make_env("transport", num_envs=num_envs, device="cpu", continuous_actions=True, seed=SEED)
    env.reset()
    gen = torch.Generator().manual_seed(SEED)
    pool = []
    for _ in range(16):  # 16 sets of 1024 x n_agents actions: enough variety, little memory
        acts = []
        for i, _agent in enumerate(env.agents):
            box = env.action_space[i]
            low, high = torch.as_tensor(box.low), torch.as_tensor(box.high)
            acts.append(low + torch.rand((num_envs, *box.shape), generator=gen) * (high - low))
        pool.append(acts)
    per_step = num_envs * env.n_agents
    k = 0

    def run(n: int) -> int:
        nonlocal k
        for _ in range(n):
            _obs, _rews, dones, _info = env.step(pool[k % len(pool)])
            k += 1
            if dones.any():  # random actions rarely deliver the package; a training loop would reset those envs
                for i in torch.nonzero(dones).flatten().tolist():
                    env.reset_at(i)
        return n * per_step

    return Workload(f"vmas transport num_envs={num_envs} ({env.n_agents} agents)", "agent-steps/s", run)


# --------------------------------------------------------------------------------------------------- timing
def calibrate(w: Workload, chunk_s: float) -> None:
    """Warm up and choose the steps per round so that one chunk lasts ~chunk_s."""
    timing.calibrate(w, chunk_s, warmup=2, first=1, factor=2, long_s=chunk_s / 4, most=1 << 20)


def time_round(workloads: list[Workload], reverse: bool) -> None:
    order = workloads[::-1] if reverse else workloads
    for w in order:
        gc.collect()
        timing.measure(w)


def core_memory(batch_size: int = CORE_B, n_robots: int = CORE_N, steps: int = MEMORY_STEPS) -> dict[str, float]:
    """Bytes of the batched core: the arrays it holds, and what stepping and observing allocate on top.

    ``held_mb``: sum of ``nbytes`` of the Core's numpy attributes and of its metric records. ``retained_mb``: everything
    ``Core(...)`` + ``reset()`` leave allocated as traced by tracemalloc (also the per-env ``np.random.Generator``
    objects). ``peak_mb``: tracemalloc peak above the baseline during ``steps`` x (``step`` + ``observe``).
    """
    from swarm_env.core import Core

    warm = Core(n_robots=n_robots, batch_size=1)  # load or compile the numba kernels before tracing
    warm.reset(seed=SEED)
    warm.step(np.zeros((1, warm.N)))
    warm.observe()
    del warm
    gc.collect()
    tracemalloc.start()
    core = Core(n_robots=n_robots, batch_size=batch_size)
    core.reset(seed=SEED)
    retained = tracemalloc.get_traced_memory()[0]
    actions = np.random.default_rng(SEED).uniform(-1.0, 1.0, (core.B, core.N))
    core.step(actions)  # the first step at this size, outside the measured window
    obs = core.observe()
    del obs
    gc.collect()
    base = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    for _ in range(steps):
        core.step(actions)
        obs = core.observe()  # held until the next one replaces it, as a training loop holds its batch
    del obs
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    held = 0
    for v in vars(core).values():  # the Core's arrays, and those of its metric records (metrics, episode stats)
        if isinstance(v, np.ndarray):
            held += v.nbytes
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            held += sum(a.nbytes for a in vars(v).values() if isinstance(a, np.ndarray))
    mb = 1e-6
    return {"held_mb": held * mb, "peak_mb": peak * mb, "retained_mb": retained * mb, "steps": steps}


# --------------------------------------------------------------------------------------------------- output
@dataclass
class Row:
    """One line of the result table. ``target`` is a least ratio, a least rate, or (``at_most``) a largest value."""

    measurement: str
    unit: str
    ours: float
    ours_range: tuple[float, float] | None = None
    theirs: float | None = None
    ratio: float | None = None
    ratio_range: tuple[float, float] | None = None
    target: float | None = None
    at_most: bool = False

    @property
    def passed(self) -> bool | None:
        if self.target is None:
            return None
        value = self.ratio if self.ratio is not None else self.ours
        return value < self.target if self.at_most else value >= self.target

    def cells(self) -> tuple[str, ...]:
        # The unit (agent-steps/s, robot-steps/s, MB) is in the measurement's label; rates print as "21.5 M/s".
        rate = self.unit.endswith("/s")
        ours = f"{si(self.ours)}/s" if rate else f"{self.ours:.1f}"
        if self.ours_range is not None:
            ours += f" ({si(self.ours_range[0]).strip()}-{si(self.ours_range[1])}/s)"
        theirs = "-" if self.theirs is None else f"{si(self.theirs)}/s"
        ratio = "-"
        if self.ratio is not None and self.ratio_range is not None:
            ratio = f"{self.ratio:.1f}x ({self.ratio_range[0]:.1f}-{self.ratio_range[1]:.1f})"
        if self.target is None:
            target = "(info)"
        elif self.at_most:
            target = f"< {self.target:g}"
        elif self.ratio is not None:
            target = f">= {self.target:g}x"
        else:
            target = f">= {si(self.target)}/s"
        result = {None: "-", True: "PASS", False: "FAIL"}[self.passed]
        return self.measurement, ours, theirs, ratio, target, result

    def to_json(self) -> dict[str, Any]:
        return {**{k: v for k, v in vars(self).items()}, "pass": self.passed}


def ratio_row(label: str, ours: Workload, theirs: Workload, target: float | None) -> Row:
    """Medians of both rates, and the median (and range) of the per-round ratio ours / theirs."""
    r = [a / b for a, b in zip(ours.rates, theirs.rates)]
    return Row(
        label, ours.unit, statistics.median(ours.rates), theirs=statistics.median(theirs.rates),
        ratio=statistics.median(r), ratio_range=(min(r), max(r)), target=target,
    )


def rate_row(label: str, w: Workload, target: float | None) -> Row:
    return Row(label, w.unit, statistics.median(w.rates), ours_range=(min(w.rates), max(w.rates)), target=target)


def si(x: float) -> str:
    """3 significant digits with an SI prefix and a trailing space: ``si(2.1e7) == "21 M"``."""
    for scale, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:.3g} {prefix}"
    return f"{x:.3g} "


def print_table(rows: list[Row]) -> None:
    head = ("measurement", "ours (min-max)", "theirs", "ratio (min-max)", "target", "result")
    cells = [head] + [r.cells() for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(head))]
    rule = "  ".join("-" * w for w in widths)
    print(rule)
    for j, c in enumerate(cells):
        print("  ".join(s.ljust(w) for s, w in zip(c, widths)).rstrip())
        if j == 0:
            print(rule)
    print(rule)


def versions() -> dict[str, str]:
    return {"python": platform.python_version(),
            **timing.package_versions(("swarm_env", "numpy", "numba", "pettingzoo", "mpe2", "vmas", "torch"))}


def profile(w: Workload, steps: int, top: int = 12) -> None:
    """Print where ``w`` spends its time: the ``top`` functions by own time, with their share of the total."""
    prof = cProfile.Profile()
    prof.enable()
    w.run(steps)
    prof.disable()
    st = pstats.Stats(prof)
    total = sum(v[2] for v in st.stats.values())  # own times add up to the profiled time
    rows = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    print(f"\nprofile of {w.name}, {steps} steps (cProfile inflates Python-call-heavy code: shares are indicative)")
    print(f"  {'own %':>6} {'incl %':>7} {'calls':>8}  function")
    for (file, lineno, func), (_prim, ncalls, own, incl, _callers) in rows:
        where = f"{os.path.relpath(file)}:{lineno}({func})" if file.startswith("/") else func
        print(f"  {100 * own / total:6.1f} {100 * incl / total:7.1f} {ncalls:8d}  {where}")


# --------------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=(__doc__ or "").split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: 3 rounds of ~0.05 s per workload")
    parser.add_argument("--rounds", type=int, default=None, help="alternating rounds (default 7; 3 with --quick)")
    parser.add_argument("--chunk-s", type=float, default=None, help="seconds per workload and round (default 0.4)")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON (atomically)")
    parser.add_argument("--profile", action="store_true", help="then print a cProfile of our PettingZoo and Core loops")
    parser.add_argument("--check", action="store_true", help="exit with status 1 if a target fails")
    parser.add_argument("--readme", metavar="FILE", help="replace the <!-- bench:start/end --> block of FILE")
    args = parser.parse_args(argv)
    rounds = args.rounds if args.rounds is not None else (3 if args.quick else 7)
    chunk_s = args.chunk_s if args.chunk_s is not None else (0.05 if args.quick else 0.4)
    if rounds < 1 or chunk_s <= 0:
        parser.error("--rounds must be >= 1 and --chunk-s > 0")

    torch = _pin_torch()  # before vmas imports it
    from swarm_env import EnvConfig

    started = datetime.datetime.now(datetime.UTC)
    print(f"bench_core: {rounds} rounds x {chunk_s:g} s per workload, one thread (torch: {torch.get_num_threads()})")
    pz, mpe = swarm_pettingzoo(), mpe2_simple_spread(max_cycles=EnvConfig(n_robots=PZ_N_ROBOTS).max_ticks)
    core, core_obs, vm = swarm_core(observe=False), swarm_core(observe=True), vmas_transport()
    core_faults = swarm_core(observe=False, faults=True)
    workloads = [pz, mpe, core, vm, core_obs, core_faults]
    for w in workloads:
        calibrate(w, chunk_s)
    for r in range(rounds):
        time_round(workloads, reverse=bool(r % 2))
        print(f"  round {r + 1}/{rounds} done", flush=True)

    mem = core_memory(steps=10 if args.quick else MEMORY_STEPS)
    rows = [
        ratio_row(f"PettingZoo API n={PZ_N_ROBOTS}, agent-steps/s, vs mpe2 simple_spread", pz, mpe, PZ_RATIO_TARGET),
        rate_row(f"Core.step B={CORE_B} N={CORE_N}, robot-steps/s", core, CORE_RATE_TARGET),
        ratio_row(f"Core.step vs VMAS transport {VMAS_NUM_ENVS} envs, agent-steps/s", core, vm, CORE_RATIO_TARGET),
        rate_row("Core.step + observe, robot-steps/s", core_obs, None),
        ratio_row(f"Core.step + observe vs VMAS transport {VMAS_NUM_ENVS} envs", core_obs, vm, None),
        ratio_row("Core.step with every fault kind vs fault-free, speed ratio", core_faults, core, 0.5),
        Row("lower_bound_s for n=1000 on the circle, ms", "ms", lower_bound_ms(), target=1000.0, at_most=True),
        Row("clock-aware lower_bound_s for n=10000 on the circle, ms", "ms", lower_bound_ms(10000), target=1000.0,
            at_most=True),
        Row("clock-aware lower_bound_s for n=10000 on a square, ms", "ms",
            lower_bound_ms(10000, body="square"), target=1000.0, at_most=True),
        Row(f"Core memory B={CORE_B} N={CORE_N}, MB: arrays + step/observe peak", "MB",
            mem["held_mb"] + mem["peak_mb"], target=MEMORY_TARGET_MB, at_most=True),
        Row("  the same with all that Core()+reset() retain, MB", "MB",
            mem["retained_mb"] + mem["peak_mb"], target=MEMORY_TARGET_MB, at_most=True),
    ]
    print()
    print_table(rows)
    print(
        f"memory detail: arrays held {mem['held_mb']:.1f} MB; Core()+reset() retain {mem['retained_mb']:.1f} MB; "
        f"peak during {mem['steps']:.0f} x (step + observe) {mem['peak_mb']:.1f} MB"
    )
    print("absolute medians over rounds (orientation only: the ratios are the result):")
    for w in workloads:
        rate = f"{si(statistics.median(w.rates)).rstrip()} {w.unit}"
        print(f"  {w.name:42s} {rate:22s} ({w.steps} steps per round)")

    if args.profile:
        profile(pz, max(pz.steps, 2000))
        profile(core, max(core.steps, 50))
        profile(core_obs, max(core_obs.steps, 50))

    failed = [r.measurement for r in rows if r.passed is False]
    if args.readme:
        from swarm_env.io import replace_marked_block

        head = "| measurement | ours | theirs | ratio (min-max) | target | result |\n|---|---|---|---|---|---|\n"
        body = "".join("| " + " | ".join(r.cells()) + " |\n" for r in rows)
        cmd = "python benchmarks/bench_core.py" + (" --quick" if args.quick else "") + f" --readme {args.readme}"
        note = f"Measured by `{cmd}` on {started:%Y-%m-%d} ({rounds} alternating rounds, one thread; medians):\n\n"
        replace_marked_block(args.readme, "bench", note + head + body)
    if args.json:
        from swarm_env.io import atomic_write_json

        atomic_write_json(args.json, {
            "command": " ".join(["python", *sys.argv]),
            "started_utc": started.isoformat(timespec="seconds"),
            "quick": args.quick,
            "rounds": rounds,
            "chunk_s": chunk_s,
            "machine": {"platform": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count()},
            "versions": versions(),
            "rows": [r.to_json() for r in rows],
            "memory_mb": mem,
            "workloads": {w.name: {"unit": w.unit, "steps_per_round": w.steps, "rates": w.rates}
                          for w in workloads},
            "all_pass": not failed,
        })
        print(f"wrote {args.json}")
    if failed:
        print(f"FAILED targets: {'; '.join(failed)}")
    return 1 if failed and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
