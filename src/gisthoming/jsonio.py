"""Writing JSON result files so that a failed or interrupted run leaves no half-written file."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from gisthoming.errors import GisthomingError

__all__ = ["write_json_atomic"]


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
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise GisthomingError(f"cannot write {path}: {exc.strerror}") from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(data, handle, indent=1)
            handle.write("\n")
        Path(tmp).replace(path)
    except OSError as exc:
        raise GisthomingError(f"cannot write {path}: {exc.strerror}") from exc
    finally:
        Path(tmp).unlink(missing_ok=True)
