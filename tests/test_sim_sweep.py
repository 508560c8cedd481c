"""``simulate --grid``: a sweep over configuration values in one table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gisthoming.config import Config
from gisthoming.errors import GisthomingError
from gisthoming.sim.sweep import grid_configs, grid_points, load_grid


def _grid(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "grid.json"
    p.write_text(text)
    return p


def test_points_are_the_product_the_last_key_fastest(tmp_path: Path) -> None:
    grid = load_grid(_grid(tmp_path, '{"control.gain": [0.5, 1.0], '
                                      '"repeat.progress_belief": [true, false]}'))
    points = grid_points(grid)
    assert points == [
        {"control.gain": 0.5, "repeat.progress_belief": True},
        {"control.gain": 0.5, "repeat.progress_belief": False},
        {"control.gain": 1.0, "repeat.progress_belief": True},
        {"control.gain": 1.0, "repeat.progress_belief": False},
    ]
    configs = grid_configs(Config(), points)
    assert [c.control.gain for c in configs] == [0.5, 0.5, 1.0, 1.0]
    assert [c.repeat.progress_belief for c in configs] == [True, False, True, False]


@pytest.mark.parametrize(("text", "message"), [
    ("[1, 2]", "JSON object of option lists"),
    ("{}", "JSON object of option lists"),
    ('{"control.gain": 1}', "non-empty list"),
    ('{"control.gain": []}', "non-empty list"),
    ("{not json", "not valid JSON"),
    ('{"a.b": [' + ",".join(["1"] * 101) + '], "c.d": [' + ",".join(["1"] * 101) + "]}",
     "at most"),
])
def test_bad_grid_files_say_what_is_wrong(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(GisthomingError, match=message):
        load_grid(_grid(tmp_path, text))


def test_a_bad_key_or_value_is_named_before_anything_runs() -> None:
    with pytest.raises(GisthomingError, match=r"control.gian=1.*unknown configuration key"):
        grid_configs(Config(), [{"control.gian": 1}])
    with pytest.raises(GisthomingError, match=r"teach.n_components=-3"):
        grid_configs(Config(), [{"teach.n_components": -3}])


@pytest.mark.slow
def test_a_sweep_runs_every_combination_with_the_same_trials(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mujoco")
    from gisthoming.cli import main

    grid = _grid(tmp_path, '{"repeat.progress_belief": [true, false]}')
    out = tmp_path / "sweep.json"
    args = ["simulate", "hallway", "--length", "1.5", "--trials", "1", "-q", "--width", "320",
            "--height", "240", "--grid", str(grid)]
    assert main([*args, "--json", "--output", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [r["values"] for r in d["runs"]] == [{"repeat.progress_belief": True},
                                                {"repeat.progress_belief": False}]
    assert [r["settings"]["repeat"]["progress_belief"] for r in d["runs"]] == [True, False]
    saved = json.loads(out.read_text())
    assert len(saved["runs"]) == 2 and "per_trial" in saved["runs"][0]
    # The first row is the plain run with that value.
    assert main(["simulate", "hallway", "--length", "1.5", "--trials", "1", "-q", "--width",
                 "320", "--height", "240", "--json"]) in (0, 1)
    plain = json.loads(capsys.readouterr().out)
    assert plain["goal_error_m"] == d["runs"][0]["goal_error_m"]
    assert main([*args, "--video", str(tmp_path / "v.mp4")]) == 2
    assert "--grid makes one table" in capsys.readouterr().err
