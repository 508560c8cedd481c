"""What every gisthoming command shares: the parser, exit codes, configuration, progress bars.

The command modules (:mod:`gisthoming.cli`, :mod:`gisthoming.evaluation.cli`,
:mod:`gisthoming.evaluation.heading_cli`, :mod:`gisthoming.sim.cli`, :mod:`gisthoming.ros2.cli`,
:mod:`gisthoming.ros2.latency`) build on this module and nothing here imports them. Importing
it is cheap (the standard library and :mod:`gisthoming.errors`): the configuration, ``tqdm``
and the rest are imported by the functions that need them, so building a parser loads no
numerical code.

User errors follow one convention: a bad option value, a missing file or a corrupt route prints
one line ``PROG: error: ...`` on stderr and the command exits with :data:`EXIT_USAGE`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from gisthoming.errors import GisthomingError

if TYPE_CHECKING:
    from gisthoming.config import Config

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_USAGE",
    "ArgumentParser",
    "ProgressFactory",
    "check_writable",
    "config_from_args",
    "interrupted",
    "printable",
    "progress_bar",
    "progress_factory",
    "read_config_file",
    "run_command",
]

#: Exit status of a user error (bad option value, missing or unreadable input).
EXIT_USAGE = 2
#: Exit status after Ctrl-C.
EXIT_INTERRUPTED = 130

#: Makes a progress bar: ``factory(total, desc)`` -> a tqdm-like object (``update``, context
#: manager); ``total`` is None when the length is unknown.
ProgressFactory = Callable[[int | None, str], Any]


class ArgumentParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line and exit with :data:`EXIT_USAGE`.

    ``gisthoming teach x --threshold abc`` prints::

        gisthoming: error: argument --threshold: invalid float value: 'abc' (see 'gisthoming
        teach --help')

    (on one line) instead of argparse's usage block. The program name of the message is the
    first word of ``prog``, so subcommand parsers (made with ``parser_class=ArgumentParser``)
    report as their program.
    """

    def error(self, message: str) -> NoReturn:
        """Print the one-line error with a pointer to ``--help`` and exit."""
        program = self.prog.split()[0] if self.prog else "gisthoming"
        self.exit(EXIT_USAGE, f"{program}: error: {message} (see '{self.prog} --help')\n")


def run_command(
    func: Callable[[argparse.Namespace], int], args: argparse.Namespace, program: str
) -> int:
    """Run a command function and turn user errors into a one-line message and an exit status.

    Parameters
    ----------
    func : callable
        The command; returns its exit status and raises
        :class:`~gisthoming.errors.GisthomingError` on user errors.
    args : argparse.Namespace
        The parsed arguments, passed to ``func``.
    program : str
        Names the program in the message (``gisthoming``, ``gisthoming-ros2``).

    Returns
    -------
    int
        ``func``'s status; :data:`EXIT_USAGE` after a user error, :data:`EXIT_INTERRUPTED`
        after Ctrl-C, 0 when stdout was closed early (``gisthoming ... | head``).
    """
    try:
        return int(func(args))
    except GisthomingError as exc:
        print(f"{program}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return interrupted(program)
    except BrokenPipeError:
        return 0


def interrupted(program: str) -> int:
    """Say ``PROG: interrupted`` on stderr (after Ctrl-C); return :data:`EXIT_INTERRUPTED`."""
    with contextlib.suppress(OSError, KeyboardInterrupt):  # stderr closed, a second Ctrl-C
        print(f"{program}: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def printable(text: str) -> str:
    r"""``text`` with each character that is not printable escaped as Python writes it.

    Names that come from files and devices (a route's ``metadata.source``, a folder's name)
    may hold terminal escape sequences, line breaks or bidirectional overrides; printed through
    this they show as ``\x1b``, ``\n``, ``\u202e`` instead of acting on the terminal.
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def read_config_file(path: Path) -> dict[str, Any]:
    """The sections of a JSON configuration file (not yet validated).

    Raises
    ------
    GisthomingError
        If the file cannot be read or is not a JSON object of sections.
    """
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise GisthomingError(f"cannot read configuration {path}: {exc.strerror}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GisthomingError(
            f"configuration {path} is not valid JSON (UTF-8 text expected): {exc}"
        ) from exc
    if not isinstance(data, dict):
        raise GisthomingError(
            f"configuration {path} must be a JSON object of sections, e.g. "
            '{"teach": {"threshold_rad": 0.2}}'
        )
    return data


def config_from_args(args: argparse.Namespace) -> Config:
    """The configuration that ``--config FILE.json`` and the tuning options describe.

    Starts from the defaults, or from the sections of the JSON file ``args.config`` (when the
    namespace has it), then applies the options of :func:`gisthoming.cli.build_parser` that are
    present and not None: ``threshold``, ``components``, ``storage``, ``paths``, ``fusion``,
    ``gain``, ``speed``, ``max_angular``.

    Raises
    ------
    GisthomingError
        If the file cannot be read or is not a JSON object of sections, or a value is invalid
        (:class:`~gisthoming.errors.ConfigError`).
    """
    from gisthoming.config import Config

    cfg = Config()
    if getattr(args, "config", None):
        cfg = Config.from_dict(read_config_file(Path(args.config)))
    changes: dict[str, Any] = {}
    for key, attr in (
        ("teach.threshold_rad", "threshold"),
        ("teach.n_components", "components"),
        ("teach.storage", "storage"),
        ("teach.path_offsets", "paths"),
        ("repeat.fusion", "fusion"),
        ("control.gain", "gain"),
        ("control.forward_speed", "speed"),
        ("control.max_angular", "max_angular"),
    ):
        value = getattr(args, attr, None)
        if value is not None:
            changes[key] = value
    return cfg.replace(**changes) if changes else cfg.validate()


def check_writable(path: Path) -> None:
    """Fail early, before a long run, if ``path`` cannot be an output file.

    Raises
    ------
    GisthomingError
        If ``path`` is a folder, or its folder does not exist or is not writable.
    """
    if path.is_dir():
        raise GisthomingError(f"output {path} is a folder; give a file name")
    if not path.parent.resolve().is_dir():
        raise GisthomingError(f"cannot write {path}: folder {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK | os.X_OK):
        raise GisthomingError(f"cannot write {path}: folder {path.parent} is not writable")


def progress_bar(total: int | None, desc: str, quiet: bool = False) -> Any:
    """A ``tqdm`` progress bar of frames on stderr (a no-op when ``quiet`` or not a terminal).

    Parameters
    ----------
    total : int or None
        Number of frames, None when unknown.
    desc : str
        Label in front of the bar.
    quiet : bool
        Show nothing.
    """
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="frame", disable=quiet or None, file=sys.stderr,
                dynamic_ncols=True, leave=False)


def progress_factory(quiet: bool = False) -> ProgressFactory:
    """A :data:`ProgressFactory` making :func:`progress_bar` bars (none when ``quiet``)."""

    def factory(total: int | None, desc: str) -> Any:
        return progress_bar(total, desc, quiet)

    return factory
