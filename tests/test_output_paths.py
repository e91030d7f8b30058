"""Output paths: only regular files and new paths are written; a device, a FIFO, a symbolic link or a folder is
refused before the run with one line and left as it was; standard output is written through and ``/dev/null``
takes the output without being replaced.

The command-line cases run as root (as CI and containers do) inside a private mount namespace whose ``/dev`` is a
folder of this test's own device nodes (``/dev/null`` and ``/dev/full`` made with mknod), so a regression replaces
the test's nodes, never the machine's.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import textwrap

import pytest

from swarm_env.io import (
    atomic_folder,
    atomic_write_text,
    check_replaceable_folder,
    check_writable_file,
    output_kind,
    replace_marked_block,
)

EVAL = ["eval", "--policy", "hold", "--scenario", "paper-n10", "--episodes", "1", "--episode-seconds", "1", "--quiet"]


def test_every_kind_of_path_is_classified_and_only_files_and_new_paths_are_written(tmp_path):
    (tmp_path / "f").write_text("old")
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "link").symlink_to(tmp_path / "f")
    (tmp_path / "dir").mkdir()
    assert output_kind(tmp_path / "f") == "file" and output_kind(tmp_path / "new" / "deeper" / "x") == "new"
    assert output_kind("/dev/stdout") == "stream" and output_kind("/dev/null") == "discard"
    for bad, why in (("fifo", "FIFO"), ("link", "symbolic link"), ("dir", "folder")):
        with pytest.raises(ValueError, match=why):
            check_writable_file(tmp_path / bad)
        with pytest.raises(ValueError, match=why):
            atomic_write_text(tmp_path / bad, "new")
    with pytest.raises(ValueError, match="(?i)not a (folder|directory)"):
        check_writable_file(tmp_path / "f" / "under")
    for empty in ("", " "):
        with pytest.raises(ValueError, match="file name"):
            output_kind(empty)
    assert stat.S_ISFIFO(os.lstat(tmp_path / "fifo").st_mode) and (tmp_path / "link").is_symlink()
    assert (tmp_path / "f").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == [
        "dir", "f", "fifo", "link"]  # no temporary file left


def test_paths_are_resolved_as_the_kernel_resolves_them_symlinks_before_dotdot(tmp_path, monkeypatch):
    """``w/lnk -> ../d/sub``: the kernel reads ``lnk/../x`` as ``d/x``. A check that normalises the text first
    (``lnk/..`` -> ``.``) looks at ``w/x``, finds nothing, and the write then replaces whatever ``d/x`` is."""
    d, w = tmp_path / "d", tmp_path / "w"
    (d / "sub").mkdir(parents=True)
    w.mkdir()
    (w / "lnk").symlink_to("../d/sub")
    os.mkfifo(d / "fifo")
    (d / "link").symlink_to("/etc/hostname")
    (d / "folder").mkdir()
    (d / "f").write_text("old")
    monkeypatch.chdir(w)
    for name, why in (("fifo", "FIFO"), ("link", "symbolic link"), ("folder", "folder")):
        for call in (output_kind, check_writable_file, lambda p: atomic_write_text(p, "new")):
            with pytest.raises(ValueError, match=why):
                call(f"lnk/../{name}")
    for name in ("lnk/..", "lnk/../", "new/", "."):
        with pytest.raises(ValueError, match="folder"):
            check_writable_file(name)
    assert output_kind("lnk/../f") == "file" and output_kind("lnk/../g") == "new"
    atomic_write_text("lnk/../f", "new")  # the kernel's d/f, not w/f
    atomic_write_text("lnk/../made/deeper/g", "g")
    assert (d / "f").read_text() == "new" and (d / "made" / "deeper" / "g").read_text() == "g"
    assert sorted(os.listdir(w)) == ["lnk"] and stat.S_ISFIFO(os.lstat(d / "fifo").st_mode)
    assert (d / "link").is_symlink() and sorted(os.listdir(d)) == ["f", "fifo", "folder", "link", "made", "sub"]
    if os.geteuid() == 0:
        os.mknod(d / "node", 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        with pytest.raises(ValueError, match="character device"):
            atomic_write_text("lnk/../node", "new")
        assert stat.S_ISCHR(os.lstat(d / "node").st_mode)
    # a board folder through the link lands where the kernel puts it, too
    with atomic_folder("lnk/../board") as tmp:
        (tmp / "x.md").write_text("x")
    assert (d / "board" / "x.md").read_text() == "x" and sorted(os.listdir(w)) == ["lnk"]


def test_the_file_is_renamed_through_the_folder_it_was_checked_in(tmp_path, monkeypatch):
    """The destination's folder is opened once; a link swapped in for the path's folder after that changes
    nothing (the write goes to the folder that was checked, never through the new link)."""
    from swarm_env import io as sio

    (tmp_path / "a").mkdir()
    (tmp_path / "elsewhere").mkdir()
    real = sio._node_kind
    swapped = []

    def swap_then_check(folder, name, what, text):
        if not swapped:
            os.rename(tmp_path / "a", tmp_path / "a_moved")
            (tmp_path / "a").symlink_to(tmp_path / "elsewhere")
            swapped.append(1)
        return real(folder, name, what, text)

    monkeypatch.setattr(sio, "_node_kind", swap_then_check)
    atomic_write_text(tmp_path / "a" / "out.json", "x")
    assert (tmp_path / "a_moved" / "out.json").read_text() == "x" and os.listdir(tmp_path / "elsewhere") == []


def test_checking_a_new_path_creates_no_folder_and_a_failed_write_removes_the_ones_it_made(tmp_path, monkeypatch):
    check_writable_file(tmp_path / "a" / "b" / "out.json")
    check_replaceable_folder(tmp_path / "c" / "board", lambda name: True)
    assert list(tmp_path.iterdir()) == []
    atomic_write_text(tmp_path / "a" / "b" / "out.json", "x")
    assert (tmp_path / "a" / "b" / "out.json").read_text() == "x"

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(OSError):
        atomic_write_text(tmp_path / "d" / "e" / "out.json", "x")
    with pytest.raises(RuntimeError), atomic_folder(tmp_path / "f" / "g" / "board"):
        raise RuntimeError("the run failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]


def test_a_symbolic_link_is_not_a_leaderboard_folder(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "board").symlink_to(tmp_path / "real")
    with pytest.raises(ValueError, match="symbolic link"):
        check_replaceable_folder(tmp_path / "board", lambda name: True)
    assert (tmp_path / "board").is_symlink()


def test_a_readme_that_is_not_a_regular_file_is_refused_without_reading_it(tmp_path):
    os.mkfifo(tmp_path / "fifo")  # reading a FIFO with no writer blocks for ever
    with pytest.raises(ValueError, match="FIFO"):
        replace_marked_block(tmp_path / "fifo", "leaderboard", "x")
    big = tmp_path / "big.md"
    with open(big, "wb") as f:
        f.truncate(17 << 20)
    with pytest.raises(ValueError, match="bytes"):
        replace_marked_block(big, "leaderboard", "x")
    ok = tmp_path / "README.md"
    ok.write_text("a\n<!-- leaderboard:start -->\nold\n<!-- leaderboard:end -->\nb\n")
    assert replace_marked_block(ok, "leaderboard", "new")
    assert ok.read_text() == "a\n<!-- leaderboard:start -->\nnew\n<!-- leaderboard:end -->\nb\n"


CASES = textwrap.dedent(
    """
    import contextlib, io, json, os, stat, sys, time
    from swarm_env.cli import main
    T = sys.argv[1]
    EVAL = json.loads(sys.argv[2])
    out = {}
    def run(name, argv):
        err = io.StringIO()
        t = time.process_time()
        with contextlib.redirect_stderr(err):
            code = main(argv)
        out[name] = {"code": code, "stderr": err.getvalue(), "seconds": time.process_time() - t}
    run("full", [*EVAL, "--json", "/dev/full"])
    run("null", [*EVAL, "--json", "/dev/null"])
    run("fifo", [*EVAL, "--json", f"{T}/fifo"])
    run("link", [*EVAL, "--json", f"{T}/link"])
    run("out_fifo", [*EVAL, "--out", f"{T}/fifo"])
    run("out_device", [*EVAL, "--out", "/dev/full"])
    run("render_fifo", ["render", "--policy", "hold", "--scenario", "paper-n10", "--out", f"{T}/fifo.png",
                        "--seconds", "1"])
    run("render_device", ["render", "--policy", "hold", "--scenario", "paper-n10", "--out", "/dev/full",
                          "--seconds", "1"])
    for name, readme in (("readme_fifo", f"{T}/fifo"), ("readme_device", "/dev/full"), ("readme_zero", "/dev/zero")):
        run(name, ["leaderboard", "--policies", "hold", "--episodes", "1", "--quiet", "--out", f"{T}/lb",
                   "--readme", readme])
    run("lb_link", ["leaderboard", "--policies", "hold", "--episodes", "1", "--quiet", "--out", f"{T}/lblink"])
    run("lb_device", ["leaderboard", "--policies", "hold", "--episodes", "1", "--quiet", "--out", "/dev/null"])
    # lnk -> sub: the kernel reads lnk/../x as T/x (the folder above the link's target), text normalisation as x
    # beside the link (in T/w, where nothing exists)
    os.chdir(f"{T}/w")
    for name in ("fifo", "link", "null_node", "real"):
        run(f"dotdot_{name}", [*EVAL, "--json", f"lnk/../{name}"])
    run("dotdot_render", ["render", "--policy", "hold", "--scenario", "paper-n10", "--out", "lnk/../fifo.png",
                          "--seconds", "1"])
    run("dotdot_out", [*EVAL, "--out", "lnk/../fifo"])
    run("trailing_slash", [*EVAL, "--json", f"{T}/new/"])
    sys.stdout.flush()
    print("@@" + json.dumps(out))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0 or shutil.which("unshare") is None,
                    reason="makes device nodes: needs root and unshare(1) on Linux")
def test_as_root_the_cli_never_replaces_a_device_fifo_or_link(tmp_path):
    dev = tmp_path / "dev"
    dev.mkdir()
    os.mknod(dev / "null", 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    os.mknod(dev / "full", 0o666 | stat.S_IFCHR, os.makedev(1, 7))
    os.mknod(dev / "zero", 0o666 | stat.S_IFCHR, os.makedev(1, 5))
    (dev / "stdout").symlink_to("/proc/self/fd/1")
    os.mkfifo(tmp_path / "fifo")
    os.mkfifo(tmp_path / "fifo.png")
    (tmp_path / "target.json").write_text("old")
    (tmp_path / "link").symlink_to(tmp_path / "target.json")
    (tmp_path / "real").mkdir()
    (tmp_path / "lblink").symlink_to(tmp_path / "real")
    os.mknod(tmp_path / "null_node", 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    (tmp_path / "sub").mkdir()
    (tmp_path / "w").mkdir()
    (tmp_path / "w" / "lnk").symlink_to("../sub")
    script = tmp_path / "cases.py"
    script.write_text(CASES)
    done = subprocess.run(
        ["unshare", "-m", "sh", "-c", f'mount --make-rprivate / && mount --bind {dev} /dev && exec "$@"', "sh",
         sys.executable, str(script), str(tmp_path), json.dumps(EVAL)],
        capture_output=True, text=True, timeout=600, env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    assert "@@" in done.stdout, done.stderr[-3000:]
    res = json.loads(done.stdout.rsplit("@@", 1)[1])
    assert res["null"]["code"] == 0, res["null"]
    for name, r in res.items():
        if name == "null":
            continue
        lines = r["stderr"].strip().splitlines()
        assert r["code"] == 2 and len(lines) == 1 and lines[0].startswith("swarm-env: error:"), (name, r)
        assert r["seconds"] < 30, (name, r)  # refused up front, not after the run (or a hang on a FIFO)
    for node in ("null", "full", "zero"):
        assert stat.S_ISCHR(os.lstat(dev / node).st_mode), f"{node} was replaced"
    assert stat.S_ISFIFO(os.lstat(tmp_path / "fifo").st_mode) and stat.S_ISFIFO(os.lstat(tmp_path / "fifo.png").st_mode)
    assert (tmp_path / "link").is_symlink() and (tmp_path / "target.json").read_text() == "old"
    assert (tmp_path / "lblink").is_symlink() and list((tmp_path / "real").iterdir()) == []
    assert stat.S_ISCHR(os.lstat(tmp_path / "null_node").st_mode) and not (tmp_path / "new").exists()
    assert sorted(os.listdir(tmp_path / "w")) == ["lnk"] and os.listdir(tmp_path / "sub") == []
    assert not (tmp_path / "lb").exists()  # refused before the run: no folder made for it
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_json_to_stdout_is_written_through_and_an_empty_name_is_refused(tmp_path):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    done = subprocess.run([sys.executable, "-m", "swarm_env", *EVAL, "--json", "/dev/stdout"], capture_output=True,
                          text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    summary_line, body = done.stdout.split("\n", 1)
    assert summary_line.startswith("hold on paper-n10") and json.loads(body)["summary"][0]["episodes"] == 1
    done = subprocess.run([sys.executable, "-m", "swarm_env", *EVAL, "--json", ""], capture_output=True, text=True,
                          timeout=300, env=env)
    assert done.returncode == 2 and done.stdout == "" and len(done.stderr.strip().splitlines()) == 1, done.stderr


README_KILL = textwrap.dedent(
    """
    import os, signal, sys
    from swarm_env import io as sio
    from swarm_env.evaluation import suites
    out, readme, policy, kill = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4] == "1"
    real = sio.atomic_write_text
    def write(path, text):
        if kill and os.path.basename(str(path)) == os.path.basename(readme):  # the board is in place: die now
            os.kill(os.getpid(), signal.SIGKILL)
        return real(path, text)
    sio.atomic_write_text = write
    suites.run_leaderboard("quick", out, policies=[policy], readme=readme, progress=False, episodes=1)
    """
)


def test_a_kill_between_the_board_and_the_readme_is_completed_by_the_next_run(tmp_path):
    """The README's table belongs to the board's set: staged before the swap, renamed in after it; a SIGKILL in
    between leaves the staged text, and the next run puts it in before anything else (so README and board agree
    again without the killed run's results being lost)."""
    out, readme = tmp_path / "lb", tmp_path / "README.md"
    readme.write_text("intro\n<!-- leaderboard:start -->\nnothing yet\n<!-- leaderboard:end -->\nend\n")
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}

    def run(policy: str, kill: bool) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-c", README_KILL, str(out), str(readme), policy, "1" if kill else "0"],
                              capture_output=True, text=True, timeout=600, env=env)

    assert run("hold", False).returncode == 0
    assert "| hold" in readme.read_text() or "hold" in readme.read_text()
    done = run("midpoint", True)
    assert done.returncode == -9, done.stderr[-2000:]
    board = json.loads((out / "leaderboard.json").read_text())
    assert [r["policy"] for r in board["rows"]] == ["midpoint"]  # the new board is in place
    staged = tmp_path / ".README.md.staged.json"
    assert staged.is_file() and "midpoint" in json.loads(staged.read_text())["text"]
    from swarm_env.evaluation.suites import board_stamp
    from swarm_env.io import finish_staged

    # what the next run does first (here without running anything else): the README gets the board's table
    assert finish_staged(readme, board_stamp(out))
    text = readme.read_text()
    assert "midpoint" in text and text.startswith("intro\n") and text.endswith("end\n") and not staged.exists()
    # a staged text whose board never made it in is dropped, not applied
    from swarm_env.io import stage_text

    stage_text(readme, "stale", "another board")
    assert not finish_staged(readme, board_stamp(out)) and readme.read_text() == text and not staged.exists()
