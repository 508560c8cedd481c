"""Bearnav: ORB features, a histogram vote for the heading, the taught velocities by distance.

T. Krajník, F. Majer, L. Halodová, T. Vintr, "Navigation without localisation: reliable
teach and repeat based on the convergence theorem", IROS 2018 (Bearnav; the open
``bearnav`` ROS package). The robot replays the velocities it was taught with, indexed by the
distance its odometry has travelled; the camera only corrects the heading: the features of the
map image for that distance are matched with the current view's, and the mode of the histogram
of their horizontal displacements steers the robot. There is no visual localization along the
route: the convergence theorem says the heading correction alone pulls the robot back onto
the path, and the odometry's error along the path stays as it was.

What this implementation chooses:

* **map**: one map image's ORB features every :data:`SPACING_M` of odometry (and the last
  frame), at most :data:`FEATURES` per image, stored as Bearnav's mapper stores them: one
  OpenCV YAML file per map image with the keypoints (x, y, size, angle, response, octave,
  class id) and the descriptors as float32 (``stroll_bearnav``'s feature message carries them
  as floats), and the path profile (odometry distance, forward speed, turn rate and flipper
  speed of every taught frame) as YAML; the files go uncompressed into the route archive.
  Bearnav also writes the camera image into the last map file; that one image is left out.
  :func:`compact_bytes` gives the size of the same map in a compact binary form;
* **features**: ``cv2.ORB_create(nfeatures=FEATURES)`` on the grey full-resolution frame,
  brute-force Hamming matching with no ratio test, matches moving more than
  :data:`MAX_DY_FRACTION` of the image height vertically dropped, the horizontal displacements
  in :data:`BIN_PX`-pixel bins and the mean of the modal bin as the offset (fewer than
  :data:`MIN_MATCHES` matches: no correction) -- the ``orb-histogram`` heading of
  ``gisthoming evaluate heading``;
* **repeat**: the map image nearest to the odometry distance; the taught forward speed and turn
  rate at that distance, plus gisthoming's proportional correction of the offset; finished when
  the odometry distance reaches the taught one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.baselines.common import BaselineStep, grey, pack, steer_baseline
from gisthoming.config import ControlConfig
from gisthoming.errors import GisthomingError

NAME = "bearnav"

#: Metres of odometry between map images.
SPACING_M = 1.0

#: ORB features per image.
FEATURES = 1000

#: Matches moving more than this share of the image height vertically are dropped.
MAX_DY_FRACTION = 0.1

#: Width of the histogram's bins in pixels.
BIN_PX = 10.0

#: Fewer matches give no correction.
MIN_MATCHES = 5

SETTINGS: dict[str, Any] = {
    "spacing_m": SPACING_M,
    "detector": f"cv2.ORB_create(nfeatures={FEATURES}) on the grey full-resolution image",
    "matching": "brute-force Hamming, nearest neighbour, no ratio test",
    "max_vertical_displacement": f"{MAX_DY_FRACTION} x image height",
    "bin_px": BIN_PX,
    "estimate": "mean horizontal displacement of the matches in the modal histogram bin",
    "min_matches": MIN_MATCHES,
    "velocities": "taught forward speed and turn rate by odometry distance",
}

FloatArray = NDArray[np.float32]
ByteArray = NDArray[np.uint8]


@dataclass(frozen=True)
class Features:
    """ORB features of one image.

    Attributes
    ----------
    xy : ndarray of float32, shape (n, 2)
        Keypoint positions (x, y) in pixels.
    descriptors : ndarray of uint8, shape (n, 32)
    attributes : ndarray of float32, shape (n, 5)
        The keypoints' size, angle, response, octave and class id (stored, not used).
    """

    xy: FloatArray
    descriptors: ByteArray
    attributes: FloatArray

    @classmethod
    def empty(cls) -> Features:
        """No features."""
        return cls(np.zeros((0, 2), np.float32), np.zeros((0, 32), np.uint8),
                   np.zeros((0, 5), np.float32))


def features(image: NDArray[np.generic]) -> Features:
    """The ORB features of a frame (shape (H, W) or (H, W, 3))."""
    orb = cv2.ORB_create(nfeatures=FEATURES)  # type: ignore[attr-defined]
    keypoints, desc = orb.detectAndCompute(grey(image), None)
    if desc is None or not keypoints:
        return Features.empty()
    xy = np.asarray([k.pt for k in keypoints], dtype=np.float32).reshape(-1, 2)
    attrs = np.asarray([(k.size, k.angle, k.response, k.octave, k.class_id) for k in keypoints],
                       dtype=np.float32).reshape(-1, 5)
    return Features(xy, np.asarray(desc, dtype=np.uint8), attrs)


def _yaml(matrices: dict[str, NDArray[np.float32]]) -> bytes:
    """An OpenCV YAML file of float32 matrices (``cv2.FileStorage``, in memory)."""
    fs = cv2.FileStorage("", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY
                         | cv2.FILE_STORAGE_FORMAT_YAML)
    for name, m in matrices.items():
        fs.write(name, np.ascontiguousarray(m, dtype=np.float32))
    return str(fs.releaseAndGetString()).encode()


def _read_yaml(data: bytes, names: tuple[str, ...], cols: tuple[int, ...]
               ) -> list[NDArray[np.float32]]:
    """The named float32 matrices of an OpenCV YAML file (empty where a matrix has no rows)."""
    try:
        fs = cv2.FileStorage(data.decode(), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, UnicodeDecodeError, SystemError) as exc:  # OpenCV's parse error
        raise GisthomingError(f"a bearnav map file is not OpenCV YAML: {exc}") from None
    out = []
    for name, c in zip(names, cols, strict=True):
        node = fs.getNode(name)
        if node.empty():
            raise GisthomingError(f"a bearnav map file lacks {name!r}")
        m = node.mat()
        m = np.zeros((0, c), np.float32) if m is None else np.asarray(m, np.float32)
        if m.ndim != 2 or m.shape[1] != c:
            raise GisthomingError(f"a bearnav map file's {name!r} has shape {m.shape}, not "
                                  f"(n, {c})")
        out.append(m)
    fs.release()
    return out


def map_yaml(f: Features) -> bytes:
    """One map image's file: its keypoints (n, 7) and descriptors (n, 32) as float32 YAML."""
    keypoints = np.column_stack([f.xy, f.attributes]) if len(f.xy) else np.zeros((0, 7))
    return _yaml({"Keypoints": keypoints.astype(np.float32),
                  "Descriptors": f.descriptors.astype(np.float32)})


def path_from_yaml(data: bytes) -> FloatArray:
    """The path profile of a route's ``Path`` file: (F, 3) distance, forward speed, turn rate."""
    try:
        fs = cv2.FileStorage(data.decode(), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, UnicodeDecodeError, SystemError) as exc:
        raise GisthomingError(f"a bearnav path profile is not OpenCV YAML: {exc}") from None
    m = fs.getNode("Path").mat()
    fs.release()
    if m is None or m.size % 4:
        raise GisthomingError("a bearnav path profile is not rows of 4 numbers")
    return np.asarray(m, np.float32).reshape(-1, 4)[:, :3].copy()


def map_from_yaml(data: bytes) -> Features:
    """The features of :func:`map_yaml`'s file."""
    keypoints, desc = _read_yaml(data, ("Keypoints", "Descriptors"), (7, 32))
    if len(keypoints) != len(desc):
        raise GisthomingError(f"a bearnav map file has {len(keypoints)} keypoints and "
                              f"{len(desc)} descriptors")
    return Features(keypoints[:, :2].copy(), np.clip(desc, 0, 255).astype(np.uint8),
                    keypoints[:, 2:].copy())


def displacements(reference: Features, query: Features, height: int) -> NDArray[np.float64]:
    """Horizontal displacements ``x_query - x_reference`` of the vertically consistent matches.

    Every reference feature's nearest query feature (Hamming); ``height``: the images'.
    Shape (M,).
    """
    if len(reference.xy) < 2 or len(query.xy) < 2:
        return np.zeros(0)
    matches = cv2.BFMatcher(cv2.NORM_HAMMING).match(reference.descriptors, query.descriptors)
    if not matches:
        return np.zeros(0)
    r = np.asarray([m.queryIdx for m in matches])
    q = np.asarray([m.trainIdx for m in matches])
    d = query.xy[q].astype(np.float64) - reference.xy[r].astype(np.float64)
    keep = np.abs(d[:, 1]) <= MAX_DY_FRACTION * height
    return np.asarray(d[keep, 0], dtype=np.float64)


def histogram_offset(dx: NDArray[np.float64], width: int) -> float | None:
    """The mean displacement in the modal :data:`BIN_PX` bin (None: too few matches)."""
    if dx.size < MIN_MATCHES:
        return None
    edges = np.arange(-width - BIN_PX / 2, width + BIN_PX, BIN_PX)
    counts, _ = np.histogram(dx, bins=edges)
    b = int(np.argmax(counts))
    inside = dx[(dx >= edges[b]) & (dx < edges[b + 1])]
    return float(inside.mean())


@dataclass
class BearnavRoute:
    """Map images' features by odometry distance, and the taught velocities.

    Attributes
    ----------
    maps : list of Features
    map_m : ndarray, shape (n,)
        Odometry distance of each map image.
    profile : ndarray of float32, shape (F, 3)
        Every taught frame's odometry distance, forward speed (m/s) and turn rate (rad/s).
    size : (int, int)
        The camera's (width, height).
    """

    maps: list[Features]
    map_m: NDArray[np.float64]
    profile: FloatArray
    size: tuple[int, int]
    settings: dict[str, Any] = field(default_factory=lambda: dict(SETTINGS))
    method: str = NAME

    @property
    def n_places(self) -> int:
        """Map images."""
        return len(self.maps)

    @property
    def length_m(self) -> float:
        """The taught odometry distance."""
        return float(self.profile[-1, 0])

    def to_bytes(self) -> bytes:
        """The map as Bearnav stores it: a YAML file per map image and the path profile."""
        files = [map_yaml(m) for m in self.maps]
        flipper = np.zeros((len(self.profile), 1), np.float32)
        path = _yaml({"Path": np.column_stack([self.profile, flipper]).reshape(1, -1)})
        arrays: dict[str, NDArray[Any]] = {
            "maps": np.frombuffer(b"".join(files), dtype=np.uint8),
            "map_ends": np.cumsum([len(f) for f in files]).astype(np.int64),
            "map_m": self.map_m.astype(np.float32),
            "path": np.frombuffer(path, dtype=np.uint8),
            "size": np.asarray(self.size, dtype=np.int64),
        }
        return pack(self.method, self.settings, arrays)

    def compact_bytes(self) -> int:
        """Bytes of the same map as compressed binary arrays.

        Float32 positions, 32-byte descriptors and float32 velocities: what a leaner format
        than Bearnav's would need.
        """
        arrays: dict[str, NDArray[Any]] = {
            "xy": np.concatenate([m.xy for m in self.maps]),
            "descriptors": np.concatenate([m.descriptors for m in self.maps]),
            "counts": np.asarray([len(m.xy) for m in self.maps], dtype=np.int64),
            "map_m": self.map_m.astype(np.float32), "profile": self.profile,
        }
        return len(pack(self.method, {}, arrays, compressed=True))

    @classmethod
    def from_arrays(cls, settings: dict[str, Any], arrays: dict[str, NDArray[Any]]
                    ) -> BearnavRoute:
        """The route of :meth:`to_bytes`'s archive."""
        try:
            buf, ends = arrays["maps"].tobytes(), arrays["map_ends"].tolist()
            starts = [0, *ends[:-1]]
            maps = [map_from_yaml(buf[a:b]) for a, b in zip(starts, ends, strict=True)]
            route = cls(maps, np.asarray(arrays["map_m"], dtype=np.float64),
                        path_from_yaml(arrays["path"].tobytes()),
                        (int(arrays["size"][0]), int(arrays["size"][1])), settings)
        except (KeyError, IndexError, ValueError) as exc:
            raise GisthomingError(f"a bearnav route archive is damaged: {exc}") from None
        if not maps or len(maps) != route.map_m.size or len(route.profile) == 0:
            raise GisthomingError("a bearnav route archive has no map images or no velocities")
        return route

    def repeater(self, control: ControlConfig) -> BearnavRepeater:
        """Repeat with ``control``'s gain and limits."""
        return BearnavRepeater(self, control)


class BearnavTeacher:
    """Records the velocities by odometry distance and a map image every :data:`SPACING_M`."""

    def __init__(self, spacing_m: float = SPACING_M) -> None:
        self.spacing_m = float(spacing_m)
        self.maps: list[Features] = []
        self.map_m: list[float] = []
        self.profile: list[tuple[float, float, float]] = []
        self._odometry = 0.0
        self._last: tuple[NDArray[np.uint8], float] | None = None
        self._size = (0, 0)

    def add(self, image: NDArray[np.uint8], travelled_m: float, forward_speed: float,
            turn_rate: float) -> None:
        """One frame of the teach drive, the odometry since the last, the velocities sent."""
        self._odometry += max(0.0, float(travelled_m))
        self._size = (int(image.shape[1]), int(image.shape[0]))
        self.profile.append((self._odometry, float(forward_speed), float(turn_rate)))
        if not self.maps or self._odometry - self.map_m[-1] >= self.spacing_m:
            self.maps.append(features(image))
            self.map_m.append(self._odometry)
            self._last = None
        else:
            self._last = (image, self._odometry)

    def finish(self) -> BearnavRoute:
        """The map; the last frame's features are the last map image."""
        if not self.maps:
            raise GisthomingError("bearnav: no frames were taught")
        maps, map_m = list(self.maps), list(self.map_m)
        if self._last is not None:
            maps.append(features(self._last[0]))
            map_m.append(self._last[1])
        return BearnavRoute(maps, np.asarray(map_m), np.asarray(self.profile, np.float32),
                            self._size, {**SETTINGS, "spacing_m": self.spacing_m})


class BearnavRepeater:
    """Replays a :class:`BearnavRoute` by odometry, correcting the heading from the map."""

    def __init__(self, route: BearnavRoute, control: ControlConfig) -> None:
        self.route, self.control = route, control
        self.odometry = 0.0
        self.finished = False

    @property
    def n_places(self) -> int:
        """Map images."""
        return self.route.n_places

    def step(self, image: NDArray[np.uint8], travelled_m: float) -> BaselineStep:
        """One frame and the odometry since the last."""
        self.odometry += max(0.0, float(travelled_m))
        route = self.route
        place = int(np.argmin(np.abs(route.map_m - self.odometry)))
        if self.odometry >= route.length_m:
            self.finished = True
        dx = displacements(route.maps[place], features(image), int(image.shape[0]))
        offset = histogram_offset(dx, int(image.shape[1]))
        k = min(int(np.searchsorted(route.profile[:, 0], self.odometry)), len(route.profile) - 1)
        forward, turn = float(route.profile[k, 1]), float(route.profile[k, 2])
        heading_px = 0.0 if offset is None else offset
        heading_rad, command = steer_baseline(heading_px, route.size[0], self.control,
                                              self.finished, turn_rate=turn,
                                              forward_speed=forward)
        score = 0.0 if offset is None else float(dx.size)
        if not math.isfinite(heading_rad):  # pragma: no cover - offsets are finite
            raise GisthomingError("bearnav: the heading is not finite")
        return BaselineStep(heading_px, heading_rad, place, command, self.finished, score)
