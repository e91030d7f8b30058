"""Atomic result files: an interrupted run never leaves a corrupt or half-written file.

Each writer writes to a temporary file in the destination's folder, flushes it to disk, then renames it over the
destination with ``os.replace`` (atomic on POSIX and Windows). ``atomic_folder`` does the same for a set of files
that belong together (the leaderboard's Markdown, JSON and plots): they are written into a temporary sibling folder
that is then swapped with the destination in one step. ``check_writable_file`` / ``check_replaceable_folder``
validate an output path before a long run starts, so a bad path costs seconds, not the run.

An ``OSError`` while writing (a full disk, a read-only folder) removes the temporary file or folder and leaves the
previous output as it was.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import json
import math
import os
import shutil
import stat as _stat
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

STREAMS = {"/dev/stdout": 1, "/dev/stderr": 2, "/dev/fd/1": 1, "/dev/fd/2": 2, "/proc/self/fd/1": 1,
           "/proc/self/fd/2": 2}
"""Output paths that mean the process's own standard output or error: written through the open descriptor."""
DISCARD = "/dev/null"
"""The one device written to (by writing nothing): output asked for and thrown away."""
MAX_TEXT_BYTES = 16 << 20
"""Largest text file ``replace_marked_block`` reads (a README, not a device)."""


def output_kind(path: str | os.PathLike[str], what: str = "output") -> str:
    """What writing ``path`` would do: ``"new"`` (no such entry yet), ``"file"`` (a regular file, replaced
    atomically), ``"stream"`` (standard output or error, written through) or ``"discard"`` (``/dev/null``).

    Anything else is refused with a one-line ValueError: a folder, a symbolic link (replacing it would destroy the
    link; give the file it points to), a device, a FIFO or a socket (replacing one would destroy it, writing into
    one may block or harm the machine), an empty name, a path under something that is not a folder."""
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{what}: give a file name, got {text!r}")
    if "\x00" in text:
        raise ValueError(f"{what}: a file name cannot hold a NUL character")
    norm = os.path.normpath(os.path.abspath(text))
    if norm in STREAMS or text in STREAMS:
        return "stream"
    if norm == DISCARD:
        return "discard"
    try:
        st = os.lstat(norm)
    except FileNotFoundError:
        _existing_ancestor(Path(norm).parent, what, text)
        return "new"
    except OSError as err:
        raise ValueError(f"cannot write {what} {text!r}: {err.strerror or err}") from None
    mode = st.st_mode
    if _stat.S_ISREG(mode):
        return "file"
    if _stat.S_ISDIR(mode):
        raise ValueError(f"{what} {text!r} is a folder; give a file name")
    if _stat.S_ISLNK(mode):
        raise ValueError(f"{what} {text!r} is a symbolic link (to {os.readlink(norm)!r}); it would be replaced by a "
                         "file: give the path it points to")
    kind = ("a character device" if _stat.S_ISCHR(mode) else "a block device" if _stat.S_ISBLK(mode)
            else "a FIFO" if _stat.S_ISFIFO(mode) else "a socket" if _stat.S_ISSOCK(mode) else "not a regular file")
    raise ValueError(f"{what} {text!r} is {kind}, not a regular file; give a file name (/dev/stdout and /dev/null "
                     "are the devices written to)")


def _existing_ancestor(folder: Path, what: str, text: str) -> Path:
    """The nearest folder above a new path that exists (it must be a folder, not a file)."""
    d = folder
    while True:
        try:
            st = os.stat(d)
        except FileNotFoundError:
            if d.parent == d:
                raise ValueError(f"cannot write {what} {text!r}: no folder of its path exists") from None
            d = d.parent
            continue
        except OSError as err:
            raise ValueError(f"cannot write {what} {text!r}: {err.strerror or err}") from None
        if not _stat.S_ISDIR(st.st_mode):
            raise ValueError(f"cannot write {what} {text!r}: {str(d)!r} is not a folder")
        return d


def _make_folders(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; returns the ones created, deepest last."""
    missing = []
    d = folder
    while not d.exists():
        missing.append(d)
        if d.parent == d:
            break
        d = d.parent
    created = []
    try:
        for m in reversed(missing):
            os.mkdir(m)
            created.append(m)
    except FileExistsError:
        pass
    except BaseException:
        _remove_folders(created)
        raise
    return created


def _remove_folders(created: list[Path]) -> None:
    """Remove folders ``_make_folders`` created (deepest first), where they are still empty."""
    for d in reversed(created):
        try:
            os.rmdir(d)
        except OSError:
            break


def _write_stream(fd: int, data: bytes) -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (creating missing folders); returns the path.

    ``path`` must be a regular file or a new path (``output_kind``); standard output and error are written
    through, ``/dev/null`` takes nothing, anything else (a folder, a symbolic link, a device, a FIFO) raises
    ValueError and is left untouched. Folders created for the file are removed again when the write fails."""
    dest = Path(path)
    kind = output_kind(dest)
    if kind == "stream":
        _write_stream(STREAMS.get(os.path.normpath(os.path.abspath(dest)), STREAMS.get(str(dest), 1)), data)
        return dest
    if kind == "discard":
        return dest
    created = _make_folders(dest.parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    except BaseException:
        _remove_folders(created)
        raise
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes the file private; results are meant to be shared
        output_kind(dest)  # still a regular file or absent (not swapped for a device or a link meanwhile)
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        _remove_folders(created)
        raise
    return dest


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, indent: int = 1) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically: the one JSON writer of the project (results,
    checkpoint sidecars, run arguments, benchmark output). JSON has no NaN or infinity: they are written as null."""
    return atomic_write_text(path, json_text(obj, indent=indent))


def json_text(obj: Any, *, indent: int = 1) -> str:
    """The text ``atomic_write_json`` writes: indented JSON, NaN and infinity as null, a final newline."""
    return json.dumps(_finite_or_none(obj), indent=indent, allow_nan=False) + "\n"


def atomic_savefig(fig: Any, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Save a matplotlib figure as PNG to ``path`` atomically (keyword arguments go to ``savefig``)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", **kwargs)
    return atomic_write_bytes(path, buf.getvalue())


def _finite_or_none(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    return obj


def read_text_file(path: str | os.PathLike[str], what: str = "file") -> str | None:
    """The UTF-8 text of a regular file, or None when it does not exist; ValueError (one line) for anything that is
    not a regular file (a FIFO would block, a device would never end) or is larger than ``MAX_TEXT_BYTES``."""
    p = Path(path)
    kind = output_kind(p, what)
    if kind == "new":
        return None
    if kind != "file":
        raise ValueError(f"{what} {str(p)!r} is not a regular file")
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0))
    except OSError as err:
        raise ValueError(f"cannot read {what} {str(p)!r}: {err.strerror or err}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not _stat.S_ISREG(st.st_mode):
            raise ValueError(f"{what} {str(p)!r} is not a regular file")
        if st.st_size > MAX_TEXT_BYTES:
            raise ValueError(f"{what} {str(p)!r} is {st.st_size} bytes, more than {MAX_TEXT_BYTES}: not a text file "
                             "this command edits")
        raw = f.read(MAX_TEXT_BYTES + 1)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{what} {str(p)!r} is not UTF-8 text") from None


def marked_block_text(text: str, name: str, block: str) -> str | None:
    """``text`` with the block between ``<!-- name:start -->`` and ``<!-- name:end -->`` replaced, or None when
    the markers are missing."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    if start not in text or end not in text:
        return None
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{start}\n{block.rstrip()}\n{end}{tail}"


def replace_marked_block(path: str | os.PathLike[str], name: str, block: str) -> bool:
    """Replace the text between ``<!-- name:start -->`` and ``<!-- name:end -->`` in a text file, atomically.

    Returns False (and changes nothing) when the file or its markers are missing. This is how generated tables
    (the leaderboard, benchmark results) get into the README without anyone typing a number. The file must be a
    regular file of at most ``MAX_TEXT_BYTES`` (``read_text_file``).
    """
    text = read_text_file(path, "README")
    if text is None:
        return False
    new = marked_block_text(text, name, block)
    if new is None:
        return False
    atomic_write_text(path, new)
    return True


def staged_path(path: str | os.PathLike[str]) -> Path:
    """Where ``stage_text`` keeps the next content of ``path``: a hidden file beside it."""
    p = Path(path)
    return p.with_name(f".{p.name}.staged.json")


def stage_text(path: str | os.PathLike[str], text: str, stamp: str) -> Path:
    """Write the next content of ``path`` beside it (atomically), tagged with ``stamp``, the identity of the set of
    files it belongs with (a board's JSON hash). ``finish_staged`` writes it to ``path`` once that set is in place.

    This is how a file outside a folder (the README) joins the folder's set: staged before the folder is swapped
    in, completed after; a kill in between leaves the staged file, which the next run completes (the folder it
    belongs with is in place) or drops (it is not)."""
    return atomic_write_json(staged_path(path), {"stamp": stamp, "text": text})


def finish_staged(path: str | os.PathLike[str], current_stamp: str | None) -> bool:
    """Complete a ``stage_text`` whose set is in place (its stamp is ``current_stamp``): write its text to
    ``path`` atomically; drop it otherwise. Returns whether ``path`` was written."""
    staged = staged_path(path)
    try:
        st = os.lstat(staged)
    except FileNotFoundError:
        return False
    if not _stat.S_ISREG(st.st_mode) or st.st_size > 4 * MAX_TEXT_BYTES:
        raise ValueError(f"{str(staged)!r} is not a file this command staged; remove it")
    try:
        data = json.loads(staged.read_text(encoding="utf-8"))
        stamp, text = data["stamp"], data["text"]
    except (OSError, ValueError, KeyError, TypeError):
        stamp, text = None, None
    written = False
    if isinstance(text, str) and stamp is not None and stamp == current_stamp:
        atomic_write_text(path, text)
        written = True
    os.unlink(staged)
    return written


def check_writable_file(path: str | os.PathLike[str], what: str = "output") -> Path:
    """Raise ValueError (one line, saying why) unless a file can be written atomically at ``path``.

    The path must be a regular file or new (``output_kind``: folders, symbolic links, devices and FIFOs are
    refused; standard output and ``/dev/null`` pass). Tries a temporary file in the destination's folder, or in
    the nearest existing folder above it (removed again; no folder is created), which catches read-only folders,
    missing permissions and a full disk before a run starts."""
    dest = Path(path)
    kind = output_kind(dest, what)
    if kind in ("stream", "discard"):
        return dest
    probe = _existing_ancestor(dest.parent, what, str(dest))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=probe)
        os.close(fd)
        os.unlink(tmp)
    except OSError as err:
        raise ValueError(f"cannot write {what} {str(dest)!r}: {err.strerror or err}") from None
    return dest


def check_replaceable_folder(
    path: str | os.PathLike[str],
    owned: Callable[[str], bool],
    what: str = "output folder",
    keep: Callable[[Path], bool] = lambda entry: False,
) -> Path:
    """Raise ValueError unless ``atomic_folder(path, owned, keep)`` may replace ``path``: it is missing or a folder
    (not a symbolic link) that holds only regular files ``owned`` claims (names the writer produces) and entries
    ``keep`` claims (carried over), and the folder above it is writable (no folder is created here)."""
    dest = Path(path)
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{what}: give a folder name, got {text!r}")
    if dest.is_symlink():
        raise ValueError(f"{what} {text!r} is a symbolic link; it would be replaced by a folder: give the folder "
                         "it points to")
    if dest.exists():
        if not dest.is_dir():
            raise ValueError(f"{what} {text!r} exists and is not a folder")
        foreign = sorted(p.name for p in dest.iterdir()
                         if not ((p.is_file() and not p.is_symlink() and owned(p.name)) or keep(p)))
        if foreign:
            shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise ValueError(
                f"{what} {text!r} holds files this command does not write ({shown}); it replaces the whole "
                "folder, so give an empty or new folder"
            )
    probe = _existing_ancestor(Path(os.path.abspath(dest)).parent, what, text)
    try:
        tempfile.TemporaryDirectory(prefix=f".{dest.name}.", dir=probe).cleanup()
    except OSError as err:
        raise ValueError(f"cannot write {what} {text!r}: {err.strerror or err}") from None
    return dest


@contextlib.contextmanager
def atomic_folder(
    path: str | os.PathLike[str],
    owned: Callable[[str], bool] = lambda name: True,
    keep: Callable[[Path], bool] = lambda entry: False,
) -> Iterator[Path]:
    """Write a set of files as one: yields a temporary folder beside ``path``; when the block ends without an
    error, that folder replaces ``path`` in one step (Linux: ``renameat2(RENAME_EXCHANGE)``; elsewhere two renames
    with a moment in between) and the old folder is deleted. On an error the temporary folder is deleted and
    ``path`` is untouched. ``owned`` and ``keep`` are checked as in ``check_replaceable_folder``; the entries
    ``keep`` claims (another writer's folder inside this one) are moved into the new folder, each by one rename,
    just before the swap."""
    dest = check_replaceable_folder(path, owned, keep=keep)
    created = _make_folders(Path(os.path.abspath(dest)).parent)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    except BaseException:
        _remove_folders(created)
        raise
    done = False
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        for f in tmp.iterdir():  # the files' data on disk before the folder is swapped in
            if f.is_file():
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
        if dest.exists():
            for entry in [p for p in dest.iterdir() if keep(p) and not (tmp / p.name).exists()]:
                os.rename(entry, tmp / entry.name)
            _exchange(tmp, dest)  # tmp now holds the old folder
        else:
            os.rename(tmp, dest)
        done = True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            _remove_folders(created)


def _exchange(a: Path, b: Path) -> None:
    """Swap two folders: atomically where the kernel can, else by two renames."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            renameat2 = libc.renameat2
        except (OSError, AttributeError):
            renameat2 = None
        if renameat2 is not None:
            at_fdcwd, rename_exchange = -100, 2
            renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
                return
            errno = ctypes.get_errno()
            if errno not in (22, 38, 95):  # EINVAL, ENOSYS, EOPNOTSUPP: fall back; anything else is a real failure
                raise OSError(errno, os.strerror(errno), str(b))
    old = a.with_name(a.name + ".old")
    os.rename(b, old)
    os.rename(a, b)
    os.rename(old, a)
