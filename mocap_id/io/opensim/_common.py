"""Text helpers shared by the OpenSim readers and writers: reading a file as lines, parsing numeric cells and
rows (naming the file, line and column of a bad cell), splitting a data line, formatting a number so that it
reads back the same, and telling translation columns (``*_tx``, ``*_ty``, ``*_tz``) from rotations.

One module for them so that the TRC and Storage readers and the writers agree on the cell syntax.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from mocap_id.errors import InputFileError, MissingFileError

_TRANSLATION_RE = re.compile(r"_t[xyz]$")


def _read_lines(path: str | os.PathLike, what: str) -> tuple[Path, list[str]]:
    """Read a text file as lines (line endings removed, other whitespace kept)."""
    p = Path(path)
    if not p.exists():
        raise MissingFileError(f"{what} file '{p}' does not exist")
    if not p.is_file():
        raise InputFileError(f"{what} path '{p}' is not a file")
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # marker labels from some capture systems; numbers are ASCII anyway
    # splitlines() would also split on \x0b, \x0c, \x1c...; only real line ends matter here
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return p, lines


def _to_float(token: str) -> float:
    """Parse one numeric cell; an empty cell is a missing sample (NaN). Raises ValueError otherwise."""
    token = token.strip()
    return float(token) if token else math.nan


def _parse_rows(
    rows: list[list[str]], line_numbers: list[int], labels: list[str], source: Path, what: str
) -> np.ndarray:
    """Turn rows of string cells into a float array of shape (n_rows, n_cols), naming the first bad cell."""
    n_cols = len(labels)
    if not rows:
        return np.zeros((0, n_cols))
    try:
        return np.array([[_to_float(c) for c in row] for row in rows], dtype=float)
    except ValueError:
        for row, ln in zip(rows, line_numbers):
            for j, cell in enumerate(row):
                try:
                    _to_float(cell)
                except ValueError:
                    raise InputFileError(
                        f"{what} '{source}' line {ln}, column {j + 1} ({labels[j]!r}): {cell.strip()!r} is "
                        "not a number (expected a decimal number, NaN or an empty cell for a missing sample)"
                    ) from None
        raise  # pragma: no cover - unreachable: some cell failed above


def _split_tabs(line: str) -> list[str]:
    """Split a data line on tabs, or on runs of whitespace when it has no tab (hand-edited files)."""
    return line.split("\t") if "\t" in line else line.split()


def _fmt(x: float) -> str:
    """Shortest text that reads back to the same double (``repr``), ``NaN`` for missing values."""
    if math.isnan(x):
        return "NaN"
    return repr(float(x))


def _is_translation(column: str) -> bool:
    return bool(_TRANSLATION_RE.search(column))
