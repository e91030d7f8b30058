"""Ctrl-C at any moment of the command, from its first instruction on: one line on stderr, exit code 130, no
traceback, for both ``swarm-env`` and ``python -m swarm_env``.

The command's first instruction comes after the interpreter's own start-up (``site`` and its ``.pth`` files, a tenth
of a second or more), where no code of the command can run. Each trial starts the command with SIGINT held by the
signal mask (as a shell's job control may hold it), so a SIGINT sent during that start-up waits for the command,
which releases it as soon as its handler is in place: every moment from the first instruction on is covered.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signal masks")

SHELL_130 = (130, -signal.SIGINT)
"""What a shell reports as status 130: an exit with code 130, or an end by SIGINT itself (128 + 2). A signal that
lands while the interpreter ends the process is the second; either way the user sees one line and $? = 130."""
TRIALS = 20
AT_ONCE = 4
LONG_RUN = ["eval", "--policy", "alg2", "--scenario", "large", "--episodes", "64", "--episode-seconds", "3000",
            "--quiet"]


def _hold_sigint() -> None:  # in the child, before exec: SIGINT stays pending until the command releases it
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def _commands() -> list[list[str]]:
    script = shutil.which("swarm-env", path=str(Path(sys.executable).parent))
    cmds = [[sys.executable, "-m", "swarm_env"]]
    if script is not None:
        cmds.append([script])
    return cmds


def _trial(cmd: list[str], delay_s: float, out: Path, extra: tuple[str, ...] = ()) -> subprocess.Popen:
    proc = subprocess.Popen([*cmd, *LONG_RUN, *extra, "--json", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONWARNINGS": "ignore"},
                            preexec_fn=_hold_sigint)
    proc.delay_s = delay_s  # type: ignore[attr-defined]
    return proc


def _run_trials(tmp_path: Path, trials: int, window_s: float, at_once: int, extra: tuple[str, ...] = ()) -> None:
    rng = random.Random(0)
    cmds = _commands()
    plan = [(cmds[i % len(cmds)], rng.uniform(0.0, window_s)) for i in range(trials)]
    results = []
    for start in range(0, trials, at_once):
        batch = plan[start : start + at_once]
        t0 = time.monotonic()
        procs = [_trial(cmd, delay, tmp_path / f"out{start + i}.json", extra) for i, (cmd, delay) in enumerate(batch)]
        for proc in sorted(procs, key=lambda p: p.delay_s):
            time.sleep(max(0.0, t0 + proc.delay_s - time.monotonic()))
            proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 60  # a generous bound: the command ends within a second of the signal
        for proc in procs:
            try:
                _, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:  # the signal was never acted on
                proc.kill()
                _, err = proc.communicate()
                err += "\n(still running 60 s after SIGINT)"
            results.append((proc.args[0], proc.delay_s, proc.returncode, err))
    bad = [(cmd, f"{d:.2f} s", code, err[-600:]) for cmd, d, code, err in results
           if code not in SHELL_130 or "Traceback" in err or err.strip().splitlines() != [
               "swarm-env: error: interrupted; the previous output files were left as they were"]]
    assert not bad, bad
    assert not list(tmp_path.iterdir())  # nothing written, no temporary file left


def test_ctrl_c_at_random_moments_of_the_first_two_seconds_is_one_line_and_exit_130(tmp_path):
    _run_trials(tmp_path, TRIALS, 2.0, AT_ONCE)


def test_ctrl_c_while_two_workers_start_is_one_line_and_exit_130(tmp_path):
    """The pool's workers start a few seconds in; a SIGINT that another thread of the command takes while they
    start (the signal mask that holds it is per thread) must still wait until every worker is known, or a
    half-started one outlives the command and prints a traceback (3 of 8 trials did)."""
    _run_trials(tmp_path, 6, 5.0, 2, ("--workers", "2", "--episode-seconds", "600"))


RACE = r"""
import threading, warnings
warnings.simplefilter("ignore")
import tqdm.auto
from swarm_env.evaluation.harness import plan_tasks, run_tasks
from swarm_env.evaluation.scenarios import get_scenario


class Interrupted:  # the progress bar: Ctrl-C lands as the first batch comes back
    def __init__(self, *args, **kwargs):
        pass

    def update(self, *args):
        raise KeyboardInterrupt

    def close(self):
        pass


if __name__ == "__main__":
    tqdm.auto.tqdm = Interrupted
    tasks = plan_tasks("midpoint", get_scenario("churn"), episodes=4, workers=2, overrides={"episode_s": 2.0})
    left = []
    for _ in range(3):
        try:
            run_tasks(tasks, workers=2)
        except KeyboardInterrupt:
            left += [t.name for t in threading.enumerate() if type(t).__name__ == "_ExecutorManagerThread"]
    print("left:", left)
"""


def test_an_interrupted_pool_leaves_no_thread_of_its_own_for_the_interpreter_exit(tmp_path):
    """Python 3.11's interpreter exit wakes each process pool's thread without the pool's lock; a wake-up that races
    the thread closing its pipe prints an EBADF traceback after the command's one line (1 of ~100 trials of the test
    above). So the interrupted run joins that thread before it lets the KeyboardInterrupt go: none is left."""
    script = tmp_path / "race.py"
    script.write_text(RACE)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "left: []", done.stdout


IN_A_COMPILE = r"""
import signal, sys, time, warnings
warnings.simplefilter("ignore")
import numba
from llvmlite.binding import executionengine
from swarm_env import _interrupt

seen = []
looked_up = executionengine.ExecutionEngine._find_module_ptr


def looked_up_after_ctrl_c(self, ptr):  # runs inside the compiler's ctypes callback: Ctrl-C lands there
    if not seen:
        seen.append(True)
        signal.raise_signal(signal.SIGINT)
    return looked_up(self, ptr)


executionengine.ExecutionEngine._find_module_ptr = looked_up_after_ctrl_c
_interrupt.restore_python_interrupt()
kernel = numba.njit(lambda x: x + 1)
start = time.monotonic()
try:
    kernel(1)
    time.sleep(60)  # what Ctrl-C ends: not a wait for anything
    print("ran on")
except KeyboardInterrupt:
    print("interrupted", seen, kernel(1), "within 30 s:", time.monotonic() - start < 30)
"""


def test_ctrl_c_inside_the_compilers_callback_is_raised_once_the_compile_returns(tmp_path):
    """Numba compiles through a ctypes callback, where a KeyboardInterrupt is printed as "Exception ignored" and
    dropped: the command ran on after Ctrl-C (1 of 20 trials of the test above, on a cold numba cache). The command's
    handler holds the interrupt until the compile has returned, raises it then even in a sleep, and the kernel it
    built works."""
    script = tmp_path / "compile.py"
    script.write_text(IN_A_COMPILE)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")})
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines() == ["interrupted [True] 2 within 30 s: True"], (done.stdout,
                                                                                             done.stderr[-2000:])
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr, done.stderr[-2000:]
