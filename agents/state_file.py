"""Read a ``torch.save`` state dict (name -> float32 tensor) without unpickling anything, within a budget.

``torch.save`` writes a zip (``archive/data.pkl``, the pickle that describes the dict; ``archive/data/N``, one raw
storage each). ``torch.load(weights_only=True)`` runs no code, but its cost is not bounded by the file's size: a
129 KB pickle of 16 Mi ``EMPTY_LIST`` opcodes takes minutes, a deflated entry inflates to any size, a tiny storage
can back a huge stride-0 tensor. This reader is a small pickle machine that knows only what a state dict needs and
refuses the rest with a one-line ``ValueError``:

- the zip: at most ``MAX_ENTRIES`` entries and a central directory of at most ``MAX_DIRECTORY_BYTES``, both read
  from the end records before the directory is (``check_zip_directory``), each entry stored uncompressed
  (``torch.save`` never compresses) and not encrypted, ``data.pkl`` at most ``MAX_PICKLE_BYTES``, the storages at
  most ``max_bytes`` together;
- the pickle: at most ``MAX_OPCODES`` opcodes, ``MAX_MEMO`` memo entries and ``MAX_STACK`` stack items; only
  ``collections.OrderedDict``, ``torch._utils._rebuild_tensor_v2`` and ``torch.FloatStorage`` as globals (another
  storage type, float64 or bfloat16, is named in the refusal);
- the dict: string keys, each value a tensor; ``_metadata`` is dropped (``load_state_dict`` does not need it, and a
  forged one changes how tensors are assigned);
- each tensor: float32, little-endian, C-contiguous (no stride 0, no overlap), its own storage, which it fills
  exactly (a storage shorter or longer than its tensor is refused).

The tensors come back as numpy arrays (copies); nothing of the file stays referenced.
"""

from __future__ import annotations

import pickletools
import struct
import zipfile
from typing import IO, Any

import numpy as np

MAX_ENTRIES = 4096
MAX_DIRECTORY_BYTES = 1 << 20
"""Largest zip central directory read (the end record says how large it is; checked before it is read)."""
MAX_PICKLE_BYTES = 1 << 20
MAX_OPCODES = 200_000
MAX_MEMO = 20_000
MAX_STACK = 20_000
_GLOBALS = {("collections", "OrderedDict"), ("torch._utils", "_rebuild_tensor_v2")}
_FLOAT32 = ("torch", "FloatStorage")


class _Dict(dict):
    pass


class _Global:
    def __init__(self, module: str, name: str) -> None:
        self.module, self.name = module, name


class _Storage:
    def __init__(self, key: str, numel: int) -> None:
        self.key, self.numel = key, numel


class _Tensor:
    def __init__(self, storage: _Storage, offset: int, size: tuple[int, ...], stride: tuple[int, ...]) -> None:
        self.storage, self.offset, self.size, self.stride = storage, offset, size, stride


class _Mark:
    pass


_MARK = _Mark()


def _fail(source: str, why: str) -> ValueError:
    return ValueError(f"{source}: policy.pth cannot be read as plain tensors of a float32 state dict ({why})")


def _ints(x: Any, what: str, source: str) -> tuple[int, ...]:
    if not isinstance(x, tuple) or not all(isinstance(v, int) and not isinstance(v, bool) for v in x):
        raise _fail(source, f"a tensor's {what} is not a tuple of integers")
    return x


def _unpickle(data: bytes, source: str) -> Any:
    stack: list[Any] = []
    memo: dict[int, Any] = {}
    count = 0
    try:
        ops = pickletools.genops(data)
        for op, arg, _ in ops:
            count += 1
            if count > MAX_OPCODES:
                raise _fail(source, f"more than {MAX_OPCODES} pickle opcodes")
            if len(stack) > MAX_STACK:
                raise _fail(source, f"more than {MAX_STACK} pickle stack items")
            name = op.name
            if name in ("PROTO", "FRAME"):
                continue
            if name == "STOP":
                if len(stack) != 1:
                    raise _fail(source, "the pickle ends with a malformed stack")
                return stack[0]
            if name == "MARK":
                stack.append(_MARK)
            elif name in ("BINPUT", "LONG_BINPUT", "MEMOIZE"):
                if not stack:
                    raise _fail(source, "memo of an empty stack")
                key = len(memo) if name == "MEMOIZE" else arg
                if key not in memo and len(memo) >= MAX_MEMO:
                    raise _fail(source, f"more than {MAX_MEMO} pickle memo entries")
                memo[key] = stack[-1]
            elif name in ("BINGET", "LONG_BINGET"):
                if arg not in memo:
                    raise _fail(source, "a memo entry is read before it is written")
                stack.append(memo[arg])
            elif name in ("BINUNICODE", "SHORT_BINUNICODE", "BININT", "BININT1", "BININT2", "LONG1", "BINFLOAT"):
                stack.append(arg)
            elif name == "NONE":
                stack.append(None)
            elif name in ("NEWTRUE", "NEWFALSE"):
                stack.append(name == "NEWTRUE")
            elif name == "EMPTY_TUPLE":
                stack.append(())
            elif name in ("TUPLE1", "TUPLE2", "TUPLE3"):
                n = int(name[-1])
                if len(stack) < n or any(v is _MARK for v in stack[-n:]):
                    raise _fail(source, "a tuple of missing items")
                items = tuple(stack[-n:])
                del stack[-n:]
                stack.append(items)
            elif name == "TUPLE":
                stack.append(tuple(_pop_mark(stack, source)))
            elif name == "EMPTY_DICT":
                stack.append(_Dict())
            elif name in ("SETITEM", "SETITEMS"):
                items = [stack.pop(), stack.pop()][::-1] if name == "SETITEM" else _pop_mark(stack, source)
                if len(items) % 2 or not stack or not isinstance(stack[-1], _Dict):
                    raise _fail(source, "items set on something that is not a dict")
                target = stack[-1]
                for k, v in zip(items[::2], items[1::2], strict=True):
                    if not isinstance(k, str):
                        raise _fail(source, f"a key is {type(k).__name__}, not a name")
                    target[k] = v
            elif name == "GLOBAL":
                module, _, attr = arg.partition(" ")
                if (module, attr) not in _GLOBALS and not (module == "torch" and attr.endswith("Storage")):
                    raise _fail(source, f"it names {module}.{attr}")
                stack.append(_Global(module, attr))
            elif name == "BINPERSID":
                pid = stack.pop()
                if (not isinstance(pid, tuple) or len(pid) != 5 or pid[0] != "storage"
                        or not isinstance(pid[1], _Global) or not isinstance(pid[2], str)
                        or not isinstance(pid[4], int) or isinstance(pid[4], bool) or pid[4] < 0):
                    raise _fail(source, "a storage reference is malformed")
                if (pid[1].module, pid[1].name) != _FLOAT32:
                    kind = pid[1].name.removesuffix("Storage") or "untyped"
                    raise _fail(source, f"a storage is {kind}, not float32")
                stack.append(_Storage(pid[2], pid[4]))
            elif name == "REDUCE":
                args, fn = stack.pop(), stack.pop()
                if not isinstance(fn, _Global) or not isinstance(args, tuple):
                    raise _fail(source, "a call of something that is not a known global")
                if fn.name == "OrderedDict" and args == ():
                    stack.append(_Dict())
                elif fn.name == "_rebuild_tensor_v2" and len(args) in (6, 7) and isinstance(args[0], _Storage):
                    offset = args[1]
                    if not isinstance(offset, int) or isinstance(offset, bool):
                        raise _fail(source, "a tensor's offset is not an integer")
                    if args[4] is not False or not (isinstance(args[5], _Dict) and not args[5]):
                        raise _fail(source, "a tensor carries gradients or hooks")
                    stack.append(_Tensor(args[0], offset, _ints(args[2], "size", source),
                                         _ints(args[3], "stride", source)))
                else:
                    raise _fail(source, f"a call of {fn.module}.{fn.name} with unexpected arguments")
            elif name == "BUILD":
                state = stack.pop()
                if not stack or not isinstance(stack[-1], _Dict) or not isinstance(state, _Dict | dict):
                    raise _fail(source, "state set on something that is not a dict")
                # an OrderedDict's __dict__ (torch's ``_metadata``): dropped
            else:
                raise _fail(source, f"pickle opcode {name} is not part of a state dict")
    except (ValueError, IndexError, TypeError, KeyError, EOFError) as err:
        if isinstance(err, ValueError) and str(err).startswith(source):
            raise
        raise _fail(source, f"a malformed pickle: {' '.join(str(err).split())[:120]}") from None
    raise _fail(source, "the pickle has no STOP")


def _pop_mark(stack: list[Any], source: str) -> list[Any]:
    for i in range(len(stack) - 1, -1, -1):
        if stack[i] is _MARK:
            items = stack[i + 1 :]
            del stack[i:]
            return items
    raise _fail(source, "no MARK on the stack")


_EOCD = b"PK\x05\x06"
_EOCD64 = b"PK\x06\x06"
_LOCATOR64 = b"PK\x06\x07"


def check_zip_directory(f: IO[bytes], size: int, max_entries: int, source: str,
                        max_bytes: int = MAX_DIRECTORY_BYTES) -> tuple[int, int]:
    """(entries, central directory bytes) of the zip in the seekable ``f`` of ``size`` bytes, read from its end
    records alone (the 22-byte end of central directory, at most 64 KiB of comment before it, and the zip64 record
    it points to) before ``zipfile`` reads the directory itself; ValueError (one line, starting with ``source``)
    when there are more than ``max_entries`` entries or the directory is larger than ``max_bytes``. ``zipfile``
    reads exactly the directory the end record describes, so this bounds its time and memory."""
    tail_len = min(size, 22 + 0xFFFF)
    f.seek(size - tail_len)
    tail = f.read(tail_len)
    at = tail.rfind(_EOCD)
    while at >= 0 and at + 22 + struct.unpack_from("<H", tail, at + 20)[0] != len(tail):
        at = tail.rfind(_EOCD, 0, at)
    if at < 0:
        raise ValueError(f"{source} is not a zip file (no end of central directory record)")
    _, disk, _, _, entries, cd_size, cd_offset, _ = struct.unpack_from("<IHHHHIIH", tail, at)
    if disk != 0:
        raise ValueError(f"{source} is a multi-disk zip, which no checkpoint is")
    if entries == 0xFFFF or cd_size == 0xFFFFFFFF or cd_offset == 0xFFFFFFFF:  # zip64: the real numbers elsewhere
        loc = size - tail_len + at - 20
        if loc < 0:
            raise ValueError(f"{source}: its zip64 end record is missing")
        f.seek(loc)
        locator = f.read(20)
        if len(locator) != 20 or locator[:4] != _LOCATOR64:
            raise ValueError(f"{source}: its zip64 end record is missing")
        rec_at = struct.unpack_from("<Q", locator, 8)[0]
        if rec_at > size - 56:
            raise ValueError(f"{source}: its zip64 end record points past the end of the file")
        f.seek(rec_at)
        rec = f.read(56)
        if len(rec) != 56 or rec[:4] != _EOCD64:
            raise ValueError(f"{source}: its zip64 end record is malformed")
        entries, cd_size = struct.unpack_from("<QQ", rec, 32)
    if entries > max_entries:
        raise ValueError(f"{source} has {entries} entries, more than the {max_entries} a checkpoint may have")
    if cd_size > max_bytes:
        raise ValueError(f"{source} has a central directory of {cd_size} bytes, more than {max_bytes}")
    f.seek(0)
    return int(entries), int(cd_size)


def read_state(raw: bytes, shapes: dict[str, tuple[int, ...]], source: str) -> dict[str, np.ndarray]:
    """The float32 arrays of a ``torch.save`` state dict ``raw``, which must hold exactly the names and shapes of
    ``shapes`` (the network it is for); ValueError (one line) for anything else. Reads at most the bytes of the
    expected tensors."""
    import io

    want_bytes = sum(4 * int(np.prod(s, dtype=np.int64)) for s in shapes.values())
    buf = io.BytesIO(raw)
    try:
        check_zip_directory(buf, len(raw), MAX_ENTRIES, f"{source}: policy.pth")
    except (ValueError, struct.error) as err:
        raise _fail(source, f"not a torch zip: {err}") from None
    try:
        zf = zipfile.ZipFile(buf)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as err:
        raise _fail(source, f"not a torch zip: {err}") from None
    with zf:
        infos = zf.infolist()
        if len(infos) > MAX_ENTRIES:
            raise _fail(source, f"more than {MAX_ENTRIES} entries")
        by_name: dict[str, zipfile.ZipInfo] = {}
        for info in infos:
            if info.flag_bits & 0x1:
                raise _fail(source, f"entry {info.filename} is encrypted")
            if info.compress_type != zipfile.ZIP_STORED:
                raise _fail(source, f"entry {info.filename} is compressed (method {info.compress_type}); torch.save "
                            "stores entries uncompressed")
            by_name[info.filename] = info
        pkl = [n for n in by_name if n.endswith("/data.pkl") and n.count("/") == 1]
        if len(pkl) != 1:
            raise _fail(source, "no single data.pkl")
        root = pkl[0].split("/")[0]
        pinfo = by_name[pkl[0]]
        if pinfo.file_size > MAX_PICKLE_BYTES:
            raise _fail(source, f"data.pkl is {pinfo.file_size} bytes, more than {MAX_PICKLE_BYTES}")
        order = by_name.get(f"{root}/byteorder")
        try:
            if order is not None and zf.read(order)[:16] != b"little":
                raise _fail(source, "the storages are not little-endian")
            obj = _unpickle(zf.read(pinfo), source)
            if not isinstance(obj, _Dict):
                raise _fail(source, "the pickle is not a dict")
            if set(obj) != set(shapes):
                missing, extra = sorted(set(shapes) - set(obj)), sorted(set(obj) - set(shapes))
                raise ValueError(f"{source}: its tensors do not fit the network its sidecar describes (missing "
                                 f"{missing[:3]}, unexpected {extra[:3]}); the sidecar and the zip belong to "
                                 "different policies")
            seen: set[str] = set()
            total = 0
            out: dict[str, np.ndarray] = {}
            for key, t in obj.items():
                if not isinstance(t, _Tensor):
                    raise _fail(source, f"{key} is not a tensor")
                shape = shapes[key]
                if t.size != tuple(shape):
                    raise ValueError(f"{source}: its tensors do not fit the network its sidecar describes ({key} is "
                                     f"{list(t.size)}, the network has {list(shape)}); the sidecar and the zip "
                                     "belong to different policies")
                numel = int(np.prod(shape, dtype=np.int64))
                contiguous = tuple(int(np.prod(shape[i + 1:], dtype=np.int64)) for i in range(len(shape)))
                if t.stride != contiguous:
                    raise _fail(source, f"{key} has strides {list(t.stride)}, not the contiguous {list(contiguous)}")
                if t.offset != 0 or t.storage.numel != numel:
                    raise _fail(source, f"{key} does not fill its storage exactly")
                if t.storage.key in seen:
                    raise _fail(source, f"{key} shares its storage with another tensor")
                seen.add(t.storage.key)
                info = by_name.get(f"{root}/data/{t.storage.key}")
                if info is None or info.file_size != 4 * numel:
                    raise _fail(source, f"the storage of {key} is missing or not {4 * numel} bytes")
                total += info.file_size
                if total > want_bytes:
                    raise _fail(source, "the storages are larger than the network")
                out[key] = np.frombuffer(zf.read(info), dtype="<f4").reshape(shape).copy()
        except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, RuntimeError) as err:
            raise _fail(source, f"an unreadable entry: {' '.join(str(err).split())[:120]}") from None
    return out
