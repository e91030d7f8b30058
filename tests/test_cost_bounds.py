"""Cost bounds instead of hangs: what is accepted resets and steps within a documented time, what costs more is
refused up front, with its estimate, in seconds.

The cases are the ones that hung or ran out of memory: the lower bound at very low speeds on polygons, a privileged
view of 100 000 robots, 10^20 episodes, an unreachable Ray cluster, every frame of a 600 s render kept, uncapped
workers; and bad command-line values (``--seconds inf``, ``--print-every inf``, ``--faults`` naming a kind twice,
``--policies ''``). Ctrl-C ends a run with one line and exit code 130, the previous output intact.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from swarm_env.cli import main
from swarm_env.config import EnvConfig
from swarm_env.core import Core, make_core
from swarm_env.evaluation import harness

RESET_BUDGET_S = 5.0  # docs/guarantees.md: an accepted config resets within this (n <= 1000)
# Budgets are CPU seconds of this process (time.process_time), not wall time: a busy machine slows the wall clock,
# not the work a refusal or a reset does, so the claims hold under any load.


@pytest.mark.parametrize("motion", ["euler", "integrated"])
@pytest.mark.parametrize("body", ["square", "random", "ngon", "triangle"])
@pytest.mark.parametrize("speed", [1e-4, 1e-6])
def test_the_bound_at_the_lowest_speeds_costs_no_more_than_at_normal_ones(body, speed, motion):
    warm = make_core(EnvConfig(body=body), batch_size=1)  # numba's compiled kernels loaded before the clock starts
    warm.reset(seed=[0])
    warm.step(warm.observe()[..., 0] * 0)
    cfg = EnvConfig(body=body, max_speed_mps=speed, n_robots=12, period_max_ticks=50, episode_s=1e6, tick_s=1.0,
                    path_motion=motion)
    core = make_core(cfg, batch_size=2)
    t = time.process_time()
    core.reset(seed=[0, 1])
    bound = core.monitor.lower_bound_s(core)
    core.step(core.observe()[..., 0] * 0)
    assert time.process_time() - t < RESET_BUDGET_S
    # still a useful bound: within a factor 2 of the continuous-time one (which ignores the clock), not 0
    free = core.monitor.lower_bound_clock_free_s(core)
    assert (bound >= 0.5 * free).all() and (free > 0).all()


def test_the_clipped_rollout_keeps_the_exact_bound_where_it_reaches():
    from swarm_env import lower_bound

    cfg = EnvConfig(body="triangle", n_robots=10, path_motion="euler")  # the motion whose bound is rolled out
    a = make_core(cfg, batch_size=4)
    a.reset(seed=[0, 1, 2, 3])
    exact = a.monitor.lower_bound_s(a).copy()
    old = lower_bound.EULER_MAX_TICKS
    try:
        lower_bound.EULER_MAX_TICKS = 3  # far below the goal's tick: the top-speed extension takes over
        b = make_core(cfg, batch_size=4)
        b.reset(seed=[0, 1, 2, 3])
        loose = b.monitor.lower_bound_s(b)
    finally:
        lower_bound.EULER_MAX_TICKS = old
    assert (loose <= exact).all() and (loose > 0.5 * exact).all() and (loose < exact).any()


def test_observations_that_would_not_fit_are_refused_with_their_size():
    t = time.process_time()
    with pytest.raises(ValueError, match="MiB.*privileged_obs"):
        EnvConfig(n_robots=100_000, privileged_obs=True)
    with pytest.raises(ValueError, match="MiB"):
        EnvConfig(n_robots=1_000_000, k_hops=256)
    big = EnvConfig(n_robots=3000, privileged_obs=True, robot_radius_m=1e-4)  # 3000 x 6016 floats: accepted
    with pytest.raises(ValueError, match="batch"):
        Core(big, batch_size=8)
    with pytest.raises(ValueError, match="batch_size"):
        Core(EnvConfig(), batch_size=True)
    assert time.process_time() - t < 5


def test_privileged_batches_stay_small():
    cfg = EnvConfig(n_robots=4000, privileged_obs=True, robot_radius_m=1e-4)
    from swarm_env.evaluation.scenarios import get_scenario

    sc = get_scenario("paper-n10")
    tasks = harness.plan_tasks("alg1", sc, episodes=8, overrides={"n_robots": 4000, "robot_radius_m": 1e-4,
                                                                 "privileged_obs": True})
    per_batch = max(len(t.seeds) for t in tasks)
    assert per_batch * harness.obs_floats(cfg) <= harness.MAX_BATCH_OBS_FLOATS


MEMORY_CHILD = """
import json, sys
import numpy as np
from swarm_env.config import EnvConfig
from swarm_env.core import make_core
warm = make_core(EnvConfig(n_robots=4), batch_size=1)  # numba's kernels loaded (or compiled) before measuring
warm.reset(seed=[0])
warm.observe()
del warm
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
cfg = EnvConfig(**json.loads(sys.argv[1]))
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # the peak resident size starts again from here (a compilation's peak does not count)
before = status("VmRSS")
core = make_core(cfg, batch_size=1)
core.reset(seed=[0])
obs = core.observe()
core.step(np.zeros((1, cfg.n_slots), dtype=np.float32))
obs = core.observe()
print("@@" + json.dumps({"grown": status("VmHWM") - before}))
"""


def _edge(budget: int, **fixed) -> dict:
    """The config of ``fixed`` fields whose free field (episode_s for the history, n_robots otherwise) brings
    the memory estimate closest to ``budget`` from below."""
    from swarm_env.config import env_memory_bytes

    free = "episode_s" if "n_robots" in fixed else "n_robots"
    lo, hi = 1, 10**9
    while hi - lo > 1:
        mid = (lo + hi) // 2
        kw = {**fixed, free: mid * (1e-6 if free == "episode_s" else 1)}
        try:
            ok = env_memory_bytes(EnvConfig(**kw))["total"] <= budget
        except ValueError:
            ok = False
        lo, hi = (mid, hi) if ok else (lo, mid)
    return {**fixed, free: lo * (1e-6 if free == "episode_s" else 1)}


@pytest.mark.parametrize("heavy", ["history", "observations", "privileged"])
def test_an_accepted_config_costs_less_than_300_mb_per_environment(heavy):
    """The largest configs the memory bound accepts, each heavy in one part (a long history of ticks, wide
    observations, a privileged view), reset and step within 300 MB of one environment; one step further is
    refused with its estimate, at once."""
    from swarm_env.config import MAX_ENV_BYTES

    fixed = {"history": {"n_robots": 12, "tick_s": 1e-6},
             "observations": {"k_hops": 256, "robot_radius_m": 1e-6},
             "privileged": {"privileged_obs": True, "robot_radius_m": 1e-6}}[heavy]
    kw = _edge(MAX_ENV_BYTES, **fixed)
    done = subprocess.run([sys.executable, "-c", MEMORY_CHILD, json.dumps(kw)], capture_output=True, text=True,
                          timeout=600)
    assert "@@" in done.stdout, done.stderr[-2000:]
    grown_mb = json.loads(done.stdout.rsplit("@@", 1)[1])["grown"] / 1e6
    assert grown_mb < 300, (kw, grown_mb)
    free = "episode_s" if heavy == "history" else "n_robots"
    t = time.process_time()
    with pytest.raises(ValueError, match="one environment would need about .* MiB"):
        EnvConfig(**{**kw, free: kw[free] * 1.1 if heavy == "history" else int(kw[free] * 1.1) + 1})
    assert time.process_time() - t < 1


def test_a_config_of_a_billion_ticks_is_refused_before_anything_is_allocated():
    t = time.process_time()
    with pytest.raises(ValueError, match=r"1,000,000,000 ticks of history 954 MiB.*shorten episode_s"):
        EnvConfig(n_robots=12, tick_s=1e-6, episode_s=1000)
    assert time.process_time() - t < 1


def test_runs_that_cost_more_than_the_limit_are_refused_before_they_start():
    t = time.process_time()
    with pytest.raises(ValueError, match="episodes must be an integer in 1"):
        harness.evaluate("alg2", "paper-n10", episodes=10**20, progress=False)
    with pytest.raises(ValueError, match="robot-ticks.*hours"):
        harness.evaluate("alg2", "paper-n10", episodes=10**6, overrides={"n_robots": 1000, "robot_radius_m": 1e-4},
                         progress=False)
    with pytest.raises(ValueError, match="workers"):
        harness.evaluate("alg2", "paper-n10", workers=10**6, progress=False)
    with pytest.raises(ValueError, match="workers"):
        harness.run_tasks([], workers=harness.max_workers() + 1, progress=False)
    assert time.process_time() - t < 10


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again when the block ends: nothing listens there


def test_an_unreachable_ray_cluster_is_one_line_within_the_timeout(monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{_closed_port()}")
    t = time.perf_counter()
    code, err, _ = _cli(["eval", "--policy", "hold", "--scenario", "paper-n10", "--episodes", "1", "--quiet",
                         "--engine", "ray"])
    assert code == 2 and "RAY_ADDRESS" in err and len(err.strip().splitlines()) == 1, err
    assert time.perf_counter() - t < harness.RAY_CONNECT_TIMEOUT_S + 20
    for bad in ("nonsense", "ray://host-without-port", "127.0.0.1:notaport"):
        with pytest.raises(ValueError, match="RAY_ADDRESS"):
            harness._check_ray_address(bad)


def _cli(argv: list[str]) -> tuple[int, str, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as done:  # argparse's refusals: one line and exit 2 as well
            code = done.code
    return code, err.getvalue(), out.getvalue()


BAD = [
    ["render", "--policy", "hold", "--scenario", "paper-n10", "--out", "{tmp}/x.png", "--seconds", "inf"],
    ["render", "--policy", "hold", "--scenario", "paper-n10", "--out", "{tmp}/x.png", "--seconds", "-1"],
    ["render", "--policy", "hold", "--scenario", "paper-n10", "--out", "{tmp}/x.png", "--seconds", "nan"],
    ["render", "--policy", "hold", "--scenario", "paper-n10", "--out", "{tmp}/x.gif", "--episode-seconds", "600"],
    ["demo", "--print-every", "inf"],
    ["demo", "--print-every", "0"],
    ["demo", "--episode-seconds", "1e300"],
    ["eval", "--policy", "hold", "--scenario", "paper-n10", "--faults", "crash:0.1,crash:0.2"],
    ["eval", "--policy", "hold", "--scenario", "paper-n10", "--episodes", "99999999999999999999"],
    ["eval", "--policy", "hold", "--scenario", "paper-n10", "--workers", "100000"],
    ["eval", "--policy", "hold", "--scenario", "paper-n10", "--seed", "-1"],
    ["eval", "--policy", "hold", "--scenario", "paper-n10", "--theta", "inf"],
    ["eval", "--policy", "hold", "--scenario", "paper-n10", "--n-robots", "9" * 30],
    ["eval", "--policy", "hold", "--scenario", "paper-n10", "--json", ""],
    ["eval", "--policy", "alg1", "--scenario", "paper-n10", "--n-robots", "100000"],
    ["eval", "--policy", "hold", "--scenario", "paper-n3", "--episodes", "1", "--episode-seconds", "1e8"],
    ["eval", "--policy", "hold", "--scenario", "paper-n3", "--policy-kwargs", "{\"a\": " + "[" * 30000 + "]" * 30000
     + "}"],
    ["eval", "--policy", "window", "--scenario", "paper-n3", "--policy-kwargs", '{"gain": "1"}'],
    ["eval", "--policy", "window", "--scenario", "paper-n3", "--policy-kwargs", '{"window": 1e400}'],
    ["eval", "--policy", "ppo", "--scenario", "paper-n3", "--policy-kwargs", '{"threads": 0}'],
    ["eval", "--policy", "ppo", "--scenario", "paper-n3", "--policy-kwargs", '{"threads": "2"}'],
    ["eval", "--policy", "ppo", "--scenario", "paper-n3", "--policy-kwargs", '{"deterministic": "no"}'],
    ["render", "--policy", "tuned_precision", "--scenario", "paper-n3", "--out", "{tmp}/x.png", "--policy-kwargs",
     '{"tuned_suite": ["v2"]}'],
    ["leaderboard", "--policies", "", "--out", "{tmp}/lb"],
    ["leaderboard", "--policies", ",", "--out", "{tmp}/lb"],
    ["leaderboard", "--policies", "hold", "--episodes", "99999999999999999999", "--out", "{tmp}/lb"],
]


@pytest.mark.parametrize("argv", BAD, ids=[" ".join(a[:1] + a[-2:])[:60] for a in BAD])
def test_bad_command_line_values_are_one_line_and_exit_2_at_once(argv, tmp_path):
    t = time.process_time()
    code, err, out = _cli([a.replace("{tmp}", str(tmp_path)) for a in argv])
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("swarm-env") and "error:" in lines[0], (code, err)
    assert time.process_time() - t < 15 and list(tmp_path.iterdir()) == []


def test_a_png_of_a_long_episode_keeps_one_frame(tmp_path, monkeypatch):
    from swarm_env import render

    drawn = []
    real = render.Renderer.draw
    monkeypatch.setattr(render.Renderer, "draw", lambda self, b=0: drawn.append(1) or real(self, b))
    code, err, out = _cli(["render", "--policy", "hold", "--scenario", "paper-n10", "--episode-seconds", "600",
                           "--out", str(tmp_path / "x.png")])
    assert code == 0, err
    assert len(drawn) == 1 and (tmp_path / "x.png").stat().st_size > 0 and "600.0 s" in out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals")
@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_is_one_line_exit_130_and_the_old_output_intact(tmp_path, workers):
    import threading

    out = tmp_path / "out.json"
    out.write_text('{"old": 1}')
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.Popen([sys.executable, "-m", "swarm_env", "eval", "--policy", "alg2", "--scenario", "large",
                             "--episodes", "64", "--episode-seconds", "600", "--workers", workers, "--json",
                             str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    err: list[str] = []
    reader = threading.Thread(target=lambda: err.extend(iter(lambda: proc.stderr.read(1), "")), daemon=True)
    reader.start()
    # An event, not a time: the first batch is done, so every worker has started and runs a batch
    # (moments before that, at random, are tests/test_interrupt.py's). A generous deadline for a loaded machine.
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and not re.search(r" 1/\d", "".join(err)) and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "".join(err)[-2000:]
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=300)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("Ctrl-C did not end the run within 300 s")
    reader.join(timeout=10)
    text = "".join(err).replace("\r", "\n")
    lines = [ln for ln in text.splitlines() if ln.startswith("swarm-env:") or "Traceback" in ln]
    assert proc.returncode == 130 and len(lines) == 1 and "interrupted" in lines[0], text[-2000:]
    assert out.read_text() == '{"old": 1}' and sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
