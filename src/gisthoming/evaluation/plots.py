"""The evaluation figure (matplotlib, Agg backend, imported only when a figure is asked for).

Left: thesis Fig. 4.2 for the middle scored query frame -- the similarity of the query to every
segment of the centre path, by eigensegment reconstruction (one curve per number of components)
and by direct keyframe comparison, with the correct segments shaded. Right: the query x
reference single-frame eigensegment similarity (the configured number of components, centre
path), the ground-truth band, and the global and tracking answers of ``gisthoming`` (of the
first method evaluated where ``gisthoming`` was not).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gisthoming.errors import GisthomingError
from gisthoming.plotting import require_matplotlib

if TYPE_CHECKING:
    from gisthoming.evaluation.localization import LocalizationEvaluation

__all__ = ["plot_localization", "require_matplotlib"]


def plot_localization(result: LocalizationEvaluation, path: str | Path) -> None:
    """Write the figure of an evaluation to ``path`` (PNG; atomic: temp file + rename).

    Parameters
    ----------
    result : LocalizationEvaluation
    path : str or Path
    """
    from gisthoming.evaluation.localization import DEFAULT_METHOD

    plt = require_matplotlib()
    out = Path(path)
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 5.2))
    curves = result.curves
    if curves is not None:
        x = np.arange(curves.keyframe.size)
        for s in np.flatnonzero(curves.correct):
            left.axvspan(s - 0.5, s + 0.5, color="tab:green", alpha=0.25, lw=0)
        for name, curve in curves.reconstruction.items():
            if name == DEFAULT_METHOD:
                continue
            left.plot(x, curve, lw=1.2, label=f"{name} reconstruction")
        left.plot(x, curves.keyframe, lw=1.2, color="black", ls="--", label="keyframe cosine")
        left.plot([], [], color="tab:green", alpha=0.4, lw=6, label="correct segment(s)")
        left.set_xlabel("segment (centre path)")
        left.set_ylabel("similarity")
        left.set_title(f"query frame {curves.query}: similarity to every segment")
        left.legend(loc="lower right", fontsize=8)
    sim = result.similarity
    image = right.imshow(sim, aspect="auto", origin="upper", cmap="viridis",
                         interpolation="nearest")
    fig.colorbar(image, ax=right, label="reconstruction similarity")
    gt = result.ground_truth
    right.plot(gt.first - 0.5, gt.query, color="white", lw=0.8)
    right.plot(gt.last + 0.5, gt.query, color="white", lw=0.8, label="ground truth")
    # The answers of gisthoming, or of the first method evaluated without it.
    shown = DEFAULT_METHOD if DEFAULT_METHOD in result.methods else next(iter(result.methods))
    method = result.methods[shown]
    q = np.arange(sim.shape[0])
    right.scatter(method.global_answers, q, s=9, marker="x", color="tab:red", label="global")
    right.scatter(method.tracking_answers, q, s=9, marker="o", facecolors="none",
                  edgecolors="tab:orange", label="tracking")
    right.set_xlim(-0.5, sim.shape[1] - 0.5)
    right.set_ylim(sim.shape[0] - 0.5, -0.5)
    right.set_xlabel("reference frame")
    right.set_ylabel("query frame")
    right.set_title(f"eigensegment similarity; answers of {shown}")
    right.legend(loc="lower left", fontsize=8)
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
