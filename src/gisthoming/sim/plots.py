"""Top-down plot of a simulated experiment (matplotlib, Agg; imported only when asked for).

The world's obstacles at robot height in grey, the taught path in black with the goal circle
(radius = goal tolerance), and every repeat trajectory: green when the trial succeeded, red when
it failed, starting at a dot.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gisthoming.errors import GisthomingError
from gisthoming.plotting import require_matplotlib
from gisthoming.sim.engine import Footprint
from gisthoming.sim.runs import Trial

MARGIN_M = 1.0


def plot_top_down(
    path: str | os.PathLike[str],
    *,
    footprints: Sequence[Footprint],
    taught: np.ndarray,
    trials: Sequence[Trial],
    goal_tolerance_m: float,
    title: str,
) -> Path:
    """Write the top-down plot to ``path`` (PNG, or any format matplotlib knows by suffix).

    Parameters
    ----------
    footprints : sequence of Footprint
    taught : ndarray, shape (n, 2) or (n, 3)
        The teach run's poses.
    trials : sequence of Trial
    goal_tolerance_m : float
    title : str

    Returns
    -------
    Path
        The file written.
    """
    plt = require_matplotlib()
    from matplotlib.patches import Circle, Polygon

    taught = np.asarray(taught)
    everything = [taught[:, :2]] + [t.trajectory[:, :2] for t in trials]
    lo = np.min([a.min(axis=0) for a in everything], axis=0) - MARGIN_M
    hi = np.max([a.max(axis=0) for a in everything], axis=0) + MARGIN_M
    span = hi - lo
    aspect = span[1] / max(span[0], 1e-6)
    fig_w = 10.0 if aspect < 1.0 else max(5.0, 8.0 / aspect)
    fig, ax = plt.subplots(figsize=(fig_w, min(10.0, max(3.0, fig_w * aspect + 1.2))))
    try:
        for f in footprints:
            centre = f.points.mean(axis=0)
            if np.any(centre < lo - 3) or np.any(centre > hi + 3):
                continue
            patch = (Polygon(f.points, closed=True) if f.kind == "polygon"
                     else Circle(tuple(f.points[0]), f.radius))
            patch.set(facecolor="0.75", edgecolor="0.55", linewidth=0.5, zorder=1)
            ax.add_patch(patch)
        ax.plot(taught[:, 0], taught[:, 1], color="black", lw=2.2, label="taught", zorder=3)
        goal = taught[-1, :2]
        ax.add_patch(Circle(tuple(goal), goal_tolerance_m, fill=False, ls="--", color="black",
                            zorder=3))
        for i, t in enumerate(trials):
            colour = "tab:green" if t.score.success else "tab:red"
            label = None
            if i == next(k for k, u in enumerate(trials) if u.score.success == t.score.success):
                label = "repeat, success" if t.score.success else "repeat, failed"
            ax.plot(t.trajectory[:, 0], t.trajectory[:, 1], color=colour, lw=1.0, alpha=0.8,
                    label=label, zorder=4)
            ax.plot(*t.trajectory[0, :2], "o", color=colour, ms=3, zorder=5)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        out = Path(path)
        tmp = out.with_name(f".{out.name}.tmp{out.suffix}")
        try:
            fig.savefig(tmp, dpi=110)
            tmp.replace(out)
        except (OSError, ValueError) as exc:
            raise GisthomingError(f"cannot write plot {out}: {exc}") from exc
        finally:
            tmp.unlink(missing_ok=True)
    finally:
        plt.close(fig)
    return out
