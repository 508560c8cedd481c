"""The configuration: the thesis's defaults (Table 4.1), validation, round trips, errors."""

from __future__ import annotations

import json
from typing import Any

import pytest

from gisthoming.config import (
    Config,
    ControlConfig,
    GistConfig,
    ImageConfig,
)
from gisthoming.errors import ConfigError, GisthomingError

# ``gist.stride`` is one int or (rows, columns), depending on the version: bad values for both.
if isinstance(GistConfig().stride, tuple):
    BAD_STRIDES: list[Any] = [(0, 4), (4, 17), (4,)]
else:
    BAD_STRIDES = [0, 17]


def test_defaults_are_table_4_1() -> None:
    c = Config()
    assert (c.image.width, c.image.height) == (600, 200)
    assert c.gist.grid == (6, 4)
    assert c.gist.n_filters == 20
    assert c.gist.orientations == (8, 8, 4)
    assert c.gist.n_cells == 24
    assert c.gist.size == 480
    assert c.teach.n_components == 2
    assert c.thesis().teach.threshold_rad == 0.1  # the default, 0.25, is bounded by length
    assert c.teach.window == (300, 200)
    assert c.teach.n_paths == 3
    # Localization window [i - 1, i + 4]: 1 behind, 4 ahead.
    assert (c.repeat.window_behind, c.repeat.window_ahead) == (1, 4)
    assert c.validate() is c


def test_heading_defaults_are_the_improvements() -> None:
    """The heading defaults depart from the thesis; its settings remain selectable."""
    c = Config()
    assert c.teach.heading_columns == 12
    assert c.teach.heading_size(c.gist) == 20 * 12 * 4
    assert c.repeat.fusion == "combined"
    assert c.repeat.heading_similarity == "normalized"
    assert c.repeat.localization == "aligned" and c.repeat.progress_belief
    thesis = Config.from_dict(
        {
            "teach": {"heading_columns": 0},
            "repeat": {"fusion": "weighted_mean", "heading_similarity": "cosine"},
        }
    )
    assert thesis.teach.heading_columns == 0 and thesis.teach.heading_size(thesis.gist) == 0
    assert thesis.repeat.fusion == "weighted_mean"
    assert thesis.repeat.heading_similarity == "cosine"


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("image.width", 10),
        ("image.width", 600.5),
        ("image.height", 0),
        ("image.crop_center", 1.5),
        ("image.crop_center", -0.1),
        ("gist.orientations", ()),
        ("gist.orientations", (8, 0)),
        ("gist.grid", (0, 4)),
        ("gist.grid", (6,)),
        ("gist.prefilter_fc", 0.0),
        ("gist.boundary", -1),
        ("gist.mode", "slow"),
        *[("gist.stride", v) for v in BAD_STRIDES],
        ("gist.support_threshold", 1.0),
        ("gist.support_threshold", -0.5),
        ("teach.window", (700, 200)),
        ("teach.window", (300, 201)),
        ("teach.window", (4, 200)),
        ("teach.path_offsets", ()),
        ("teach.path_offsets", (-151, 0)),
        ("teach.threshold_rad", 0.0),
        ("teach.threshold_rad", 1.6),
        ("teach.threshold_rad", float("nan")),
        ("teach.n_components", -1),
        ("teach.storage", "float64"),
        ("teach.heading_columns", 1),
        ("teach.heading_columns", -3),
        ("teach.heading_columns", 301),
        ("repeat.window_behind", -1),
        ("repeat.window_ahead", -2),
        ("repeat.fusion", "mean"),
        ("repeat.fusion", "weighted_median"),
        ("repeat.heading_similarity", "ncc"),
        ("repeat.finish_distance_m", -1.0),
        ("repeat.localization", "path"),
        ("repeat.align_px", -1),
        ("repeat.view_spread_rad", 0.0),
        ("repeat.pace_range", 0.5),
        ("repeat.pace_change", 1.5),
        ("safety.min_confidence", 1.5),
        ("safety.frame_timeout_s", 0.0),
        ("control.gain", -1.0),
        ("control.max_angular", 0.0),
        ("control.hfov_deg", 0.5),
        ("control.hfov_deg", 400.0),
    ],
)
def test_validate_rejects_bad_values(key: str, value: Any) -> None:
    with pytest.raises(ConfigError) as info:
        Config().replace(**{key: value})
    assert key in str(info.value), str(info.value)
    assert isinstance(info.value, GisthomingError) and isinstance(info.value, ValueError)
    # The same value in a section built directly is rejected by validate().
    section, _, name = key.partition(".")
    from gisthoming.config import SECTIONS

    cfg = Config(**{section: SECTIONS[section](**{name: value})})
    with pytest.raises(ConfigError):
        cfg.validate()


@pytest.mark.parametrize(
    "key", ["image.width", "gist.stride", "teach.threshold_rad", "control.gain"]
)
def test_validate_rejects_none(key: str) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        Config().replace(**{key: None})


@pytest.mark.parametrize("key", ["control.gain", "control.max_angular"])
def test_validate_rejects_nan(key: str) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        Config().replace(**{key: float("nan")})


def test_round_trip() -> None:
    c = Config()
    assert Config.from_dict(c.to_dict()) == c
    assert Config.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    custom = Config().replace(
        **{
            "image.width": 640,
            "gist.grid": [4, 2],
            "gist.orientations": [4, 4],
            "gist.mode": "exact",
            "teach.path_offsets": [-100, 0, 50, 100],
            "teach.threshold_rad": 0.2,
            "repeat.fusion": "weighted_mean",
            "repeat.heading_similarity": "cosine",
            "repeat.localization": "algorithm2",
            "safety.min_confidence": 0.3,
            "teach.heading_columns": 12,
            "control.gain": 0.5,
        }
    )
    assert custom.gist.grid == (4, 2) and isinstance(custom.gist.grid, tuple)
    assert custom.teach.path_offsets == (-100, 0, 50, 100)
    assert custom.gist.size == 8 * 8
    again = Config.from_dict(json.loads(json.dumps(custom.to_dict())))
    assert again == custom
    assert again.to_dict() == custom.to_dict()


def test_to_dict_is_json_ready() -> None:
    d = Config().to_dict()
    assert set(d) == {"image", "gist", "teach", "repeat", "control", "safety",
                      "relocalize"}
    assert d["teach"]["threshold_rad"] == 0.25
    json.dumps(d, allow_nan=False)


def test_from_dict_partial() -> None:
    c = Config.from_dict({"teach": {"threshold_rad": 0.2}, "control": {}})
    assert c.teach.threshold_rad == 0.2
    assert c.teach.window == (300, 200)
    assert c.image == ImageConfig() and c.control == ControlConfig()
    assert Config.from_dict({}) == Config()


def test_replace() -> None:
    base = Config()
    c = base.replace(**{"teach.threshold_rad": 0.2})
    assert c.teach.threshold_rad == 0.2
    assert base.teach.threshold_rad == 0.25  # frozen, not changed in place
    assert c.image == base.image and c.gist == base.gist and c.repeat == base.repeat
    two = base.replace(**{"repeat.window_ahead": 6, "control.max_angular": 1.0})
    assert two.repeat.window_ahead == 6 and two.control.max_angular == 1.0
    assert base.replace() == base


@pytest.mark.parametrize(
    "key", ["teach.threshold", "nosuch.width", "threshold_rad", "image.", ".width", "gist.size"]
)
def test_replace_unknown_key(key: str) -> None:
    with pytest.raises(ConfigError, match="unknown"):
        Config().replace(**{key: 1})


def test_from_dict_unknown() -> None:
    with pytest.raises(ConfigError, match=r"teach\.foo"):
        Config.from_dict({"teach": {"foo": 1}})
    with pytest.raises(ConfigError, match="nosuch"):
        Config.from_dict({"nosuch": {}})
    with pytest.raises(ConfigError, match="mapping"):
        Config.from_dict({"teach": [1, 2]})


def test_from_dict_validates() -> None:
    with pytest.raises(ConfigError, match=r"teach\.threshold_rad"):
        Config.from_dict({"teach": {"threshold_rad": 2.0}})


def test_frozen() -> None:
    c = Config()
    with pytest.raises(AttributeError):
        c.teach.threshold_rad = 0.3  # type: ignore[misc]


def test_thesis_switches_every_improvement_off() -> None:
    from gisthoming.config import THESIS_SETTINGS

    cfg = Config()
    thesis = cfg.thesis()
    for key, value in THESIS_SETTINGS.items():
        section, name = key.split(".")
        assert getattr(getattr(thesis, section), name) == value
        assert getattr(getattr(cfg, section), name) != value  # the default is the improvement
    with pytest.raises(ConfigError, match=r"control\.feedforward"):
        Config.from_dict({"control": {"feedforward": "sometimes"}})


def test_every_option_has_a_one_line_doc() -> None:
    import dataclasses

    from gisthoming.config import SECTIONS

    for name, section in SECTIONS.items():
        for f in dataclasses.fields(section):
            doc = f.metadata.get("doc", "")
            assert doc and "\n" not in doc, f"{name}.{f.name} has no one-line doc"
    assert len(dataclasses.fields(SECTIONS["repeat"])) <= 12


@pytest.mark.parametrize(
    ("key", "replacement"),
    [("repeat.motion_prior", "progress_belief"), ("repeat.localize_at", "localization"),
     ("repeat.heading_template", "heading_similarity"), ("repeat.finish_rule", "nothing")],
)
def test_removed_options_name_what_replaced_them(key: str, replacement: str) -> None:
    section, _, name = key.partition(".")
    with pytest.raises(ConfigError, match=replacement):
        Config.from_dict({section: {name: True}})
    with pytest.raises(ConfigError, match=replacement):
        Config().replace(**{key: True})


def test_configurations_of_earlier_versions_are_upgraded() -> None:
    """Route files store their repeat settings; an earlier version's map onto this one's."""
    from gisthoming.config import upgrade_config_dict

    old_default = {"repeat": {"fusion": "combined", "heading_template": "fine",
                              "localize_at": "aligned", "refine_heading": True, "recover": True,
                              "motion_prior": True, "pace_prior": True, "max_shift_px": None,
                              "finish_rule": "all", "progress_estimate": "window_median",
                              "rotation_prior": True, "window_ahead": 5}}
    cfg = Config.from_dict(upgrade_config_dict(old_default))
    assert cfg.repeat == dataclasses_replace(Config().repeat, window_ahead=5)
    old_thesis = {"repeat": {"fusion": "weighted_mean", "heading_template": "keyframe",
                             "heading_similarity": "cosine", "localize_at": "path",
                             "refine_heading": False, "recover": False, "motion_prior": False,
                             "pace_prior": False, "rotation_prior": False}}
    assert Config.from_dict(upgrade_config_dict(old_thesis)).repeat == Config().thesis().repeat
    odd = {"repeat": {"fusion": "weighted_median"}}
    assert Config.from_dict(upgrade_config_dict(odd)).repeat.fusion == "combined"
    assert old_default["repeat"]["fusion"] == "combined"  # the input is not changed


def dataclasses_replace(obj, **changes):  # type: ignore[no-untyped-def]
    import dataclasses

    return dataclasses.replace(obj, **changes)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("image.width", 4097),
        ("image.height", 20_000),
        ("image.width", 10**400),
        ("gist.boundary", 129),
        ("gist.boundary", 10**30),
        ("gist.orientations", (8,) * 9),
        ("gist.orientations", (33, 8)),
        ("gist.grid", (65, 4)),
        ("teach.n_components", 65),
        ("teach.path_offsets", tuple(range(-8, 9))),
        ("teach.path_offsets", (0, 0)),
        ("teach.path_offsets", (-75, 0, 75, 0)),
        ("repeat.window_ahead", 1001),
        ("repeat.window_behind", 10**20),
        ("repeat.align_px", 4097),
        ("repeat.finish_distance_m", 1001.0),
        ("control.gain", 10**400),
    ],
)
def test_validate_rejects_values_above_the_limits(key: str, value: Any) -> None:
    """Upper bounds keep what a configuration (or a route file's) makes gisthoming allocate
    bounded; the message names the option (and stays short for a number of 400 digits)."""
    with pytest.raises(ConfigError) as info:
        Config().replace(**{key: value})
    message = str(info.value)
    assert key in message and len(message) < 200, message


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"image.width": 2048, "image.height": 1024}, "at most 1048576 pixels"),
        ({"image.width": 1024, "image.height": 1024, "gist.orientations": (8, 8, 8, 8)},
         r"filter pixels per frame, more than 33554432 \(fast mode\)"),
        ({"image.width": 1000, "image.height": 1000, "gist.mode": "exact"},
         r"filter pixels per frame, more than 16777216 \(exact mode\)"),
        ({"gist.orientations": (32,) * 8, "gist.grid": (8, 8)},
         "descriptors of 16384 floats|filter pixels"),
        ({"gist.grid": (64, 64)}, "descriptors of 81920 floats, more than 16384"),
        ({"teach.heading_columns": 300, "gist.grid": (6, 20)},
         "heading templates of 120000 floats"),
    ],
)
def test_validate_bounds_what_options_cost_together(changes: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        Config().replace(**changes)


def test_the_limits_leave_room() -> None:
    """Larger settings than the defaults, within the limits, are accepted."""
    Config().replace(**{"image.width": 1280, "image.height": 400, "gist.boundary": 32,
                        "gist.orientations": (8, 8, 8, 8), "teach.window": (640, 400),
                        "teach.path_offsets": (-300, -150, 0, 150, 300),
                        "teach.n_components": 8, "teach.heading_columns": 64})
    Config().replace(**{"image.width": 1024, "image.height": 1024})
    Config().replace(**{"image.width": 1024, "image.height": 768, "gist.mode": "exact"})
