"""Heading (horizontal offset) accuracy on pairs of images of the same place.

The protocol of Krajník et al., "Image features for visual teach-and-repeat navigation in
changing environments" (Robotics and Autonomous Systems, 2016): reference frame i and query
frame i show the same place at different times (e.g. Stromovka autumn / winter). Every method
estimates the horizontal pixel offset of the query relative to the reference; an estimate is an
*error* when it differs from the hand-labelled offset by more than the tolerance (35 px at
1024 px image width, scaled with the width). Reported: the error rate and the median absolute
error.

Offsets file: one line per pair, ``dx dy`` (full-resolution pixels; content at column u of the
reference appears near column u + dx of the query -- gisthoming's convention, README
"Conventions"). Only ``dx`` is used. Blank lines and ``#`` comments are skipped.

Methods (one pass over the pairs):

``gisthoming``
    A one-frame route taught from the reference image with the default
    :class:`~gisthoming.config.Config`; ``Repeater(route).step(query).heading_px`` (defaults:
    ``heading_similarity="normalized"`` against the heading templates, fusion ``combined``,
    ``localization="aligned"``).
``gisthoming-path0``, ``gisthoming-path1``, ``gisthoming-path2``
    The same step's per-path ``offset_px`` (paths in ``teach.path_offsets`` order: left,
    centre, right window).
``gisthoming-thesis``
    The thesis: heading from the keyframes by cosine similarity
    (``heading_similarity="cosine"``), fusion ``weighted_mean``, and Algorithm 2's localization
    (``localization="algorithm2"``).
``gisthoming-cosine``
    The defaults with the thesis's heading (``heading_similarity="cosine"``, fusion
    ``weighted_mean``): gisthoming before the heading improvements.
``gisthoming-keyframe``
    The defaults on the route without its heading templates (as taught with
    ``teach.heading_columns=0``): the normalised similarity and combined curves on the
    6-column keyframes.
``gisthoming-mean``
    The defaults with fusion ``weighted_mean`` of the paths' peaks instead of the combined
    curve.
``orb-histogram``, ``ncc-thumbnail``, ``matsumoto-template``, ``mutual-information``
    See :mod:`~gisthoming.evaluation.heading_baselines`.

Published error rates on the full Stromovka dataset (Krajník et al. 2016, 35 px tolerance):
STAR+GRIEF 5.0 %, SpG+CNN 5.2 %, STAR+BRIEF 13.0 %, ORB+ORB 23.2 %.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gisthoming.config import Config
from gisthoming.errors import GisthomingError, RouteError
from gisthoming.evaluation import heading_baselines as hb
from gisthoming.evaluation.localization import Frames
from gisthoming.evaluation.metrics import json_safe, select_methods
from gisthoming.gist import GistExtractor
from gisthoming.preprocess import working_image
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.teach import Teacher

FloatArray = NDArray[np.float64]

DEFAULT_METHOD = "gisthoming"
TOLERANCE_PX_AT_1024 = 35.0
OUTPUT_FORMAT = "gisthoming-heading-evaluation"
PUBLISHED_ERROR_RATES = {
    "STAR+GRIEF": 0.050,
    "SpG+CNN": 0.052,
    "STAR+BRIEF": 0.130,
    "ORB+ORB": 0.232,
}
PUBLISHED_SOURCE = "Krajnik et al., RAS 2016, full Stromovka dataset, 35 px tolerance"


def default_tolerance(width: int) -> float:
    """The protocol's tolerance for an image width: ``35 * width / 1024`` pixels."""
    return TOLERANCE_PX_AT_1024 * width / 1024.0


def _pair(estimates: ArrayLike, labels: ArrayLike) -> tuple[FloatArray, FloatArray]:
    e = np.asarray(estimates, dtype=np.float64)
    g = np.asarray(labels, dtype=np.float64)
    if e.ndim != 1 or e.shape != g.shape:
        raise ValueError(f"estimates {e.shape} and labels {g.shape} must be equal 1-D shapes")
    return e, g


def abs_errors(estimates: ArrayLike, labels: ArrayLike) -> FloatArray:
    """``|estimate - label|`` of every pair (pixels).

    Parameters
    ----------
    estimates, labels : array-like of float, shape (N,)

    Returns
    -------
    ndarray of float64, shape (N,)
    """
    e, g = _pair(estimates, labels)
    out: FloatArray = np.abs(e - g)
    return out


def error_rate(estimates: ArrayLike, labels: ArrayLike, tolerance: float) -> float:
    """Fraction of pairs whose estimate is off by more than ``tolerance`` (NaN for none).

    Parameters
    ----------
    estimates, labels : array-like of float, shape (N,)
    tolerance : float
        Pixels; an error of exactly ``tolerance`` is still correct.

    Returns
    -------
    float
    """
    err = abs_errors(estimates, labels)
    return float(np.mean(err > tolerance)) if err.size else float("nan")


def median_abs_error(estimates: ArrayLike, labels: ArrayLike) -> float:
    """Median of ``|estimate - label|`` (pixels; NaN for no pair)."""
    err = abs_errors(estimates, labels)
    return float(np.median(err)) if err.size else float("nan")


def load_offsets(path: str | Path, n_pairs: int) -> FloatArray:
    """Read the labelled ``dx`` of the first ``n_pairs`` lines of an offsets file.

    Parameters
    ----------
    path : str or Path
        Lines ``dx dy`` (whitespace- or comma-separated numbers); blank lines and ``#``
        comments are skipped.
    n_pairs : int

    Returns
    -------
    ndarray of float64, shape (n_pairs,)

    Raises
    ------
    GisthomingError
        Missing or unreadable file, a malformed line (naming it), or fewer lines than pairs.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise GisthomingError(f"offsets file {p} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GisthomingError(f"cannot read offsets file {p}: {exc}") from None
    dx: list[float] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        parts = line.split()
        try:
            values = [float(v) for v in parts]
        except ValueError:
            values = []
        if len(values) != 2 or not all(np.isfinite(values)):
            raise GisthomingError(
                f"offsets file {p} line {lineno}: expected two numbers 'dx dy', got {raw.strip()!r}"
            )
        dx.append(values[0])
    if len(dx) < n_pairs:
        raise GisthomingError(
            f"offsets file {p} has {len(dx)} offset lines but there are {n_pairs} image pairs"
        )
    return np.asarray(dx[:n_pairs], dtype=np.float64)


@dataclass
class HeadingEvaluation:
    """Everything one heading evaluation produced.

    Attributes
    ----------
    dataset, settings : dict
        JSON-ready descriptions of the pairs and of how each method was run.
    labels : ndarray of float64, shape (N,)
        Labelled offsets (pixels).
    tolerance_px : float
    estimates : dict of str to ndarray of float64, shape (N,)
        Every method's estimates, ``gisthoming`` first.
    elapsed_s : float
    timings_s : dict of str to float
        Seconds spent in each method (gisthoming variants together under ``gisthoming``).
    """

    dataset: dict[str, Any]
    settings: dict[str, Any]
    labels: FloatArray
    tolerance_px: float
    estimates: dict[str, FloatArray]
    elapsed_s: float = 0.0
    timings_s: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, dict[str, float | int]]:
        """``{method: {"error_rate", "median_abs_error_px", "n_pairs"}}``."""
        return {
            name: {
                "error_rate": error_rate(e, self.labels, self.tolerance_px),
                "median_abs_error_px": median_abs_error(e, self.labels),
                "n_pairs": int(e.size),
            }
            for name, e in self.estimates.items()
        }

    def to_json(self) -> dict[str, Any]:
        """``{"dataset", "settings", "methods"}``: what ``--json`` prints."""
        return {
            "dataset": self.dataset,
            "settings": self.settings,
            "methods": json_safe(self.summary()),
        }

    def to_output(self) -> dict[str, Any]:
        """The self-describing record ``--output`` writes: summary plus per-pair estimates."""
        return {
            "format": OUTPUT_FORMAT,
            "version": 1,
            "description": (
                "Horizontal offset of query frame i relative to reference frame i, in "
                "full-resolution pixels (positive: content moved right in the query), by each "
                "method; an estimate is correct when |estimate - label| <= tolerance_px."
            ),
            "dataset": self.dataset,
            "settings": self.settings,
            "labels_px": self.labels.tolist(),
            "estimates_px": {
                name: [round(float(v), 3) for v in e] for name, e in self.estimates.items()
            },
            "correct": {
                name: [bool(v) for v in abs_errors(e, self.labels) <= self.tolerance_px]
                for name, e in self.estimates.items()
            },
            "methods": json_safe(self.summary()),
            "published_error_rates": {"source": PUBLISHED_SOURCE, **PUBLISHED_ERROR_RATES},
            "elapsed_s": round(self.elapsed_s, 3),
            "timings_s": {k: round(v, 3) for k, v in self.timings_s.items()},
        }

    def table(self) -> str:
        """A human-readable table, one line per method, and the published figures."""
        rows = [("method", "error rate", "median |err| px", "pairs")]
        for name, s in self.summary().items():
            rows.append(
                (
                    name,
                    f"{100 * s['error_rate']:.1f} %",
                    f"{s['median_abs_error_px']:.1f}",
                    str(s["n_pairs"]),
                )
            )
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines = [
            "  ".join(
                c.ljust(w) if i == 0 else c.rjust(w)
                for i, (c, w) in enumerate(zip(r, widths, strict=True))
            )
            for r in rows
        ]
        d = self.dataset
        head = (
            f"heading: reference {d['reference']}, query {d['query']}\n"
            f"offsets {d['offsets']}: {d['n_pairs']} pairs, {d['image_width']} px wide; "
            f"tolerance {self.tolerance_px:.1f} px; {self.elapsed_s:.1f} s"
        )
        published = ", ".join(f"{k} {100 * v:.1f} %" for k, v in PUBLISHED_ERROR_RATES.items())
        foot = (
            "error rate: pairs off by more than the tolerance; median |err|: median absolute "
            f"offset error\npublished ({PUBLISHED_SOURCE}): {published}"
        )
        return "\n".join([head, *lines, foot])


def method_names(n_paths: int) -> list[str]:
    """The method names in table order for a route of ``n_paths`` paths."""
    return [
        DEFAULT_METHOD,
        *(f"gisthoming-path{p}" for p in range(n_paths)),
        "gisthoming-thesis",
        "gisthoming-cosine",
        "gisthoming-keyframe",
        "gisthoming-mean",
        *hb.PEERS,
    ]


def evaluate_heading(
    reference: Frames,
    query: Frames,
    labels: ArrayLike,
    *,
    tolerance_px: float | None = None,
    offsets_source: str = "offsets",
    config: Config | None = None,
    methods: Sequence[str] | None = None,
    progress: bool = False,
) -> HeadingEvaluation:
    """Estimate the offset of every pair with every method.

    Parameters
    ----------
    reference, query : Frames
        N frames each; frame i of both shows the same place. All frames must be equally wide.
    labels : array-like of float, shape (N,)
        Labelled offsets ``dx`` (full-resolution pixels).
    tolerance_px : float, optional
        Default :func:`default_tolerance` of the image width.
    offsets_source : str
        Where the labels came from (for the report).
    config : Config, optional
        What every gisthoming method starts from (default ``Config()``): the route is taught
        and repeated with it, and the variants change only what they name.
    methods : sequence of str, optional
        Names from :func:`method_names` to run and report (default: all); the others are
        not computed.
    progress : bool
        Show a progress bar over the pairs on stderr.

    Returns
    -------
    HeadingEvaluation

    Raises
    ------
    GisthomingError
        No pairs, different numbers of frames or labels, frames of different widths, a bad
        tolerance, an unknown method, or a reference frame that cannot be taught (e.g.
        blank).
    """
    start = time.perf_counter()
    n = len(reference)
    if n == 0:
        raise GisthomingError("reference and query need at least one image each")
    if len(query) != n:
        raise GisthomingError(
            f"reference has {n} images but query has {len(query)}; pairs need equal numbers"
        )
    gt = np.asarray(labels, dtype=np.float64)
    if gt.shape != (n,):
        raise GisthomingError(f"{gt.size} labelled offsets for {n} image pairs")
    widths = {int(im.shape[1]) for im in (*reference.images, *query.images)}
    if len(widths) != 1:
        raise GisthomingError(
            f"all images must be equally wide (offsets are in pixels); widths {sorted(widths)}"
        )
    width = widths.pop()
    if tolerance_px is None:
        tol = default_tolerance(width)
    elif not (np.isfinite(tolerance_px) and tolerance_px > 0):
        raise GisthomingError(
            f"--tolerance must be a positive number of pixels, got {tolerance_px}"
        )
    else:
        tol = float(tolerance_px)

    cfg = Config() if config is None else config
    cosine = dataclasses.replace(cfg.repeat, heading_similarity="cosine", fusion="weighted_mean")
    variants = {
        "gisthoming-thesis": dataclasses.replace(cosine, localization="algorithm2"),
        "gisthoming-cosine": cosine,
        "gisthoming-keyframe": cfg.repeat,  # on the route without its heading templates
        "gisthoming-mean": dataclasses.replace(cfg.repeat, fusion="weighted_mean"),
    }
    n_paths = len(cfg.teach.path_offsets)
    try:
        names = select_methods(methods, method_names(n_paths))
    except ValueError as exc:
        raise GisthomingError(str(exc)) from None
    variants = {name: rcfg for name, rcfg in variants.items() if name in names}
    default_step = any(n == DEFAULT_METHOD or n.startswith("gisthoming-path") for n in names)
    gist_methods = default_step or bool(variants)
    est: dict[str, list[float]] = {name: [] for name in names}
    timings = {n: 0.0 for n in (DEFAULT_METHOD, *hb.PEERS)
               if n in names or (n == DEFAULT_METHOD and gist_methods)}
    extractor = GistExtractor(cfg.image, cfg.gist, cfg.teach.window[1])

    from tqdm import tqdm

    pairs = list(zip(reference.images, query.images, strict=True))
    bar = tqdm(
        pairs,
        desc="evaluate",
        unit="pair",
        disable=not progress or None,
        file=sys.stderr,
        dynamic_ncols=True,
        leave=False,
    )
    for i, (ref, qry) in enumerate(bar):
        t0 = time.perf_counter()
        if gist_methods:
            teacher = Teacher(cfg)
            teacher.add(ref)
            try:
                route = teacher.finish()
            except RouteError as exc:
                raise GisthomingError(f"reference image {reference.names[i]}: {exc}") from exc
            working, crop = working_image(qry, cfg.image)
            maps = extractor.maps(working)
        if default_step:
            res = Repeater(route, repeat=cfg.repeat, control=cfg.control).step_maps(
                maps, crop, image_width=width
            )
            if DEFAULT_METHOD in est:
                est[DEFAULT_METHOD].append(res.heading_px)
            for p, path in enumerate(res.paths):
                if f"gisthoming-path{p}" in est:
                    est[f"gisthoming-path{p}"].append(path.offset_px)
        for name, rcfg in variants.items():
            used = without_heading_templates(route) if name == "gisthoming-keyframe" else route
            r = Repeater(used, repeat=rcfg, control=cfg.control).step_maps(
                maps, crop, image_width=width
            )
            est[name].append(r.heading_px)
        t1 = time.perf_counter()
        if DEFAULT_METHOD in timings:
            timings[DEFAULT_METHOD] += t1 - t0
        for name, (offset, _) in hb.PEERS.items():
            if name in est:
                est[name].append(offset(ref, qry))
                t2 = time.perf_counter()
                timings[name] += t2 - t1
                t1 = t2
    bar.close()

    dataset = {
        "reference": reference.description,
        "query": query.description,
        "offsets": offsets_source,
        "n_pairs": n,
        "image_width": width,
    }
    settings = {
        "tolerance_px": tol,
        "tolerance_rule": "given" if tolerance_px is not None else "35 * width / 1024",
        "offset_convention": "content at column u of the reference appears near column "
        "u + offset of the query (full-resolution pixels)",
        "gisthoming": {
            "route": "one-frame route taught from the reference image with the "
            "configuration under 'config'" + (" (the defaults)" if config is None else ""),
            DEFAULT_METHOD: "Repeater(route).step(query).heading_px, the config's repeat settings "
            f"(heading_similarity={cfg.repeat.heading_similarity}, fusion={cfg.repeat.fusion}, "
            f"localization={cfg.repeat.localization}; "
            f"teach.heading_columns={cfg.teach.heading_columns})",
            "gisthoming-pathN": "the same step's paths[N].offset_px; path offsets "
            f"{list(cfg.teach.path_offsets)} working px",
            **{
                name: ", ".join(
                    f"{k}={getattr(rcfg, k)}"
                    for k in dataclasses.asdict(rcfg)
                    if getattr(rcfg, k) != getattr(cfg.repeat, k)
                )
                for name, rcfg in variants.items()
            },
        },
        **{name: settings for name, (_, settings) in hb.PEERS.items() if name in names},
        "methods": names,
        "config": cfg.to_dict(),
    }
    return HeadingEvaluation(
        dataset, settings, gt, tol,
        {name: np.asarray(v, dtype=np.float64) for name, v in est.items()},
        time.perf_counter() - start, timings,
    )  # fmt: skip


def plot_heading(result: HeadingEvaluation, path: str | Path) -> None:
    """Estimated vs labelled offset of every pair, one panel per method (PNG, atomic).

    Each panel shows the diagonal (estimate = label) with the tolerance band, correct
    estimates in blue and errors in red.

    Parameters
    ----------
    result : HeadingEvaluation
    path : str or Path

    Raises
    ------
    GisthomingError
        If matplotlib is missing or the file cannot be written.
    """
    from gisthoming.evaluation.plots import require_matplotlib

    plt = require_matplotlib()
    out = Path(path)
    names = list(result.estimates)
    cols = min(4, len(names))
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.4 * rows), squeeze=False)
    gt, tol = result.labels, result.tolerance_px
    allv = np.concatenate([gt, *result.estimates.values()])
    lo, hi = float(np.min(allv)) - tol, float(np.max(allv)) + tol
    line = np.array([lo, hi])
    summary = result.summary()
    for ax, name in zip(axes.ravel(), names, strict=False):
        e = result.estimates[name]
        ok = np.abs(e - gt) <= tol
        ax.fill_between(line, line - tol, line + tol, color="tab:green", alpha=0.2, lw=0)
        ax.plot(line, line, color="tab:green", lw=0.8)
        ax.scatter(gt[ok], e[ok], s=10, color="tab:blue", label="correct")
        ax.scatter(gt[~ok], e[~ok], s=12, color="tab:red", marker="x", label="error")
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_title(f"{name}: {100 * summary[name]['error_rate']:.1f} % errors", fontsize=9)
        ax.set_xlabel("labelled offset (px)", fontsize=8)
        ax.set_ylabel("estimated offset (px)", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    axes[0, 0].legend(loc="upper left", fontsize=7)
    fig.suptitle(f"heading offsets, tolerance +-{tol:.1f} px (green band)", fontsize=10)
    fig.tight_layout()
    tmp = out.with_name(f".{out.name}.tmp.png")
    try:
        fig.savefig(tmp, dpi=110, format="png")
        tmp.replace(out)
    except OSError as exc:
        raise GisthomingError(f"cannot write figure {out}: {exc.strerror}") from exc
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)


def without_heading_templates(route: Route) -> Route:
    """``route`` as if taught with ``teach.heading_columns=0`` (no heading templates)."""
    config = route.config.replace(**{"teach.heading_columns": 0})
    paths = tuple(dataclasses.replace(p, heading_keyframes=None) for p in route.paths)
    return dataclasses.replace(route, config=config, paths=paths)
