"""Splicing a query run with jumps, and the per-jump figures (evaluate localization --jumps)."""

from __future__ import annotations

import numpy as np
import pytest

from gisthoming.errors import GisthomingError
from gisthoming.evaluation.groundtruth import same_index_ground_truth
from gisthoming.evaluation.jumps import (
    MIN_JUMP_SHARE,
    Reordered,
    jump_figures,
    splice,
    spliced_ground_truth,
)


def test_a_splice_is_seeded_and_jumps_far_both_ways() -> None:
    a, b = splice(120, 5, seed=3), splice(120, 5, seed=3)
    assert np.array_equal(a.order, b.order) and not np.array_equal(a.order,
                                                                   splice(120, 5, 4).order)
    assert a.order.size == 6 * 20 and a.jumps.tolist() == [20, 40, 60, 80, 100]
    steps = np.diff(a.order)
    inside = np.ones(steps.size, dtype=bool)
    inside[a.jumps - 1] = False
    assert (steps[inside] == 1).all()  # runs on frame by frame between the jumps
    assert all(abs(m) >= MIN_JUMP_SHARE * 120 - 1 for m in a.moved())
    assert a.order.min() >= 0 and a.order.max() < 120
    moved = [m for s in range(6) for m in splice(120, 5, s).moved()]
    assert min(moved) < 0 < max(moved)


def test_too_many_jumps_are_refused() -> None:
    with pytest.raises(GisthomingError, match="too many"):
        splice(20, 10)
    with pytest.raises(GisthomingError, match=">= 1"):
        splice(20, 0)


def test_the_spliced_ground_truth_follows_the_frames() -> None:
    gt = same_index_ground_truth(40, 40, 1)
    cut = splice(40, 2, seed=0)
    sgt = spliced_ground_truth(gt, cut)
    assert np.array_equal(sgt.query, np.arange(cut.order.size))
    assert np.array_equal(sgt.first, np.maximum(0, cut.order - 1))
    shown = Reordered(list(range(100, 140)), cut.order)
    assert shown[0] == 100 + int(cut.order[0]) and len(shown) == cut.order.size
    assert shown[1:3] == [100 + int(v) for v in cut.order[1:3]]


def test_jump_figures_on_hand_made_answers() -> None:
    gt = same_index_ground_truth(60, 60, 0)
    cut = splice(60, 2, seed=1)
    sgt = spliced_ground_truth(gt, cut)
    answers = cut.order.copy()
    j0, j1 = (int(v) for v in cut.jumps)
    answers[j0:j0 + 4] = 0  # wrong for 4 frames after the first jump
    answers[j1:] = -1  # never right after the second
    states = ["tracking"] * cut.order.size
    states[j0 + 2] = "lost"
    states[j0 + 3] = "relocalizing"
    f = jump_figures(answers, sgt, cut, states)
    assert f["recover_frames"] == [4, None] and f["recovered"] == 1
    assert f["detect_frames"] == [2, None] and f["detected"] == 1
    assert f["recall_at_1_after_recovery"] == 1.0
    assert "detected" not in jump_figures(answers, sgt, cut)
