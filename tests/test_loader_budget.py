"""The checkpoint loader has a budget: a crafted file is refused with one line (ValueError) in under 5 s and
200 MB, whatever it declares; and a process loads a checkpoint once.

The files are crafted from the shipped checkpoint: pickles of millions of opcodes, deflate bombs inside the torch
zip, storages of a gigabyte, architectures of 8 x 4096, stride-0 and overlapping tensors, float64 and bfloat16
storages, int keys, forged ``_metadata``, odd compression methods, encrypted entries, sidecar fields that are not
objects; a FIFO, a link to /dev/zero (as the zip or the sidecar), a zip of 1.42 M entries in 64 MiB, embedded
metadata that inflates to 16 MiB or nests 100 000 deep, a described rule with an infinite window. All run in one
child process, which times each refusal and reports its peak memory.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import struct
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "agents" / "checkpoints" / "ppo_default.zip"


def shipped_state() -> dict:
    from swarm_env.agents.checkpoint import load_policy_network

    return {k: v.clone() for k, v in load_policy_network(SHIPPED).state_dict().items()}


def _copy(tmp: Path, name: str, meta_change=None) -> Path:
    dst = tmp / f"{name}.zip"
    shutil.copy(SHIPPED, dst)
    meta = json.loads(SHIPPED.with_suffix(".json").read_text())
    if meta_change is not None:
        meta_change(meta)
    dst.with_suffix(".json").write_text(json.dumps(meta))
    return dst


def _replace(path: Path, name: str, data: bytes | Path, method: int = zipfile.ZIP_DEFLATED) -> None:
    """Write ``path`` again with entry ``name`` replaced by ``data`` (bytes, or a file streamed in)."""
    with zipfile.ZipFile(path) as zf:
        keep = {n: zf.read(n) for n in zf.namelist() if n != name}
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for n, b in keep.items():
            zf.writestr(n, b)
        if isinstance(data, Path):
            zf.write(data, name, compress_type=method, compresslevel=1)
        else:
            zf.writestr(name, data, compress_type=method, compresslevel=1)


def _torch_zip(entries: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for n, b in entries.items():
            zf.writestr(n, b, compress_type=method)
    return buf.getvalue()


def _saved(state) -> bytes:
    buf = io.BytesIO()
    torch.save(state, buf)
    return buf.getvalue()


def _pickle_entries(raw: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(raw)) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _patch_headers(path: Path, name: str, *, flags: int | None = None, method: int | None = None) -> None:
    """Set the general-purpose flags or the compression method of entry ``name`` in both of its zip headers."""
    raw = bytearray(path.read_bytes())
    enc = name.encode()
    for sig, off_flags, off_name_len, off_name in ((b"PK\x03\x04", 6, 26, 30), (b"PK\x01\x02", 8, 28, 46)):
        i = raw.find(sig)
        while i >= 0:
            n = struct.unpack_from("<H", raw, i + off_name_len)[0]
            if bytes(raw[i + off_name : i + off_name + n]) == enc:
                if flags is not None:
                    struct.pack_into("<H", raw, i + off_flags, flags)
                if method is not None:
                    struct.pack_into("<H", raw, i + off_flags + 2, method)
            i = raw.find(sig, i + 4)
    path.write_bytes(bytes(raw))


def craft_all(tmp: Path) -> dict[str, Path]:
    """Every crafted checkpoint, by case name."""
    state = shipped_state()
    base = _saved(state)
    entries = _pickle_entries(base)
    pkl = next(n for n in entries if n.endswith("data.pkl"))
    root = pkl.split("/")[0]
    out: dict[str, Path] = {}

    def pth(name: str, raw: bytes, method: int = zipfile.ZIP_DEFLATED) -> None:
        out[name] = p = _copy(tmp, name)
        _replace(p, "policy.pth", raw, method)

    # pickles that cost minutes: 16 Mi EMPTY_LIST opcodes (16 MiB, deflated into the outer zip); and 900 k of
    # them, under the pickle's size cap, which the opcode count stops
    pth("empty_list_16mi", _torch_zip({**entries, pkl: b"\x80\x02" + b"]" * (16 << 20) + b"."}))
    pth("empty_list_900k", _torch_zip({**entries, pkl: b"\x80\x02" + b"]" * 900_000 + b"."}))
    pth("proto_400k", _torch_zip({**entries, pkl: b"\x80\x02" * 400_000 + b"."}))  # 400 k opcodes in 800 kB
    flood = b"".join(b"r" + struct.pack("<I", i) for i in range(30_000))  # LONG_BINPUT 30 000 memo entries
    pth("memo_flood", _torch_zip({**entries, pkl: b"\x80\x02N" + flood + b"."}))
    # 256 MiB data.pkl deflated inside the inner torch zip (about 250 kB on disk)
    pth("inner_deflate_bomb", _torch_zip({**entries, pkl: bytes(256 << 20)}, method=zipfile.ZIP_DEFLATED))
    # a 1 GiB storage record, streamed (the inner zip holds 1 GiB of zeros; deflated outside)
    big = tmp / "big_inner.pth"
    with zipfile.ZipFile(big, "w") as zf:
        for n, b in entries.items():
            if not n.endswith("data/0"):
                zf.writestr(n, b)
        with zf.open(f"{root}/data/0", "w", force_zip64=True) as f:
            chunk = bytes(1 << 24)
            for _ in range(64):
                f.write(chunk)
    out["storage_1gib"] = p = _copy(tmp, "storage_1gib")
    _replace(p, "policy.pth", big)
    big.unlink()
    # a sidecar declaring 8 x 4096 (a network of 235 M parameters), with stride-0 tensors of that size
    wide = {"class": "mlp", "net_arch": [4096] * 8, "log_std_init": 0.0, "gap_scale": 1.0}
    out["arch_8x4096"] = p = _copy(tmp, "arch_8x4096", lambda m: m.__setitem__("policy", wide))
    huge = {k: torch.zeros(1).expand(*v.shape) for k, v in state.items()}
    _replace(p, "policy.pth", _saved(huge))
    # stride 0, overlapping, short and long storages on the real network
    pth("stride_0", _saved({k: torch.zeros(1).expand(*v.shape) if v.ndim == 2 else v for k, v in state.items()}))
    shared = torch.zeros(sum(v.numel() for v in state.values()))
    pth("overlapping", _saved({k: shared[: v.numel()].view(v.shape) for k, v in state.items()}))
    transposed = {k: v.t().contiguous().t() if v.ndim == 2 and v.shape[0] != v.shape[1] else v
                  for k, v in state.items()}
    pth("transposed_strides", _saved(transposed))
    w = next(k for k, v in state.items() if v.ndim == 2)
    short = _pickle_entries(base)
    key = None
    for n in short:
        if "/data/" in n and len(short[n]) == 4 * state[w].numel():
            key = n
            break
    short[key] = short[key][:-4]
    pth("short_storage", _torch_zip(short))
    pth("offset_view", _saved({**state, w: torch.zeros(state[w].numel() + 7)[7:].view(state[w].shape)}))
    # dtypes: float64 and bfloat16 storages, a float64 with a forged _metadata that asks to assign
    pth("float64", _saved({k: v.double() for k, v in state.items()}))
    pth("bfloat16", _saved({k: v.bfloat16() for k, v in state.items()}))
    from collections import OrderedDict

    forged = OrderedDict((k, v.double()) for k, v in state.items())
    forged._metadata = OrderedDict({"": {"version": 1, "assign_to_params_buffers": True}})
    pth("float64_assign_metadata", _saved(forged))
    # int keys; forged _metadata of the wrong type (loads: the metadata is dropped)
    pth("int_keys", _saved({i: v for i, v in enumerate(state.values())}))
    bad_meta = OrderedDict(state)
    bad_meta._metadata = "not a dict"
    pth("forged_metadata_loads", _saved(bad_meta))
    pth("not_a_dict", _saved([v for v in state.values()]))
    # zip level: odd compression method, encrypted entry, bzip2 inside the torch zip, too many entries
    out["odd_method"] = p = _copy(tmp, "odd_method")
    _replace(p, "policy.pth", base, zipfile.ZIP_STORED)
    _patch_headers(p, "policy.pth", method=99)
    out["encrypted"] = p = _copy(tmp, "encrypted")
    _replace(p, "policy.pth", base, zipfile.ZIP_STORED)
    _patch_headers(p, "policy.pth", flags=0x1)
    pth("inner_bzip2", _torch_zip(entries, method=zipfile.ZIP_BZIP2))
    pth("inner_many_entries", _torch_zip({**entries, **{f"{root}/pad/{i}": b"" for i in range(5000)}}))
    # sidecar fields that are not objects
    for field, value in (("observation", "x"), ("action", [1]), ("config", 3), ("policy", "mlp"), ("train", 5),
                         ("observation", None)):
        name = f"sidecar_{field}_{type(value).__name__}"
        out[name] = _copy(tmp, name, lambda m, f=field, v=value: m.__setitem__(f, v))
    out["sidecar_huge_int"] = p = _copy(tmp, "sidecar_huge_int")
    p.with_suffix(".json").write_text('{"env_id": "swarm_env/StructureForming-v0", "x": 1' + "0" * 5000 + "}")
    out["sidecar_deep"] = p = _copy(tmp, "sidecar_deep")
    p.with_suffix(".json").write_text("[" * 100_000 + "]" * 100_000)
    # files that are not regular files: opened O_NOFOLLOW | O_NONBLOCK and refused on fstat, never read
    os.mkfifo(tmp / "fifo.zip")
    out["fifo_zip"] = tmp / "fifo.zip"
    (tmp / "devzero.zip").symlink_to("/dev/zero")
    out["devzero_link"] = tmp / "devzero.zip"
    out["link_to_a_good_zip"] = tmp / "linked.zip"
    (tmp / "linked.zip").symlink_to(_copy(tmp, "link_target"))
    out["sidecar_fifo"] = p = _copy(tmp, "sidecar_fifo")
    p.with_suffix(".json").unlink()
    os.mkfifo(p.with_suffix(".json"))
    out["sidecar_devzero"] = p = _copy(tmp, "sidecar_devzero")
    p.with_suffix(".json").unlink()
    p.with_suffix(".json").symlink_to("/dev/zero")
    # 1.42 M central-directory records in 64 MiB, all naming one local file (zip64 end records): refused from the
    # end record before zipfile builds a ZipInfo for each
    n = 1_420_000
    local = struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, 0, 0, 0, 0, 0, 0, 1, 0) + b"a"
    rec = struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0) + b"a"
    cd_size = len(rec) * n
    z64 = struct.pack("<IQHHIIQQQQ", 0x06064B50, 44, 45, 45, 0, 0, n, n, cd_size, len(local))
    loc = struct.pack("<IIQI", 0x07064B50, 0, len(local) + cd_size, 1)
    eocd = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0)
    out["zip_1_42m_entries"] = p = _copy(tmp, "zip_1_42m_entries")
    with open(p, "wb") as f:
        f.write(local)
        for _ in range(n // 10_000):
            f.write(rec * 10_000)
        f.write(z64 + loc + eocd)
    assert p.stat().st_size < 64 << 20
    # embedded metadata (read before the sidecar) that inflates to 16 MiB of small numbers, or nests 100 000 deep
    big = '{"env_id": "swarm_env/StructureForming-v0", "x": [' + ",".join(["0"] * (8 << 20)) + "]}"
    for name, text in (("metadata_16mib", big), ("metadata_deep", '{"a": ' + "[" * 100_000 + "]" * 100_000 + "}")):
        out[name] = p = _copy(tmp, name)
        _replace(p, "swarm_env_metadata.json", text.encode())
    # a described base rule whose window is infinite, or whose gain has 400 digits (no OverflowError escapes)
    base = {"rule": "consensus", "gain": 1.0, "window": float("inf"), "momentum": 0.0, "feedforward": 0.0,
            "deadband": 0.0, "skip_stuck": False, "period_mix": 0.0}
    for name, change in (("base_window_inf", {}), ("base_gain_400_digits", {"window": 2, "gain": 10**400})):
        desc = {"class": "symmetric", "net_arch": [64, 64], "features": ["reach"], "base": {**base, **change}}
        out[name] = _copy(tmp, name, lambda m, d=desc: m.__setitem__("policy", d))
    return out


LOADS = {"forged_metadata_loads"}

RUNNER = textwrap.dedent(
    """
    import json, resource, sys, time
    import numpy as np
    from swarm_env.agents.learned import LearnedPolicy
    from swarm_env.config import EnvConfig
    cases, reference = json.loads(sys.argv[1]), sys.argv[2]
    cfg = EnvConfig(n_robots=12)
    shipped = LearnedPolicy(cfg, checkpoint=reference)  # the checkpoint the crafted files were made from
    obs = np.random.default_rng(0).random((12, 16)).astype(np.float32) * 0.3
    want = shipped.predict(obs)[0]
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = {}
    for name, path in cases.items():
        t = time.process_time()
        try:
            pol = LearnedPolicy(cfg, checkpoint=path)
            same = bool(np.array_equal(pol.predict(obs)[0], want))
            out[name] = ["loaded", same, time.process_time() - t]
        except ValueError as err:
            out[name] = ["ValueError", str(err), time.process_time() - t]
        except BaseException as err:
            out[name] = ["escape", f"{type(err).__name__}: {err}"[:500], time.process_time() - t]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print("@@" + json.dumps({"cases": out, "base_kb": base, "peak_kb": peak}))
    """
)


def test_every_crafted_checkpoint_is_refused_with_one_line_fast_and_small(tmp_path):
    cases = craft_all(tmp_path)
    named = json.dumps({k: str(v) for k, v in cases.items()})
    done = subprocess.run([sys.executable, "-c", RUNNER, named, str(SHIPPED)],
                          capture_output=True, text=True, timeout=600)
    assert "@@" in done.stdout, done.stderr[-3000:]
    res = json.loads(done.stdout.rsplit("@@", 1)[1])
    for name, (kind, detail, seconds) in res["cases"].items():
        if name in LOADS:
            assert kind == "loaded" and detail is True, (name, detail)
        else:
            assert kind == "ValueError", (name, kind, detail)
            assert "\n" not in detail and len(detail) < 600, (name, detail)
        assert seconds < 5, (name, seconds)
    grown_mb = (res["peak_kb"] - res["base_kb"]) / 1024
    assert grown_mb < 200, f"the crafted files raised the peak memory by {grown_mb:.0f} MB"
    reasons = {k: v[1] for k, v in res["cases"].items()}
    print("\n".join(f"{k}: {v[0]} {v[1]} ({v[2]:.2f} s)" for k, v in res["cases"].items()), f"{grown_mb:.0f} MB")
    assert "opcodes" in reasons["proto_400k"] and "float32" in reasons["float64"]
    assert "parameters" in reasons["arch_8x4096"] and "strides" in reasons["stride_0"]
    assert "bfloat16" in reasons["bfloat16"].lower() and "encrypted" in reasons["encrypted"]
    assert "storage" in reasons["overlapping"] and "key" in reasons["int_keys"]
    assert "FIFO" in reasons["fifo_zip"] and "FIFO" in reasons["sidecar_fifo"]
    assert "symbolic link" in reasons["devzero_link"] and "symbolic link" in reasons["sidecar_devzero"]
    assert "symbolic link" in reasons["link_to_a_good_zip"] and "1420000 entries" in reasons["zip_1_42m_entries"]
    assert "bytes" in reasons["metadata_16mib"] and "deep" in reasons["metadata_deep"]


def test_a_process_loads_a_checkpoint_once(tmp_path, monkeypatch):
    from swarm_env.agents import checkpoint, state_file
    from swarm_env.config import EnvConfig
    from swarm_env.evaluation.harness import evaluate

    path = _copy(tmp_path, "mine")
    calls = []
    real = state_file.read_state
    monkeypatch.setattr(state_file, "read_state", lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(checkpoint, "_CACHE", {})
    recs = evaluate(str(path), "polygons", episodes=1, progress=False, overrides={"episode_s": 2.0})
    assert len({r["variant"] for r in recs}) > 1 and len(calls) == 1  # several variants, one load
    from swarm_env.agents.learned import LearnedPolicy

    LearnedPolicy(EnvConfig(n_robots=12), checkpoint=path)
    assert len(calls) == 1
    path.touch()  # a changed file is read again
    LearnedPolicy(EnvConfig(n_robots=12), checkpoint=path)
    assert len(calls) == 2
