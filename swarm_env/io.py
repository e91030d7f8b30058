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


def _target(path: str | os.PathLike[str], what: str) -> tuple[str, str]:
    """``path`` as text, and its kind by name alone: ``"stream"``, ``"discard"`` or ``"path"`` (ValueError, one
    line, for an empty name, a NUL or a name that ends in a slash, ``.`` or ``..``: a folder, not a file)."""
    try:
        text = os.fspath(path)
    except TypeError:
        raise ValueError(f"{what}: give a file name, got {path!r}") from None
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{what}: give a file name, got {text!r}")
    if "\x00" in text:
        raise ValueError(f"{what}: a file name cannot hold a NUL character")
    if text in STREAMS:
        return text, "stream"
    if text == DISCARD:
        return text, "discard"
    seps = os.sep + (os.altsep or "")
    if text.endswith(tuple(seps)) or os.path.basename(text) in (".", ".."):
        raise ValueError(f"{what} {text!r} names a folder; give a file name")
    return text, "path"


class _Folder:
    """An open folder (a descriptor from ``os.open(..., O_DIRECTORY)``), reached by the kernel's own resolution of
    a path: symbolic links in the folders of the path are followed where the kernel follows them (``lnk/..`` is the
    folder above the link's target, not the folder that holds the link). ``missing`` lists the trailing folders of
    the path that do not exist yet; ``created`` the ones ``_open_folder(create=True)`` made."""

    def __init__(self, fd: int, shown: str) -> None:
        self.fd, self.shown = fd, shown
        self.missing: list[str] = []
        self.created: list[tuple[int, str]] = []  # (descriptor of the folder above, name), shallowest first

    def close(self, remove_created: bool = False) -> None:
        if remove_created:
            for above, name in reversed(self.created):
                try:
                    os.rmdir(name, dir_fd=above)
                except OSError:
                    break
        for above, _ in self.created:
            with contextlib.suppress(OSError):
                os.close(above)
        self.created = []
        with contextlib.suppress(OSError):
            os.close(self.fd)


_DIR_FLAGS = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NONBLOCK", 0)


def _open_folder(folder: str, what: str, text: str, *, create: bool) -> _Folder:
    """Open ``folder`` component by component (``openat``), as the kernel resolves it. With ``create``, missing
    folders are made (and listed in ``created``); without, the walk stops at the first missing one and lists it
    and the rest in ``missing``. ValueError (one line) when a component is not a folder or cannot be opened."""
    start = os.sep if os.path.isabs(folder) else "."
    parts = [c for c in folder.replace(os.altsep or os.sep, os.sep).split(os.sep) if c not in ("", ".")]
    try:
        fd = os.open(start, _DIR_FLAGS)
    except OSError as err:
        raise ValueError(f"cannot write {what} {text!r}: {err.strerror or err}") from None
    out = _Folder(fd, start)
    try:
        for i, part in enumerate(parts):
            try:
                nxt = os.open(part, _DIR_FLAGS, dir_fd=out.fd)
            except FileNotFoundError:
                if part == ".." or not create:
                    if part == "..":
                        raise ValueError(f"cannot write {what} {text!r}: no folder of its path exists") from None
                    out.missing = parts[i:]
                    return out
                try:
                    os.mkdir(part, dir_fd=out.fd)
                except FileExistsError:
                    pass
                nxt = os.open(part, _DIR_FLAGS, dir_fd=out.fd)
                out.created.append((os.dup(out.fd), part))
            except NotADirectoryError:
                raise ValueError(f"cannot write {what} {text!r}: {os.path.join(*parts[: i + 1])!r} is not a "
                                 "folder") from None
            os.close(out.fd)
            out.fd = nxt
        return out
    except ValueError:
        out.close(remove_created=True)
        raise
    except OSError as err:
        out.close(remove_created=True)
        raise ValueError(f"cannot write {what} {text!r}: {err.strerror or err}") from None
    except BaseException:
        out.close(remove_created=True)
        raise


def _node_kind(folder: _Folder, name: str, what: str, text: str) -> str:
    """``"new"`` or ``"file"`` for the entry ``name`` of an open folder, looked at with ``lstat`` through its
    descriptor (the link itself, never what it points to); ValueError for anything else."""
    if folder.missing:
        return "new"
    try:
        st = os.stat(name, dir_fd=folder.fd, follow_symlinks=False)
    except FileNotFoundError:
        return "new"
    except OSError as err:
        raise ValueError(f"cannot write {what} {text!r}: {err.strerror or err}") from None
    mode = st.st_mode
    if _stat.S_ISREG(mode):
        return "file"
    if _stat.S_ISDIR(mode):
        raise ValueError(f"{what} {text!r} is a folder; give a file name")
    if _stat.S_ISLNK(mode):
        try:
            to = os.readlink(name, dir_fd=folder.fd)
        except OSError:
            to = "?"
        raise ValueError(f"{what} {text!r} is a symbolic link (to {to!r}); it would be replaced by a file: give the "
                         "path it points to")
    kind = ("a character device" if _stat.S_ISCHR(mode) else "a block device" if _stat.S_ISBLK(mode)
            else "a FIFO" if _stat.S_ISFIFO(mode) else "a socket" if _stat.S_ISSOCK(mode) else "not a regular file")
    raise ValueError(f"{what} {text!r} is {kind}, not a regular file; give a file name (/dev/stdout and /dev/null "
                     "are the devices written to)")


def output_kind(path: str | os.PathLike[str], what: str = "output") -> str:
    """What writing ``path`` would do: ``"new"`` (no such entry yet), ``"file"`` (a regular file, replaced
    atomically), ``"stream"`` (standard output or error, written through) or ``"discard"`` (``/dev/null``).

    The path is resolved by the kernel, folder by folder through open descriptors (``lnk/../x``, with ``lnk`` a
    link to ``d/sub``, is ``d/x``), and its last entry is looked at itself, not followed. Anything but a regular
    file or a new name is refused with a one-line ValueError: a folder, a symbolic link (replacing it would destroy
    the link; give the file it points to), a device, a FIFO or a socket (replacing one would destroy it, writing
    into one may block or harm the machine), an empty name, a name ending in a slash, a path under something that
    is not a folder."""
    text, kind = _target(path, what)
    if kind != "path":
        return kind
    folder = _open_folder(os.path.dirname(text), what, text, create=False)
    try:
        return _node_kind(folder, os.path.basename(text), what, text)
    finally:
        folder.close()


def _existing_ancestor(folder: Path, what: str, text: str) -> Path:
    """The nearest folder above a new path that exists, resolved by the kernel (it must be a folder)."""
    d = Path(os.path.realpath(folder))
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
    """Create ``folder`` (resolved by the kernel) and its missing parents; returns the ones created, deepest last."""
    missing = []
    d = Path(os.path.realpath(folder))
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
    ValueError and is left untouched. The folder is opened once, as the kernel resolves it; the temporary file is
    created in it, checked and renamed over the destination through that one descriptor, so a link swapped into the
    path meanwhile changes nothing. Folders created for the file are removed again when the write fails."""
    dest = Path(path)
    text, kind = _target(path, "output")
    if kind == "stream":
        _write_stream(STREAMS[text], data)
        return dest
    if kind == "discard":
        return dest
    name = os.path.basename(text)
    folder = _open_folder(os.path.dirname(text), "output", text, create=True)
    done = False
    tmp = None
    try:
        _node_kind(folder, name, "output", text)
        fd, tmp = _temp_file(folder.fd, name)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            os.fchmod(f.fileno(), 0o666 & ~_umask())  # the temporary file is private; results are meant to be shared
        _node_kind(folder, name, "output", text)  # still a regular file or absent (not swapped for a device or link)
        os.replace(tmp, name, src_dir_fd=folder.fd, dst_dir_fd=folder.fd)
        done = True
    finally:
        if not done and tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp, dir_fd=folder.fd)
        folder.close(remove_created=not done)
    return dest


def _temp_file(dir_fd: int, name: str) -> tuple[int, str]:
    """A new private file ``.NAME.XXXXXXXX.tmp`` in the open folder ``dir_fd``: (descriptor, name)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = f".{name[:200]}.{os.urandom(4).hex()}.tmp"
        try:
            return os.open(tmp, flags, 0o600, dir_fd=dir_fd), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {name!r}")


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


MAX_JSON_DEPTH = 64
"""Deepest nesting ``parse_json`` accepts by default (a deeper text is refused before it is parsed)."""
_JSON_STRING = None


def json_depth(text: str) -> int:
    """How deep the arrays and objects of a JSON text nest (brackets inside strings do not count), found without
    parsing it: linear time and no recursion, whatever the text."""
    global _JSON_STRING
    import re

    import numpy as np

    if _JSON_STRING is None:
        _JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"?', re.DOTALL)
    bare = _JSON_STRING.sub("", text)
    codes = np.frombuffer(bare.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    step = (np.isin(codes, (0x5B, 0x7B)).astype(np.int64) - np.isin(codes, (0x5D, 0x7D)).astype(np.int64))
    return int(np.cumsum(step).max(initial=0))


def parse_json(text: str | bytes, what: str, *, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """``json.loads(text)`` with every failure as one ValueError naming ``what``: nesting deeper than ``max_depth``
    (checked first, so a deep text costs no recursion), invalid JSON, an integer of too many digits."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as err:
            raise ValueError(f"{what} is not UTF-8 text ({err.reason})") from None
    depth = json_depth(text)
    if depth > max_depth:
        raise ValueError(f"{what} nests {depth} levels deep, more than the {max_depth} accepted")
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"{what} is not valid JSON ({err.msg} at line {err.lineno} column {err.colno})") from None
    except (ValueError, RecursionError, MemoryError) as err:  # an integer of more than 4300 digits, ...
        text_err = " ".join(str(err).split())[:160]
        raise ValueError(f"{what} is not valid JSON ({text_err})") from None


def read_text_file(path: str | os.PathLike[str], what: str = "file") -> str | None:
    """The UTF-8 text of a regular file, or None when it does not exist; ValueError (one line) for anything that is
    not a regular file (a FIFO would block, a device would never end) or is larger than ``MAX_TEXT_BYTES``.

    The file is opened as ``output_kind`` resolves it, with ``O_NOFOLLOW | O_NONBLOCK``, and checked with ``fstat``
    on that descriptor before a byte is read."""
    text, kind = _target(path, what)
    if kind != "path":
        raise ValueError(f"{what} {text!r} is not a regular file")
    folder = _open_folder(os.path.dirname(text), what, text, create=False)
    try:
        if _node_kind(folder, os.path.basename(text), what, text) == "new":
            return None
        raw = read_regular_file(os.path.basename(text), MAX_TEXT_BYTES, f"{what} {text!r}", dir_fd=folder.fd)
    finally:
        folder.close()
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{what} {text!r} is not UTF-8 text") from None


def open_regular_file(path: str | os.PathLike[str], max_bytes: int, source: str, *, dir_fd: int | None = None) -> int:
    """A read-only descriptor of ``path``, checked before anything is read: opened with ``O_NOFOLLOW |
    O_NONBLOCK`` (a symbolic link is refused, a FIFO does not block the open), then ``fstat`` on that descriptor
    must show a regular file of at most ``max_bytes``. ValueError (one line, starting with ``source``) otherwise;
    the caller closes the descriptor."""
    flags = (os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
             | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0))
    try:
        fd = os.open(path, flags, dir_fd=dir_fd)
    except FileNotFoundError:
        raise ValueError(f"{source} does not exist") from None
    except OSError as err:
        if err.errno == getattr(__import__("errno"), "ELOOP", -1):
            raise ValueError(f"{source} is a symbolic link; give the file it points to") from None
        raise ValueError(f"{source} cannot be read ({err.strerror or err})") from None
    try:
        st = os.fstat(fd)
        mode = st.st_mode
        if not _stat.S_ISREG(mode):
            kind = ("a folder" if _stat.S_ISDIR(mode) else "a character device" if _stat.S_ISCHR(mode)
                    else "a block device" if _stat.S_ISBLK(mode) else "a FIFO" if _stat.S_ISFIFO(mode)
                    else "a socket" if _stat.S_ISSOCK(mode) else "not a regular file")
            raise ValueError(f"{source} is {kind}, not a regular file")
        if st.st_size > max_bytes:
            raise ValueError(f"{source} is {st.st_size} bytes, more than the {max_bytes} accepted")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_regular_file(path: str | os.PathLike[str], max_bytes: int, source: str, *, dir_fd: int | None = None
                      ) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (``open_regular_file``: checked before reading)."""
    fd = open_regular_file(path, max_bytes, source, dir_fd=dir_fd)
    with os.fdopen(fd, "rb") as f:
        raw = f.read(max_bytes + 1)
    if len(raw) > max_bytes:
        raise ValueError(f"{source} grew past {max_bytes} bytes while it was read")
    return raw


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

    The path must be a regular file or new (``output_kind``, resolved by the kernel: folders, symbolic links,
    devices and FIFOs are refused, and so is a name that ends in a slash; standard output and ``/dev/null`` pass).
    Tries a temporary file in the destination's folder, or in the nearest existing folder above it (removed again;
    no folder is created), which catches read-only folders and missing permissions before a run starts."""
    dest = Path(path)
    text, kind = _target(path, what)
    if kind != "path":
        return dest
    folder = _open_folder(os.path.dirname(text), what, text, create=False)
    try:
        _node_kind(folder, os.path.basename(text), what, text)
        try:
            fd, tmp = _temp_file(folder.fd, os.path.basename(text))
            os.close(fd)
            os.unlink(tmp, dir_fd=folder.fd)
        except OSError as err:
            raise ValueError(f"cannot write {what} {text!r}: {err.strerror or err}") from None
    finally:
        folder.close()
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
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{what}: give a folder name, got {text!r}")
    if "\x00" in text:
        raise ValueError(f"{what}: a folder name cannot hold a NUL character")
    dest = resolved_folder_target(text, what)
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
    probe = _existing_ancestor(dest.parent, what, text)
    try:
        tempfile.TemporaryDirectory(prefix=f".{dest.name}.", dir=probe).cleanup()
    except OSError as err:
        raise ValueError(f"cannot write {what} {text!r}: {err.strerror or err}") from None
    return dest


def resolved_folder_target(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """The folder ``path`` names, with the folder that holds it resolved by the kernel (``os.path.realpath``:
    ``lnk/../board`` is beside the link's target, as the kernel would have it) and its own last name kept (a link
    there stays a link, to be refused). ValueError for a last name of ``.`` or ``..``."""
    text = os.fspath(path).rstrip(os.sep + (os.altsep or ""))
    if not text:
        raise ValueError(f"{what} {os.fspath(path)!r} is the root folder; give a folder of its own")
    name = os.path.basename(text)
    if name in (".", ".."):
        raise ValueError(f"{what} {os.fspath(path)!r}: give the folder by its own name, not {name!r}")
    return Path(os.path.realpath(os.path.dirname(text) or ".")) / name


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
    created = _make_folders(dest.parent)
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
