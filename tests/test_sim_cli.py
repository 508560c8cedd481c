"""``gisthoming simulate`` on a user's world (MJCF + waypoint CSV), and its bad-input errors."""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import pytest

pytest.importorskip("mujoco")

from gisthoming.cli import main

# A 2.2 m wide corridor with textured walls (MuJoCo's built-in procedural textures).
CORRIDOR = """
<mujoco model="user-corridor">
  <visual><quality offsamples="0"/><headlight ambient=".4 .4 .4" diffuse=".5 .5 .5"/></visual>
  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1=".3 .3 .35" rgb2=".6 .6 .6"
             width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="8 8"/>
    <texture name="left" type="2d" builtin="checker" rgb1=".8 .2 .2" rgb2=".2 .2 .8"
             width="256" height="256" mark="random" random="0.05" markrgb="1 1 0"/>
    <material name="left" texture="left" texrepeat="6 1"/>
    <texture name="right" type="2d" builtin="gradient" rgb1=".9 .9 .3" rgb2=".1 .5 .1"
             width="256" height="256" mark="random" random="0.1" markrgb="0 0 0"/>
    <material name="right" texture="right" texrepeat="4 1"/>
  </asset>
  <worldbody>
    <light pos="3 0 3" dir="0 0 -1" castshadow="false"/>
    <geom type="plane" size="10 10 .1" material="floor"/>
    <geom type="box" pos="3 1.1 1" size="5 .05 1" material="left"/>
    <geom type="box" pos="3 -1.1 1" size="5 .05 1" material="right"/>
    <geom type="box" pos="8 0 1" size=".05 1.1 1" rgba=".3 .7 .7 1"/>
    <geom type="box" pos="2 0.8 .3" size=".2 .2 .3" rgba=".9 .5 .1 1"/>
    <geom type="cylinder" pos="4 -0.8 .5" size=".15 .5" rgba=".2 .9 .3 1"/>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def world(tmp_path: Path) -> tuple[Path, Path]:
    xml = tmp_path / "corridor.xml"
    xml.write_text(CORRIDOR)
    route = tmp_path / "route.csv"
    route.write_text("x,y\n0,0\n3,0\n")
    return xml, route


@pytest.mark.slow
def test_simulate_a_user_world_end_to_end(world: tuple[Path, Path], tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    xml, route = world
    out = tmp_path / "out"
    out.mkdir()
    code = main(["simulate", "--world", str(xml), "--route", str(route), "--trials", "2",
                 "--seed", "3", "--json", "-q", "--plot", str(out / "top.png"),
                 "--video", str(out / "dash.mp4"), "--output", str(out / "res.json"),
                 "--save-route", str(out / "c.route")])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0, summary
    for key in ("scenario", "trials", "success_rate", "cross_track_mean_m", "cross_track_max_m",
                "goal_error_m", "route_bytes", "segments"):
        assert key in summary
    assert summary["scenario"] == "corridor" and summary["trials"] == 2
    assert summary["success_rate"] == 1.0
    assert summary["cross_track_max_m"] < 0.6
    # --save-route writes the route again: its size may differ by a few bytes
    assert summary["route_bytes"] == pytest.approx((out / "c.route").stat().st_size, abs=64)
    assert sorted(p.name for p in out.iterdir()) == ["c.route", "dash.mp4", "res.json",
                                                     "top.png"]
    video = cv2.VideoCapture(str(out / "dash.mp4"))
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) > 50
    assert video.get(cv2.CAP_PROP_FRAME_WIDTH) == 2 * 640
    results = json.loads((out / "res.json").read_text())
    assert len(results["per_trial"]) == 2 and len(results["repeat_paths"]) == 2
    assert results["settings"]["seed"] == 3
    assert cv2.imread(str(out / "top.png")) is not None


@pytest.mark.slow
def test_same_seed_same_trials(world: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
                               ) -> None:
    xml, route = world
    args = ["simulate", "--world", str(xml), "--route", str(route), "--trials", "1", "--json",
            "-q", "--length", "1.5", "--width", "320", "--height", "240"]
    runs = []
    for seed in ("5", "5", "6"):
        main([*args, "--seed", seed])
        d = json.loads(capsys.readouterr().out)
        runs.append((d["cross_track_mean_m"], d["goal_error_m"], d["segments"]))
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_camera_only_teaches_without_motion(world: tuple[Path, Path], tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    xml, route = world
    out = tmp_path / "res.json"
    code = main(["simulate", "--world", str(xml), "--route", str(route), "--trials", "1",
                 "--json", "-q", "--length", "1.5", "--width", "320", "--height", "240",
                 "--camera-only", "--output", str(out), "--save-route", str(tmp_path / "c.route")])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0, summary
    assert json.loads(out.read_text())["settings"]["trial"]["record_motion"] is False
    from gisthoming.repeat import Repeater
    from gisthoming.routefile import load_route

    taught = load_route(tmp_path / "c.route")
    assert Repeater(taught).estimates_pace and not Repeater(taught).uses_motion


@pytest.mark.slow
def test_the_ending_of_a_builtin_route_is_reported(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["simulate", "tight", "--ending", "wall", "--trials", "1", "--json", "-q",
                 "--length", "1.5", "--width", "320", "--height", "240"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0, summary
    assert summary["scenario"] == "tight" and summary["ending"] == "wall"


@pytest.mark.slow
def test_the_bundled_atrium_world_teaches_and_repeats(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    """examples/worlds/atrium.xml: three rooms, two turns, its PNG posters next to the file."""
    examples = Path(__file__).resolve().parent.parent / "examples" / "worlds"
    code = main(["simulate", "--world", str(examples / "atrium.xml"), "--route",
                 str(examples / "atrium.csv"), "--trials", "1", "--json", "-q",
                 "--width", "320", "--height", "240"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0, summary
    assert summary["scenario"] == "atrium" and summary["ending"] is None
    assert 8.0 <= summary["path_length_m"] <= 15.0
    assert summary["success_rate"] == 1.0 and summary["teach_collisions"] == 0


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--world", "W"], "--world and --route go together"),
        ([], "give a scenario"),
        (["hallway", "--world", "W", "--route", "R"], "not both"),
        (["--world", "W", "--route", "R", "--trials", "0"], "--trials must be >= 1"),
        (["--world", "missing.xml", "--route", "R"], "no such world file: missing.xml"),
        (["--world", "W", "--route", "missing.csv"], "cannot read route missing.csv"),
        (["--world", "W", "--route", "R", "--output", "no/such/dir/r.json"], "does not exist"),
        (["--world", "W", "--route", "R", "--noise", "-1"], "actuation_noise"),
        (["--world", "W", "--route", "R", "--video", "no/such/dir/v.mp4"], "does not exist"),
        (["--world", "W", "--route", "R", "--hfov", "0"], "hfov"),
        (["--world", "W", "--route", "R", "--repeat-lighting", "morning"], "built-in scenarios"),
        (["outdoor", "--repeat-lighting", "midnight"], "unknown lighting 'midnight'"),
        (["hallway", "--length", "0"], "--length must be a number of metres >= 1, got 0"),
        (["hallway", "--length", "-2"], "--length must be a number of metres >= 1, got -2"),
        (["hallway", "--length", "0.05"], "--length must be a number of metres >= 1, got 0.05"),
        (["hallway", "--length", "nan"], "--length must be a number of metres >= 1, got nan"),
        (["--world", "W", "--route", "R", "--length", "inf"], "--length must be"),
        (["hallway", "--yaw", "500"], "--yaw must be in 0..180 degrees, got 500"),
        (["hallway", "--yaw", "-1"], "--yaw must be in 0..180 degrees"),
        (["hallway", "--lateral", "inf"], "--lateral must be a number of metres >= 0"),
        (["hallway", "--seed", "-1"], "--seed must be >= 0, got -1"),
        (["hallway", "--paths", "0,0"], "teach.path_offsets must not repeat an offset"),
        (["hallway", "--paths", "75,-75,75"], "got 75 more than once"),
        (["hallway", "--ending", "cliff"],
         "unknown ending 'cliff': choose one of corridor, wall, doorway, open"),
        (["--world", "W", "--route", "R", "--ending", "wall"],
         "--ending applies to built-in scenarios"),
        (["hallway", "--method", "bearnav", "--kidnap"], "--kidnap applies to gisthoming only"),
        (["hallway", "--method", "entropy", "--start", "anywhere", "--camera-only"],
         "--start anywhere, --camera-only applies to gisthoming only"),
        (["hallway", "--method", "matsumoto", "--thesis"],
         "--thesis and --method matsumoto do not go together"),
    ],
)
def test_bad_input_is_one_line(world: tuple[Path, Path], extra: list[str], message: str,
                               capsys: pytest.CaptureFixture[str], tmp_path: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    xml, route = world
    monkeypatch.chdir(tmp_path)
    argv = ["simulate"] + [str(xml) if a == "W" else str(route) if a == "R" else a
                           for a in extra]
    start = time.perf_counter()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("gisthoming: error:") and message in err
    assert len(err.strip().splitlines()) == 1
    assert time.perf_counter() - start < 5  # refused before teaching anything


def test_route_storage_and_where_each_repeat_finished_are_reported(
        world: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    xml, route = world
    out = tmp_path / "res.json"
    code = main(["simulate", "--world", str(xml), "--route", str(route), "--trials", "1", "-q",
                 "--length", "1.5", "--width", "320", "--height", "240", "--output", str(out),
                 "--save-route", str(tmp_path / "c.route")])
    text = capsys.readouterr().out
    d = json.loads(out.read_text())
    assert code == 0, text
    n_bytes, length = d["route_bytes"], d["path_length_m"]
    # (a route file's size varies by a few bytes from one writing to the next)
    assert n_bytes == pytest.approx((tmp_path / "c.route").stat().st_size, abs=64)
    mean_segments = sum(d["segments_per_path"]) / len(d["segments_per_path"])
    assert d["bytes_per_segment"] == pytest.approx(n_bytes / mean_segments, abs=0.05)
    assert d["bytes_per_m"] * length == pytest.approx(n_bytes, rel=1e-3)
    assert d["segments_per_m"] * length == pytest.approx(d["segments"], rel=1e-3)
    # the route as gisthoming info sees the saved file: the same bytes per segment
    assert main(["info", str(tmp_path / "c.route"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["bytes_per_segment"] == pytest.approx(d["bytes_per_segment"], rel=1e-3)
    assert info["length_m"] == pytest.approx(length, rel=0.05)  # from speeds, not poses
    (trial,) = d["per_trial"]
    assert trial["actions"].get("finished") == 1  # the repeat stops at its first finished frame
    assert trial["finish_short_m"] == pytest.approx(length - trial["finish_along_m"], abs=2e-4)
    assert -0.5 < trial["finish_short_m"] < 0.5  # negative: declared finished past the goal
    assert d["finish_short_max_m"] == trial["finish_short_m"]
    assert d["early_finishes"] == int(trial["finish_short_m"] > 0.3)
    assert (f"route {n_bytes / 1024:.0f} KB = {d['bytes_per_segment'] / 1024:.1f} KB per "
            f"segment, {d['bytes_per_m'] / 1024:.0f} KB/m") in text
    assert (f"declared finished at most {trial['finish_short_m']:.2f} m short of the goal, "
            f"{d['early_finishes']} more than 0.3 m short") in text


@pytest.mark.slow
@pytest.mark.parametrize("method", ["matsumoto", "entropy", "bearnav"])
def test_a_baseline_method_repeats_in_the_loop(world: tuple[Path, Path], method: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    xml, route = world
    argv = ["simulate", "--world", str(xml), "--route", str(route), "--trials", "2", "--seed",
            "1", "--json", "-q", "--jobs", "1"]
    assert main([*argv, "--method", method]) in (0, 1)
    base = json.loads(capsys.readouterr().out)
    assert base["method"] == method and base["trials"] == 2
    assert base["settings"]["baseline"]["spacing_m"] > 0
    assert main(argv) in (0, 1)
    gist = json.loads(capsys.readouterr().out)
    assert gist["method"] == "gisthoming"
    # The same trials (start offsets, noise, scoring) for both methods, in the same world;
    # the baselines see whole frames.
    assert base["settings"]["trial"].pop("render_band") is False
    gist["settings"]["trial"].pop("render_band")
    assert base["settings"]["trial"] == gist["settings"]["trial"]
    # Its stored views are its segments: 3 per metre (bearnav: 1), and the goal's.
    per_m = 1.0 if method == "bearnav" else 3.0
    assert base["segments"] == pytest.approx(base["path_length_m"] * per_m + 1, abs=1.5)
    assert base["route_bytes"] > 1000 * base["segments"]  # images or features, not nothing
    assert base["successes"] >= 1  # 3 m of a textured corridor: every method gets there
