"""matplotlib for gisthoming's figures: imported only when a figure is asked for, Agg backend."""

from __future__ import annotations

from typing import Any

from gisthoming.errors import GisthomingError

__all__ = ["INSTALL_HINT", "require_matplotlib"]

INSTALL_HINT = "--plot needs matplotlib: pip install 'gisthoming[plots]'"


def require_matplotlib() -> Any:
    """Import matplotlib with the Agg backend and return ``matplotlib.pyplot``.

    Raises
    ------
    GisthomingError
        If matplotlib is not installed (naming the extra to install).
    """
    try:
        import matplotlib
    except ImportError:
        raise GisthomingError(INSTALL_HINT) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
