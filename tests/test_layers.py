"""The package's import structure: layers, no cycles, and what the maths may import.

Every ``import`` statement of every module is read with :mod:`ast` -- at module level, inside
functions, and under ``if TYPE_CHECKING:`` alike -- so that an import deferred into a function
(to keep start-up fast) still counts. Each module has a layer (:data:`LAYERS`); a module may
import modules of its own layer or below, never above, and the imports between gisthoming
modules form no cycle.

Layers, bottom up:

0. maths and models: pure computation on arrays, no files, devices, ROS, simulator or plots;
1. the library built on them: teach, repeat, route files, frame sources, the robot loop, and the
   small helpers every command shares (:mod:`gisthoming.commandline` imports only the errors
   and the configuration, so it sits here, below every command);
2. I/O and tools: ROS bags, the ROS 2 node, the simulator, the evaluation, dashboards, bench;
3. commands: argument parsing and the work of one command line each;
4. ``python -m gisthoming``.

The package module ``gisthoming`` (``__init__.py``) is a facade outside the table: it may import
layers 0 and 1 (the public API, loaded lazily by name), and no module of the package imports it
(the version comes from :mod:`gisthoming._version`).
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import gisthoming

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "gisthoming"
ROOT = "gisthoming"

MATHS, LIBRARY, TOOLS, COMMANDS, ENTRY = range(5)

#: The layer of every module, by its name in the package ("sim.engine": gisthoming.sim.engine);
#: a name whose module does not exist (any more, or yet) is ignored.
LAYERS: dict[str, int] = {
    # 0: maths and models
    "_version": MATHS,
    "errors": MATHS,
    "config": MATHS,
    "gabor": MATHS,
    "gist": MATHS,
    "gistmaps": MATHS,
    "eigensegment": MATHS,
    "heading": MATHS,
    "localize": MATHS,
    "lost": MATHS,
    "relocalize": MATHS,
    "progress": MATHS,
    "control": MATHS,
    "route": MATHS,
    "preprocess": MATHS,
    "lmgist": MATHS,
    "synthetic": MATHS,
    # 1: the library
    "teach": LIBRARY,
    "repeat": LIBRARY,
    "routefile": LIBRARY,
    "sources": LIBRARY,
    "imagemsg": LIBRARY,
    "loop": LIBRARY,
    "plotting": LIBRARY,
    "jsonio": LIBRARY,
    "commandline": LIBRARY,
    "threads": LIBRARY,  # one thread per step (threadpoolctl, OpenCV)
    # 2: I/O and tools
    "baselines": TOOLS,  # the methods compared with; their routes are PNG images, features
    "baselines.common": TOOLS,
    "baselines.sequence": TOOLS,
    "baselines.matsumoto": TOOLS,
    "baselines.entropy": TOOLS,
    "baselines.bearnav": TOOLS,
    "bag": TOOLS,
    "dashboard": TOOLS,
    "bench": TOOLS,
    "demo": TOOLS,
    "viewer": TOOLS,
    "video": TOOLS,
    "evaluation": TOOLS,
    "evaluation.metrics": TOOLS,
    "evaluation.groundtruth": TOOLS,
    "evaluation.jumps": TOOLS,
    "evaluation.baselines": TOOLS,
    "evaluation.localization": TOOLS,
    "evaluation.heading": TOOLS,
    "evaluation.heading_baselines": TOOLS,
    "evaluation.plots": TOOLS,
    "sim": TOOLS,
    "sim.errors": TOOLS,
    "sim.engine": TOOLS,
    "sim.robot": TOOLS,
    "sim.scoring": TOOLS,
    "sim.textures": TOOLS,
    "sim.worlds": TOOLS,
    "sim.runs": TOOLS,
    "sim.experiment": TOOLS,
    "sim.recording": TOOLS,
    "sim.source": TOOLS,
    "sim.plots": TOOLS,
    "sim.parallel": TOOLS,
    "sim.teachpool": TOOLS,
    "sim.sweep": TOOLS,
    "sim.loopbench": TOOLS,
    "ros2": TOOLS,
    "ros2.params": TOOLS,
    "ros2.node": TOOLS,
    "ros2.latency": TOOLS,  # its own small command line, on commandline's parser
    # 3: commands
    "cli": COMMANDS,
    "evaluation.cli": COMMANDS,
    "evaluation.heading_cli": COMMANDS,
    "sim.cli": COMMANDS,
    "sim.demo": COMMANDS,  # the work of 'gisthoming demo': prints the sim.cli table
    "ros2.cli": COMMANDS,
    # 4: python -m gisthoming
    "__main__": ENTRY,
}

#: What the maths (layer 0) may import besides the standard library.
MATHS_THIRD_PARTY = {"numpy", "scipy"}
#: OpenCV is image maths in these modules (resize, blur, colour transforms, remapping and
#: element-wise arithmetic), as numpy is; none reads or writes a file or a device.
MATHS_CV2 = {"gist", "preprocess", "lmgist", "synthetic"}
#: The OpenCV functions that are I/O (files, video, cameras, windows): never in the maths.
CV2_IO = {
    "imread", "imreadmulti", "imwrite", "imdecode", "imencode", "haveImageReader",
    "VideoCapture", "VideoWriter", "VideoWriter_fourcc", "imshow", "namedWindow", "waitKey",
    "destroyAllWindows",
}  # fmt: skip
#: Never imported by the maths, whatever the module.
FORBIDDEN_IN_MATHS = {"rclpy", "rosbags", "matplotlib", "mujoco", "skimage", "tqdm"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    """Every module of the package by relative name ("" is the package itself)."""
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


MODULES = _modules()


def _full(name: str) -> str:
    return f"{ROOT}.{name}" if name else ROOT


def _relative(full: str) -> str | None:
    if full == ROOT:
        return ""
    if full.startswith(ROOT + "."):
        return full[len(ROOT) + 1 :]
    return None


def _resolve(name: str, path: Path, node: ast.ImportFrom) -> str:
    """The absolute module of a ``from ... import`` (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    package = _full(name).split(".")
    if path.name != "__init__.py":
        package.pop()
    base = package[: len(package) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def imports(name: str) -> Iterator[tuple[str, int]]:
    """``(imported absolute module, line)`` for every import statement of module ``name``.

    ``from gisthoming.sim import source`` imports ``gisthoming.sim.source``; ``from
    gisthoming.teach import Teacher`` imports ``gisthoming.teach``.
    """
    path = MODULES[name]
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            module = _resolve(name, path, node)
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                inner = _relative(sub)
                yield (sub if inner is not None and inner in MODULES else module), node.lineno


def internal_imports(name: str) -> dict[str, int]:
    """The gisthoming modules that ``name`` imports (relative names), with a line of each."""
    found: dict[str, int] = {}
    for full, line in imports(name):
        inner = _relative(full)
        if inner is not None and inner != name:
            found.setdefault(inner, line)
    return found


def _where(name: str, line: int) -> str:
    return f"{MODULES[name].relative_to(PACKAGE.parent)}:{line}"


def test_every_module_has_a_layer() -> None:
    unknown = sorted(m for m in MODULES if m and m not in LAYERS)
    assert not unknown, (
        f"modules without a layer: {', '.join(_full(m) for m in unknown)}; place each in "
        "LAYERS of tests/test_layers.py (0 maths, 1 library, 2 I/O and tools, 3 commands)"
    )


def test_imports_of_gisthoming_modules_exist() -> None:
    dangling = [
        f"{_where(name, line)} imports {_full(target)}"
        for name in MODULES
        for target, line in internal_imports(name).items()
        if target not in MODULES
    ]
    assert not dangling, "\n".join(dangling)


def test_no_upward_imports() -> None:
    upward = [
        f"{_where(name, line)}: {_full(name)} (layer {LAYERS[name]}) imports {_full(target)} "
        f"(layer {LAYERS[target]})"
        for name in MODULES
        if name in LAYERS
        for target, line in internal_imports(name).items()
        if target in LAYERS and LAYERS[target] > LAYERS[name]
    ]
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_no_import_cycles() -> None:
    graph = {name: sorted(internal_imports(name)) for name in MODULES}
    cycles: list[list[str]] = []
    state: dict[str, int] = {}  # 1 = on the current path, 2 = done
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in graph.get(node, []):
            if state.get(nxt) == 1:
                cycles.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)
    assert not cycles, "import cycles:\n" + "\n".join(
        " -> ".join(_full(m) for m in cycle) for cycle in cycles
    )


def test_the_package_facade_imports_only_the_library_and_is_not_imported() -> None:
    above = [
        f"{_where('', line)} imports {_full(target)}"
        for target, line in internal_imports("").items()
        if LAYERS.get(target, ENTRY) > LIBRARY
    ]
    assert not above, "the facade gisthoming/__init__.py imports above layer 1:\n" + "\n".join(
        above
    )
    lazy = sorted({_relative(m) or "" for m in gisthoming._EXPORTS.values()})
    assert [m for m in lazy if LAYERS.get(m, ENTRY) > LIBRARY] == []  # the names it loads
    importers = [
        f"{_where(name, line)}" for name in MODULES if name
        for target, line in internal_imports(name).items() if target == ""
    ]  # fmt: skip
    assert not importers, (
        "modules import the facade gisthoming (import gisthoming._version or the module "
        "that defines the name instead):\n" + "\n".join(importers)
    )


def test_the_facade_exports_what_all_names() -> None:
    assert set(gisthoming.__all__) == set(gisthoming._EXPORTS) | {"__version__"}
    for name in gisthoming.__all__:
        assert getattr(gisthoming, name) is not None, name
    assert callable(gisthoming.teach) and callable(gisthoming.lmgist)  # not the submodules


def _third_party(name: str) -> dict[str, int]:
    found: dict[str, int] = {}
    for full, line in imports(name):
        top = full.split(".")[0]
        if top not in (ROOT, "__future__") and top not in sys.stdlib_module_names:
            found.setdefault(top, line)
    return found


@pytest.mark.parametrize("name", sorted(m for m, layer in LAYERS.items() if layer == MATHS
                                        and m in MODULES))  # fmt: skip
def test_the_maths_imports_no_io(name: str) -> None:
    allowed = MATHS_THIRD_PARTY | ({"cv2"} if name in MATHS_CV2 else set())
    outside = {top: line for top, line in _third_party(name).items() if top not in allowed}
    assert not outside, f"{_full(name)} (layer 0) imports " + ", ".join(
        f"{top} (line {line})" for top, line in outside.items()
    )
    assert not FORBIDDEN_IN_MATHS & set(_third_party(name))
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    io_calls = sorted(
        f"cv2.{node.attr} (line {node.lineno})"
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
        and node.value.id == "cv2" and node.attr in CV2_IO
    )  # fmt: skip
    assert not io_calls, f"{_full(name)} (layer 0) does OpenCV I/O: {', '.join(io_calls)}"


def test_the_tool_packages_do_not_import_one_another() -> None:
    """The simulator, the evaluation and ROS share code only through the layers below."""
    packages = ("sim", "evaluation", "ros2")
    crossing = [
        f"{_where(name, line)} imports {_full(target)}"
        for name in MODULES
        for target, line in internal_imports(name).items()
        if name.split(".")[0] in packages and target.split(".")[0] in packages
        and name.split(".")[0] != target.split(".")[0]
    ]  # fmt: skip
    assert not crossing, "\n".join(crossing)


def test_the_reader_follows_deferred_imports() -> None:
    """The walker itself: module-level, function-level and TYPE_CHECKING imports all count."""
    found = internal_imports("cli")
    assert "commandline" in found  # module level
    assert "teach" in found and "sim.demo" in found  # inside functions
    assert "sources" in found  # under TYPE_CHECKING (and in functions)


_HEAVY = ("numpy", "scipy", "cv2", "tqdm", "mujoco", "rosbags", "rclpy", "matplotlib")


def _imported_after(code: str) -> list[str]:
    import subprocess

    probe = f"import sys\n{code}\nprint(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=60).stdout.split()
    return sorted(m for m in out if m.split(".")[0] in _HEAVY)


def test_importing_gisthoming_loads_no_numerical_ros_or_simulator_code() -> None:
    assert _imported_after("import gisthoming") == []


def test_building_the_command_line_parser_loads_no_numerical_code() -> None:
    loaded = _imported_after("from gisthoming.cli import build_parser\nbuild_parser()")
    assert loaded == []


def test_bag_and_sim_sources_are_found_through_entry_points() -> None:
    from importlib.metadata import entry_points

    from gisthoming import sources

    installed = {ep.name: ep.value for ep in entry_points(group=sources.ENTRY_POINT_GROUP)}
    if not installed:
        pytest.skip("gisthoming is not installed (no entry points)")
    assert installed == {"bag": "gisthoming.bag:open_bag", "sim": "gisthoming.sim.source:open_sim"}
    assert {"bag", "camera", "sim"} <= set(sources.source_schemes())
