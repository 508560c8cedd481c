"""Output files that appear whole or not at all: JSON results, and the temporary files of others.

Every file gisthoming writes (route files, JSON results, the per-frame log, videos) is written
the same way:

1. a temporary file is created beside the target, ``.NAME.XXXXXXXXXXXX.tmp`` (twelve random
   hex digits; a video keeps its suffix last, ``.NAME.XXXXXXXXXXXX.tmp.mp4``), exclusively
   (``O_CREAT | O_EXCL``: never through a link or a file already there), with the mode a plain
   ``open()`` gives a new file (0666 less the umask, usually 0644);
2. it is written and synced, given the mode of the file it replaces (when there is one), and
   renamed over the target; the folder is synced so that the rename survives a power cut;
3. temporary files of the same target that a killed writer left behind, older than the current
   write, are removed.

An interrupted write leaves the old file or none, never a half-written one. Errors name the
target (and its folder), never the temporary file.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import secrets
import stat
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from gisthoming.errors import GisthomingError

__all__ = [
    "TEMP_SUFFIX",
    "create_temp",
    "fsync_folder",
    "place_temp",
    "remove_stale_temps",
    "write_error",
    "write_json_atomic",
]

#: The suffix of temporary files (a video's own suffix follows it).
TEMP_SUFFIX = ".tmp"

_FLAGS = (
    os.O_WRONLY | os.O_CREAT | os.O_EXCL
    | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
)  # fmt: skip
# Errors of fsync on a folder that only mean the file system cannot sync folders.
_NO_FOLDER_SYNC = {errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EBADF}


def create_temp(target: Path, suffix: str = TEMP_SUFFIX) -> tuple[int, Path]:
    """Create an empty temporary file beside ``target``, exclusively; return (fd, path).

    The name is ``.NAME.XXXXXXXXXXXX`` + ``suffix`` (random hex digits), the mode 0666 less the
    umask, as :func:`open` gives a new file.

    Raises
    ------
    OSError
        If the file cannot be created; its ``filename`` is the target's folder.
    """
    for _ in range(100):
        path = target.with_name(f".{target.name}.{secrets.token_hex(6)}{suffix}")
        try:
            return os.open(path, _FLAGS, 0o666), path
        except FileExistsError:
            continue
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(target.parent)) from None
    raise OSError(errno.EEXIST, "no free temporary file name", str(target.parent))


def fsync_folder(folder: Path) -> None:
    """Sync ``folder`` (a rename in it is then on disk); nothing where folders cannot be synced.

    Raises
    ------
    OSError
        If the sync itself fails (an I/O error).
    """
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # a platform where folders cannot be opened
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in _NO_FOLDER_SYNC:
            raise
    finally:
        os.close(fd)


def place_temp(tmp: Path, target: Path) -> None:
    """Rename the complete, synced temporary file ``tmp`` over ``target`` and sync the folder.

    The new file takes the mode of the file it replaces, if there is one (as writing into that
    file would have kept it).

    Raises
    ------
    OSError
        If the rename or the sync fails (``tmp`` is then left for the caller to remove).
    """
    try:
        st = target.stat()
    except OSError:
        st = None
    if st is not None and stat.S_ISREG(st.st_mode):
        tmp.chmod(stat.S_IMODE(st.st_mode))
    tmp.replace(target)
    fsync_folder(target.parent)


def remove_stale_temps(target: Path, before: float, suffix: str = TEMP_SUFFIX) -> int:
    """Remove the temporary files of ``target`` last modified before ``before`` (a time).

    Only regular files named as :func:`create_temp` names them (and as earlier versions did,
    with 8 to 16 letters, digits or ``_``) are removed: what a killed writer left behind.
    Returns how many were removed.
    """
    pattern = re.compile(
        rf"\.{re.escape(target.name)}\.[a-z0-9_]{{8,16}}{re.escape(suffix)}", re.ASCII
    )
    removed = 0
    with contextlib.suppress(OSError), os.scandir(target.parent) as entries:
        for entry in entries:
            if not pattern.fullmatch(entry.name):
                continue
            with contextlib.suppress(OSError):
                st = entry.stat(follow_symlinks=False)
                if stat.S_ISREG(st.st_mode) and st.st_mtime < before:
                    Path(entry.path).unlink()
                    removed += 1
    return removed


def write_error(target: Path, exc: OSError, what: str = "") -> str:
    """The one-line message of a failed write of ``target``: target, folder and reason."""
    name = f"{what} {target}" if what else str(target)
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None and Path(exc.filename) == target.parent:
        return f"cannot write {name}: cannot create a file in folder {target.parent} ({reason})"
    return f"cannot write {name}: {reason}"


@contextlib.contextmanager
def atomic_text(path: str | os.PathLike[str]) -> Iterator[IO[str]]:
    """A text file that appears at ``path`` only when the ``with`` block succeeds.

    Written into a temporary file of its own beside ``path`` (:func:`create_temp`), synced and
    renamed over ``path`` (:func:`place_temp`); on an error nothing is left behind, and the
    temporary files an earlier interrupted write left are removed.

    Raises
    ------
    GisthomingError
        If the file cannot be written.
    """
    target = Path(path)
    start = time.time()
    try:
        fd, tmp = create_temp(target)
    except OSError as exc:
        raise GisthomingError(write_error(target, exc)) from exc
    handle = os.fdopen(fd, "w", encoding="utf-8")
    try:
        yield handle
        try:
            handle.flush()
            os.fsync(handle.fileno())
            handle.close()
            place_temp(tmp, target)
        except OSError as exc:
            raise GisthomingError(write_error(target, exc)) from exc
    finally:
        with contextlib.suppress(OSError):
            handle.close()
        tmp.unlink(missing_ok=True)
    remove_stale_temps(target, start)


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> None:
    """Write JSON to a temporary file beside ``path``, then rename it over ``path``.

    Parameters
    ----------
    path : str or PathLike
        The file to write (replaced if it exists).
    data : object
        Anything ``json.dump`` takes; written with one-space indentation and a final newline.

    Raises
    ------
    GisthomingError
        If the file cannot be written (nothing half-written is left behind).
    """
    try:
        with atomic_text(path) as handle:
            json.dump(data, handle, indent=1)
            handle.write("\n")
    except OSError as exc:
        raise GisthomingError(write_error(Path(path), exc)) from exc
