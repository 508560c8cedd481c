"""Time and peak memory of ``gisthoming evaluate localization`` on a long synthetic pair.

Renders two drives of one long procedural corridor (``gisthoming.synthetic``: a taught drive
on the centre line, a repeat drive offset, swaying, darker and noisy), N frames each, as PNG
files in a temporary folder, then runs the command on them in a child process and prints its
wall time, its peak resident memory and its summary table.

    .venv/bin/python tools/localization_scale.py [--frames 3000] [--size 320x240]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

from gisthoming.synthetic import CorridorWorld, repeat_run, teach_run

STEP_M = 0.05
CHUNK = 200  # frames rendered at a time (a whole run would not fit the memory either)


def write_run(folder: Path, n: int, size: tuple[int, int], repeat: bool) -> None:
    """Render ``n`` frames of one drive into ``folder`` (f000000.png, ...)."""
    corridor = CorridorWorld(length_m=n * STEP_M + 2.0, seed=11).build()
    folder.mkdir(parents=True)
    w, h = size
    for first in range(0, n, CHUNK):
        last = min(n, first + CHUNK) - 1
        kw = {"step_m": STEP_M, "start_m": 0.5 + first * STEP_M,
              "end_m": 0.5 + last * STEP_M + 1e-6, "width": w, "height": h}
        run = repeat_run(corridor, **kw) if repeat else teach_run(corridor, **kw)
        for k, frame in enumerate(run.frames):
            cv2.imwrite(str(folder / f"f{first + k:06d}.png"), frame)


def main() -> int:
    """Render the pair, evaluate it, print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--size", default="320x240", help="WIDTHxHEIGHT of the frames")
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_run(Path(tmp) / "reference", args.frames, size, repeat=False)
        write_run(Path(tmp) / "query", args.frames, size, repeat=True)
        print(f"rendered 2 x {args.frames} frames of {args.size} in "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        cmd = [sys.executable, "-m", "gisthoming", "evaluate", "localization", "--reference",
               f"{tmp}/reference", "--query", f"{tmp}/query", "--ground-truth", "same",
               "--tolerance", "2", "-q"]
        t0 = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(out.stdout.rstrip())
    if out.returncode:
        print(out.stderr.rstrip(), file=sys.stderr)
        return out.returncode
    print(f"evaluate localization on {args.frames} + {args.frames} frames ({args.size}): "
          f"{wall / 60:.1f} min wall, peak memory {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
