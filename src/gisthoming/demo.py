"""``gisthoming demo --synthetic``: teach and repeat a rendered corridor, open loop, no MuJoCo.

The robot is driven down the middle of a procedurally textured corridor
(:mod:`gisthoming.synthetic`) and the route is taught from its camera frames. The repeat run
drives the same stretch 0.15 m to the side, with its heading swinging +-8 degrees, under dimmer
light and sensor noise; gisthoming sees only the frames. The demo reports whether each path
localized in order and finished, and how well the heading follows the true yaw, and writes the
route file, a per-frame JSON log and a picture.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.dashboard import dashboard
from gisthoming.errors import GisthomingError
from gisthoming.loop import JsonLinesLog, RobotLoop
from gisthoming.repeat import Repeater
from gisthoming.routefile import route_size_report, save_route
from gisthoming.synthetic import CorridorWorld, repeat_run, teach_run
from gisthoming.teach import Teacher

WIDTH, HEIGHT, HFOV = 640, 480, 60.0
def _panel_heading(est: NDArray[np.float64], truth: NDArray[np.float64], w: int, h: int
                   ) -> NDArray[np.uint8]:
    img = np.full((h, w, 3), 255, np.uint8)
    lim = max(float(np.abs(truth).max()), float(np.abs(est).max()), 1.0)
    xs = np.linspace(40, w - 8, len(est))
    for series, colour in ((truth, (150, 150, 150)), (est, (40, 40, 200))):
        ys = h / 2 - series / lim * (h / 2 - 20)
        cv2.polylines(img, [np.stack([xs, ys], 1).astype(np.int32)], False, colour, 2, cv2.LINE_AA)
    cv2.line(img, (40, h // 2), (w - 8, h // 2), (0, 0, 0), 1)
    cv2.putText(img, "heading offset per frame: estimate (red) vs f*tan(true yaw) (grey)",
                (8, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def run_demo(out: Path, *, quiet: bool = False, length_m: float = 8.0, thesis: bool = False) -> int:
    """Run the demo, writing into ``out``; return 0 if the repeat finished.

    ``thesis=True`` repeats with Algorithm 2 as printed (each path localized at its own best
    offset, heading from the segment before localization, independent paths) and the thesis's
    heading (keyframes, cosine similarity, weighted mean of the paths' offsets) instead of
    gisthoming's defaults.
    """
    from tqdm import tqdm

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GisthomingError(f"cannot create output folder {out}: {exc.strerror}") from exc
    corridor = CorridorWorld(length_m=length_m, seed=0).build()
    end = length_m - 0.5
    taught = teach_run(corridor, end_m=end, width=WIDTH, height=HEIGHT, hfov_deg=HFOV)
    again = repeat_run(corridor, end_m=end, width=WIDTH, height=HEIGHT, hfov_deg=HFOV)
    teacher = Teacher()
    for frame in tqdm(taught.frames, desc="teach", disable=quiet or None, leave=False):
        teacher.add(frame)
    route = teacher.finish({"source": f"synthetic corridor, {length_m:g} m, seed 0"})
    route_path = out / "corridor.route"
    n_bytes = save_route(route, route_path)
    # The thesis's repeat settings (Config.thesis(); the route was taught with the defaults).
    repeat_cfg = route.config.thesis().repeat if thesis else route.config.repeat
    repeater = Repeater(route, repeat=repeat_cfg)
    results = []
    with (out / "repeat.jsonl").open("w") as log:
        # The recorded repeat run drove on whatever was sent (replay).
        loop = RobotLoop(repeater, observers=[JsonLinesLog(log)], replay=True)
        for frame in tqdm(again.frames, desc="repeat", disable=quiet or None, leave=False):
            step = loop.step(frame)
            assert step.result is not None
            results.append(step.result)
        loop.close()
    f = (WIDTH / 2) / math.tan(math.radians(HFOV / 2))
    # How far each path's place is from the truth, in taught frames: the belief's place, or
    # without a belief the nearest frame of the path's segment.
    errors = []
    for k, r in enumerate(results):
        for path, p in zip(route.paths, r.paths, strict=True):
            if r.place is not None:
                errors.append(abs(r.place - k))
            else:
                first = int(path.start_frames[p.segment])
                last = first + int(path.frame_counts[p.segment]) - 1
                errors.append(max(first - k, k - last, 0))
    within = float(np.mean(np.asarray(errors) <= 5))
    truth = f * np.tan(again.yaw)
    est = np.array([r.heading_px for r in results])
    corr = float(np.corrcoef(est, truth)[0, 1])
    finished = next((r.frame for r in results if r.finished), None)
    backwards = max(
        int(max(0, -np.diff([r.paths[p].segment for r in results]).min(initial=0)))
        for p in range(route.n_paths)
    )
    mid = results[len(results) // 2]
    frame = again.frames[len(results) // 2]
    top = dashboard(frame, mid, route.segments, f"frame {mid.frame}")
    heading = _panel_heading(est, truth, 2 * WIDTH, 200)
    picture = out / "dashboard.png"
    cv2.imwrite(str(picture), np.vstack([top, heading]))
    report = route_size_report(route, n_bytes)
    print(
        f"taught {route.n_frames} frames ({length_m - 1:g} m), segments per path "
        f"{', '.join(map(str, route.segments))}; route {n_bytes} bytes "
        f"({report['bytes_per_segment'] / 1024:.2f} KB per segment)\n"
        f"repeated {len(results)} frames 0.15 m to the side, yaw +-8 deg, darker and noisier: "
        + (f"finished at frame {finished}" if finished is not None else "did NOT finish")
        + f"; largest step back {backwards} segment(s); localized within 5 frames (25 cm) "
        f"of the truth on {within:.0%} of frames x paths\n"
        f"heading vs true yaw: correlation {corr:.3f}, median |error| "
        f"{float(np.median(np.abs(est - truth))):.1f} px\n"
        f"wrote {route_path}, {out / 'repeat.jsonl'}, {picture}"
    )
    return 0 if finished is not None else 1
