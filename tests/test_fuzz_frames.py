"""Fuzzing the robot loop's frame checks: small, odd and degenerate frames never drive.

Random arrays of any small shape, dtype and content go through :meth:`RobotLoop.step` of a
route taught at 320x240: each ends in a step (a command only where the action is ``drive``
and the frame is usable; zero otherwise; the Repeater untouched by an unusable frame) or a
:class:`~gisthoming.errors.FrameError` for arrays that are no image. With the size rule off,
every frame of at most 8x8 pixels, whatever its content, is unusable by the structure rule
(or blank when constant).

The number of examples is small by default (a few seconds each, derandomized);
``GISTHOMING_FUZZ_EXAMPLES=N`` runs N random ones.
"""

from __future__ import annotations

import copy
import os
from typing import Any

import numpy as np
import pytest

pytest.importorskip("hypothesis")

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from gisthoming.config import SafetyConfig
from gisthoming.errors import FrameError
from gisthoming.localize import Motion
from gisthoming.loop import Action, RobotLoop
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.synthetic import SyntheticRun
from gisthoming.teach import teach

_N = int(os.environ.get("GISTHOMING_FUZZ_EXAMPLES", "0") or 0)


def fuzz(ci_examples: int) -> Any:
    """Hypothesis settings: ``ci_examples`` derandomized, or ``$GISTHOMING_FUZZ_EXAMPLES``."""
    return settings(max_examples=_N or ci_examples, derandomize=not _N, deadline=None,
                    database=None, suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module")
def route(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> Route:
    return teach(synthetic_runs[0].frames)


@pytest.fixture(scope="module")
def warm(route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> RobotLoop:
    """A loop some frames into the route (so that an unusable frame has a state to keep)."""
    loop = RobotLoop(Repeater(route))
    for image in synthetic_runs[1].frames[:5]:
        assert loop.step(image).action is Action.DRIVE
    return loop


@pytest.fixture(scope="module")
def no_size_rule(route: Route) -> RobotLoop:
    return RobotLoop(Repeater(route), SafetyConfig(min_frame_fraction=0.0))


DTYPES = [np.uint8, np.uint8, np.uint8, np.uint16, np.float32, np.float64, np.int8, np.bool_]


@st.composite
def frames(draw: st.DrawFn) -> np.ndarray:
    """Arrays of small or odd shapes: constant, noise, binary, ramps, with NaN and inf."""
    side = st.one_of(st.integers(0, 12), st.integers(0, 96), st.integers(50, 250))
    height, width = draw(side), draw(side)
    channels = draw(st.sampled_from([None, None, 3, 1, 4, 2]))
    shape = (height, width) if channels is None else (height, width, channels)
    dtype = np.dtype(draw(st.sampled_from(DTYPES)))
    content = draw(st.sampled_from(["noise", "binary", "constant", "ramp", "special"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    size = int(np.prod(shape))
    if content == "constant":
        values = np.full(size, draw(st.integers(0, 255)), np.float64)
    elif content == "binary":
        values = rng.choice([0.0, 255.0], size)
    elif content == "ramp":
        values = np.linspace(0, 255, max(size, 1))[:size]
    else:
        values = rng.uniform(0, 255, size)
    if content == "special" and size and dtype.kind == "f":
        values[rng.integers(0, size, max(1, size // 5))] = rng.choice([np.nan, np.inf, -np.inf])
    if dtype.kind in "ui":
        values = np.clip(np.nan_to_num(values), 0, np.iinfo(dtype).max)
    return values.reshape(shape).astype(dtype)


@fuzz(300)
@given(image=frames())
def test_small_and_odd_frames_never_drive(warm: RobotLoop, image: np.ndarray) -> None:
    loop = warm
    rep = loop.repeater
    before = (list(rep.segments), rep.frame, rep.finished)
    # What an unusable frame may do to the belief: move it as the robot drove since the last
    # frame (the speed last sent, one frame period without stamps), and nothing else.
    loc = rep.localizer
    moved = copy.deepcopy(loc, {id(loc.route): loc.route, id(loc.scorer): loc.scorer})
    moved.predict(Motion(None, None, rep._last_speed, rep.config.control.forward_speed),
                  first_frame=rep.frame == 0)
    try:
        step = loop.step(image)
    except FrameError:
        return  # not an image: the caller decides (the node skips it, the command line stops)
    taught_w, taught_h = rep.route.input_size
    small = image.shape[1] < taught_w / 4 or image.shape[0] < taught_h / 4
    if step.action is Action.DRIVE:
        assert loop.check(image).usable and not small
        assert step.result is not None and step.command == step.result.command
    else:
        assert (step.command.linear, step.command.angular) == (0.0, 0.0)
    if small or max(image.shape[:2]) <= 8:
        assert step.action is Action.UNUSABLE and step.reason
    if step.action is Action.UNUSABLE:
        assert (list(rep.segments), rep.frame, rep.finished) == before
        if rep.belief is not None:
            assert np.array_equal(rep.belief.belief, moved.filter.belief)  # type: ignore[union-attr]
        assert step.result is not None and step.result.confidence == 0.0


@fuzz(300)
@given(image=st.integers(2, 8).flatmap(lambda h: st.integers(2, 8).flatmap(
    lambda w: hnp.arrays(np.uint8, st.sampled_from([(h, w), (h, w, 3)])))))
def test_frames_of_at_most_8x8_pixels_have_too_little_structure(no_size_rule: RobotLoop,
                                                                image: np.ndarray) -> None:
    """Whatever the pixels, with the size rule off: unusable, or constant (blank)."""
    loop = no_size_rule
    check = loop.check(image)
    assert check.structure is not None and check.structure < loop.safety.min_structure, (
        check.structure, image.tolist())
    assert not check.usable or check.structure == 0.0  # usable only to be found blank
