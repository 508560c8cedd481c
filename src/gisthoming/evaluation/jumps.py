"""Jumps in the query run: does a method that keeps a state notice them and recover.

``evaluate localization --jumps N`` splices the query run: it is cut into N + 1 stretches of
about equal length, and after each stretch the sequence jumps (forward or back, drawn with
``--seed``) to another place of the run at least :data:`MIN_JUMP_SHARE` of its length away, and
goes on from there. Every spliced frame keeps its own ground truth, so the usual table is
measured on the spliced run. For each method that keeps a state (its *tracking* answers) and
each jump this module reports:

* ``recover_frames``: frames from the jump until the method's answers are correct and stay
  correct up to the next jump (scored frames only; None: never);
* ``detect_frames`` (``gisthoming`` only, the method with a localization state,
  :mod:`gisthoming.lost`): frames from the jump until the state becomes ``lost`` (0 where it
  was lost already, searching the whole route; None: never);
* Recall@1 over the frames after each recovery (the frames that count once the method has
  found the place again).

Pure numpy on the evaluation's answers; the splicing itself is index arithmetic.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import GisthomingError
from gisthoming.evaluation.groundtruth import GroundTruth

IntArray = NDArray[np.int64]

#: A jump moves at least this share of the query run's length.
MIN_JUMP_SHARE = 0.15

#: Stretches between jumps are at least this many frames.
MIN_STRETCH = 4


@dataclass(frozen=True)
class Splice:
    """A query run with jumps.

    Attributes
    ----------
    order : ndarray of int64, shape (M,)
        The original query frame shown at each spliced position.
    jumps : ndarray of int64, shape (N,)
        Spliced positions of the first frame after each jump.
    """

    order: IntArray
    jumps: IntArray

    def moved(self) -> list[int]:
        """Query frames each jump moved (negative: back)."""
        return [int(self.order[j] - self.order[j - 1] - 1) for j in self.jumps]


def splice(n_query: int, jumps: int, seed: int = 0) -> Splice:
    """Cut ``n_query`` frames into ``jumps + 1`` stretches joined by seeded jumps.

    Raises
    ------
    GisthomingError
        ``jumps`` < 1, or too many for the run (stretches under :data:`MIN_STRETCH` frames).
    """
    if jumps < 1:
        raise GisthomingError(f"--jumps must be >= 1, got {jumps}")
    length = n_query // (jumps + 1)
    if length < MIN_STRETCH:
        raise GisthomingError(f"--jumps {jumps} is too many for a query run of {n_query} frames "
                              f"(at most {max(0, n_query // MIN_STRETCH - 1)})")
    rng = np.random.default_rng(seed)
    gap = max(2, round(MIN_JUMP_SHARE * n_query))
    order: list[int] = list(range(length))
    starts: list[int] = []
    for _ in range(jumps):
        here = order[-1]
        ahead = list(range(here + 1 + gap, n_query - length + 1))
        behind = list(range(0, max(0, here + 1 - gap)))
        choices = (ahead, behind) if rng.uniform() < 0.5 else (behind, ahead)
        pool = choices[0] or choices[1]
        if not pool:
            raise GisthomingError(f"--jumps {jumps}: no place {gap} frames from query frame "
                                  f"{here} to jump to")
        to = int(rng.choice(pool))
        starts.append(len(order))
        order.extend(range(to, to + length))
    return Splice(np.asarray(order, dtype=np.int64), np.asarray(starts, dtype=np.int64))


class Reordered(Sequence[Any]):
    """A sequence shown in another order (the spliced query images, read on use)."""

    def __init__(self, items: Sequence[Any], order: IntArray) -> None:
        self.items, self.order = items, order

    def __len__(self) -> int:
        return int(self.order.size)

    @overload
    def __getitem__(self, index: int) -> Any: ...

    @overload
    def __getitem__(self, index: slice) -> list[Any]: ...

    def __getitem__(self, index: int | slice) -> Any:
        if isinstance(index, slice):
            return [self.items[int(self.order[k])] for k in range(*index.indices(len(self)))]
        return self.items[int(self.order[index])]


def spliced_ground_truth(gt: GroundTruth, cut: Splice) -> GroundTruth:
    """The ground truth of the spliced run: every position gets its query frame's."""
    row = {int(q): k for k, q in enumerate(gt.query)}
    keep = [(i, row[int(q)]) for i, q in enumerate(cut.order) if int(q) in row]
    pos = np.asarray([i for i, _ in keep], dtype=np.int64)
    idx = np.asarray([k for _, k in keep], dtype=np.int64)
    return GroundTruth(pos, gt.first[idx], gt.last[idx],
                       f"{gt.source}, spliced with {cut.jumps.size} jumps")


def jump_figures(answers: IntArray, gt: GroundTruth, cut: Splice,
                 states: Sequence[str] | None = None) -> dict[str, Any]:
    """One method's figures over the jumps (see the module docstring).

    Parameters
    ----------
    answers : ndarray of int64, shape (M,)
        The method's tracking answers on the spliced run.
    gt : GroundTruth
        The spliced run's (:func:`spliced_ground_truth`).
    states : sequence of str, length M, optional
        The localization state per frame (gisthoming).
    """
    m = int(cut.order.size)
    scored = np.zeros(m, dtype=bool)
    correct = np.zeros(m, dtype=bool)
    scored[gt.query] = True
    correct[gt.query] = (answers[gt.query] >= gt.first) & (answers[gt.query] <= gt.last)
    ends = [*cut.jumps[1:].tolist(), m]
    recover: list[int | None] = []
    detect: list[int | None] = []
    after_hits = after_n = 0
    for start, end in zip(cut.jumps.tolist(), ends, strict=True):
        wrong = [k for k in range(start, end) if scored[k] and not correct[k]]
        first_good = start if not wrong else wrong[-1] + 1
        found = first_good < end and scored[first_good:end].any()
        recover.append(first_good - start if found else None)
        if found:
            after_hits += int(correct[first_good:end].sum())
            after_n += int(scored[first_good:end].sum())
        if states is not None:
            if states[start - 1] == "lost":  # already searching the whole route
                detect.append(0)
            else:
                entered = [k for k in range(start, end)
                           if states[k] == "lost" and states[k - 1] != "lost"]
                detect.append(entered[0] - start if entered else None)
    got = [r for r in recover if r is not None]
    out: dict[str, Any] = {
        "jumps": len(recover),
        "recovered": len(got),
        "recover_frames": recover,
        "recover_frames_median": float(np.median(got)) if got else None,
        "recall_at_1_after_recovery": round(after_hits / after_n, 4) if after_n else None,
    }
    if states is not None:
        seen = [d for d in detect if d is not None]
        out.update(detected=len(seen), detect_frames=detect,
                   detect_frames_median=float(np.median(seen)) if seen else None)
    return out


def jump_table(figures: dict[str, dict[str, Any]], cut: Splice) -> str:
    """The per-method jump figures as text, one line per method."""
    moved = ", ".join(f"{v:+d}" for v in cut.moved())
    rows = [("method (tracking)", "detected", "med detect", "recovered", "med recover",
             "R@1 after")]
    for name, f in figures.items():
        det = f"{f['detected']}/{f['jumps']}" if "detected" in f else "-"
        med_det = f.get("detect_frames_median")
        rows.append((
            name, det, "-" if med_det is None else f"{med_det:.1f}",
            f"{f['recovered']}/{f['jumps']}",
            "-" if f["recover_frames_median"] is None else f"{f['recover_frames_median']:.1f}",
            "-" if f["recall_at_1_after_recovery"] is None
            else f"{f['recall_at_1_after_recovery']:.3f}",
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True))) for r in rows]
    head = f"jumps: {cut.jumps.size} at spliced frames {cut.jumps.tolist()}, moved {moved} frames"
    foot = ("detect: frames until the state becomes lost (0: lost already); recover: frames "
            "until the answers are correct up to the next jump")
    return "\n".join([head, *lines, foot])
