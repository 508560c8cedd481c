"""Fuzzing the image-message decoder: any message is an image of its declared size or a clean
:class:`~gisthoming.errors.GisthomingError`, in bounded memory and time.

Each property runs in a child process (this file run as a script) whose address space is
limited (``RLIMIT_AS``) to what it holds after importing numpy, OpenCV, hypothesis and
gisthoming and decoding one image of each kind, plus a small headroom: a decoder that
allocated for what a message declares rather than for what it holds (``step = 2**31`` with
one row, a PNG header of 20000x20000 pixels) fails with ``MemoryError``, which is no clean
error. Every decode must also take less than 2 s.

The number of examples per property is small by default (a few seconds each, derandomized so
that CI runs are repeatable); ``GISTHOMING_FUZZ_EXAMPLES=N`` runs N random ones instead.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("hypothesis")

#: Examples per property in CI (a few seconds each on a 2-core machine).
CI_EXAMPLES = {"raw": 400, "compressed": 300}
#: Address space allowed above what the child holds before the property runs (about 310 MB
#: with numpy, OpenCV and hypothesis). Raw messages are at most 64 KiB here, so nothing
#: legitimate needs more than a few MB; a compressed image may decode to MAX_MESSAGE_PIXELS
#: (16.8 million) pixels, 96 MiB for the 16-bit colour PNG seed, with the decoder's buffers.
#: A decode that fails for want of memory fails the property.
HEADROOM_MB = {"raw": 16, "compressed": 128}
TIME_LIMIT_S = 2.0
#: Examples per hypothesis run; longer runs are several of them.
BATCH = 1000


def _examples(kind: str) -> tuple[int, bool]:
    """(examples, derandomize) for a property."""
    n = int(os.environ.get("GISTHOMING_FUZZ_EXAMPLES", "0") or 0)
    return (n, False) if n > 0 else (CI_EXAMPLES[kind], True)


@pytest.mark.parametrize("kind", ["raw", "compressed"])
def test_messages_decode_or_fail_cleanly_in_bounded_memory(kind: str) -> None:
    examples, _ = _examples(kind)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MALLOC_ARENA_MAX": "2"}  # fmt: skip
    timeout = max(120.0, examples * 0.5)
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), kind],
                          capture_output=True, text=True, timeout=timeout, env=env)  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-6000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["examples"] >= min(examples, 50)
    print(json.dumps(report))


# --- the child --------------------------------------------------------------------------------


def _child(kind: str) -> None:
    import array
    import resource
    import struct
    import time
    import zlib

    import cv2
    import numpy as np
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from gisthoming.errors import GisthomingError
    from gisthoming.imagemsg import (
        _LAYOUTS,
        MAX_MESSAGE_PIXELS,
        SUPPORTED_ENCODINGS,
        decode_compressed,
        decode_raw,
    )

    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    counter = {"examples": 0, "images": 0, "errors": 0}

    def checked(call, height=None, width=None):  # type: ignore[no-untyped-def]
        counter["examples"] += 1
        t0 = time.perf_counter()
        try:
            out = call()
        except GisthomingError as exc:  # not for want of memory: the limit must not be hit
            assert "memory" not in str(exc).lower(), str(exc)
            counter["errors"] += 1
            out = None
        elapsed = time.perf_counter() - t0
        assert elapsed < TIME_LIMIT_S, f"took {elapsed:.2f} s"
        if out is not None:
            counter["images"] += 1
            assert out.dtype == np.uint8 and out.flags.c_contiguous
            assert out.ndim == 2 or (out.ndim == 3 and out.shape[2] == 3), out.shape
            assert out.shape[0] * out.shape[1] <= MAX_MESSAGE_PIXELS
            if height is not None:
                assert out.shape[:2] == (height, width)

    # --- raw sensor_msgs/Image fields -------------------------------------------------------
    names = list(_LAYOUTS) + list(SUPPORTED_ENCODINGS) + [
        "MONO8", " bgr8 ", "Yuv422", "32FC1", "8UC2", "16SC1", "", "bayer_xyz8", "mono8\x00",
        "rgb8" * 20,
    ]  # fmt: skip
    big = st.sampled_from([2**16, 2**20, 2**24, 2**31 - 1, 2**31, 2**32 - 1, 2**40])
    wild_int = st.one_of(st.integers(-3, 70), st.integers(0, 2**33), big)
    # image sizes around MAX_MESSAGE_PIXELS and OpenCV's own limit (2**30 pixels)
    dimension = st.one_of(st.integers(0, 70), st.integers(1000, 40000), st.integers(0, 2**33), big)

    def payload(n: int, how: int) -> object:
        raw = rng.integers(0, 256, n, dtype=np.uint8).tobytes() if how % 2 else bytes(n)
        kind_of = how // 2
        if kind_of == 1:
            return bytearray(raw)
        if kind_of == 2:
            return memoryview(raw)
        if kind_of == 3:
            return np.frombuffer(raw, np.uint8)
        if kind_of == 4:
            return array.array("B", raw)
        return raw

    @st.composite
    def consistent(draw):  # type: ignore[no-untyped-def]
        """Fields that mostly fit: the size, a step of the row plus some padding, data of
        about height x step bytes."""
        encoding = draw(st.sampled_from(list(_LAYOUTS)))
        nbytes, channels, _ = _LAYOUTS[encoding]
        height, width = draw(st.integers(1, 40)), draw(st.integers(1, 40))
        row = width * channels * nbytes
        step = row + draw(st.sampled_from([0, 0, 0, 1, 2, 3, 8, -1]))
        n = height * step + draw(st.sampled_from([0, 0, 0, -1, -row, 1, 7, -(step - row)]))
        return height, width, encoding, step, max(0, n)

    text = st.text(max_size=12)

    @st.composite
    def wild(draw):  # type: ignore[no-untyped-def]
        encoding = draw(st.one_of(st.sampled_from(names), text))
        return (draw(wild_int), draw(wild_int), encoding, draw(wild_int),
                draw(st.integers(0, 1 << 16)))

    examples, derandomize = _examples(kind)
    # Long runs go in batches: hypothesis's own bookkeeping grows with a run's examples.
    batch = min(examples, BATCH)
    common = settings(max_examples=batch, derandomize=derandomize, deadline=None,
                      database=None, suppress_health_check=list(HealthCheck))

    @common
    @given(fields=st.one_of(consistent(), wild()), big_endian=st.sampled_from([0, 1, 2, True]),
           how=st.integers(0, 9))
    def raw_property(fields, big_endian, how):  # type: ignore[no-untyped-def]
        height, width, encoding, step, n = fields
        data = payload(n, how)
        checked(lambda: decode_raw(height, width, encoding, step, data,
                                   is_bigendian=bool(big_endian)),
                height if height > 0 else None, width)

    # --- sensor_msgs/CompressedImage data -------------------------------------------------
    def encode(ext: str, image: np.ndarray) -> bytes:
        ok, buf = cv2.imencode(ext, image)
        assert ok
        return buf.tobytes()

    small = rng.integers(0, 256, (12, 20, 3), dtype=np.uint8)
    seeds = {
        "png": encode(".png", small), "png16": encode(".png", small.astype(np.uint16) * 257),
        "pnggrey": encode(".png", small[:, :, 0]), "jpeg": encode(".jpg", small),
        "jpeggrey": encode(".jpg", small[:, :, 0]), "bmp": encode(".bmp", small),
        "webp": encode(".webp", small), "tiff": encode(".tiff", small),
        "ppm": encode(".ppm", small),
    }  # fmt: skip

    def resize_header(data: bytes, name: str, width: int, height: int) -> bytes:
        """The seed with its header's size changed (PNG with a valid CRC)."""
        b = bytearray(data)
        if name.startswith("png"):
            b[16:24] = struct.pack(">II", width % 2**32, height % 2**32)
            b[29:33] = struct.pack(">I", zlib.crc32(bytes(b[12:29])))
        elif name.startswith("jpeg"):
            at = next(i for i in range(2, len(b) - 9)
                      if b[i] == 0xFF and b[i + 1] in (0xC0, 0xC1, 0xC2))
            b[at + 5:at + 9] = struct.pack(">HH", height % 2**16, width % 2**16)
        elif name == "bmp":
            b[18:26] = struct.pack("<ii", width % 2**31, height % 2**31)
        elif name == "ppm":
            return f"P6\n{width} {height}\n255\n".encode() + data.split(b"\n", 3)[3]
        return bytes(b)

    @common
    @given(name=st.sampled_from(sorted(seeds)), width=dimension, height=dimension,
           resize=st.booleans(), cut=st.integers(0, 4000), flips=st.lists(
               st.tuples(st.integers(0, 4000), st.integers(0, 255)), max_size=4),
           junk=st.binary(max_size=40), mode=st.integers(0, 4),
           fmt=st.sampled_from(["png", "jpeg", "bgr8; jpeg compressed bgr8",
                                "16UC1; compressedDepth png", "", "tiff"]))
    def compressed_property(name, width, height, resize, cut, flips, junk, mode, fmt):  # type: ignore[no-untyped-def]
        data = seeds[name]
        if resize:
            data = resize_header(data, name, width, height)
        b = bytearray(data)
        for at, value in flips:
            if b:
                b[at % len(b)] = value
        if mode == 1:
            b = b[: cut % (len(b) + 1)]
        elif mode == 2:
            b = bytearray(junk) + b
        elif mode == 3:
            b = bytearray(junk)
        elif mode == 4:
            b = bytearray(12) + b  # a compressedDepth header
        blob = bytes(b)
        checked(lambda: decode_compressed(fmt, blob))

    # Warm up (codecs' first use allocates), then limit the address space.
    decode_raw(4, 4, "bgr8", 12, bytes(48))
    decode_raw(4, 4, "yuv422", 8, bytes(32))
    decode_raw(4, 4, "bayer_rggb16", 8, bytes(32))
    for data in seeds.values():
        decode_compressed("", data)
    # Hypothesis builds its table of the characters st.text may draw on first use (a list of
    # every code point, cached on disk afterwards); build it before the address space is
    # limited, or a first run in a fresh clone spends minutes failing to allocate it.
    text.validate()
    status = Path("/proc/self/status").read_text().splitlines()
    vm = next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmSize:"))
    limit = vm + HEADROOM_MB[kind] * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    t0 = time.perf_counter()
    for _ in range(-(-examples // batch)):
        (raw_property if kind == "raw" else compressed_property)()
    report = {"kind": kind, **counter, "seconds": round(time.perf_counter() - t0, 2),
              "address_space_mb": round(limit / 2**20), "before_mb": round(vm / 2**20)}
    print(json.dumps(report))


if __name__ == "__main__":
    _child(sys.argv[1])
