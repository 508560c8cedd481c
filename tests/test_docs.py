"""The README and docs/ say what the program does: generated blocks, configuration, links."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _tool(name: str) -> ModuleType:
    """A script of tools/ as a module."""
    spec = importlib.util.spec_from_file_location(f"_docs_{name}", ROOT / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def examples() -> ModuleType:
    return _tool("readme_examples")


@pytest.fixture(scope="module")
def configuration_doc() -> ModuleType:
    return _tool("configuration_doc")


def test_generated_blocks_are_what_the_program_prints(examples: ModuleType) -> None:
    stale = examples.differences()
    assert not stale, f"out of date (run python tools/readme_examples.py): {stale}"


def test_number_tolerance_of_the_check(examples: ModuleType) -> None:
    assert examples.same("wrote r.route: 605577 bytes", "wrote r.route: 605581 bytes")
    assert not examples.same("progress 98.0%", "progress 96.0%")
    assert not examples.same("finished at frame 49", "not finished")


def test_readme_has_the_generated_blocks(examples: ModuleType) -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    names = [m.group("name") for m in examples.BLOCK.finditer(readme)]
    assert "teach-repeat" in names and "synopsis" in names


def test_configuration_doc_is_generated_from_config(configuration_doc: ModuleType) -> None:
    page = (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8")
    assert page == configuration_doc.render(), (
        "docs/configuration.md is out of date: run python tools/configuration_doc.py")


def test_every_option_has_a_doc(configuration_doc: ModuleType) -> None:
    assert configuration_doc.missing_docs() == []


def test_an_option_without_doc_is_refused(configuration_doc: ModuleType,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    @dataclasses.dataclass(frozen=True)
    class Section:
        documented: int = dataclasses.field(default=1, metadata={"doc": "has one"})
        undocumented: int = 2

    monkeypatch.setattr(configuration_doc, "sections", lambda: [("extra", Section())])
    assert configuration_doc.missing_docs() == ["extra.undocumented"]
    with pytest.raises(configuration_doc.MissingDocError, match=r"extra\.undocumented"):
        configuration_doc.render()


def test_readme_python_example_runs(examples: ModuleType, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.DOTALL)
    assert code is not None
    examples.write_frames(tmp_path / "corridor")
    previous = Path.cwd()
    os.chdir(tmp_path)
    try:
        exec(compile(code.group(1), "README.md", "exec"), {"__name__": "readme"})
    finally:
        os.chdir(previous)
    assert "Action.FINISHED" in capsys.readouterr().out
    assert (tmp_path / "corridor.route").is_file()


def test_readme_is_a_front_page() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 300


PAGES = ["README.md", "CHANGELOG.md", *(f"docs/{p.name}" for p in sorted(ROOT.glob("docs/*.md")))]


def _anchors(text: str) -> set[str]:
    """GitHub's anchors of a page's headings."""
    text = re.sub(r"```.*?```", "", text, flags=re.DOTALL)
    out = set()
    for heading in re.findall(r"^#+ (.+)$", text, re.MULTILINE):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower())
        out.add(slug.replace(" ", "-"))
    return out


@pytest.mark.parametrize("page", PAGES)
def test_relative_links_resolve(page: str) -> None:
    path = ROOT / page
    text = path.read_text(encoding="utf-8")
    for target, anchor in re.findall(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)", text):
        if "://" in target:
            continue
        linked = (path.parent / target) if target else path
        assert linked.exists(), f"{page} links to missing {target}"
        if anchor and linked.suffix == ".md":
            assert anchor in _anchors(linked.read_text(encoding="utf-8")), (
                f"{page} links to {target}#{anchor}, which has no such heading")


def test_endings_grid_runs_simulate_commands_and_tabulates_their_summaries(
    tmp_path: Path,
) -> None:
    """tools/endings_grid.py: every cell is a valid ``simulate`` command; the table reads them."""
    from gisthoming.cli import build_parser

    grid = _tool("endings_grid")
    rows = grid.cells(["hallway", "atrium"], ["wall", "camera"])
    assert rows == [("hallway", "wall"), ("hallway", "camera"), ("atrium", "open")]
    parser = build_parser()
    for scenario, ending in rows:
        args = parser.parse_args(grid.command(scenario, ending, 7, 20)[3:])
        assert (args.seed, args.trials, args.json) == (7, 20, True)
        assert args.camera_only == (ending == "camera")
        assert args.ending == (ending if ending == "wall" else None)
        assert (args.world is None) == (scenario != "atrium")
    summary = {"successes": 19, "trials": 20, "goal_error_m": 0.0312, "finish_short_max_m": -0.2}
    (tmp_path / "hallway_wall_s7.json").write_text(json.dumps(summary))
    (tmp_path / "hallway_camera_s7.json").write_text("")  # a run still writing its file
    table = grid.table(tmp_path, rows, [7, 1]).splitlines()
    assert table[2] == "| `hallway` | wall | 19/20, 0.031 m, -0.20 m |  |"
    assert table[3] == "| `hallway` | camera |  |  |"
