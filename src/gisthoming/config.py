"""The one configuration object: the thesis's defaults (Table 4.1) and the improvements.

Where an improvement is the default, the thesis's behaviour stays selectable
(:meth:`Config.thesis`). Every number the algorithms use lives here; every option carries a
one-line meaning (``dataclasses.fields(Section)[i].metadata["doc"]``), from which
``docs/configuration.md`` is generated. The sections are:

* :class:`ImageConfig` -- how an input frame becomes the working image (thesis 4.3).
* :class:`GistConfig` -- the Gabor-gist descriptor (thesis 2.2).
* :class:`TeachConfig` -- paths, segmentation threshold, eigensegments (thesis 3.1).
* :class:`RepeatConfig` -- localization, heading search, finishing (thesis 3.2).
* :class:`ControlConfig` -- the proportional steering controller (thesis eq. 3.2).
* :class:`SafetyConfig` -- when the robot loop stops the robot (:mod:`gisthoming.loop`).

A route file stores every section; ``image``, ``gist`` and ``teach`` are fixed when the route
is taught, ``repeat``, ``control`` and ``safety`` may be changed at repeat time.

Convention (used everywhere in gisthoming): image x grows to the right. A positive heading
offset means the taught view appears shifted to the *right* in the current image, i.e. the
route lies to the right of the robot's heading and the robot must turn right (clockwise seen
from above). Angular velocities follow ROS REP 103 (positive = counter-clockwise = left), so
the controller output has the opposite sign of the heading offset.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

from gisthoming.errors import ConfigError

FusionRule = Literal["combined", "weighted_mean"]
HeadingSimilarity = Literal["normalized", "cosine"]
Localization = Literal["aligned", "algorithm2"]
StorageDtype = Literal["float32", "float16", "q8", "q4"]
GistMode = Literal["fast", "exact"]

_T = TypeVar("_T")

#: Largest working-image width or height (px).
MAX_IMAGE_SIDE = 4096
#: Most pixels of the working image (width x height).
MAX_WORKING_PIXELS = 2**20
#: Most filter pixels a gist may compute per frame: n_filters x the padded working image
#: (width + 2 boundary) x (height + 2 boundary); 2.7 million with the defaults. Half of it in
#: exact mode, whose full-resolution responses take more memory per pixel.
MAX_FILTER_PIXELS = 2**25
#: Longest gist descriptor (n_filters x grid cells; 480 with the defaults).
MAX_DESCRIPTOR = 2**14
#: Longest heading template (n_filters x heading_columns x grid rows; 960 with the defaults).
MAX_HEADING_TEMPLATE = 2**16
#: Most paths (teach.path_offsets).
MAX_PATHS = 16


def option(default: _T, doc: str) -> _T:
    """A configuration field with its default and its one line of meaning."""
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class ImageConfig:
    """Preprocessing of an input frame into the working image.

    The frame is reduced to grey by the mean of its colour channels (as LMgist does, not luma),
    scaled by one factor so that it covers ``width x height`` (the thesis: 640x480 -> 600x450),
    and a band of ``height`` rows is cut out at ``crop_center`` (with the defaults, input rows
    134-346 of a 640x480 frame). If the scaled frame is wider than ``width`` (aspect > 3:1 by
    default), the middle ``width`` columns are kept.
    """

    width: int = option(600, "working image width in pixels (16 to 4096; width x height at "
                             "most 1048576)")
    height: int = option(200, "working image height in pixels: the band cut from the scaled "
                              "frame (16 to 4096)")
    crop_center: float = option(0.5, "where the band is cut: 0 = top, 0.5 = middle, "
                                     "1 = bottom of the frame")

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        _positive("image.width", self.width, minimum=16, maximum=MAX_IMAGE_SIDE)
        _positive("image.height", self.height, minimum=16, maximum=MAX_IMAGE_SIDE)
        if self.width * self.height > MAX_WORKING_PIXELS:
            raise ConfigError(
                f"image.width x image.height must be at most {MAX_WORKING_PIXELS} pixels, got "
                f"{self.width}x{self.height}"
            )
        if not 0.0 <= self.crop_center <= 1.0:
            raise ConfigError(f"image.crop_center must be in [0, 1], got {self.crop_center}")


@dataclass(frozen=True)
class GistConfig:
    """Gabor-gist descriptor of one window (thesis 2.2, LMgist).

    The default 6 x 4 grid with (8, 8, 4) orientations gives 20 x 24 = 480 floats (Table 4.1).
    ``mode="fast"`` computes each filter's response magnitude from the part of the spectrum
    where its transfer function exceeds ``support_threshold``, folded onto a grid ``stride``
    times coarser (exact samples of the response on every ``stride``-th pixel), and averages
    the samples over each cell; ``mode="exact"`` computes full-resolution responses as LMgist
    does (slow; for checks and benchmarks).
    """

    orientations: tuple[int, ...] = option(
        (8, 8, 4), "orientations per scale, highest frequency first (LMgist's "
                   "orientationsPerScale; 1 to 8 scales of 1 to 32)")
    grid: tuple[int, int] = option((6, 4), "averaging cells (columns, rows), 1 to 64 each")
    prefilter_fc: float = option(4.0, "LMgist's prefilter cut-off fc_prefilt, cycles per "
                                      "working-image width")
    boundary: int = option(8, "symmetric padding in pixels before filtering (0 to 128)")
    mode: GistMode = option("fast", "fast (folded spectra, sampled responses) or exact "
                                    "(full-resolution responses, as LMgist)")
    stride: tuple[int, int] = option((4, 4), "fast mode: sampling step of the responses "
                                             "(rows, columns)")
    support_threshold: float = option(0.01, "fast mode: spectrum kept where a filter's "
                                            "transfer function exceeds this")

    @property
    def n_filters(self) -> int:
        """Number of Gabor filters in the bank."""
        return sum(self.orientations)

    @property
    def n_cells(self) -> int:
        """Number of averaging cells per filter."""
        return self.grid[0] * self.grid[1]

    @property
    def size(self) -> int:
        """Length of one descriptor."""
        return self.n_filters * self.n_cells

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        if not 1 <= len(self.orientations) <= 8 or any(
            not 1 <= int(o) <= 32 for o in self.orientations
        ):
            raise ConfigError(
                f"gist.orientations must be 1 to 8 scales of 1 to 32 orientations, got "
                f"{self.orientations}"
            )
        if len(self.grid) != 2 or not all(1 <= int(v) <= 64 for v in self.grid):
            raise ConfigError(f"gist.grid must be (columns, rows) in 1..64, got {self.grid}")
        if not (math.isfinite(self.prefilter_fc) and self.prefilter_fc > 0):
            raise ConfigError(f"gist.prefilter_fc must be finite and > 0, got {self.prefilter_fc}")
        if not 0 <= self.boundary <= 128:
            raise ConfigError(f"gist.boundary must be in 0..128, got {self.boundary}")
        _choice("gist.mode", self.mode, ("fast", "exact"))
        if len(self.stride) != 2 or not all(1 <= int(v) <= 16 for v in self.stride):
            raise ConfigError(f"gist.stride must be (rows, columns) in 1..16, got {self.stride}")
        if not 0.0 <= self.support_threshold < 1.0:
            raise ConfigError(
                f"gist.support_threshold must be in [0, 1), got {self.support_threshold}"
            )


@dataclass(frozen=True)
class TeachConfig:
    """Route building (thesis 3.1, Algorithm 1, Fig. 4.4).

    A new segment starts when the angle between the current descriptor and the segment's
    keyframe exceeds ``threshold_rad``. Heading templates (``heading_columns``) and the shared,
    bounded segments are gisthoming's improvements, off in :meth:`Config.thesis`;
    ``docs/method.md`` says why and what they were measured to change.
    """

    window: tuple[int, int] = option((300, 200), "gist window (width, height) in working-image "
                                                 "pixels")
    path_offsets: tuple[int, ...] = option(
        (-75, 0, 75), "horizontal offset of each path's window centre from the image centre, "
                      "working px (negative = left)")
    threshold_rad: float = option(0.25, "a new segment starts when the view is this far (rad) "
                                        "from the segment's keyframe (thesis: 0.1)")
    shared_segments: bool = option(
        True, "the paths start their segments together, when the mean of their views' angles "
              "from their keyframes exceeds threshold_rad (false: each path on its own, thesis)")
    segment_m: tuple[float, float] = option(
        (0.15, 2.0), "shortest and longest segment in metres of taught distance, for frames "
                     "with recorded speeds and stamps (0 = no bound; thesis: 0, 0)")
    segment_frames: tuple[int, int] = option(
        (0, 60), "shortest and longest segment in taught frames, for frames without recorded "
                 "speeds (0 = no bound; thesis: 0, 0)")
    n_components: int = option(2, "k, principal components kept per eigensegment")
    storage: StorageDtype = option("q4", "how the route file stores descriptors: float32, "
                                         "float16, q8 or q4 (8 or 4 bits, per-row scales)")
    heading_columns: int = option(
        12, "columns of each segment's heading template, a finer gist of the keyframe's window "
            "for the heading search (0: none, the thesis); where they split the gist grid's "
            "columns evenly, the route file stores no keyframes but pools them from the templates")
    closing_keyframe: bool = option(
        True, "the route's last frame starts a segment of its own: the view where the teach "
              "run stopped is the last keyframe, which the final approach homes onto "
              "(false: the thesis)")
    yaw_step_rad: float = option(
        0.2, "shared segments: a keyframe's rotation as its views measured it is not taken "
             "where it differs by more than this (rad) from the turn predicted since the last "
             "frame (0: always taken)")

    def heading_size(self, gist: GistConfig) -> int:
        """Length of one heading template (0 when ``heading_columns`` is 0)."""
        return gist.n_filters * self.heading_columns * gist.grid[1]

    @property
    def n_paths(self) -> int:
        """Number of independent paths."""
        return len(self.path_offsets)

    def validate(self, image: ImageConfig) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        w, h = self.window
        if w < 8 or h < 8 or w > image.width or h > image.height:
            raise ConfigError(
                f"teach.window {self.window} must fit in the working image "
                f"{image.width}x{image.height}"
            )
        if not self.path_offsets:
            raise ConfigError("teach.path_offsets must name at least one path")
        if len(self.path_offsets) > MAX_PATHS:
            raise ConfigError(
                f"teach.path_offsets may name at most {MAX_PATHS} paths, got "
                f"{len(self.path_offsets)}"
            )
        repeated = sorted({o for o in self.path_offsets if self.path_offsets.count(o) > 1})
        if repeated:
            raise ConfigError(
                f"teach.path_offsets must not repeat an offset (each path is one window), "
                f"got {', '.join(map(str, repeated))} more than once in {self.path_offsets}"
            )
        for off in self.path_offsets:
            left = (image.width - w) // 2 + off
            if left < 0 or left + w > image.width:
                raise ConfigError(
                    f"teach.path_offsets: a window of width {w} at offset {off} leaves the "
                    f"{image.width}-pixel working image"
                )
        if not 0.0 < self.threshold_rad < math.pi / 2:
            raise ConfigError(f"teach.threshold_rad must be in (0, pi/2), got {self.threshold_rad}")
        _boolean("teach.shared_segments", self.shared_segments)
        _boolean("teach.closing_keyframe", self.closing_keyframe)
        lo, hi = self.segment_m if len(self.segment_m) == 2 else (-1.0, -1.0)
        if not (0 <= lo <= 1000 and 0 <= hi <= 1000 and (hi == 0 or lo <= hi)):
            raise ConfigError(f"teach.segment_m must be (shortest, longest) metres in 0..1000, "
                              f"shortest <= longest or longest 0, got {self.segment_m}")
        f_lo, f_hi = self.segment_frames if len(self.segment_frames) == 2 else (-1, -1)
        if not (0 <= f_lo <= 100_000 and 0 <= f_hi <= 100_000 and (f_hi == 0 or f_lo <= f_hi)):
            raise ConfigError(f"teach.segment_frames must be (shortest, longest) frames in "
                              f"0..100000, shortest <= longest or longest 0, got "
                              f"{self.segment_frames}")
        if not 0 <= self.n_components <= 64:  # the thesis compares k = 2, 10 and 50
            raise ConfigError(f"teach.n_components must be in 0..64, got {self.n_components}")
        if self.storage not in ("float32", "float16", "q8", "q4"):
            raise ConfigError(
                f"teach.storage must be float32, float16, q8 or q4, got {self.storage!r}"
            )
        if not (math.isfinite(self.yaw_step_rad) and 0 <= self.yaw_step_rad <= math.pi):
            raise ConfigError(f"teach.yaw_step_rad must be in [0, pi], got {self.yaw_step_rad}")
        if self.heading_columns != 0 and not 2 <= self.heading_columns <= w:
            raise ConfigError(
                f"teach.heading_columns must be 0 (none) or in [2, window width {w}], "
                f"got {self.heading_columns}"
            )


@dataclass(frozen=True)
class RepeatConfig:
    """Route following (thesis 3.2, Algorithm 2); each option's meaning is in its ``doc``.

    The thesis's settings are ``localization="algorithm2"``, ``progress_belief=False``,
    ``heading_similarity="cosine"``, ``fusion="weighted_mean"`` (:meth:`Config.thesis`). How
    each improvement works, and what it was measured to change, is in ``docs/method.md``.
    """

    window_behind: int = option(1, "segments behind the current one compared when localizing "
                                   "(thesis: i-1)")
    window_ahead: int = option(4, "segments ahead of the current one compared when localizing "
                                  "(thesis: i+4)")
    localization: Localization = option(
        "aligned", "aligned: every candidate segment compared at its own alignment near the "
        "paths' fused heading, heading from the newly localized segment, paths recover each "
        "other's place; algorithm2: the thesis's Algorithm 2 (each path at its own best offset, "
        "heading from the segment before localization, independent paths)")
    align_px: int = option(16, "aligned localization: how far (working px) each candidate's "
                               "alignment may move from where the fused heading puts it")
    progress_belief: bool = option(
        True, "one belief over the taught frames shared by the paths, moved by the distance "
              "driven (routes with recorded motion) or at an estimated pace (routes without); "
              "false: the best segment of the local window (thesis)")
    motion_noise: float = option(0.1, "relative uncertainty of each frame's move of the "
                                      "progress belief")
    pace_range: float = option(1.25, "routes without recorded motion: the pace lies between "
                                     "1/pace_range and pace_range times the taught pace")
    pace_change: float = option(0.05, "routes without recorded motion: share of the belief "
                                      "that takes a new pace each frame")
    view_spread_rad: float = option(0.1, "progress belief: spread (rad) of a view around the "
                                         "taught views of its segment in the view likelihood")
    heading_similarity: HeadingSimilarity = option(
        "normalized", "normalized: correlation of the normalised horizontal structure against "
        "the route's heading templates (its keyframes where it has none); cosine: the thesis's "
        "cosine similarity against the keyframes")
    fusion: FusionRule = option(
        "combined", "how the paths' searches give one heading: combined (their similarity "
        "curves summed on a common axis of offsets) or weighted_mean (thesis: the mean of "
        "their peaks weighted by max - min similarity)")
    finish_distance_m: float = option(
        0.02, "finished when the progress belief places the robot within this distance "
              "(taught metres) of the route's end (without a belief, the thesis: every path "
              "within 2 segments of its last)")

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        if not (0 <= self.window_behind <= 1000 and 0 <= self.window_ahead <= 1000):
            raise ConfigError("repeat.window_behind and repeat.window_ahead must be in 0..1000")
        _choice("repeat.localization", self.localization, ("aligned", "algorithm2"))
        if not 0 <= self.align_px <= MAX_IMAGE_SIDE:
            raise ConfigError(
                f"repeat.align_px must be in 0..{MAX_IMAGE_SIDE}, got {self.align_px}"
            )
        _boolean("repeat.progress_belief", self.progress_belief)
        _fraction("repeat.motion_noise", self.motion_noise)
        if not (math.isfinite(self.pace_range) and 1 <= self.pace_range <= 10):
            raise ConfigError(f"repeat.pace_range must be in [1, 10], got {self.pace_range}")
        _fraction("repeat.pace_change", self.pace_change)
        if not (math.isfinite(self.view_spread_rad) and 0 < self.view_spread_rad < math.pi):
            raise ConfigError(
                f"repeat.view_spread_rad must be in (0, pi), got {self.view_spread_rad}"
            )
        _choice("repeat.heading_similarity", self.heading_similarity, ("normalized", "cosine"))
        _choice("repeat.fusion", self.fusion, ("combined", "weighted_mean"))
        if not (math.isfinite(self.finish_distance_m) and 0 <= self.finish_distance_m <= 1000):
            raise ConfigError(f"repeat.finish_distance_m must be in 0..1000 m, got "
                              f"{self.finish_distance_m}")

    @property
    def algorithm2(self) -> bool:
        """Whether localization follows the thesis's Algorithm 2 as printed."""
        return self.localization == "algorithm2"


@dataclass(frozen=True)
class ControlConfig:
    """Proportional steering (thesis eq. 3.2): ``omega = -gain * heading_rad``, clipped.

    With ``integral_s`` the heading error is also summed while the robot drives, ``b`` (rad, at
    most :data:`gisthoming.control.MAX_INTEGRAL_RAD`), and ``omega = -gain * (heading_rad +
    b)``: a proportional-integral controller, so that a turn the base keeps making on its own
    (one wheel slipping more than the other) does not leave a standing heading error, which
    outdoors, where the views say little about a sideways offset, becomes one.

    ``hfov_deg`` only expresses the pixel heading offset as an angle (``heading_rad =
    heading_px / width * hfov``), so that ``gain`` has units of 1/s whatever the resolution; no
    calibration is needed, a wrong value only rescales the gain. With ``feedforward`` and a
    route that recorded its motion, ``omega = kappa * forward_speed - gain * heading_rad``,
    kappa the curvature the current segment was taught with.
    """

    gain: float = option(1.0, "steering gain K_p in 1/s (rad/s of turn per rad of heading "
                              "error)")
    max_angular: float = option(0.6, "angular velocity limit in rad/s")
    forward_speed: float = option(0.3, "forward speed in m/s while repeating")
    hfov_deg: float = option(60.0, "the camera's approximate horizontal field of view in "
                                   "degrees (pixels to radians)")
    feedforward: bool = option(
        True, "add the curvature the route was taught with to the P controller (false: the "
              "thesis's pure P controller)")
    approach_m: float = option(
        0.3, "final approach: over the route's last this many metres (by the progress belief) "
             "the speed falls linearly to a quarter, and the distance driven counts down the "
             "rest from where a sure belief entered them; a route without recorded motion is "
             "finished there once the views fit one of its last frames best (0: full speed to the "
             "end, the thesis)")
    integral_s: float = option(
        10.0, "integral time in s: a heading error that persists while driving (wheel slip, a "
              "turn the base does not make as taught) is summed and steered away over about "
              "this time (0: none, the thesis's P controller)")

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        if not (math.isfinite(self.gain) and self.gain >= 0):
            raise ConfigError(f"control.gain must be a finite number >= 0, got {self.gain}")
        if not (math.isfinite(self.max_angular) and self.max_angular > 0):
            raise ConfigError(f"control.max_angular must be finite and > 0, got {self.max_angular}")
        if not (math.isfinite(self.forward_speed) and self.forward_speed >= 0):
            raise ConfigError(
                f"control.forward_speed must be a finite number >= 0, got {self.forward_speed}"
            )
        if not 1.0 <= self.hfov_deg <= 360.0:
            raise ConfigError(f"control.hfov_deg must be in [1, 360], got {self.hfov_deg}")
        _boolean("control.feedforward", self.feedforward)
        if not (math.isfinite(self.approach_m) and 0 <= self.approach_m <= 1000):
            raise ConfigError(f"control.approach_m must be in 0..1000 m, got {self.approach_m}")
        if not (math.isfinite(self.integral_s) and 0 <= self.integral_s <= 1e4):
            raise ConfigError(f"control.integral_s must be in 0..10000 s, got {self.integral_s}")


@dataclass(frozen=True)
class SafetyConfig:
    """When the robot loop (:class:`gisthoming.loop.RobotLoop`) stops the robot.

    The same rules hold in the command line's ``repeat``, the simulator and the ROS 2 node. The
    thesis has no such rules; :meth:`Config.thesis` keeps these.
    """

    min_confidence: float = option(0.2, "below this confidence (0..1) the robot is lost and "
                                        "stops")
    frame_timeout_s: float = option(0.5, "seconds without a fresh frame before the robot "
                                         "stops; older frames are dropped")
    min_frame_fraction: float = option(0.25, "a frame narrower or lower than this share "
                                             "(0..1) of the taught frame size is unusable "
                                             "and stops the robot")
    min_structure: float = option(0.04, "a frame with less fine structure than this (0..1, "
                                        "gisthoming.loop.structure) is unusable and stops the "
                                        "robot")

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        _fraction("safety.min_confidence", self.min_confidence)
        _fraction("safety.min_frame_fraction", self.min_frame_fraction)
        _fraction("safety.min_structure", self.min_structure)
        if not (math.isfinite(self.frame_timeout_s) and self.frame_timeout_s > 0):
            raise ConfigError(
                f"safety.frame_timeout_s must be > 0 seconds, got {self.frame_timeout_s}"
            )


@dataclass(frozen=True)
class RelocalizeConfig:
    """Knowing when the robot is lost and finding the route again (:mod:`gisthoming.lost`).

    Needs the progress belief (``repeat.progress_belief``); the thesis has neither
    (:meth:`Config.thesis` turns it off).
    """

    enabled: bool = option(True, "search the whole route every frame, stop when the views say "
                                 "the robot is elsewhere than the belief, seed the belief where "
                                 "they are and go on once it agrees")
    index_dims: int = option(32, "principal directions of the segment means kept in the "
                                 "whole-route index (at most the descriptor's length)")
    memory_frames: float = option(8.0, "frames over which the whole-route sequence search "
                                       "remembers the views (>= 1)")
    margin: float = option(0.1, "how much better (in fit: 1 is how well taught views fit "
                                "their own segment) a place must fit the recent views than "
                                "the rest of the route, and than the belief's place, to count")
    lost_frames: int = option(3, "frames in a row a place outside the belief must win before "
                                 "the robot is lost")
    confirm_frames: int = option(5, "frames in a row the belief must agree with a found place "
                                    "before the robot goes on")
    search_turn: float = option(0.0, "rad/s the robot turns on the spot while lost (0: it "
                                     "stands still)")
    search_speed: float = option(0.0, "m/s the robot creeps forward while lost, steered by the "
                                      "views' heading at the search's best place, where the "
                                      "views fit the route there (0: it stands still)")
    start_speed: float = option(0.1, "m/s a robot started anywhere on the route creeps "
                                     "forward, as with search_speed, until it has first found "
                                     "its place (0: it stands still; a robot that becomes "
                                     "lost later moves at search_speed)")

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        _boolean("relocalize.enabled", self.enabled)
        if not 1 <= self.index_dims <= 4096:
            raise ConfigError(f"relocalize.index_dims must be in 1..4096, got {self.index_dims}")
        if not (math.isfinite(self.memory_frames) and 1 <= self.memory_frames <= 1000):
            raise ConfigError(f"relocalize.memory_frames must be in [1, 1000], got "
                              f"{self.memory_frames}")
        if not (math.isfinite(self.margin) and 0 < self.margin <= 100):
            raise ConfigError(f"relocalize.margin must be in (0, 100], got {self.margin}")
        for name in ("lost_frames", "confirm_frames"):
            v = getattr(self, name)
            if not 1 <= v <= 1000:
                raise ConfigError(f"relocalize.{name} must be in 1..1000, got {v}")
        if not (math.isfinite(self.search_turn) and 0 <= self.search_turn <= 10):
            raise ConfigError(f"relocalize.search_turn must be in [0, 10] rad/s, got "
                              f"{self.search_turn}")
        if not (math.isfinite(self.search_speed) and 0 <= self.search_speed <= 10):
            raise ConfigError(f"relocalize.search_speed must be in [0, 10] m/s, got "
                              f"{self.search_speed}")
        if not (math.isfinite(self.start_speed) and 0 <= self.start_speed <= 10):
            raise ConfigError(f"relocalize.start_speed must be in [0, 10] m/s, got "
                              f"{self.start_speed}")


SECTIONS: dict[str, type[Any]] = {
    "image": ImageConfig,
    "gist": GistConfig,
    "teach": TeachConfig,
    "repeat": RepeatConfig,
    "control": ControlConfig,
    "safety": SafetyConfig,
    "relocalize": RelocalizeConfig,
}
"""The configuration's sections by name."""

ROUTE_SECTIONS: tuple[str, ...] = ("image", "gist", "teach")
"""Sections a route fixes when it is taught (changing them needs a new teach run)."""

REPEAT_SECTIONS: tuple[str, ...] = ("repeat", "control", "safety", "relocalize")
"""Sections that may change at repeat time."""


@dataclass(frozen=True)
class Config:
    """All of gisthoming's parameters: the thesis's (Table 4.1) except for the improvements."""

    image: ImageConfig = field(default_factory=ImageConfig)
    gist: GistConfig = field(default_factory=GistConfig)
    teach: TeachConfig = field(default_factory=TeachConfig)
    repeat: RepeatConfig = field(default_factory=RepeatConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    relocalize: RelocalizeConfig = field(default_factory=RelocalizeConfig)

    def validate(self) -> Config:
        """Check every section; return ``self`` so that calls can be chained."""
        self.image.validate()
        self.gist.validate()
        self.teach.validate(self.image)
        _check_sizes(self)
        self.repeat.validate()
        self.control.validate()
        self.safety.validate()
        self.relocalize.validate()
        return self

    def to_dict(self) -> dict[str, Any]:
        """A nested dictionary of plain values (JSON writes the tuples as lists)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Config:
        """Build a configuration from a (possibly partial) nested dictionary.

        Unknown sections or keys raise :class:`ConfigError` naming them (and, for an option
        an earlier version had, what replaced it).
        """
        kwargs: dict[str, Any] = {}
        for name, values in data.items():
            if name not in SECTIONS:
                raise ConfigError(f"unknown configuration section {name!r}")
            if not isinstance(values, dict):
                raise ConfigError(f"configuration section {name!r} must be a mapping")
            kwargs[name] = _section_from_dict(SECTIONS[name], name, values)
        return cls(**kwargs).validate()

    def thesis(self) -> Config:
        """Return a copy with every gisthoming improvement off: the thesis's method.

        Algorithm 2's localization (``repeat.localization="algorithm2"``, no progress belief),
        the heading from the keyframes by cosine similarity fused by the weighted mean, each
        path segmented on its own at 0.1 rad (so no rotation measured by the views), no
        heading templates, and the pure P controller.
        """
        return self.replace(**THESIS_SETTINGS)

    def replace(self, **changes: Any) -> Config:
        """Return a copy with dotted keys changed.

        Example: ``replace(**{"teach.threshold_rad": 0.2})``.
        """
        data = self.to_dict()
        for key, value in changes.items():
            section, _, name = key.partition(".")
            if section not in data or name not in data[section]:
                raise ConfigError(f"unknown configuration key {key!r}" + _renamed_hint(key))
            data[section][name] = value
        return Config.from_dict(data)


THESIS_SETTINGS: dict[str, Any] = {
    "teach.threshold_rad": 0.1,
    "teach.shared_segments": False,
    "teach.segment_m": (0.0, 0.0),
    "teach.segment_frames": (0, 0),
    "teach.heading_columns": 0,
    "teach.closing_keyframe": False,
    "repeat.localization": "algorithm2",
    "repeat.progress_belief": False,
    "repeat.heading_similarity": "cosine",
    "repeat.fusion": "weighted_mean",
    "control.feedforward": False,
    "control.approach_m": 0.0,
    "control.integral_s": 0.0,
    "relocalize.enabled": False,
}
"""The settings :meth:`Config.thesis` changes (every improvement's switch)."""

REMOVED_OPTIONS: dict[str, str] = {
    "repeat.motion_prior": "repeat.progress_belief",
    "repeat.pace_prior": "repeat.progress_belief",
    "repeat.localize_at": 'repeat.localization ("path" is "algorithm2")',
    "repeat.refine_heading": 'repeat.localization ("algorithm2" takes the heading from the '
                             "segment before localization)",
    "repeat.recover": 'repeat.localization ("algorithm2" keeps the paths independent)',
    "repeat.rotation_prior": 'repeat.localization ("aligned" always uses the taught rotation)',
    "repeat.heading_template": 'repeat.heading_similarity ("normalized" compares the heading '
                               'templates, "cosine" the keyframes)',
    "repeat.progress_estimate": "nothing (the belief answers from its most probable window)",
    "repeat.finish_rule": "nothing (every path must reach the end)",
    "repeat.max_shift_px": "nothing (the search covers the whole image)",
    "teach.visual_rotation": "nothing (every route with shared segments keeps the rotation "
                             "its views measured, whether it recorded turn rates or not)",
    "repeat.finish_segments": "repeat.finish_distance_m (without a progress belief a route "
                              "is finished within 2 segments of its end, the thesis's rule)",
}
"""Options of earlier versions, and what replaced them."""


def upgrade_config_dict(data: dict[str, Any]) -> dict[str, Any]:
    """A configuration dictionary of an earlier version, in this version's options.

    Route files store their whole configuration. Earlier versions had more options
    (:data:`REMOVED_OPTIONS`): the repeat-time ones are mapped where this version has an
    equivalent and otherwise dropped, as is ``teach.visual_rotation`` (what it taught, turn
    rates, stays in the route's motion).
    """
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    teach = out.get("teach")
    if isinstance(teach, dict):
        teach.pop("visual_rotation", None)
    rep = out.get("repeat")
    if not isinstance(rep, dict):
        return out
    if "motion_prior" in rep or "pace_prior" in rep:
        rep.setdefault("progress_belief",
                       bool(rep.get("motion_prior", True) or rep.get("pace_prior", True)))
    if "localize_at" in rep:
        rep.setdefault("localization",
                       "algorithm2" if rep.get("localize_at") == "path" else "aligned")
    if rep.get("fusion") not in (None, "combined", "weighted_mean"):
        rep["fusion"] = "combined"
    for key in list(rep):
        if f"repeat.{key}" in REMOVED_OPTIONS:
            del rep[key]
    return out


def _renamed_hint(key: str) -> str:
    replaced = REMOVED_OPTIONS.get(key)
    return f": this version has {replaced} instead" if replaced else ""


def _section_from_dict(kind: type[Any], section: str, values: dict[str, Any]) -> Any:
    """Build one section, checking each value against the type of the field's default."""
    known = {f.name: f for f in dataclasses.fields(kind)}
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if key not in known:
            raise ConfigError(
                f"unknown configuration key {section}.{key}" + _renamed_hint(f"{section}.{key}")
            )
        default = kind().__getattribute__(key)
        kwargs[key] = _coerce(f"{section}.{key}", value, default)
    return kind(**kwargs)


def _coerce(name: str, value: Any, default: Any) -> Any:
    """``value`` converted to the type of ``default``, or a :class:`ConfigError`."""
    if value is None:
        raise ConfigError(f"{name} must not be null")
    if isinstance(default, tuple):
        if name == "gist.stride" and isinstance(value, int) and not isinstance(value, bool):
            value = (value, value)  # one stride for both directions
        if not isinstance(value, list | tuple) or not value:
            raise ConfigError(f"{name} must be a list of numbers, got {value!r}")
        return tuple(_coerce(name, v, default[0]) for v in value)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name} must be an integer, got {_show(value)}")
        if isinstance(value, float) and (not math.isfinite(value) or value != int(value)):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name} must be a number, got {value!r}")
        try:
            number = float(value)
        except OverflowError:  # an integer too large for a float
            raise ConfigError(f"{name} must be a finite number, got {_show(value)}") from None
        if not math.isfinite(number):
            raise ConfigError(f"{name} must be finite, got {value!r}")
        return number
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {value!r}")
        return value
    return value


def _positive(name: str, value: int, minimum: int = 1, maximum: int | None = None) -> None:
    if int(value) != value or value < minimum or (maximum is not None and value > maximum):
        bounds = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
        raise ConfigError(f"{name} must be an integer {bounds}, got {_show(value)}")


def _show(value: Any) -> str:
    """``value`` for a message, shortened (a number of a thousand digits is not read)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def _check_sizes(cfg: Config) -> None:
    """Refuse a gist that costs more per frame, or gives longer descriptors, than the limits."""
    g, image = cfg.gist, cfg.image
    b = int(g.boundary)
    padded = (image.width + 2 * b) * (image.height + 2 * b)
    most = MAX_FILTER_PIXELS if g.mode == "fast" else MAX_FILTER_PIXELS // 2
    if g.n_filters * padded > most:
        raise ConfigError(
            f"gist: {g.n_filters} filters on a {image.width}x{image.height} working image "
            f"(boundary {b}) compute {g.n_filters * padded} filter pixels per frame, more than "
            f"{most} ({g.mode} mode): use a smaller image.width/height or fewer "
            "gist.orientations"
        )
    if g.size > MAX_DESCRIPTOR:
        raise ConfigError(
            f"gist: {g.n_filters} filters x {g.n_cells} cells give descriptors of {g.size} "
            f"floats, more than {MAX_DESCRIPTOR}: use fewer gist.orientations or gist.grid cells"
        )
    dh = cfg.teach.heading_size(g)
    if dh > MAX_HEADING_TEMPLATE:
        raise ConfigError(
            f"teach.heading_columns {cfg.teach.heading_columns} gives heading templates of {dh} "
            f"floats, more than {MAX_HEADING_TEMPLATE}"
        )


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")


def _boolean(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")


def _fraction(name: str, value: Any) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and 0 <= value <= 1):
        raise ConfigError(f"{name} must be in [0, 1], got {value}")
