"""Failures during a run: a full disk, an unwritable path, a dead worker, a killed parent, SIGKILL at any moment.

Every case runs the real ``swarm-env`` command in a child process. The promise (docs/guarantees.md): bad output
paths are refused with exit 2 before the run; a failure during the run exits 1; either way the error is one line,
the previous output is intact and no temporary file is left behind. Workers die with the process that started
them. A SIGKILL at any moment leaves the complete old output or the complete new one.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

CLI = [sys.executable, "-m", "swarm_env"]
EVAL = ["eval", "--policy", "alg2", "--scenario", "paper-n10", "--episodes", "2", "--quiet"]
LEADERBOARD = ["leaderboard", "--episodes", "1", "--quiet"]
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}


def run(args: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, env=ENV)


def one_line_error(done: subprocess.CompletedProcess, code: int) -> str:
    assert done.returncode == code, (done.returncode, done.stderr[-2000:])
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarm-env: error: "), done.stderr[-2000:]
    return lines[0]


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") or p.name.endswith(".tmp"))


# ------------------------------------------------------------------ bad output paths, before the run
def test_an_unwritable_json_path_is_refused_before_the_run(tmp_path):
    (tmp_path / "a_file").write_text("x")
    t = time.perf_counter()
    done = run([*EVAL, "--json", str(tmp_path / "a_file" / "out.json")])
    line = one_line_error(done, 2)
    assert "a_file" in line and done.stdout == ""  # nothing ran: no summary line was printed
    done = run([*EVAL, "--json", str(tmp_path)])
    assert "is a folder" in one_line_error(done, 2)
    assert time.perf_counter() - t < 120


def test_the_leaderboard_refuses_a_folder_it_would_wipe(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    done = run([*LEADERBOARD, "--policies", "midpoint", "--out", str(tmp_path)])
    assert "notes.txt" in one_line_error(done, 2)
    assert (tmp_path / "notes.txt").read_text() == "mine" and done.stdout == ""


# ------------------------------------------------------------------ a full disk and a read-only folder
def _in_tmpfs(script: str, tmp_path: Path) -> subprocess.CompletedProcess:
    """Run a shell script with $D a fresh 1 MiB tmpfs (a private mount namespace; skipped where that is denied)."""
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1)")
    d = tmp_path / "disk"
    d.mkdir()
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=1m tmpfs {d}"],
                           capture_output=True)
    if probe.returncode != 0:
        pytest.skip("cannot mount a tmpfs in a user namespace here")
    cli = " ".join(CLI)
    full = f"set -u; D={d}; mount -t tmpfs -o size=1m tmpfs $D; CLI='{cli}'\n{script}"
    return subprocess.run(["unshare", "-rm", "sh", "-c", full], capture_output=True, text=True, timeout=300, env=ENV)


FILL = "dd if=/dev/zero of=$D/fill bs=4096 2>/dev/null; true\n"


def _failed_with_one_line(done: subprocess.CompletedProcess, tmp_path: Path) -> str:
    """Assert that the command in the full tmpfs exited 1 with one line on stderr, the disk being full; its stdout."""
    out = done.stdout
    assert "rc=1" in out, out + done.stderr
    err = (tmp_path / "err").read_text().strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0], err
    return out


def test_a_full_disk_ends_eval_with_one_line_old_file_intact_no_temp_file(tmp_path):
    done = _in_tmpfs(
        "echo '{\"old\": 1}' > $D/out.json\n" + FILL
        + f"$CLI {' '.join(EVAL)} --json $D/out.json 2>$D/../err; echo rc=$?\n"
        "cat $D/out.json; ls -A $D; cat $D/../err\n",
        tmp_path,
    )
    out = _failed_with_one_line(done, tmp_path)
    assert '{"old": 1}' in out and "fill\nout.json\n" in out  # the old file, and nothing else was left


def test_a_full_disk_ends_the_leaderboard_with_the_old_folder_intact(tmp_path):
    done = _in_tmpfs(
        "mkdir $D/lb; echo old > $D/lb/LEADERBOARD.md; echo '{}' > $D/lb/leaderboard.json\n" + FILL
        + f"$CLI {' '.join(LEADERBOARD)} --policies midpoint --out $D/lb 2>$D/../err; echo rc=$?\n"
        "cat $D/lb/LEADERBOARD.md; ls -A $D $D/lb\n",
        tmp_path,
    )
    out = _failed_with_one_line(done, tmp_path)
    assert "old\n" in out and "fill\nlb\n" in out and "LEADERBOARD.md\nleaderboard.json" in out, out


def test_a_read_only_folder_is_refused_before_the_run(tmp_path):
    done = _in_tmpfs(
        "echo old > $D/out.json; mount -o remount,ro $D\n"
        f"$CLI {' '.join(EVAL)} --json $D/out.json 2>$D/../err; echo rc=$?; cat $D/out.json\n",
        tmp_path,
    )
    assert "rc=2\nold\n" in done.stdout, done.stdout + done.stderr
    err = (tmp_path / "err").read_text().strip().splitlines()
    assert len(err) == 1 and "Read-only file system" in err[0], err


# ------------------------------------------------------------------ dead workers, dead parents
def _descendants(pid: int) -> list[int]:
    """Every live process below ``pid`` (from /proc)."""
    parent = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(stat.parent.name)] = int(fields[1])
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        frontier += kids
    return out


def _start_with_workers(args: list[str]) -> tuple[subprocess.Popen, list[int]]:
    """Start the command and wait until its pool's two workers run (children of the fork server)."""
    proc = subprocess.Popen([*CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    deadline = time.monotonic() + 600  # generous: a loaded machine starts workers slowly
    while time.monotonic() < deadline:
        kids = _descendants(proc.pid)
        workers = [k for k in kids if k not in _children(proc.pid)]
        # an event, not a pause: both workers have spent CPU time (a batch runs), however slow the machine
        if len(workers) >= 2 and all(_cpu_ticks(w) >= 10 for w in workers):
            return proc, workers
        if proc.poll() is not None:
            pytest.fail(f"the run ended before its workers were seen: {proc.stderr.read()[-2000:]}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no two running worker processes within 600 s")


def _cpu_ticks(pid: int) -> int:
    """User + system CPU time of process ``pid`` so far, in clock ticks (0 when it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0
    return int(fields[11]) + int(fields[12])


def _children(pid: int) -> list[int]:
    return [c for c in _descendants(pid) if _ppid(c) == pid]


def _ppid(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except OSError:
        return -1


LONG_EVAL = ["eval", "--policy", "alg2", "--scenario", "large", "--episodes", "16", "--workers", "2", "--quiet"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_dead_worker_ends_eval_with_exit_1_and_the_old_file_intact(tmp_path):
    out = tmp_path / "out.json"
    out.write_text('{"old": 1}')
    proc, workers = _start_with_workers([*LONG_EVAL, "--json", str(out)])
    os.kill(workers[0], signal.SIGKILL)
    _, stderr = proc.communicate(timeout=300)
    lines = stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1 and "worker process died" in lines[0], stderr[-2000:]
    assert out.read_text() == '{"old": 1}' and leftovers(tmp_path) == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_die_with_their_parent(tmp_path):
    proc, _ = _start_with_workers([*LONG_EVAL, "--json", str(tmp_path / "out.json")])
    below = _descendants(proc.pid)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and any(_ppid(p) != -1 for p in below):
        time.sleep(0.1)
    alive = [p for p in below if _ppid(p) != -1]
    for p in alive:
        os.kill(p, signal.SIGKILL)
    assert alive == [], "processes outlived the killed parent"
    assert not (tmp_path / "out.json").exists() and leftovers(tmp_path) == []


# ------------------------------------------------------------------ SIGKILL at any moment
def _kill_at_random_moments(versions: list[list[str]], kills: int, read, seed: int) -> int:
    """Two commands writing different outputs to the same place. Each is run to completion once (its output
    recorded, its duration timed); then, ``kills`` times, the command whose output is not there now starts and gets
    SIGKILL at a random moment within 1.5 times the longer run (or finishes first). After each, ``read()`` must
    return the output that was there before or the new one, complete. Returns how many runs got to the new one."""
    outputs, durations = [], []
    for args in versions:
        t = time.perf_counter()
        done = run(args)
        assert done.returncode == 0, done.stderr[-2000:]
        durations.append(time.perf_counter() - t)
        outputs.append(read())
    assert outputs[0] != outputs[1]
    rng = np.random.default_rng(seed)
    replaced = 0
    for k in range(kills):
        current = read()
        assert current in outputs
        target = 1 - outputs.index(current)
        proc = subprocess.Popen([*CLI, *versions[target]], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env=ENV)
        try:
            proc.wait(timeout=rng.uniform(0.0, 1.5 * max(durations)))
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        after = read()
        assert after in (current, outputs[target]), f"kill {k}: the output is neither the old nor the new one"
        replaced += after == outputs[target]
    return replaced


@pytest.mark.expensive
def test_sigkill_of_eval_at_50_moments_leaves_the_old_or_the_new_json(tmp_path):
    out = tmp_path / "out.json"

    def read():
        data = json.loads(out.read_text())  # complete, parseable
        data.pop("provenance")  # names the git commit, which may move while the test runs
        return json.dumps(data, sort_keys=True)

    versions = [[*EVAL, "--seed", str(s), "--json", str(out)] for s in (1, 2)]
    replaced = _kill_at_random_moments(versions, 50, read, seed=1)
    assert 0 < replaced < 50  # the kills landed both before and after the swap


@pytest.mark.expensive
def test_sigkill_of_the_leaderboard_at_50_moments_leaves_the_old_or_the_new_folder(tmp_path):
    out = tmp_path / "lb"

    def read():
        files = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
        board = json.loads(files["leaderboard.json"])  # complete, parseable
        board.pop("provenance")  # names the git commit, which may move while the test runs
        files["leaderboard.json"] = json.dumps(board, sort_keys=True).encode()
        return tuple(sorted(files.items()))

    versions = [[*LEADERBOARD, "--policies", p, "--out", str(out)] for p in ("midpoint", "alg2")]
    replaced = _kill_at_random_moments(versions, 50, read, seed=2)
    assert 0 < replaced < 50


# ------------------------------------------------------------------ the folder writer itself
def test_atomic_folder_swaps_the_set_keeps_nested_boards_and_cleans_up_on_error(tmp_path):
    from swarm_env.evaluation.board import is_other_board, is_output
    from swarm_env.io import atomic_folder, atomic_write_text

    out = tmp_path / "board"
    (out / "v1").mkdir(parents=True)
    (out / "v1" / "leaderboard.json").write_text("{}")
    (out / "LEADERBOARD.md").write_text("old")
    (out / "stale.png").write_text("old plot")  # not written again: it must not survive into the new set
    with atomic_folder(out, is_output, keep=is_other_board) as folder:
        atomic_write_text(folder / "LEADERBOARD.md", "new")
    assert sorted(p.name for p in out.iterdir()) == ["LEADERBOARD.md", "v1"]
    assert (out / "LEADERBOARD.md").read_text() == "new" and (out / "v1" / "leaderboard.json").read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["board"]  # no temporary folder left
    with pytest.raises(RuntimeError), atomic_folder(out, is_output, keep=is_other_board) as folder:
        atomic_write_text(folder / "LEADERBOARD.md", "newer")
        raise RuntimeError("the run failed")
    assert (out / "LEADERBOARD.md").read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["board"]
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="notes.txt"), atomic_folder(out, is_output, keep=is_other_board):
        pass
