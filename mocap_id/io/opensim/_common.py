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


# A plain decimal number, ASCII digits only: what OpenSim and every capture system write. Python's float() would
# also take "inf", "Infinity", "1_234.5" and full-width digits, none of which is a coordinate.
_DECIMAL_RE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
_NAN_TOKENS = frozenset({"nan", "-nan", "+nan"})  # OpenSim writes NaN; some C libraries -nan


def printable(text: str, limit: int = 40) -> str:
    r"""Quote file text for a message: control and non-ASCII characters escaped, cut to ``limit`` characters.

    Parameters
    ----------
    text : str
        Text read from a file (a cell, a label, a header line).
    limit : int
        Longest result before the quotes; longer text ends with ``…`` and its length.

    Returns
    -------
    str
        ``'...'`` with only printable ASCII inside (``\n``, ``\t``, ``\x00``, ``\uff11`` …).
    """
    out = []
    for ch in text:
        o = ord(ch)
        if ch == "\\":
            out.append("\\\\")
        elif ch == "'":
            out.append("\\'")
        elif 32 <= o < 127:
            out.append(ch)
        elif ch in "\n\r\t":
            out.append({"\n": "\\n", "\r": "\\r", "\t": "\\t"}[ch])
        elif o < 256:
            out.append(f"\\x{o:02x}")
        elif o < 65536:
            out.append(f"\\u{o:04x}")
        else:
            out.append(f"\\U{o:08x}")
    esc = "".join(out)
    if len(esc) > limit:
        esc = f"{esc[:limit]}… ({len(text)} characters)"
    return f"'{esc}'"


def _to_float(token: str) -> float:
    """Parse one numeric cell: a plain decimal, or an empty / NaN cell for a missing sample. ValueError otherwise
    (also for a decimal that overflows to infinity)."""
    token = token.strip(" ")
    if not token or token.lower() in _NAN_TOKENS:
        return math.nan
    if not _DECIMAL_RE.fullmatch(token):
        raise ValueError(token)
    x = float(token)
    if not math.isfinite(x):
        raise ValueError(token)
    return x


def _parse_rows(
    rows: list[list[str]], line_numbers: list[int], labels: list[str], source: Path, what: str
) -> np.ndarray:
    """Turn rows of string cells into a float array of shape (n_rows, n_cols), naming the first bad cell as
    ``file:line:column`` (the column counted in characters, 1-based) with its field and label."""
    n_cols = len(labels)
    if not rows:
        return np.zeros((0, n_cols))
    try:
        return np.array([[_to_float(c) for c in row] for row in rows], dtype=float)
    except ValueError:
        for row, ln in zip(rows, line_numbers):
            col = 1
            for j, cell in enumerate(row):
                try:
                    _to_float(cell)
                except ValueError:
                    token = cell.strip(" ")
                    lead = len(cell) - len(cell.lstrip(" "))
                    why = ("overflows a double" if _DECIMAL_RE.fullmatch(token) else "is not a plain decimal number")
                    raise InputFileError(
                        f"{what} {source}:{ln}:{col + lead}: cell {printable(token)} in field {j + 1} "
                        f"({printable(labels[j])}) {why} (expected digits 0-9 with an optional sign, '.' and "
                        "exponent, or NaN / an empty cell for a missing sample)"
                    ) from None
                col += len(cell) + 1
        raise  # pragma: no cover - unreachable: some cell failed above


def gap_report(counts: dict[str, int], n_rows: int, what: str, limit: int = 8) -> list[str]:
    """Sentences about missing samples: items missing in every row, then items with gaps (counts), lists cut.

    Parameters
    ----------
    counts : dict of str -> int
        Item (marker, column) -> number of rows with a missing sample, in file order.
    n_rows : int
        Rows in the file.
    what : str
        The items' noun, plural (``"markers"``, ``"columns"``).
    limit : int
        Most items named per sentence; the rest are counted.

    Returns
    -------
    list of str
        Empty when nothing is missing.
    """
    out = []
    never = [k for k, c in counts.items() if n_rows and c == n_rows]
    some = [(k, c) for k, c in counts.items() if 0 < c < n_rows]
    if never:
        out.append(f"{len(never)} {what} missing in all {n_rows} rows: {cut_list(never, limit)}")
    if some:
        out.append(f"{len(some)} {what} with missing samples (NaN or empty cells): "
                   + cut_list([f"{k} {c}/{n_rows}" for k, c in some], limit))
    return out


def cut_list(items: list[str], limit: int = 8) -> str:
    """``a, b, c`` — or the first ``limit`` items and ``… and N more``.

    Parameters
    ----------
    items : list of str
    limit : int

    Returns
    -------
    str
    """
    items = [str(i) for i in items]
    if len(items) <= limit:
        return ", ".join(items)
    return ", ".join(items[:limit]) + f", … and {len(items) - limit} more"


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
