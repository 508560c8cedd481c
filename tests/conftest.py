"""Shared fixtures: the real-data folder outside the repository, rendered synthetic runs.

Real data (LMgist reference descriptors, the corridor and Stromovka datasets) lives in a folder
*next to* the repository (``<repo>/../shared``), or wherever ``GISTHOMING_SHARED`` points. A
fresh clone has none, so every test that needs it asks :func:`shared_dir`, which skips the
test when the folder is missing.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from pathlib import Path

import pytest

from gisthoming.route import Route
from gisthoming.sim.engine import choose_gl_backend
from gisthoming.sim.errors import SimulationError
from gisthoming.synthetic import CorridorWorld, SyntheticRun, repeat_run, teach_run
from gisthoming.teach import Teacher

# Before any test imports MuJoCo: a headless GL backend (a no-display machine aborts otherwise).
with contextlib.suppress(SimulationError):  # then the simulator tests skip
    choose_gl_backend()

REPO = Path(__file__).resolve().parent.parent
SYNTH_WIDTH, SYNTH_HEIGHT = 320, 240


def shared_root() -> Path:
    """The shared data folder: ``$GISTHOMING_SHARED``, else ``<repo>/../shared``."""
    return Path(os.environ.get("GISTHOMING_SHARED", REPO / ".." / "shared"))


def resolve_shared(*parts: str) -> Path:
    """``shared_root() / parts``; skip the calling test when that path does not exist."""
    path = shared_root().joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data {path} not available (set GISTHOMING_SHARED)")
    return path


@pytest.fixture(scope="session")
def shared_dir() -> Callable[..., Path]:
    """``shared_dir("datasets", "corridor")``: the path, or a skip if it is missing."""
    return resolve_shared


@pytest.fixture(scope="session")
def synthetic_runs() -> tuple[SyntheticRun, SyntheticRun]:
    """(teach run, repeat run) through a 4 m synthetic corridor, 320x240 BGR frames."""
    corridor = CorridorWorld(length_m=4.0).build()
    return (
        teach_run(corridor, width=SYNTH_WIDTH, height=SYNTH_HEIGHT),
        repeat_run(corridor, width=SYNTH_WIDTH, height=SYNTH_HEIGHT),
    )


@pytest.fixture(scope="session")
def moving_route(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> Route:
    """The teach run of :func:`synthetic_runs` with its motion recorded (0.5 m/s, 10 Hz)."""
    teacher = Teacher()
    for k, image in enumerate(synthetic_runs[0].frames):
        teacher.add(image, timestamp=0.1 * k, forward_speed=0.5, turn_rate=0.0)
    return teacher.finish()
