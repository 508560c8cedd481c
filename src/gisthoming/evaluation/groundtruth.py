"""Ground truth of a localization evaluation: which reference frames each query frame matches.

File format (CSV, UTF-8, comma-separated, one header line)::

    query,ref_first,ref_last
    0,0,2
    1,0,3

Each row says that query frame ``query`` shows the place of reference frames ``ref_first`` ..
``ref_last`` (inclusive). Frame indices are 0-based positions in the folders' natural name order
(``f2`` before ``f10``), the order in which ``gisthoming teach`` reads them. Columns may come in
any order; extra columns are ignored; blank lines are skipped. A query may appear at most once;
query frames without a row are not scored (they are still fed to the tracking methods, which
need the whole sequence).

Instead of a file, ``same`` with a tolerance N says that query q matches reference frames
``q - N .. q + N`` (clipped to the reference run): for two runs sampled at the same places.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import GisthomingError

IntArray = NDArray[np.int64]
COLUMNS = ("query", "ref_first", "ref_last")


class GroundTruthError(GisthomingError):
    """A ground-truth file is missing, malformed, or names frames that do not exist."""


@dataclass(frozen=True)
class GroundTruth:
    """The scored query frames and their correct reference ranges.

    Attributes
    ----------
    query : ndarray of int64, shape (Q,)
        Scored query frame indices, increasing.
    first, last : ndarray of int64, shape (Q,)
        Inclusive range of correct reference frames of each scored query.
    source : str
        Where it came from (the file, or ``"same index +- N"``).
    """

    query: IntArray
    first: IntArray
    last: IntArray
    source: str

    def __len__(self) -> int:
        return int(self.query.size)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form: source and the three columns as lists."""
        return {
            "source": self.source,
            "query": self.query.tolist(),
            "ref_first": self.first.tolist(),
            "ref_last": self.last.tolist(),
        }


def load_ground_truth(path: str | Path, n_query: int, n_reference: int) -> GroundTruth:
    """Read a ground-truth CSV (see the module docstring) and check it against the runs.

    Parameters
    ----------
    path : str or Path
    n_query, n_reference : int
        Number of frames in the query and reference runs.

    Raises
    ------
    GroundTruthError
        One line naming the file (and row) at fault.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise GroundTruthError(f"ground-truth file does not exist: {p}") from None
    except IsADirectoryError:
        raise GroundTruthError(f"ground truth {p} is a folder, expected a CSV file") from None
    except OSError as exc:
        raise GroundTruthError(f"cannot read ground truth {p}: {exc.strerror}") from exc
    except UnicodeDecodeError:
        raise GroundTruthError(f"ground truth {p} is not UTF-8 text (CSV expected)") from None
    try:
        rows = list(csv.reader(text.splitlines()))
    except csv.Error as exc:
        raise GroundTruthError(f"ground truth {p} is not valid CSV: {exc}") from exc
    numbered = [(i + 1, r) for i, r in enumerate(rows) if any(c.strip() for c in r)]
    if not numbered:
        raise GroundTruthError(f"ground truth {p} is empty (expected header {','.join(COLUMNS)})")
    header = [c.strip().lower() for c in numbered[0][1]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise GroundTruthError(
            f"ground truth {p} line {numbered[0][0]}: header must name the columns "
            f"{','.join(COLUMNS)} (missing {', '.join(missing)})"
        )
    cols = [header.index(c) for c in COLUMNS]
    seen: dict[int, int] = {}
    triples: list[tuple[int, int, int]] = []
    for line, row in numbered[1:]:
        where = f"ground truth {p} line {line}"
        if len(row) < len(header):
            raise GroundTruthError(f"{where}: expected {len(header)} values, got {len(row)}")
        try:
            q, f, la = (int(row[c].strip()) for c in cols)
        except ValueError:
            raise GroundTruthError(
                f"{where}: query, ref_first and ref_last must be integers, got "
                f"{', '.join(repr(row[c].strip()) for c in cols)}"
            ) from None
        if not 0 <= q < n_query:
            raise GroundTruthError(
                f"{where}: query frame {q} does not exist (the query run has {n_query} frames, "
                f"0..{n_query - 1})"
            )
        if not 0 <= f <= la < n_reference:
            raise GroundTruthError(
                f"{where}: reference range {f}..{la} is not within 0..{n_reference - 1} "
                f"(the reference run has {n_reference} frames) or ref_first > ref_last"
            )
        if q in seen:
            raise GroundTruthError(f"{where}: query frame {q} already given on line {seen[q]}")
        seen[q] = line
        triples.append((q, f, la))
    if not triples:
        raise GroundTruthError(f"ground truth {p} has a header but no rows")
    arr = np.asarray(sorted(triples), dtype=np.int64)
    return GroundTruth(arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy(), str(p))


def same_index_ground_truth(n_query: int, n_reference: int, tolerance: int = 0) -> GroundTruth:
    """Query q matches reference frames ``q - tolerance .. q + tolerance`` (clipped).

    Parameters
    ----------
    n_query, n_reference : int
    tolerance : int
        >= 0.

    Raises
    ------
    GroundTruthError
        If the tolerance is negative, or a query frame lies beyond the reference run plus the
        tolerance (the runs cannot be the same places frame by frame).
    """
    if tolerance < 0:
        raise GroundTruthError(f"--tolerance must be >= 0, got {tolerance}")
    if n_query > n_reference + tolerance:
        raise GroundTruthError(
            f"ground truth 'same': query frame {n_query - 1} has no reference frame within "
            f"{tolerance} of its index (the reference run has {n_reference} frames)"
        )
    q = np.arange(n_query, dtype=np.int64)
    first = np.maximum(q - tolerance, 0)
    last = np.minimum(q + tolerance, n_reference - 1)
    return GroundTruth(q, first, last, f"same index +- {tolerance}")
