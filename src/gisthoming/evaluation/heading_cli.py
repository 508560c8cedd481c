"""``gisthoming evaluate heading``: heading-offset accuracy of every method on image pairs.

::

    gisthoming evaluate heading --reference DIR --query DIR --offsets FILE
        [--tolerance PX] [--config FILE.json] [--method NAME ...] [--json]
        [--plot FILE.png] [--output RESULTS.json] [-q]

Argument parsing stays here; :func:`~gisthoming.evaluation.heading.evaluate_heading` does the
work. User errors raise :class:`~gisthoming.errors.GisthomingError` (one line).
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
from gisthoming.jsonio import write_json_atomic

__all__ = ["add_heading_parser", "chosen_methods", "cmd_heading", "main"]


def add_heading_parser(evaluate_subparsers: Any) -> argparse.ArgumentParser:
    """Add ``heading`` to the subparsers of the ``evaluate`` group.

    The subcommand sets ``func`` to :func:`cmd_heading`, which returns the exit status and
    raises :class:`~gisthoming.errors.GisthomingError` on user errors.
    """
    p: argparse.ArgumentParser = evaluate_subparsers.add_parser(
        "heading", help="heading-offset error rate of gisthoming and baselines on image pairs",
        description=(
            "For every image pair (reference frame i, query frame i: the same place at "
            "different times) estimate the horizontal offset of the query with each method "
            "(gisthoming and its per-path / fusion variants, orb-histogram, ncc-thumbnail, "
            "matsumoto-template, mutual-information) and "
            "report the error rate (off by more than the tolerance) and the median absolute "
            "error, as in Krajnik et al. (RAS 2016)."
        ),
    )  # fmt: skip
    p.add_argument(
        "--reference",
        required=True,
        metavar="DIR",
        help="folder of reference images, in natural name order",
    )
    p.add_argument(
        "--query",
        required=True,
        metavar="DIR",
        help="folder of query images (same number), in natural name order",
    )
    p.add_argument(
        "--offsets",
        required=True,
        metavar="FILE",
        help="one line 'dx dy' per pair (full-resolution px; content at column u of "
        "the reference appears near u + dx in the query)",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        metavar="PX",
        help="largest correct error in px (default 35 * image width / 1024)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help='print {"dataset", "settings", "methods"} as JSON instead of a table',
    )
    p.add_argument(
        "--plot",
        metavar="FILE.png",
        help="write a figure (needs matplotlib: pip install 'gisthoming[plots]')",
    )
    p.add_argument(
        "--output",
        metavar="RESULTS.json",
        help="write settings, per-pair estimates and the summary as JSON",
    )
    p.add_argument(
        "--config",
        metavar="FILE.json",
        help="gisthoming configuration sections the gisthoming methods start from, as for "
        "'gisthoming teach --config' (e.g. {\"teach\": {\"heading_columns\": 40}})",
    )
    p.add_argument(
        "--method",
        action="append",
        metavar="NAME",
        help="run and report only this method (repeat the option or separate names by "
        "commas; default: every method)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_heading)
    return p


def cmd_heading(args: argparse.Namespace) -> int:
    """Run ``evaluate heading`` from parsed arguments; return the exit status."""
    from gisthoming.evaluation.heading import (
        evaluate_heading,
        load_offsets,
        method_names,
        plot_heading,
    )
    from gisthoming.evaluation.localization import load_frames

    config = config_from_args(argparse.Namespace(config=args.config))
    methods = chosen_methods(args.method, method_names(len(config.teach.path_offsets)))

    if args.tolerance is not None and not args.tolerance > 0:
        raise GisthomingError(
            f"--tolerance must be a positive number of pixels, got {args.tolerance}"
        )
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
    if len(reference) != len(query):
        raise GisthomingError(
            f"reference has {len(reference)} images but query has {len(query)}; "
            "pairs need equal numbers"
        )
    labels = load_offsets(args.offsets, len(reference))
    show = not args.quiet and sys.stderr.isatty()
    result = evaluate_heading(
        reference,
        query,
        labels,
        tolerance_px=args.tolerance,
        offsets_source=str(args.offsets),
        config=config,
        methods=methods,
        progress=show,
    )
    if output is not None:
        write_json_atomic(output, result.to_output())
    if plot is not None:
        plot_heading(result, plot)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    else:
        print(result.table())
        for what, path in (("results", output), ("figure", plot)):
            if path is not None:
                print(f"wrote {what} {path}")
    return 0


def chosen_methods(requested: Sequence[str] | None, available: Sequence[str]) -> list[str]:
    """``--method`` values checked against a command's methods (in their order).

    Raises
    ------
    GisthomingError
        Naming an unknown method.
    """
    from gisthoming.evaluation.metrics import select_methods

    try:
        return select_methods(requested, available)
    except ValueError as exc:
        raise GisthomingError(f"--method: {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``heading`` stand-alone (``argv`` without ``heading``); return the exit status."""
    parser = ArgumentParser(prog="gisthoming evaluate")
    add_heading_parser(parser.add_subparsers(dest="evaluate_command", required=True,
                                             parser_class=ArgumentParser))
    args = parser.parse_args(["heading", *(sys.argv[1:] if argv is None else argv)])
    return run_command(args.func, args, "gisthoming")


if __name__ == "__main__":
    raise SystemExit(main())
