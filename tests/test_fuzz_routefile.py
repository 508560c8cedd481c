"""Property tests of the route loader on crafted files, in a process with a memory limit.

The header's checksum protects against damage, not against a crafted file: these tests play
an attacker who recomputes it. Each property builds files from valid routes (three storages,
with and without heading templates) and changes what a crafted file could change:

* header fields, edited or removed, with the checksum recomputed;
* the ``.npy`` headers and payloads of the array members, with or without the header's
  ``arrays`` entry (and checksums) changed to match;
* members that decompress far beyond their size (zip bombs), declared truly or not, and routes
  whose every size is consistent and large;
* the archive itself: members missing, repeated, reordered, added, stored, compressed otherwise.

Every file is loaded by :func:`gisthoming.routefile.load_route` in a worker process whose
address space is limited to :data:`MEMORY_LIMIT` (``RLIMIT_AS``); each load must end in a
route or a one-line :class:`~gisthoming.errors.RouteFileError` naming the file, within
:data:`SECONDS` and under :data:`PEAK_MB` of resident memory. Anything else (another exception,
a crash, a hang) fails the property, and hypothesis shrinks the file to a small example.

The number of files per property is set to take a few seconds each, or
``GISTHOMING_FUZZ_EXAMPLES=N`` for a longer run (``GISTHOMING_FUZZ_EXAMPLES=2000 pytest
tests/test_fuzz_routefile.py``). The default run is derandomized (the same files every time);
a run with ``GISTHOMING_FUZZ_EXAMPLES`` set draws new ones.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import select
import struct
import subprocess
import sys
import warnings
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crafted import HEADER_MEMBER, bomb, deflated, members_of, npy, raw_zip, reseal
from gisthoming import routefile as rf
from gisthoming.config import Config
from gisthoming.route import PathModel, Route, TaughtMotion

#: Address space of the worker that loads the files (its imports take about 150 MB).
MEMORY_LIMIT = 512 * 2**20
#: Peak resident memory of one load (MB), and its time (s).
PEAK_MB = 500
SECONDS = 2.0
#: Files per property: ``GISTHOMING_FUZZ_EXAMPLES`` for all, else each property's default
#: (about 3 seconds of loads each).
EXAMPLES = int(os.environ.get("GISTHOMING_FUZZ_EXAMPLES") or 0)


def fuzz(default: int) -> Any:
    """The settings of a property that loads ``default`` files in the default run."""
    return settings(
        max_examples=EXAMPLES or default,
        deadline=None,
        database=None,
        derandomize=not EXAMPLES,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                               HealthCheck.function_scoped_fixture],
    )

WORKER = r"""
import json, resource, sys, time, traceback
resource.setrlimit(resource.RLIMIT_AS, (int(sys.argv[1]), int(sys.argv[1])))
from gisthoming.errors import RouteFileError
from gisthoming.routefile import load_route

def peak_mb():
    try:
        with open("/proc/self/status") as f:
            return next(int(l.split()[1]) for l in f if l.startswith("VmHWM:")) / 1024
    except (OSError, StopIteration):
        return None

def reset_peak():
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass

print(json.dumps({"ready": True}), flush=True)
for line in sys.stdin:
    reset_peak()
    start = time.perf_counter()
    try:
        if line.startswith("!allocate "):  # a control of the limit itself
            bytearray(int(line.split()[1]))
            print(json.dumps({"outcome": "allocated"}), flush=True)
            continue
        route = load_route(line.rstrip("\n"))
        out = {"outcome": "route", "segments": list(route.segments)}
    except RouteFileError as exc:
        out = {"outcome": "RouteFileError", "message": str(exc)}
    except BaseException as exc:
        out = {"outcome": type(exc).__name__, "message": str(exc)[:500],
               "where": traceback.format_exc().splitlines()[-3:]}
    out["seconds"] = time.perf_counter() - start
    out["peak_mb"] = peak_mb()
    print(json.dumps(out), flush=True)
"""


class Loader:
    """The worker process: loads one file per request, restarted after it dies."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen[str] | None = None
        self.loads = 0

    def _start(self) -> subprocess.Popen[str]:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   MKL_NUM_THREADS="1")
        proc = subprocess.Popen([sys.executable, "-c", WORKER, str(MEMORY_LIMIT)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                env=env)
        assert proc.stdout is not None
        assert json.loads(proc.stdout.readline()) == {"ready": True}
        return proc

    def load(self, path: Path | str, timeout: float = 30.0) -> dict[str, Any]:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = self._start()
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(f"{path}\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if ready else ""
        if not line:
            self.close()
            return {"outcome": "no answer (crashed or hung)", "seconds": timeout}
        self.loads += 1
        result: dict[str, Any] = json.loads(line)
        return result

    def close(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


@pytest.fixture(scope="module")
def loader() -> Iterator[Loader]:
    worker = Loader()
    yield worker
    worker.close()


def unit_rows(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    x = np.abs(rng.normal(size=shape)) + 0.05
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


def small_route(storage: str, heading_columns: int, seed: int) -> Route:
    """A valid route of 3 paths, 2 to 4 segments each, over 12 frames."""
    config = Config().replace(**{"teach.storage": storage,
                                 "teach.heading_columns": heading_columns})
    rng = np.random.default_rng(seed)
    d, k = config.gist.size, config.teach.n_components
    dh = config.teach.heading_size(config.gist)
    n, paths = 12, []
    for offset in config.teach.path_offsets:
        s = int(rng.integers(2, 5))
        starts = np.concatenate([[0], np.sort(rng.choice(np.arange(1, n), s - 1,
                                                         replace=False))])
        components = np.stack([np.linalg.qr(rng.normal(size=(d, k)))[0].T for _ in range(s)])
        paths.append(PathModel(
            offset_px=offset, keyframes=unit_rows(rng, (s, d)), means=unit_rows(rng, (s, d)),
            components=components.astype(np.float32),
            eigenvalues=rng.uniform(0.01, 1, (s, k)).astype(np.float32),
            frame_counts=np.diff(np.append(starts, n)).astype(np.int64),
            start_frames=starts.astype(np.int64),
            contrast=rng.uniform(0.1, 0.5, s).astype(np.float32),
            heading_keyframes=unit_rows(rng, (s, dh)) if dh else None))
    speed = np.full(n, 0.3)
    speed[::3] = np.nan
    motion = TaughtMotion(np.arange(n) / 15.0, speed, np.linspace(-0.2, 0.2, n))
    return Route(config=config, paths=tuple(paths), n_frames=n, input_size=(640, 480),
                 motion=motion, metadata={"source": "fuzz", "skipped": [1, 2]})


BASES = [("float32", 20), ("float16", 20), ("q8", 20), ("q4", 20), ("float16", 0), ("q8", 0)]


class Bases(list[dict[str, bytes]]):
    """The members of each base route file (shown briefly in a failing example)."""

    def __repr__(self) -> str:
        return f"<{len(self)} base routes: {', '.join(f'{s}/{c}' for s, c in BASES)}>"


@pytest.fixture(scope="module")
def bases(tmp_path_factory: pytest.TempPathFactory) -> Bases:
    """The members of each base route file, as saved."""
    root = tmp_path_factory.mktemp("bases")
    out = Bases()
    for i, (storage, columns) in enumerate(BASES):
        path = root / f"base{i}.route"
        rf.save_route(small_route(storage, columns, i), path)
        out.append(members_of(path))
    return out


def check(loader: Loader, path: Path) -> dict[str, Any]:
    """Load ``path``: a route or a clean one-line RouteFileError, in bounded time and memory."""
    result = loader.load(path)
    assert result["outcome"] in ("route", "RouteFileError"), result
    if result["outcome"] == "RouteFileError":
        message = result["message"]
        assert message.startswith(f"{path}: ") and "\n" not in message, result
    assert result["seconds"] < SECONDS, result
    assert result["peak_mb"] is None or result["peak_mb"] < PEAK_MB, result
    return result


def write(tmp_path: Path, data: bytes, name: str = "fuzz.route") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


# --- values a crafted header holds ------------------------------------------------------------

EDGE_INTS = [0, 1, -1, 2, 3, 12, 13, 480, 2**15, 2**16, 2**31 - 1, 2**31, 2**32, 2**53 + 1,
             2**63 - 1, 2**63, 2**64, 10**6, 10**6 + 1, 10**9, 10**12, 10**30, 10**400]
ints = st.one_of(st.integers(-3, 40), st.sampled_from(EDGE_INTS),
                 st.sampled_from(EDGE_INTS).map(lambda v: -v),
                 st.integers(-(2**70), 2**70))
scalars = st.one_of(ints, st.floats(), st.booleans(), st.none(), st.text(max_size=12),
                    st.sampled_from(["float32", "float16", "q8", "uint8", "int8", "float64",
                                     "<f4", "raw", "q8", "", "gisthoming-route"]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=10)


def leaves(node: Any, at: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """The path of every value in a JSON document (containers included)."""
    yield at
    if isinstance(node, dict):
        for key, value in node.items():
            yield from leaves(value, (*at, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from leaves(value, (*at, i))


def get(node: Any, at: tuple[Any, ...]) -> Any:
    for key in at:
        node = node[key]
    return node


@st.composite
def edited_value(draw: st.DrawFn, current: Any) -> Any:
    """A value near ``current`` (a neighbour, a multiple, a longer or shorter list) or any."""
    options = [values]
    if isinstance(current, int) and not isinstance(current, bool):
        options += [st.integers(-3, 3).map(lambda d: current + d),
                    st.sampled_from([10, 1000, 10**6, 2**31]).map(lambda f: current * f),
                    st.sampled_from([float(current), str(current), [current]])]
    if isinstance(current, list):
        options += [st.lists(ints, max_size=5), st.just(current[:-1]),
                    st.just([*current, current[-1] if current else 0]),
                    st.just([v * 1000 if type(v) is int else v for v in current])]
    if isinstance(current, str):
        options += [st.just(current[:-1]), st.just(current.upper()), st.just(current + "\x00")]
    return draw(st.one_of(*options))


@given(data=st.data())
@fuzz(150)
def test_edited_header_fields(data: st.DataObject, bases: list[dict[str, bytes]],
                              loader: Loader, tmp_path: Path) -> None:
    """Any header field edited (or removed, or added), the checksum recomputed."""
    members = dict(bases[data.draw(st.integers(0, len(bases) - 1))])
    header = json.loads(members[HEADER_MEMBER])
    for _ in range(data.draw(st.integers(1, 3))):
        at = data.draw(st.sampled_from([p for p in leaves(header) if p]))
        parent, key = get(header, at[:-1]), at[-1]
        action = data.draw(st.sampled_from(["edit", "edit", "edit", "remove", "add"]))
        if action == "remove":
            del parent[key]
        elif action == "add" and isinstance(parent, dict):
            parent[data.draw(st.text(max_size=6))] = data.draw(values)
        else:
            parent[key] = data.draw(edited_value(get(header, at)))
    try:
        members[HEADER_MEMBER] = reseal(header)
    except (ValueError, TypeError):  # a value JSON cannot hold, e.g. NaN keys: not a file
        return
    check(loader, write(tmp_path, raw_zip([(n, *deflated(d)) for n, d in members.items()])))


# --- .npy members -------------------------------------------------------------------------------

DESCRS = ["<f4", "<f2", "<f8", ">f4", "|u1", "|i1", "<i4", "<i8", ">i4", "|O", "<U8", "|V16",
          "|b1", "<c8"]


def npy_header(text: str, version: int = 1) -> bytes:
    body = text.encode("latin1", "replace")
    size = 12 if version == 2 else 10
    body += b" " * ((64 - (size + len(body) + 1) % 64) % 64) + b"\n"
    length = struct.pack("<I" if version == 2 else "<H", len(body) % (2**32 if version == 2
                                                                      else 2**16))
    return b"\x93NUMPY" + bytes([version, 0]) + length + body


def npy_member(draw: Any, array: np.ndarray) -> tuple[bytes, str, list[int], str]:
    """(member bytes, descr, shape, payload sha256) of a crafted .npy of ``array``."""
    descr = draw(st.one_of(st.just(array.dtype.str), st.sampled_from(DESCRS)))
    shape = list(array.shape)
    shape = draw(st.one_of(st.just(shape), st.lists(ints.filter(lambda v: abs(v) < 2**64),
                                                    max_size=4)))
    fortran = draw(st.booleans()) if draw(st.integers(0, 4)) == 0 else False
    text = f"{{'descr': '{descr}', 'fortran_order': {fortran}, 'shape': {tuple(shape)}, }}"
    if draw(st.integers(0, 2)) == 0:  # garbage where the dictionary is
        text = draw(st.one_of(
            st.text(max_size=80), st.just("(" * 300 + ")" * 300),
            st.just("[" * 3000), st.just("{'descr': '<f4', 'shape': (10**12,)}"),
            st.just(text.replace("}", ""))))
    payload = array.tobytes()
    cut = draw(st.sampled_from(["same", "same", "short", "long", "empty"]))
    if cut == "short":
        payload = payload[: draw(st.integers(0, max(0, len(payload) - 1)))]
    elif cut == "long":
        payload += bytes(draw(st.integers(1, 65536)))
    elif cut == "empty":
        payload = b""
    head = npy_header(text, version=draw(st.sampled_from([1, 1, 2, 3])))
    return head + payload, descr, shape, hashlib.sha256(payload).hexdigest()


@given(data=st.data())
@fuzz(150)
def test_edited_npy_members(data: st.DataObject, bases: list[dict[str, bytes]],
                            loader: Loader, tmp_path: Path) -> None:
    """Array members with crafted .npy headers (huge or negative shapes, foreign dtypes,
    Fortran order, unparseable text) and payloads, the header's entry made to match or not."""
    base = bases[data.draw(st.integers(0, len(bases) - 1))]
    members = dict(base)
    header = json.loads(members[HEADER_MEMBER])
    names = [n for n in members if n != HEADER_MEMBER]
    for _ in range(data.draw(st.integers(1, 2))):
        name = data.draw(st.sampled_from(names))
        array = np.load(io.BytesIO(base[name]))
        member, descr, shape, sha = npy_member(data.draw, array)
        members[name] = member
        if data.draw(st.booleans()):  # the header says so too, checksums recomputed
            entry = header["arrays"][name.removesuffix(".npy")]
            entry["shape"], entry["sha256"] = shape, sha
            entry["dtype"] = data.draw(st.sampled_from([entry["dtype"], descr]))
    members[HEADER_MEMBER] = reseal(header)
    check(loader, write(tmp_path, raw_zip([(n, *deflated(d)) for n, d in members.items()])))


# --- zip bombs and large consistent routes ----------------------------------------------------


@given(data=st.data())
@fuzz(80)
def test_zip_bombs(data: st.DataObject, bases: list[dict[str, bytes]], loader: Loader,
                   tmp_path: Path) -> None:
    """A member (the header or an array) that decompresses to up to 64 MiB from a few KB, its
    size declared truly, as the original's, or anything."""
    members = dict(bases[data.draw(st.integers(0, len(bases) - 1))])
    name = data.draw(st.sampled_from(list(members)))
    keep = data.draw(st.sampled_from([0, 8, 128, len(members[name])]))
    fill = data.draw(st.sampled_from([0, 32, 0xFF]))
    stream, crc, size = bomb(members[name][:keep], fill, data.draw(st.sampled_from([1, 8, 64])))
    size = data.draw(st.one_of(st.just(size), st.just(len(members[name])),
                               st.integers(0, 2**32 - 1)))
    crc = data.draw(st.one_of(st.just(crc), st.integers(0, 2**32 - 1)))
    check(loader, write(tmp_path, raw_zip([(n, stream, crc, size) if n == name
                                           else (n, *deflated(d)) for n, d in members.items()])))


@given(data=st.data())
@fuzz(30)
def test_large_consistent_routes(data: st.DataObject, bases: list[dict[str, bytes]],
                                 loader: Loader, tmp_path: Path) -> None:
    """Every size consistent (frames, segments, shapes, checksums) and large, the arrays of
    zeros that compress a thousandfold: loaded in bounded memory, or refused by the ratio of
    their size to the file's."""
    members = dict(bases[data.draw(st.integers(0, len(bases) - 1))])
    header = json.loads(members[HEADER_MEMBER])
    n = data.draw(st.sampled_from([1, 2, 1000, 10**5, 10**6, 10**6 + 1]))
    segments = [data.draw(st.sampled_from([1, 2, 100, 1500])) for _ in header["paths"]]
    header["n_frames"] = n
    arrays: dict[str, np.ndarray] = {}
    for name, entry in header["arrays"].items():
        base, _, field = name.partition("/")
        length = n if base == "motion" else segments[int(base.removeprefix("path"))]
        shape = (length, *entry["shape"][1:])
        if field == "start_frames":
            a = np.minimum(np.arange(length), max(n - 1, 0)).astype(np.int32)
        elif field == "frame_counts":
            a = np.ones(length, np.int32)
        else:
            a = np.zeros(shape, np.dtype(entry["dtype"]))
        arrays[name] = a
        entry["shape"] = list(shape)
        entry["sha256"] = hashlib.sha256(a.tobytes()).hexdigest()
    for p, s in enumerate(segments):
        header["paths"][p]["n_segments"] = s
    out = [(HEADER_MEMBER, *deflated(reseal(header)))]
    out += [(name + ".npy", *deflated(npy(a), 1)) for name, a in arrays.items()]
    check(loader, write(tmp_path, raw_zip(out)))


# --- the archive ---------------------------------------------------------------------------------


@given(data=st.data())
@fuzz(60)
def test_edited_archives(data: st.DataObject, bases: list[dict[str, bytes]], loader: Loader,
                         tmp_path: Path) -> None:
    """Members missing, repeated, reordered, renamed, added, stored or compressed otherwise,
    flagged as encrypted; the central directory of another size."""
    members = list(bases[data.draw(st.integers(0, len(bases) - 1))].items())
    for _ in range(data.draw(st.integers(1, 3))):
        action = data.draw(st.sampled_from(["drop", "repeat", "swap", "rename", "add"]))
        i = data.draw(st.integers(0, len(members) - 1))
        if action == "drop" and len(members) > 1:
            members.pop(i)
        elif action == "repeat":
            members.insert(data.draw(st.integers(0, len(members))), members[i])
        elif action == "swap":
            j = data.draw(st.integers(0, len(members) - 1))
            members[i], members[j] = members[j], members[i]
        elif action == "rename":
            members[i] = (data.draw(st.sampled_from(
                ["../x.npy", "/etc/passwd", "", "gisthoming-route.JSON", "path9/keyframes.npy",
                 members[i][0] + "\x00", "motion\\timestamps.npy"])), members[i][1])
        else:
            members.insert(i, (data.draw(st.text(min_size=1, max_size=10)),
                               data.draw(st.binary(max_size=64))))
    method = data.draw(st.sampled_from([zipfile.ZIP_DEFLATED, zipfile.ZIP_DEFLATED,
                                        zipfile.ZIP_STORED, zipfile.ZIP_BZIP2,
                                        zipfile.ZIP_LZMA]))
    buf = io.BytesIO()
    with warnings.catch_warnings(), zipfile.ZipFile(buf, "w", method) as zf:
        warnings.simplefilter("ignore")  # "Duplicate name": what this file is made of
        for name, content in members:
            info = zipfile.ZipInfo(name or "x")
            info.compress_type = method
            if data.draw(st.integers(0, 20)) == 0:
                info.flag_bits |= 0x1  # says "encrypted"
            zf.writestr(info, content)
    raw = bytearray(buf.getvalue())
    if data.draw(st.integers(0, 5)) == 0:  # the end record counts other members
        at = raw.rfind(b"PK\x05\x06")
        struct.pack_into("<HH", raw, at + 8, *(data.draw(st.integers(0, 2**16 - 1)),) * 2)
    check(loader, write(tmp_path, bytes(raw)))


def test_the_properties_load_every_base_route(bases: list[dict[str, bytes]], loader: Loader,
                                              tmp_path: Path) -> None:
    """Control: the files the properties start from are valid routes."""
    for i, members in enumerate(bases):
        result = check(loader, write(tmp_path, raw_zip([(n, *deflated(d))
                                                        for n, d in members.items()]),
                                     f"base{i}.route"))
        assert result["outcome"] == "route", result


def test_the_worker_is_held_to_its_memory_limit(loader: Loader) -> None:
    """Control of the harness: the worker cannot take more memory than its limit."""
    assert loader.load(f"!allocate {64 * 2**20}")["outcome"] == "allocated"
    assert loader.load(f"!allocate {MEMORY_LIMIT}")["outcome"] == "MemoryError"
