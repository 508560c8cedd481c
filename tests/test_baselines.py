"""The baseline methods (Matsumoto's VSRR, entropy homing, Bearnav): matching, storage, repeat."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from gisthoming.baselines import METHODS, bearnav, entropy, load, matsumoto, teacher
from gisthoming.baselines.common import PAST_LAST_FRAMES, pack
from gisthoming.config import ControlConfig
from gisthoming.errors import GisthomingError
from gisthoming.sim.cli import BASELINES
from gisthoming.synthetic import CorridorWorld, repeat_run, teach_run


def _texture(seed: int = 0) -> NDArray[np.uint8]:
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (480, 800)).astype(np.float32), (0, 0), 3)
    return np.asarray(cv2.normalize(base, None, 0, 255, cv2.NORM_MINMAX), dtype=np.uint8)


@pytest.mark.parametrize("shift", [-30, -8, 0, 8, 30])
def test_each_method_finds_the_shift_of_a_view(shift: int) -> None:
    base = _texture()
    ref, qry = base[:, 80:720], base[:, 80 - shift:720 - shift]  # content moved right by shift
    off, score = matsumoto.template_match(matsumoto.prepare(ref), matsumoto.prepare(qry))
    assert off * 640 / matsumoto.SIZE[0] == pytest.approx(shift, abs=1.0)
    assert score > 0.8
    off, _ = entropy.mi_match(entropy.prepare(ref), entropy.prepare(qry))
    assert off * 2 == pytest.approx(shift, abs=1.0)
    dx = bearnav.displacements(bearnav.features(ref), bearnav.features(qry), 480)
    assert bearnav.histogram_offset(dx, 640) == pytest.approx(shift, abs=1.0)


def test_scores_prefer_the_same_place() -> None:
    a, b = _texture(0)[:, :640], _texture(1)[:, :640]
    same = matsumoto.template_match(matsumoto.prepare(a), matsumoto.prepare(a))[1]
    other = matsumoto.template_match(matsumoto.prepare(a), matsumoto.prepare(b))[1]
    assert same > other + 0.5
    same = entropy.mi_match(entropy.prepare(a), entropy.prepare(a))[1]
    other = entropy.mi_match(entropy.prepare(a), entropy.prepare(b))[1]
    assert same > 3 * other
    blank = np.zeros((480, 640), np.uint8)
    assert bearnav.histogram_offset(
        bearnav.displacements(bearnav.features(blank), bearnav.features(a), 480), 640) is None


def test_the_simulator_names_every_baseline() -> None:
    assert tuple(METHODS) == BASELINES


@pytest.fixture(scope="module")
def runs() -> tuple[list[NDArray[np.uint8]], list[NDArray[np.uint8]], float]:
    corridor = CorridorWorld(length_m=5.0, seed=3).build()
    kw = {"step_m": 0.05, "start_m": 0.5, "end_m": 3.5, "width": 320, "height": 240}
    taught = teach_run(corridor, **kw)
    repeat = repeat_run(corridor, lateral_m=0.05, yaw_amplitude_deg=3.0, **kw)
    return list(taught.frames), list(repeat.frames), 0.05


def _taught(method: str, frames: list[NDArray[np.uint8]], step: float) -> bytes:
    t = teacher(method)
    for k, im in enumerate(frames):
        t.add(im, step if k else 0.0, 0.3, 0.0)
    return t.finish().to_bytes()


@pytest.mark.parametrize("method", METHODS)
def test_a_route_is_stored_and_read_back(method: str, runs: tuple) -> None:
    frames, _, step = runs
    data = _taught(method, frames, step)
    route = load(data)
    assert route.method == method
    # 3 m of frames 5 cm apart: a view every 1/3 m (1 m for bearnav), and the last frame.
    spacing = bearnav.SPACING_M if method == "bearnav" else 1 / 3
    length = (len(frames) - 1) * step
    assert route.n_places in (math.floor(length / spacing + 1e-6) + 1,
                              math.floor(length / spacing + 1e-6) + 2)
    assert route.to_bytes() == load(route.to_bytes()).to_bytes()
    if method != "bearnav":
        first = frames[0].mean(axis=2).astype(np.uint8)
        prepare = matsumoto.prepare if method == "matsumoto" else entropy.prepare
        assert np.array_equal(route.views[0], prepare(first))  # type: ignore[attr-defined]


def test_damaged_or_foreign_routes_are_refused(runs: tuple) -> None:
    frames, _, step = runs
    data = _taught("matsumoto", frames, step)
    with pytest.raises(GisthomingError, match="not a baseline route"):
        load(data[: len(data) // 2])
    with pytest.raises(GisthomingError, match="unknown method"):
        load(pack("vtr3", {}, {"x": np.zeros(3)}))
    with pytest.raises(GisthomingError, match="lacks"):
        load(pack("entropy", {}, {"x": np.zeros(3)}))
    with pytest.raises(GisthomingError, match="unknown baseline method"):
        teacher("gist")
    with pytest.raises(GisthomingError, match="no frames"):
        teacher("entropy").finish()


@pytest.mark.parametrize("method", ["matsumoto", "entropy"])
def test_a_view_sequence_advances_along_the_route_and_finishes_past_the_last_view(
        method: str, runs: tuple) -> None:
    frames, repeat, step = runs
    route = load(_taught(method, frames, step))
    rep = route.repeater(ControlConfig())
    places, finished_at = [], None
    for k, im in enumerate([*repeat, *[repeat[-1]] * 10]):
        s = rep.step(im, step)
        places.append(s.place)
        if s.finished:
            finished_at = k
            assert s.command.linear == 0 and s.command.angular == 0
            break
        assert s.command.linear == pytest.approx(ControlConfig().forward_speed)
    assert places == sorted(places)  # never back
    assert places[-1] == route.n_places - 1
    # The robot at a taught view's place is at that view (+-1), all along the route.
    ideal = np.floor(np.arange(len(places)) * step / (1 / 3) + 1e-9).clip(0, route.n_places - 1)
    assert np.abs(np.asarray(places) - ideal).max() <= 1
    assert finished_at is not None and finished_at >= len(repeat) - 1
    assert finished_at <= len(repeat) - 1 + PAST_LAST_FRAMES + 1


def test_bearnav_replays_the_taught_velocities_by_odometry(runs: tuple) -> None:
    frames, repeat, step = runs
    t = bearnav.BearnavTeacher()
    for k, im in enumerate(frames):
        t.add(im, step if k else 0.0, 0.25, 0.1 if k < len(frames) // 2 else -0.1)
    taught = t.finish()
    route = load(taught.to_bytes())
    assert isinstance(route, bearnav.BearnavRoute)
    # Stored as Bearnav stores it (YAML, float32 descriptors), read back exactly.
    for a, b in zip(taught.maps, route.maps, strict=True):
        assert np.array_equal(a.xy, b.xy) and np.array_equal(a.descriptors, b.descriptors)
    assert np.array_equal(taught.profile, route.profile)
    assert len(taught.to_bytes()) > 3 * taught.compact_bytes()
    with pytest.raises(GisthomingError, match=r"not OpenCV YAML|lacks"):
        bearnav.map_from_yaml(b"Keypoints: [1, 2")
    rep = route.repeater(ControlConfig(gain=0.0))  # no correction: the taught turn alone
    first = rep.step(repeat[0], 0.0)
    assert first.command.linear == pytest.approx(0.25)
    assert first.command.angular == pytest.approx(0.1)
    late = rep.step(repeat[-5], step * (len(frames) - 6))
    assert late.command.angular == pytest.approx(-0.1)
    assert late.place == route.n_places - 1 or late.place == route.n_places - 2
    assert not late.finished
    done = rep.step(repeat[-1], step * 5)
    assert done.finished and done.command.linear == 0.0


def test_the_heading_steers_back(runs: tuple) -> None:
    frames, _, step = runs
    corridor = CorridorWorld(length_m=5.0, seed=3).build()
    from gisthoming.synthetic import render

    for method in METHODS:
        route = load(_taught(method, frames, step))
        for yaw_deg in (-6.0, 6.0):
            rep = route.repeater(ControlConfig())
            view = render(corridor, 0.5, 0.0, math.radians(yaw_deg), width=320, height=240)
            s = rep.step(view, 0.0)
            # Turned left (positive yaw): the content moved right, the robot must turn right.
            assert np.sign(s.heading_px) == np.sign(yaw_deg), (method, yaw_deg, s.heading_px)
            assert np.sign(s.command.angular) == -np.sign(yaw_deg), (method, yaw_deg)
            assert abs(math.degrees(s.heading_rad)) == pytest.approx(abs(yaw_deg), abs=2.5)
