"""``gisthoming evaluate``: the command group, and ``evaluate localization`` on two runs.

::

    gisthoming evaluate localization --reference DIR --query DIR --ground-truth FILE|same
        [--tolerance N] [--threshold RAD] [--config FILE.json] [--method NAME ...]
        [--json] [--plot FILE.png] [--output RESULTS.json] [-q]
    gisthoming evaluate heading ...         (see gisthoming.evaluation.heading_cli)

Argument parsing stays here; :func:`~gisthoming.evaluation.localization.evaluate_localization`
does the work. User errors raise :class:`~gisthoming.errors.GisthomingError` (one line; the
main command prints ``gisthoming: error: ...`` and exits with status 2).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gisthoming.commandline import ArgumentParser, check_writable, config_from_args, run_command
from gisthoming.errors import GisthomingError
from gisthoming.evaluation.heading_cli import add_heading_parser, chosen_methods
from gisthoming.jsonio import write_json_atomic

__all__ = ["add_subcommand", "build_parser", "chosen_methods", "cmd_localization", "main"]


def add_subcommand(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``evaluate localization|heading`` to a parser's subparsers (``add_subparsers()``).

    The subcommands set ``func`` to :func:`cmd_localization` and
    :func:`~gisthoming.evaluation.heading_cli.cmd_heading`, which return the exit status and
    raise :class:`~gisthoming.errors.GisthomingError` on user errors.
    """
    p: argparse.ArgumentParser = subparsers.add_parser(
        "evaluate", help="measure localization and heading accuracy against ground truth",
        description="Measure gisthoming beside baseline methods against ground truth. "
        "localization: which taught frame each query frame of a second run shows (Recall@1, "
        "median frame error). heading: the horizontal offset between the images of each "
        "reference/query pair (error rate beyond a tolerance, median error in px).",
    )  # fmt: skip
    sub = p.add_subparsers(dest="evaluate_command", required=True, parser_class=type(p))
    loc = sub.add_parser(
        "localization", help="Recall@1 of gisthoming and baselines on a reference/query pair",
        description=(
            "Teach a route from the reference frames, localize every query frame with each "
            "method (gisthoming, eigensegment-k2/k10/k50, keyframe, thumbnail-sad; global and "
            "tracking) and report Recall@1 (the share of scored query frames localized within "
            "their ground-truth range) and the median frame error, as a table or JSON."
        ),
    )  # fmt: skip
    loc.add_argument("--reference", required=True, metavar="DIR",
                     help="folder of reference (taught) images, in natural name order")
    loc.add_argument("--query", required=True, metavar="DIR",
                     help="folder of query (repeat) images, in natural name order")
    loc.add_argument("--ground-truth", required=True, metavar="FILE|same",
                     help="CSV with header query,ref_first,ref_last (inclusive ranges), or "
                     "'same': query q matches reference q-N..q+N (N = --tolerance)")
    loc.add_argument("--tolerance", type=int, metavar="N",
                     help="with --ground-truth same: frames either side that count as "
                     "correct (default 0)")
    loc.add_argument("--threshold", type=float, metavar="RAD",
                     help="segmentation threshold of every taught route (default 0.25 rad)")
    loc.add_argument("--config", metavar="FILE.json",
                     help="gisthoming configuration sections every method starts from, as for "
                     "'gisthoming teach --config' (e.g. {\"repeat\": {\"pace_change\": 0.1}})")
    loc.add_argument("--method", action="append", metavar="NAME",
                     help="run and report only this method (repeat the option or separate "
                     "names by commas; default: every method)")
    loc.add_argument("--jumps", type=int, metavar="N",
                     help="splice the query run with N seeded jumps (forward and back) and "
                     "report, per tracking method, the frames to detect (gisthoming's lost "
                     "state) and to recover each jump")
    loc.add_argument("--seed", type=int, default=0,
                     help="seed of the --jumps (default 0)")
    loc.add_argument("--json", action="store_true",
                     help='print {"dataset", "settings", "methods"} as JSON instead of a table')
    loc.add_argument("--plot", metavar="FILE.png",
                     help="write a figure (needs matplotlib: pip install 'gisthoming[plots]')")
    loc.add_argument("--output", metavar="RESULTS.json",
                     help="write settings, per-query answers and the summary as JSON")
    loc.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    loc.set_defaults(func=cmd_localization)
    add_heading_parser(sub)
    return p


def cmd_localization(args: argparse.Namespace) -> int:
    """Run ``evaluate localization`` from parsed arguments; return the exit status."""
    from gisthoming.evaluation.groundtruth import load_ground_truth, same_index_ground_truth
    from gisthoming.evaluation.localization import METHODS, evaluate_localization, load_frames

    base = config_from_args(argparse.Namespace(config=args.config))
    methods = chosen_methods(args.method, METHODS)
    same = args.ground_truth == "same"
    if args.tolerance is not None and not same:
        raise GisthomingError("--tolerance is only used with --ground-truth same")
    plot = Path(args.plot) if args.plot else None
    if plot is not None:
        from gisthoming.plotting import require_matplotlib

        require_matplotlib()  # fail before the long run, not after
        check_writable(plot)
    output = Path(args.output) if args.output else None
    if output is not None:
        check_writable(output)
    reference = load_frames(args.reference, "reference")
    query = load_frames(args.query, "query")
    if same:
        gt = same_index_ground_truth(len(query), len(reference), args.tolerance or 0)
    else:
        gt = load_ground_truth(args.ground_truth, len(query), len(reference))
    cut = None
    if args.jumps is not None:
        from gisthoming.evaluation.jumps import Reordered, splice, spliced_ground_truth
        from gisthoming.evaluation.localization import Frames

        cut = splice(len(query), args.jumps, args.seed)
        query = Frames(Reordered(query.images, cut.order),
                       [query.names[int(k)] for k in cut.order],
                       f"{query.description}, spliced with {args.jumps} jumps (seed "
                       f"{args.seed})")
        gt = spliced_ground_truth(gt, cut)
    show = not args.quiet and sys.stderr.isatty()
    result = evaluate_localization(reference, query, gt, threshold_rad=args.threshold,
                                   config=base, methods=methods, progress=show)
    jumps = None
    if cut is not None:
        from gisthoming.evaluation.jumps import jump_figures

        jumps = {name: jump_figures(m.tracking_answers, result.ground_truth, cut,
                                    m.tracking_states)
                 for name, m in result.methods.items() if name != "dead-reckoning"}
        result.settings["jumps"] = {"seed": args.seed, "at": cut.jumps.tolist(),
                                    "moved_frames": cut.moved(), "order": cut.order.tolist()}
    if output is not None:
        record = result.to_output()
        if jumps is not None:
            record["jumps"] = jumps
        write_json_atomic(output, record)
    if plot is not None:
        from gisthoming.evaluation.plots import plot_localization

        plot_localization(result, plot)
    if args.json:
        record = result.to_json()
        if jumps is not None:
            record["jumps"] = jumps
        print(json.dumps(record, indent=2))
    else:
        print(result.table())
        if jumps is not None and cut is not None:
            from gisthoming.evaluation.jumps import jump_table

            print(jump_table(jumps, cut))
        for what, path in (("results", output), ("figure", plot)):
            if path is not None:
                print(f"wrote {what} {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """A stand-alone parser (``python -m gisthoming.evaluation.cli localization ...``)."""
    p = ArgumentParser(prog="gisthoming")
    sub = p.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    add_subcommand(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the stand-alone command line; return the exit status (2 on user errors)."""
    args = build_parser().parse_args(["evaluate", *(sys.argv[1:] if argv is None else argv)])
    return run_command(args.func, args, "gisthoming")


if __name__ == "__main__":
    raise SystemExit(main())
