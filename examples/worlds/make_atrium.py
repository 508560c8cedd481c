"""Write the atrium example's route (atrium.csv) and its poster textures (atrium_*.png).

    python examples/worlds/make_atrium.py

The world itself, atrium.xml, is written by hand; this script only makes the files it and
``gisthoming simulate --world atrium.xml --route atrium.csv`` read. Deterministic: running it
again writes the same files.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
SPACING_M = 0.1  # between waypoints
STEP_M = 0.005  # the pieces are sampled this finely before resampling
TURN_RADIUS_M = 1.0  # both corners (gisthoming.sim.worlds.MIN_TURN_RADIUS_M is 0.5)

# (straight metres) or (turn degrees, + = left); from (0, 0) heading +x
PIECES: list[tuple[str, float]] = [("straight", 4.5), ("arc", 90.0), ("straight", 2.0),
                                   ("arc", -90.0), ("straight", 3.5)]


def route() -> np.ndarray:
    """Waypoints every :data:`SPACING_M` along the pieces, shape (n, 2), metres."""
    x, y, heading = 0.0, 0.0, 0.0
    pts = [(x, y)]
    for kind, value in PIECES:
        if kind == "straight":
            n = round(value / STEP_M)
            for _ in range(n):
                x += STEP_M * math.cos(heading)
                y += STEP_M * math.sin(heading)
                pts.append((x, y))
        else:
            turn = math.radians(value)
            side = math.copysign(1.0, turn)
            cx = x - side * TURN_RADIUS_M * math.sin(heading)
            cy = y + side * TURN_RADIUS_M * math.cos(heading)
            n = round(abs(turn) * TURN_RADIUS_M / STEP_M)
            start = heading - side * math.pi / 2
            for k in range(1, n + 1):
                phi = start + turn * k / n
                pts.append((cx + TURN_RADIUS_M * math.cos(phi), cy + TURN_RADIUS_M * math.sin(phi)))
            heading += turn
            x, y = pts[-1]
    line = np.asarray(pts)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], math.ceil(s[-1] / SPACING_M) + 1)
    return np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], axis=1)


def poster(seed: int, title: str, kind: str, size: tuple[int, int] = (192, 256)) -> np.ndarray:
    """A bold abstract poster with a title, BGR, shape (rows, cols, 3)."""
    rng = np.random.default_rng(seed)
    rows, cols = size
    palette = [tuple(int(c) for c in rng.integers(30, 240, 3)) for _ in range(6)]
    img = np.full((rows, cols, 3), 235, np.uint8)
    if kind == "circles":
        for k in range(7, 0, -1):
            cv2.circle(img, (cols // 2, rows // 2 - 10), k * 12, palette[k % 6], -1, cv2.LINE_AA)
    elif kind == "stripes":
        for k in range(-rows, cols, 24):
            cv2.line(img, (k, rows), (k + rows, 0), palette[(k // 24) % 6], 10, cv2.LINE_AA)
    elif kind == "grid":
        for r in range(0, rows - 40, 38):
            for c in range(0, cols, 51):
                cv2.rectangle(img, (c + 3, r + 3), (c + 47, r + 34), palette[int(rng.integers(6))],
                              -1)
    else:  # triangles
        for _ in range(14):
            p = rng.integers(0, [cols, rows - 40], size=(3, 2)).astype(np.int32)
            cv2.fillPoly(img, [p], palette[int(rng.integers(6))], cv2.LINE_AA)
    cv2.rectangle(img, (0, rows - 40), (cols, rows), (40, 40, 40), -1)
    cv2.putText(img, title, (10, rows - 12), cv2.FONT_HERSHEY_DUPLEX, 0.9, (245, 245, 245), 2,
                cv2.LINE_AA)
    cv2.rectangle(img, (0, 0), (cols - 1, rows - 1), (30, 30, 30), 6)
    return img


def main() -> None:
    """Write atrium.csv and the posters next to this file."""
    way = route()
    lines = ["x,y", "# the atrium example's route: metres, every 0.1 m (make_atrium.py)"]
    lines += [f"{x:.4f},{y:.4f}" for x, y in way]
    (HERE / "atrium.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    for name, seed, title, kind in (("office", 1, "OFFICE", "circles"),
                                    ("gallery", 2, "GALLERY", "stripes"),
                                    ("lounge", 3, "LOUNGE", "grid"),
                                    ("atrium", 4, "ATRIUM", "triangles"),
                                    ("exhibit", 5, "EXHIBIT", "circles")):
        cv2.imwrite(str(HERE / f"atrium_{name}.png"), poster(seed, title, kind),
                    [cv2.IMWRITE_PNG_COMPRESSION, 9])


if __name__ == "__main__":
    main()
