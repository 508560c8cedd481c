"""Crafted route files and images, and measuring what reading them costs.

Helpers of the tests that play an attacker: ZIP archives written byte by byte (members of any
declared size, DEFLATE data that expands a thousandfold), headers re-sealed with a recomputed
checksum, and a fresh interpreter that runs one step and reports its error, its time and its
peak memory.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

HEADER_MEMBER = "gisthoming-route.json"


def canonical_sha(header: dict[str, Any]) -> str:
    """The header checksum as ``gisthoming.routefile`` documents it."""
    body = {k: v for k, v in header.items() if k != "header_sha256"}
    return hashlib.sha256(
        json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()


def reseal(header: dict[str, Any]) -> bytes:
    """The header as JSON bytes, with its checksum recomputed."""
    header["header_sha256"] = canonical_sha(header)
    return json.dumps(header).encode()


def npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=False)
    return buf.getvalue()


def members_of(path: Path) -> dict[str, bytes]:
    """Every member of a ZIP archive, in order."""
    with zipfile.ZipFile(path) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def deflated(data: bytes, level: int = 6) -> tuple[bytes, int, int]:
    """(raw DEFLATE data, crc32, size) of ``data``: a member for :func:`raw_zip`."""
    c = zlib.compressobj(level, zlib.DEFLATED, -15)
    return c.compress(data) + c.flush(), zlib.crc32(data), len(data)


@functools.lru_cache(maxsize=8)
def bomb(prefix: bytes, fill: int, n_mib: int) -> tuple[bytes, int, int]:
    """A member of ``prefix`` then ``n_mib`` MiB of the byte ``fill``: about 1 KB per MiB."""
    chunk = bytes([fill]) * 2**20
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = c.compress(prefix) + c.compress(chunk) + c.flush(zlib.Z_FULL_FLUSH)
    block = c.compress(chunk) + c.flush(zlib.Z_FULL_FLUSH)  # the same for every further MiB
    crc = zlib.crc32(chunk, zlib.crc32(prefix))
    for _ in range(n_mib - 1):
        crc = zlib.crc32(chunk, crc)
    return head + block * (n_mib - 1) + c.flush(), crc, len(prefix) + n_mib * 2**20


def raw_zip(members: list[tuple[str, bytes, int, int]]) -> bytes:
    """A ZIP archive of ``(name, raw DEFLATE data, crc32, declared size)`` members."""
    out, central = bytearray(), bytearray()
    for name, data, crc, size in members:
        encoded = name.encode()
        offset = len(out)
        out += struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, 8, 0, 0x21, crc, len(data),
                           size, len(encoded), 0) + encoded + data
        central += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, 8, 0, 0x21, crc,
                               len(data), size, len(encoded), 0, 0, 0, 0, 0o644 << 16,
                               offset) + encoded
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(central),
                      len(out), 0)
    return bytes(out + central + end)


def rezip(members: dict[str, bytes], replace: dict[str, tuple[bytes, int, int]] | None = None
          ) -> bytes:
    """The archive of ``members`` (deflated), some given as ready-made :func:`raw_zip` data."""
    replace = replace or {}
    return raw_zip([(n, *(replace[n] if n in replace else deflated(d)))
                    for n, d in members.items()])


PEAK = r"""
def _peak_mb():
    # This program's own peak RSS (ru_maxrss also counts the process it was started from).
    import resource
    try:
        with open("/proc/self/status") as f:
            kb = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
    except (OSError, StopIteration):
        kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024
"""

MEASURE = PEAK + r"""
import importlib, json, sys, time
module, name = sys.argv[1].rsplit(".", 1)
func = getattr(importlib.import_module(module), name)
start = time.perf_counter()
try:
    func(*sys.argv[2:])
    out = {"error": None}
except BaseException as exc:
    out = {"error": type(exc).__name__, "message": str(exc)[:1000]}
out["seconds"] = time.perf_counter() - start
out["peak_mb"] = _peak_mb()
print(json.dumps(out))
"""

MEASURE_CHILD = r"""
import json, resource, subprocess, sys, time
start = time.perf_counter()
done = subprocess.run(sys.argv[1:], capture_output=True, text=True, check=False)
print(json.dumps({"status": done.returncode, "stdout": done.stdout, "stderr": done.stderr,
                  "seconds": time.perf_counter() - start,
                  "peak_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))
"""


def measured_call(function: str, *args: str | Path, timeout: float = 120) -> dict[str, Any]:
    """Call ``module.function(*args)`` in a fresh interpreter.

    Returns its ``error`` (the exception's type name, None) and ``message``, the ``seconds``
    of the call (imports excluded) and the interpreter's peak RSS ``peak_mb`` (imports
    included).
    """
    done = subprocess.run([sys.executable, "-c", MEASURE, function, *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, check=True)
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def measured_cli(*args: str | Path, timeout: float = 120) -> dict[str, Any]:
    """Run ``python -m gisthoming ARGS`` as the only child of a fresh interpreter.

    Returns its ``status``, ``stdout``, ``stderr``, ``seconds`` (start-up included) and peak
    RSS ``peak_mb``.
    """
    done = subprocess.run(
        [sys.executable, "-c", MEASURE_CHILD, sys.executable, "-m", "gisthoming",
         *map(str, args)], capture_output=True, text=True, timeout=timeout, check=True)
    result: dict[str, Any] = json.loads(done.stdout)
    return result
