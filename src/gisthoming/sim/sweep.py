"""A sweep over configuration values: ``gisthoming simulate SCENARIO --grid GRID.json``.

The grid file is a JSON object of dotted configuration keys (as in
:meth:`~gisthoming.config.Config.replace`), each with a list of values::

    {"control.integral_s": [0, 10], "repeat.progress_belief": [true, false]}

Every combination (the Cartesian product, in the file's key order, the last key varying
fastest) is taught and repeated as one ``simulate`` run with the same trials and seeds, and
the runs make one table: a row per combination with its success, cross-track error, goal error
and route size.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gisthoming.config import Config
from gisthoming.errors import ConfigError, GisthomingError

#: The most combinations one grid may ask for (a typing slip should not start a week of work).
MAX_POINTS = 10_000


def load_grid(path: str | Path) -> dict[str, list[Any]]:
    """Read a grid file: ``{"section.option": [value, ...], ...}``.

    Raises
    ------
    GisthomingError
        If the file cannot be read, is not a JSON object of non-empty lists, or asks for
        more than :data:`MAX_POINTS` combinations.
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise GisthomingError(f"cannot read grid {p}: {exc.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GisthomingError(f"grid {p} is not valid JSON (UTF-8 text expected): {exc}"
                              ) from None
    example = '{"control.integral_s": [0, 10], "repeat.progress_belief": [true, false]}'
    if not isinstance(data, dict) or not data:
        raise GisthomingError(f"grid {p} must be a JSON object of option lists, e.g. {example}")
    n = 1
    for key, values in data.items():
        if not isinstance(values, list) or not values:
            raise GisthomingError(f"grid {p}: {key!r} must have a non-empty list of values, "
                                  f"e.g. {example}")
        n *= len(values)
    if n > MAX_POINTS:
        raise GisthomingError(f"grid {p} asks for {n} combinations; at most {MAX_POINTS}")
    return data


def grid_points(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """Every combination of the grid's values, the last key varying fastest."""
    keys = list(grid)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*grid.values())]


def grid_configs(base: Config, points: Sequence[dict[str, Any]]) -> list[Config]:
    """``base`` with each point's values; every point is checked before anything runs.

    Raises
    ------
    GisthomingError
        Naming the combination with an unknown key or a bad value.
    """
    out = []
    for point in points:
        try:
            out.append(base.replace(**{k: _tuple(v) for k, v in point.items()}))
        except ConfigError as exc:
            raise GisthomingError(f"grid combination {point_label(point)}: {exc}") from None
    return out


def _tuple(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def point_label(point: dict[str, Any]) -> str:
    """``key=value, ...`` of one combination (values as JSON)."""
    return ", ".join(f"{k}={json.dumps(v)}" for k, v in point.items())


def sweep_rows(points: Sequence[dict[str, Any]], reports: Sequence[Any]) -> list[dict[str, Any]]:
    """One JSON-ready row per combination: its values and its run's summary."""
    return [{"values": point, **report.to_dict(per_trial=False)}
            for point, report in zip(points, reports, strict=True)]


def sweep_table(rows: Sequence[dict[str, Any]]) -> str:
    """The sweep's printed table: a row per combination."""
    keys = list(rows[0]["values"]) if rows else []
    widths = [max(len(k), *(len(json.dumps(r["values"][k])) for r in rows)) for k in keys]
    head = "  ".join(k.ljust(w) for k, w in zip(keys, widths, strict=True))
    lines = [f"{head}  {'ok':>7} {'xtrack mean':>11} {'xtrack max':>10} {'goal err':>8} "
             f"{'seg/m':>6} {'route KB':>8}"]
    for r in rows:
        vals = "  ".join(json.dumps(r["values"][k]).ljust(w)
                         for k, w in zip(keys, widths, strict=True))
        seg = "-" if r["segments_per_m"] is None else f"{r['segments_per_m']:.1f}"
        lines.append(
            f"{vals}  {r['successes']:>3}/{r['trials']:<3} {r['cross_track_mean_m']:>9.3f} m "
            f"{r['cross_track_max_m']:>8.3f} m {r['goal_error_m']:>6.3f} m {seg:>6} "
            f"{r['route_bytes'] / 1024:>8.0f}"
        )
    return "\n".join(lines)
