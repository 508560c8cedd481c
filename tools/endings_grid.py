"""Run the route-endings grid of the simulator and print its results table.

Every combination of scenario, route ending and world seed is one ``gisthoming simulate ...
--trials N --json`` run, written to ``DIR/SCENARIO_ENDING_sSEED.json``; runs whose file exists
are not repeated, so an interrupted grid goes on where it stopped. ``atrium`` is the bundled
user world (``examples/worlds/atrium.xml``, which ends in open space); ``camera`` as an ending
is the scenario's default ending taught with ``--camera-only``.

    .venv/bin/python tools/endings_grid.py DIR [--seeds 0 7 1 2] [--trials 20]
        [--scenarios hallway turn tight atrium] [--endings wall doorway open] [--table-only]

The table gives, per scenario and ending, each seed's successes, median goal error and the
largest distance short of the goal at which a repeat declared itself finished.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORLDS = {"atrium": (ROOT / "examples/worlds/atrium.xml", ROOT / "examples/worlds/atrium.csv")}


def command(scenario: str, ending: str, seed: int, trials: int) -> list[str]:
    """The ``gisthoming simulate`` command line of one cell."""
    cmd = [sys.executable, "-m", "gisthoming", "simulate"]
    if scenario in WORLDS:
        world, route = WORLDS[scenario]
        cmd += ["--world", str(world), "--route", str(route)]
    else:
        cmd.append(scenario)
        if ending == "camera":
            cmd.append("--camera-only")
        elif ending != "corridor":
            cmd += ["--ending", ending]
    return [*cmd, "--seed", str(seed), "--trials", str(trials), "--json", "-q"]


def cells(scenarios: list[str], endings: list[str]) -> list[tuple[str, str]]:
    """(scenario, ending) rows: a user world has its own ending only."""
    out = []
    for s in scenarios:
        out += [(s, "open")] if s in WORLDS else [(s, e) for e in endings]
    return out


def _done(result: Path) -> bool:
    """Whether a cell's result file is there (an empty one is a run still writing it)."""
    return result.is_file() and result.stat().st_size > 0


def run(folder: Path, rows: list[tuple[str, str]], seeds: list[int], trials: int) -> None:
    """Run every missing cell, one after another (each run uses the machine's cores)."""
    folder.mkdir(parents=True, exist_ok=True)
    todo = [(s, e, seed) for seed in seeds for s, e in rows
            if not _done(folder / f"{s}_{e}_s{seed}.json")]
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    for k, (s, e, seed) in enumerate(todo, 1):
        out = folder / f"{s}_{e}_s{seed}.json"
        t0 = time.perf_counter()
        done = subprocess.run(command(s, e, seed, trials), capture_output=True, text=True,
                              env=env)
        # ``simulate`` exits with 1 where a trial failed: the cell's results are still there.
        if done.returncode not in (0, 1) or not done.stdout.strip():
            print(f"{s} {e} seed {seed} failed (exit status {done.returncode}):\n"
                  f"{done.stderr.strip()}", file=sys.stderr)
            continue
        tmp = out.with_suffix(".part")
        tmp.write_text(done.stdout)
        tmp.replace(out)
        print(f"[{k}/{len(todo)}] {s} {e} seed {seed}: {time.perf_counter() - t0:.0f} s",
              flush=True)


def table(folder: Path, rows: list[tuple[str, str]], seeds: list[int]) -> str:
    """The Markdown table of the cells found in ``folder``."""
    head = "| scenario | ending | " + " | ".join(f"seed {s}" for s in seeds) + " |"
    lines = [head, "|---|---|" + "---|" * len(seeds)]
    for s, e in rows:
        cols = []
        for seed in seeds:
            f = folder / f"{s}_{e}_s{seed}.json"
            if not _done(f):
                cols.append("")
                continue
            try:
                d = json.loads(f.read_text())
            except (OSError, ValueError):
                cols.append("unreadable")
                continue
            short = d.get("finish_short_max_m")
            short_txt = "" if short is None else f", {short:.2f} m"
            cols.append(f"{d['successes']}/{d['trials']}, {d['goal_error_m']:.3f} m{short_txt}")
        lines.append(f"| `{s}` | {e} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def main() -> int:
    """Run the grid (unless ``--table-only``) and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 7, 1, 2])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--scenarios", nargs="+", default=["hallway", "turn", "tight", "atrium"])
    ap.add_argument("--endings", nargs="+", default=["wall", "doorway", "open"])
    ap.add_argument("--table-only", action="store_true", help="print the table of what exists")
    args = ap.parse_args()
    if args.folder.exists() and not args.folder.is_dir():
        ap.error(f"{args.folder} is not a folder")
    rows = cells(args.scenarios, args.endings)
    if not args.table_only:
        run(args.folder, rows, args.seeds, args.trials)
    print(table(args.folder, rows, args.seeds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
