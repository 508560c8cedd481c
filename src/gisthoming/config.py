"""The one configuration object: the thesis's defaults (Table 4.1) and the improvements.

Where an improvement is the default (each documented with its option), the thesis's behaviour
stays selectable.

Every number the algorithms use lives here. The sections are:

* :class:`ImageConfig` -- how an input frame becomes the working image (thesis 4.3).
* :class:`GistConfig` -- the Gabor-gist descriptor (thesis 2.2).
* :class:`TeachConfig` -- paths, segmentation threshold, eigensegments (thesis 3.1).
* :class:`RepeatConfig` -- localization window, fusion, finishing (thesis 3.2).
* :class:`ControlConfig` -- the proportional steering controller (thesis eq. 3.2).

A route file stores ``image``, ``gist`` and ``teach`` (everything needed to repeat); ``repeat``
and ``control`` may be changed at repeat time without re-teaching.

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
from typing import Any, Literal

from gisthoming.errors import ConfigError

FusionRule = Literal["combined", "weighted_mean", "weighted_median", "centre"]
HeadingSimilarity = Literal["normalized", "cosine"]
HeadingTemplate = Literal["fine", "keyframe"]
FinishRule = Literal["all", "majority", "any"]
ProgressEstimate = Literal["window_median", "median"]
StorageDtype = Literal["float32", "float16", "q8"]
GistMode = Literal["fast", "exact"]


@dataclass(frozen=True)
class ImageConfig:
    """Preprocessing of an input frame into the working image.

    The frame is reduced to grey by the mean of its colour channels (as LMgist does, not luma),
    scaled by one factor so that it covers ``width x height`` (the thesis: 640x480 -> 600x450),
    and a band of ``height`` rows is cut out at ``crop_center`` (0 = top, 0.5 = middle,
    1 = bottom; with the defaults, input rows 134-346 of a 640x480 frame). If the scaled frame
    is wider than ``width`` (aspect > 3:1 by default), the middle ``width`` columns are kept.
    """

    width: int = 600
    height: int = 200
    crop_center: float = 0.5

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        _positive("image.width", self.width, minimum=16)
        _positive("image.height", self.height, minimum=16)
        if not 0.0 <= self.crop_center <= 1.0:
            raise ConfigError(f"image.crop_center must be in [0, 1], got {self.crop_center}")


@dataclass(frozen=True)
class GistConfig:
    """Gabor-gist descriptor of one window.

    ``orientations`` gives the number of orientations for each scale, from the highest to the
    lowest frequency (LMgist's ``orientationsPerScale``); ``grid`` is (columns, rows) of the
    averaging cells. The default 6 x 4 grid with (8, 8, 4) orientations gives 20 x 24 = 480
    floats (Table 4.1).

    ``mode="fast"`` computes each filter's response magnitude from the part of the spectrum
    where its transfer function exceeds ``support_threshold``, folded onto a grid
    ``stride = (rows, columns)`` times coarser (exact samples of the response on every
    ``stride``-th pixel), and averages the samples over each cell. ``mode="exact"`` computes
    full-resolution
    responses as LMgist does (slow; for checks and benchmarks).

    ``prefilter_fc`` is LMgist's ``fc_prefilt`` in cycles per working-image width;
    ``boundary`` is the symmetric padding in pixels before filtering.
    """

    orientations: tuple[int, ...] = (8, 8, 4)
    grid: tuple[int, int] = (6, 4)
    prefilter_fc: float = 4.0
    boundary: int = 8
    mode: GistMode = "fast"
    stride: tuple[int, int] = (4, 4)
    support_threshold: float = 0.01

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
        if not self.orientations or any(int(o) < 1 for o in self.orientations):
            raise ConfigError(f"gist.orientations must be positive, got {self.orientations}")
        if len(self.grid) != 2 or min(self.grid) < 1:
            raise ConfigError(f"gist.grid must be (columns, rows) >= 1, got {self.grid}")
        if not (math.isfinite(self.prefilter_fc) and self.prefilter_fc > 0):
            raise ConfigError(f"gist.prefilter_fc must be finite and > 0, got {self.prefilter_fc}")
        if self.boundary < 0:
            raise ConfigError(f"gist.boundary must be >= 0, got {self.boundary}")
        if self.mode not in ("fast", "exact"):
            raise ConfigError(f"gist.mode must be 'fast' or 'exact', got {self.mode!r}")
        if len(self.stride) != 2 or not all(1 <= int(v) <= 16 for v in self.stride):
            raise ConfigError(f"gist.stride must be (rows, columns) in 1..16, got {self.stride}")
        if not 0.0 <= self.support_threshold < 1.0:
            raise ConfigError(
                f"gist.support_threshold must be in [0, 1), got {self.support_threshold}"
            )


@dataclass(frozen=True)
class TeachConfig:
    """Route building (thesis 3.1, Algorithm 1, Fig. 4.4).

    ``window`` is the gist window (width, height) in working-image pixels; ``path_offsets``
    the horizontal offset of each path's window centre from the image centre (negative = left).
    A new segment starts when the angle between the current descriptor and the segment's
    keyframe exceeds ``threshold_rad``. ``n_components`` is k, the number of principal
    components kept per eigensegment.

    ``heading_columns`` (improvement; 0 = the thesis, nothing extra): each segment also stores
    a *heading template*, the gist of its keyframe's window on a grid of ``heading_columns``
    columns (same filters and rows as ``GistConfig.grid``), for the repeat-time heading search
    (``RepeatConfig.heading_template="fine"``). The 6 columns of the localization descriptor
    average the view over 50-pixel-wide cells; finer columns keep the horizontal structure
    (trunks, posts, gaps in the skyline) that fixes the heading. Default 20: 15-pixel cells in
    the 300-pixel window (3.75 gist samples at the default stride of 4), 1600 values per
    keyframe. A window width that the columns divide keeps the cells equally wide, which the
    search uses for a faster path. Between 12 and 30 columns the heading error rates measured
    on the Stromovka pairs (full and cropped views) differ by no more than a few pairs; the
    cost grows with the columns. The templates are stored like the keyframes, which more than
    doubles the route size (about 6 KB -> 14 KB per segment in float16).

    ``visual_rotation`` (improvement; False = the thesis): where the teach run gives no turn
    rates but its frames carry timestamps (a camera without odometry), each frame's turn rate
    is estimated from how far the previous frame's centre view moved sideways
    (:meth:`gisthoming.teach.Teacher.add`), so the repeat keeps its rotation prior in turns.
    """

    window: tuple[int, int] = (300, 200)
    path_offsets: tuple[int, ...] = (-75, 0, 75)
    threshold_rad: float = 0.1
    n_components: int = 2
    storage: StorageDtype = "float16"
    heading_columns: int = 20
    visual_rotation: bool = True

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
        for off in self.path_offsets:
            left = (image.width - w) // 2 + off
            if left < 0 or left + w > image.width:
                raise ConfigError(
                    f"teach.path_offsets: a window of width {w} at offset {off} leaves the "
                    f"{image.width}-pixel working image"
                )
        if not 0.0 < self.threshold_rad < math.pi / 2:
            raise ConfigError(f"teach.threshold_rad must be in (0, pi/2), got {self.threshold_rad}")
        if self.n_components < 0:
            raise ConfigError(f"teach.n_components must be >= 0, got {self.n_components}")
        if self.storage not in ("float32", "float16", "q8"):
            raise ConfigError(
                f"teach.storage must be float32, float16 or q8, got {self.storage!r}"
            )
        if self.heading_columns != 0 and not 2 <= self.heading_columns <= w:
            raise ConfigError(
                f"teach.heading_columns must be 0 (none) or in [2, window width {w}], "
                f"got {self.heading_columns}"
            )


@dataclass(frozen=True)
class RepeatConfig:
    """Route following (thesis 3.2, Algorithm 2).

    Localization compares the segments ``[i - window_behind, i + window_ahead]`` around each
    path's current segment i (thesis: [i-1, i+4]). ``max_shift_px`` limits the heading search
    to that many working-image pixels either side of the taught window position (``None``:
    as far as the image allows).

    Heading (the thesis: ``heading_template="keyframe"``, ``heading_similarity="cosine"``,
    ``fusion="weighted_mean"``; the defaults are the improvements, which cut the error rate on
    the Stromovka autumn/winter pairs from 46.5 % to 10.9 %, README "Evaluating heading"):

    ``heading_template`` is what each path's window search compares with the current image:
    ``"fine"`` the segment's heading template (``TeachConfig.heading_columns`` columns) when the
    route has them, else the keyframe; ``"keyframe"`` the localization keyframe (thesis).

    ``heading_similarity="cosine"`` is the thesis's cosine similarity of the raw descriptors.
    Gist energies are all positive, so it is dominated by each filter's overall energy, which a
    change of season or light (snow on the ground and the branches, bare trees) changes
    everywhere: the curve is shallow and its peak often wrong. ``"normalized"`` first divides
    each cell's vector of filter energies by its L2 norm (keeping the distribution over
    orientations and scales, dropping the local contrast, as HOG block normalisation does),
    then subtracts from each (filter, row) profile its mean across the window's columns, and
    takes the cosine of what remains: the correlation of the horizontal structure, in [-1, 1].

    ``fusion`` combines the paths. ``"combined"`` combines their similarity curves, not their
    peaks: on the common axis of offsets, offset d scores ``sum_p s_p(d) / sqrt(n(d) * P)``
    over the n(d) of the P paths whose search reaches d (the mean where all do, scaled down by
    sqrt(n / P) where fewer windows vouch for d, as the z-score of an average of n noisy
    curves is), and the heading is its peak (see :func:`gisthoming.heading.combine_searches`).
    The side windows reach further towards their own side than the centre one, so the combined
    curve covers the union of the paths' ranges (+-225 working px with the defaults instead of
    the centre window's +-150), and a single path's wrong peak wins only where the other
    paths' curves do not contradict it. ``weighted_mean`` is the thesis's rule (weights = max - min
    similarity of each search), ``weighted_median`` the weighted median, ``centre`` the middle
    path alone.

    A route is finished when the paths
    (``finish_rule``: all, a majority, any) are within ``finish_segments`` of their last
    segment. ``refine_heading`` takes the heading from the segment each path is in after this
    frame's localization (False: the thesis's Algorithm 2 order, heading from the segment
    before localization). ``localize_at`` places each path's window for localization at the fused
    offset of the paths' keyframe searches (``"fused"``: the rotation common to all paths) or
    at the path's own best offset for the current keyframe (``"path"``, Algorithm 2).
    Localization compares keyframe descriptors, so its windows are placed by the keyframes'
    own (cosine) searches, fused by ``fusion`` (with ``"combined"`` their combined curve,
    whatever the heading settings); the heading reported for steering comes from the heading
    settings above. Forward motion pushes the side windows'
    own best offsets outwards, towards the view of the keyframe being left, which biases
    Algorithm 2's localization backwards; the fused offset cancels that to first order.
    ``"aligned"`` (default) goes one step further: each candidate segment is compared at its
    own best alignment, found by its keyframe within ``align_px`` pixels of the fused offset,
    so a segment further along the route is not judged through a window aligned to the
    segment being left. In a tight turn the segments i..i+4 face directions several degrees
    apart, more than ``align_px``: with ``rotation_prior`` (default) and a route that recorded
    its motion (timestamps and turn rates), each candidate's alignment is centred at the fused
    heading minus the rotation the route was taught with between the current segment and the
    candidate. Routes without recorded motion align around the fused heading alone.
    ``motion_prior`` (default on; False = the thesis's hard choice in the local window): with a
    route that recorded its motion (speeds and timestamps), the paths share a belief over the
    taught frames (:class:`gisthoming.progress.ProgressFilter`) that each frame moves by the
    distance driven since the last one (the speed the Repeater commanded times the time between
    frames, or a distance the caller measured) with a relative uncertainty ``motion_noise``,
    and weighs by how well each candidate segment reconstructs each path's view (the angle to
    each reconstruction, against a spread of ``teach.threshold_rad`` or, when no candidate
    explains the view that well, the best candidate's angle; the paths' log-likelihoods
    averaged).
    The candidates are the local window and every segment where the belief holds mass; each
    path's segment is the one holding the belief's median (see ``progress_estimate``).
    Near-ties between the views of neighbouring segments (a change of light) are then decided
    by the distance driven instead of by whichever segment the path was in.
    ``pace_prior`` (default on; False = the thesis's hard choice in the local window): for a
    route that recorded no motion (taught from images or a video), the same belief over the
    taught frames, moved each frame by about one taught frame (scaled by the time between
    frames over the taught frame period where both are known, and by the commanded speed over
    ``control.forward_speed``) at a pace the belief estimates jointly with the place
    (:func:`gisthoming.progress.pace_filter`): between ``1 / pace_range`` and ``pace_range``
    times the taught pace, a fraction ``pace_change`` of the belief taking a new pace from
    that range each frame. Sequence matching, as SeqSLAM does over speeds of about 0.8 to
    1.25; it assumes the route is repeated at about the taught pace, so a repeat at another
    frame rate or speed (without timestamps in the route and frames) needs a wider
    ``pace_range`` or ``pace_prior=False``.
    ``progress_estimate`` is where along the route the belief answers:
    ``"window_median"`` the median within the local window (``window_behind + window_ahead +
    1`` segments of the centre path) that holds the most belief, which is the plain median
    whenever the belief fits in one window, and the most probable place where it has
    several modes (from an unknown start); ``"median"`` the median of the whole belief, which
    can fall between two modes where the belief holds nothing.
    ``recover`` lets a path whose place along the route disagrees with another path's also
    score the segments around that other place, and move there if they explain its view
    better (see :meth:`gisthoming.repeat.Repeater._recover`); False = the thesis's
    independent paths.
    """

    window_behind: int = 1
    window_ahead: int = 4
    max_shift_px: int | None = None
    fusion: FusionRule = "combined"
    heading_similarity: HeadingSimilarity = "normalized"
    heading_template: HeadingTemplate = "fine"
    finish_segments: int = 2
    finish_rule: FinishRule = "all"
    refine_heading: bool = True
    recover: bool = True
    localize_at: Literal["aligned", "fused", "path"] = "aligned"
    align_px: int = 16
    rotation_prior: bool = True
    motion_prior: bool = True
    motion_noise: float = 0.1
    pace_prior: bool = True
    pace_range: float = 1.25
    pace_change: float = 0.05
    progress_estimate: ProgressEstimate = "window_median"

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad value."""
        if self.window_behind < 0 or self.window_ahead < 0:
            raise ConfigError("repeat.window_behind and repeat.window_ahead must be >= 0")
        if self.max_shift_px is not None and self.max_shift_px < 0:
            raise ConfigError(f"repeat.max_shift_px must be >= 0, got {self.max_shift_px}")
        if self.fusion not in ("combined", "weighted_mean", "weighted_median", "centre"):
            raise ConfigError(f"repeat.fusion: unknown rule {self.fusion!r}")
        if self.heading_similarity not in ("normalized", "cosine"):
            raise ConfigError(
                "repeat.heading_similarity must be normalized or cosine, got "
                f"{self.heading_similarity!r}"
            )
        if self.heading_template not in ("fine", "keyframe"):
            raise ConfigError(
                f"repeat.heading_template must be fine or keyframe, got {self.heading_template!r}"
            )
        if self.finish_segments < 0:
            raise ConfigError(f"repeat.finish_segments must be >= 0, got {self.finish_segments}")
        if self.finish_rule not in ("all", "majority", "any"):
            raise ConfigError(f"repeat.finish_rule: unknown rule {self.finish_rule!r}")
        if self.localize_at not in ("aligned", "fused", "path"):
            raise ConfigError(
                f"repeat.localize_at must be aligned, fused or path, got {self.localize_at!r}"
            )
        if self.align_px < 0:
            raise ConfigError(f"repeat.align_px must be >= 0, got {self.align_px}")
        if not isinstance(self.motion_prior, bool):
            raise ConfigError(
                f"repeat.motion_prior must be true or false, got {self.motion_prior}"
            )
        if not (isinstance(self.motion_noise, (int, float)) and math.isfinite(self.motion_noise)
                and 0 <= self.motion_noise <= 1):
            raise ConfigError(
                f"repeat.motion_noise must be in [0, 1], got {self.motion_noise}"
            )
        if not isinstance(self.pace_prior, bool):
            raise ConfigError(f"repeat.pace_prior must be true or false, got {self.pace_prior}")
        if not (isinstance(self.pace_range, (int, float)) and 1 <= self.pace_range <= 10):
            raise ConfigError(f"repeat.pace_range must be in [1, 10], got {self.pace_range}")
        if not (isinstance(self.pace_change, (int, float)) and 0 <= self.pace_change <= 1):
            raise ConfigError(f"repeat.pace_change must be in [0, 1], got {self.pace_change}")
        if not isinstance(self.rotation_prior, bool):
            raise ConfigError(
                f"repeat.rotation_prior must be true or false, got {self.rotation_prior}"
            )
        if self.progress_estimate not in ("window_median", "median"):
            raise ConfigError(
                "repeat.progress_estimate must be window_median or median, got "
                f"{self.progress_estimate!r}"
            )


@dataclass(frozen=True)
class ControlConfig:
    """Proportional steering (thesis eq. 3.2): ``omega = -gain * heading_rad``, clipped.

    ``hfov_deg`` is the camera's approximate horizontal field of view, used only to express
    the pixel heading offset as an angle (``heading_rad = heading_px / width * hfov``), so
    that ``gain`` has units of 1/s whatever the resolution. No calibration is needed: a wrong
    value only rescales the gain. ``forward_speed`` in m/s, ``max_angular`` in rad/s.

    ``feedforward`` (gisthoming's improvement; ``False`` is the thesis's pure P controller):
    when the route recorded the taught motion (speed and turn rate, e.g. from odometry,
    ``cmd_vel`` or the simulator), the curvature the route was driven with in the current
    segment is added: ``omega = kappa * forward_speed - gain * heading_rad``. In a turn the
    heading error then only corrects, instead of having to build up until it alone turns the
    robot (which makes a P-only robot lag, lose sight of the keyframe and cut corners). Routes
    without recorded motion steer as the thesis does.
    """

    gain: float = 1.0
    max_angular: float = 0.6
    forward_speed: float = 0.3
    hfov_deg: float = 60.0
    feedforward: bool = True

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
        if not isinstance(self.feedforward, bool):
            raise ConfigError(f"control.feedforward must be true or false, got {self.feedforward}")


@dataclass(frozen=True)
class Config:
    """All of gisthoming's parameters: the thesis's (Table 4.1) except for the improvements."""

    image: ImageConfig = field(default_factory=ImageConfig)
    gist: GistConfig = field(default_factory=GistConfig)
    teach: TeachConfig = field(default_factory=TeachConfig)
    repeat: RepeatConfig = field(default_factory=RepeatConfig)
    control: ControlConfig = field(default_factory=ControlConfig)

    def validate(self) -> Config:
        """Check every section; return ``self`` so that calls can be chained."""
        self.image.validate()
        self.gist.validate()
        self.teach.validate(self.image)
        self.repeat.validate()
        self.control.validate()
        return self

    def to_dict(self) -> dict[str, Any]:
        """A nested dictionary of plain values (JSON writes the tuples as lists)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Config:
        """Build a configuration from a (possibly partial) nested dictionary.

        Unknown sections or keys raise :class:`ConfigError` naming them.
        """
        sections: dict[str, type[Any]] = {
            "image": ImageConfig,
            "gist": GistConfig,
            "teach": TeachConfig,
            "repeat": RepeatConfig,
            "control": ControlConfig,
        }
        kwargs: dict[str, Any] = {}
        for name, values in data.items():
            if name not in sections:
                raise ConfigError(f"unknown configuration section {name!r}")
            if not isinstance(values, dict):
                raise ConfigError(f"configuration section {name!r} must be a mapping")
            kwargs[name] = _section_from_dict(sections[name], name, values)
        return cls(**kwargs).validate()

    def thesis(self) -> Config:
        """Return a copy with every gisthoming improvement off: the thesis's method.

        Algorithm 2's localization order (``localize_at="path"``, ``refine_heading=False``,
        ``recover=False``), the heading from the keyframes by cosine similarity fused by the
        weighted mean, no heading templates, no rotation prior and the pure P controller.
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
                raise ConfigError(f"unknown configuration key {key!r}")
            data[section][name] = value
        return Config.from_dict(data)


THESIS_SETTINGS: dict[str, Any] = {
    "teach.heading_columns": 0,
    "teach.visual_rotation": False,
    "repeat.localize_at": "path",
    "repeat.refine_heading": False,
    "repeat.recover": False,
    "repeat.rotation_prior": False,
    "repeat.motion_prior": False,
    "repeat.pace_prior": False,
    "repeat.fusion": "weighted_mean",
    "repeat.heading_template": "keyframe",
    "repeat.heading_similarity": "cosine",
    "control.feedforward": False,
}
"""The settings :meth:`Config.thesis` changes (every improvement's switch)."""


def _section_from_dict(kind: type[Any], section: str, values: dict[str, Any]) -> Any:
    """Build one section, checking each value against the type of the field's default."""
    known = {f.name: f for f in dataclasses.fields(kind)}
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if key not in known:
            raise ConfigError(f"unknown configuration key {section}.{key}")
        default = kind().__getattribute__(key)
        kwargs[key] = _coerce(f"{section}.{key}", value, default)
    return kind(**kwargs)


def _coerce(name: str, value: Any, default: Any) -> Any:
    """``value`` converted to the type of ``default``, or a :class:`ConfigError`."""
    if value is None:
        if name == "repeat.max_shift_px":
            return None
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
    if isinstance(default, int) or (default is None and name == "repeat.max_shift_px"):
        if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{name} must be finite, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {value!r}")
        return value
    return value


def _positive(name: str, value: int, minimum: int = 1) -> None:
    if int(value) != value or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value}")
