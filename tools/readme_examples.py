"""Regenerate the worked examples and option lists in README.md and docs/ from the program.

::

    python tools/readme_examples.py              # rewrite the generated blocks in place
    python tools/readme_examples.py --check      # exit 1 when a block differs from the program
    python tools/readme_examples.py --frames DIR # write the example's frames into DIR only

A generated block sits between ``<!-- example:NAME -->`` and ``<!-- /example -->`` in a
Markdown file; everything between the two markers is replaced. The blocks are:

* ``teach-repeat`` (README.md, docs/cli.md): ``gisthoming teach``, ``info`` and ``repeat`` run
  on a 5 m stretch of the synthetic corridor of :mod:`gisthoming.synthetic`, rendered at
  160x120: the taught run along the centre line, the repeated run 0.15 m to the side with its
  heading weaving +-8 degrees, darker and noisier.
* ``jsonl`` (docs/cli.md): the first per-frame record of that repeat, pretty-printed.
* ``synopsis`` (README.md): one line per subcommand, from the argument parser.
* ``options:COMMAND`` (docs/): the options of one subcommand with their help text
  (``options:ros2-repeat`` is ``gisthoming ros2 repeat``).
* ``ros-parameters`` (docs/ros.md): the ROS 2 node's own parameters.

The commands run in this process on the installed gisthoming (``gisthoming.cli.main``); what
they print is captured as a user would see it. The route files carry their time of writing,
so their size in bytes changes by a few bytes from run to run: ``--check`` compares numbers
within 0.1 % and all other text exactly.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"(<!-- example:(?P<name>[\w:-]+) -->\n)(?P<body>.*?)(<!-- /example -->)",
                   re.DOTALL)
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
RELATIVE_TOLERANCE = 1e-3

# The example's corridor: 6 m long, frames every 0.1 m from 0.5 m to 5.5 m.
LENGTH_M, END_M, STEP_M = 6.0, 5.5, 0.1
WIDTH, HEIGHT = 160, 120


# --- the example's frames ---------------------------------------------------------------------


def write_frames(folder: Path) -> tuple[Path, Path]:
    """Render the taught and the repeated run as PNG files into ``folder``/ref and /query."""
    import cv2

    from gisthoming.synthetic import CorridorWorld, repeat_run, teach_run

    corridor = CorridorWorld(length_m=LENGTH_M, seed=0).build()
    kw = {"step_m": STEP_M, "end_m": END_M, "width": WIDTH, "height": HEIGHT}
    runs = {"ref": teach_run(corridor, **kw), "query": repeat_run(corridor, **kw)}
    for name, run in runs.items():
        out = folder / name
        out.mkdir(parents=True, exist_ok=True)
        for k, frame in enumerate(run.frames):
            if not cv2.imwrite(str(out / f"{k:03d}.png"), frame):
                raise OSError(f"cannot write {out / f'{k:03d}.png'}")
    return folder / "ref", folder / "query"


@contextlib.contextmanager
def _inside(folder: Path) -> Iterator[None]:
    previous = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(previous)


def _run(argv: list[str]) -> str:
    """What ``gisthoming ARGV`` prints on stdout and stderr, in order; raises on failure."""
    from gisthoming.cli import main

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
        status = main(argv)
    if status != 0:
        raise RuntimeError(f"gisthoming {' '.join(argv)} exited with {status}:\n"
                           f"{buffer.getvalue()}")
    return buffer.getvalue()


def _console(session: list[tuple[str, str]]) -> str:
    parts = []
    for command, output in session:
        parts.append(f"$ {command}\n{output}")
    return "```console\n" + "\n".join(p.rstrip("\n") + "\n" for p in parts) + "```\n"


def example_blocks() -> dict[str, str]:
    """The ``teach-repeat`` and ``jsonl`` blocks, from a run in a temporary folder."""
    with tempfile.TemporaryDirectory(prefix="gisthoming-example-") as tmp:
        folder = Path(tmp)
        write_frames(folder / "corridor")
        with _inside(folder):
            teach = ["teach", "corridor/ref", "-o", "corridor.route"]
            info = ["info", "corridor.route"]
            repeat = ["repeat", "corridor.route", "corridor/query", "--jsonl", "run.jsonl"]
            session = [(f"gisthoming {' '.join(argv)}", _run(argv))
                       for argv in (teach, info, repeat)]
            first = Path("run.jsonl").read_text(encoding="utf-8").splitlines()[0]
    record = json.dumps(json.loads(first), indent=4)
    jsonl = _console([("head -n 1 run.jsonl | python3 -m json.tool", record + "\n")])
    return {"teach-repeat": _console(session), "jsonl": jsonl}


# --- the command line's options -----------------------------------------------------------------


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _walk(parser: argparse.ArgumentParser,
          prefix: str) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    subs = _subcommands(parser)
    if not subs:
        yield prefix, parser
    for name, sub in subs.items():
        yield from _walk(sub, f"{prefix} {name}")


def _metavar(action: argparse.Action) -> str:
    if action.nargs == 0:
        return ""
    if action.nargs == argparse.REMAINDER:
        return "..."
    if action.metavar is not None:
        text = str(action.metavar)
    elif action.choices is not None:
        text = "|".join(map(str, action.choices))
    else:
        text = action.dest.upper()
    if action.nargs in ("+", "*"):
        return f"{text}..."
    return text


def _usage_item(action: argparse.Action) -> str:
    if not action.option_strings:
        return f"[{_metavar(action)}]" if action.nargs == "?" else _metavar(action)
    option = max(action.option_strings, key=len)
    value = _metavar(action)
    text = f"{option} {value}" if value else option
    required = getattr(action, "required", False)
    return text if required else f"[{text}]"


def _visible(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions
            if not isinstance(a, argparse._HelpAction | argparse._VersionAction)
            and a.help != argparse.SUPPRESS]


def synopsis_block() -> str:
    """One usage line per subcommand, wrapped at 100 columns."""
    from gisthoming.cli import build_parser

    lines = []
    for command, parser in _walk(build_parser(), "gisthoming"):
        items = [_usage_item(a) for a in _visible(parser)]
        positional = [i for i, a in zip(items, _visible(parser), strict=True)
                      if not a.option_strings]
        optional = [i for i, a in zip(items, _visible(parser), strict=True) if a.option_strings]
        line, indent = command, " " * (len(command) + 1)
        for item in positional + optional:
            if len(line) + 1 + len(item) > 100:
                lines.append(line)
                line = indent + item
            else:
                line = f"{line} {item}"
        lines.append(line)
    return "```text\n" + "\n".join(lines) + "\n```\n"


def options_block(command: str) -> str:
    """A Markdown table of the options of ``gisthoming COMMAND`` (e.g. ``"ros2 repeat"``)."""
    from gisthoming.cli import build_parser

    parsers = dict(_walk(build_parser(), "gisthoming"))
    parser = parsers[f"gisthoming {command}"]
    rows = ["| argument | meaning |", "|---|---|"]
    for action in _visible(parser):
        names = ", ".join(action.option_strings) or _metavar(action)
        value = _metavar(action) if action.option_strings else ""
        text = f"`{names} {value}`" if value else f"`{names}`"
        meaning = " ".join((action.help or "").split()).replace("|", "\\|")
        shows_default = f"({action.default})" in meaning or "default" in meaning
        if (action.option_strings and not shows_default
                and action.default not in (None, False, [], argparse.SUPPRESS)):
            meaning += f" (default {action.default})"
        rows.append(f"| {text.replace('|', chr(92) + '|')} | {meaning} |")
    return "\n".join(rows) + "\n"


def ros_parameters_block() -> str:
    """A Markdown table of the ROS 2 node's own parameters (``NODE_PARAMETERS``)."""
    from gisthoming.ros2.params import NODE_PARAMETERS

    rows = ["| parameter | default | meaning |", "|---|---|---|"]
    for name, (default, meaning) in NODE_PARAMETERS.items():
        text = " ".join(str(meaning).split()).replace("|", "\\|")
        rows.append(f"| `{name}` | `{json.dumps(default)}` | {text} |")
    return "\n".join(rows) + "\n"


# --- splicing ---------------------------------------------------------------------------------


def _generators() -> dict[str, Callable[[], str]]:
    cache: dict[str, str] = {}

    def example(name: str) -> Callable[[], str]:
        def make() -> str:
            if not cache:
                cache.update(example_blocks())
            return cache[name]
        return make

    gens: dict[str, Callable[[], str]] = {
        "teach-repeat": example("teach-repeat"),
        "jsonl": example("jsonl"),
        "synopsis": synopsis_block,
        "ros-parameters": ros_parameters_block,
    }
    return gens


def files() -> list[Path]:
    """README.md and every page under docs/ that may hold generated blocks."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def regenerate(text: str, make: Callable[[str], str]) -> str:
    """``text`` with every generated block's body replaced by ``make(name)``.

    A block that is :func:`same` as what it would become is kept as it is, so that a run does
    not rewrite the files for a route size a few bytes off.
    """
    def body(m: re.Match[str]) -> str:
        new, old = make(m.group("name")), m.group("body")
        return m.group(1) + (old if same(new, old) else new) + m.group(4)

    return BLOCK.sub(body, text)


def same(generated: str, written: str) -> bool:
    """Equal text, numbers within :data:`RELATIVE_TOLERANCE` (route sizes vary by a few bytes)."""
    if NUMBER.sub("#", generated) != NUMBER.sub("#", written):
        return False
    for a, b in zip(NUMBER.findall(generated), NUMBER.findall(written), strict=True):
        x, y = float(a), float(b)
        if x != y and abs(x - y) > RELATIVE_TOLERANCE * max(abs(x), abs(y)):
            return False
    return True


def block_maker() -> Callable[[str], str]:
    """A function from a block's name to its generated body (examples are run once)."""
    gens = _generators()

    def make(name: str) -> str:
        if name.startswith("options:"):
            return options_block(name.partition(":")[2].replace("-", " "))
        if name not in gens:
            raise KeyError(f"unknown generated block {name!r}")
        return gens[name]()

    return make


def differences(paths: list[Path] | None = None) -> list[str]:
    """``FILE: block NAME`` for every generated block that differs from the program's output."""
    make = block_maker()
    found = []
    for path in paths or files():
        text = path.read_text(encoding="utf-8")
        for match in BLOCK.finditer(text):
            name = match.group("name")
            if not same(make(name), match.group("body")):
                found.append(f"{path.relative_to(ROOT)}: block {name}")
    return found


def write(paths: list[Path] | None = None) -> list[Path]:
    """Rewrite every generated block in place; return the files that changed."""
    make = block_maker()
    changed = []
    for path in paths or files():
        text = path.read_text(encoding="utf-8")
        new = regenerate(text, make)
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(path)
    return changed


def main(argv: list[str] | None = None) -> int:
    """Command line: rewrite, check, or write the example's frames."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 when README.md or docs/ differ from the program's output")
    parser.add_argument("--frames", metavar="DIR", type=Path,
                        help="only write the example's frames into DIR/ref and DIR/query")
    args = parser.parse_args(argv)
    if args.frames:
        ref, query = write_frames(args.frames)
        print(f"wrote {ref} and {query}")
        return 0
    if args.check:
        stale = differences()
        for item in stale:
            print(f"out of date: {item} (run python tools/readme_examples.py)", file=sys.stderr)
        return 1 if stale else 0
    for path in write():
        print(f"rewrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
