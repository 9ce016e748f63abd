"""Body-segment parameter tables: packaged CSV files (or a user's CSV of the same form) loaded and validated.

A table file is plain CSV preceded by a block of ``#`` comment lines. Comment lines of the form ``# key:
text`` start an entry (``title``, ``citation``, ``doi``, ``found``, ``units``, ``confidence``, ``flag``,
``note``); indented ``#   text`` lines continue the previous entry. ``flag`` may repeat. Then comes one header
row and the data rows, one per (segment, sex)::

    # citation: Winter, D. A. (2009). Biomechanics and Motor Control of Human Movement ...
    # units: mass_fraction = segment mass / total body mass ...
    segment,sex,mass_fraction,com_fraction,rg_fraction,length_fraction,proximal,distal,flag
    thigh,average,0.100,0.433,0.323,0.245,greater trochanter,femoral condyles,

Columns (``REQUIRED_COLUMNS`` must be present, cells may be empty = "not given by this source"):

``segment``
    snake_case name (``thigh``, ``whole_trunk``, ``hat``, ``foot_length``...).
``sex``
    ``male``, ``female`` or ``average``.
``mass_fraction``
    segment mass / total body mass, in [0, 1].
``com_fraction``
    distance of the centre of mass from the ``proximal`` end / segment length, in [0, 1].
``rg_fraction``
    radius of gyration about the centre of mass, sagittal-plane rotation / segment length, in (0, 1.5].
``length_fraction``
    segment length (or a landmark height) / stature, in (0, 1).

Optional numeric columns (``OPTIONAL_NUMERIC_COLUMNS``): ``rg_prox_fraction``, ``rg_dist_fraction`` (radius of
gyration about the proximal / distal end), ``rg_sag_fraction``, ``rg_long_fraction`` (de Leva's other radius
columns), ``length_mm`` (the source's reference-subject length). Optional text columns: ``proximal``,
``distal``, ``flag``. Other columns are ignored with a warning.

A ``flag`` cell (and a ``# flag:`` header entry) holds parts separated by ``" | "``; a part that starts with a
column name without ``_fraction`` (``"mass: ..."``, ``"com: ..."``, ``"rg: ..."``, ``"length: ..."``,
``"rg_prox: ..."``) concerns that column only, any other part the whole row (or table). Results quote only the
parts that concern the numbers they used.
"""

from __future__ import annotations

import csv
import math
import os
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

from mocap_id.errors import InputFileError, MissingFieldError, MissingFileError, ValidationError

__all__ = [
    "OPTIONAL_NUMERIC_COLUMNS",
    "REQUIRED_COLUMNS",
    "SEXES",
    "SHIPPED_TABLES",
    "SegmentRow",
    "SegmentTable",
    "flag_parts",
    "load_table",
    "parse_table",
    "shipped_tables",
]

REQUIRED_COLUMNS: tuple[str, ...] = (
    "segment",
    "sex",
    "mass_fraction",
    "com_fraction",
    "rg_fraction",
    "length_fraction",
)
"""Columns every table must have (cells may be empty)."""

TEXT_COLUMNS: tuple[str, ...] = ("proximal", "distal", "flag")

SEXES: tuple[str, ...] = ("male", "female", "average")

# Allowed range of every numeric column: (low, low included, high, high included).
_RANGES: dict[str, tuple[float, bool, float, bool]] = {
    "mass_fraction": (0.0, True, 1.0, True),
    "com_fraction": (0.0, True, 1.0, True),
    "rg_fraction": (0.0, False, 1.5, True),
    "length_fraction": (0.0, False, 1.0, False),
    "rg_prox_fraction": (0.0, False, 1.5, True),
    "rg_dist_fraction": (0.0, False, 1.5, True),
    "rg_sag_fraction": (0.0, False, 1.5, True),
    "rg_long_fraction": (0.0, False, 1.5, True),
    "length_mm": (0.0, False, math.inf, False),
}
NUMERIC_COLUMNS: tuple[str, ...] = REQUIRED_COLUMNS[2:]
OPTIONAL_NUMERIC_COLUMNS: tuple[str, ...] = tuple(c for c in _RANGES if c not in NUMERIC_COLUMNS)

SHIPPED_TABLES: tuple[str, ...] = ("plagenhoef1983", "winter2009", "deleva1996")
"""Names of the tables packaged in ``mocap_id/anthropometry/data/``."""

_SEGMENT_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_HEADER_KEY = re.compile(r"^#\s?([a-z_]+):\s*(.*)$")


def _short(column: str) -> str:
    return column.removesuffix("_fraction")


_FLAG_TAGS = frozenset(_short(c) for c in _RANGES)
_FLAG_TAG = re.compile(r"^([a-z_]+):\s*(.*)$", re.DOTALL)


def flag_parts(text: str, columns: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The parts of a flag text that concern ``columns`` (all parts if None).

    Parameters
    ----------
    text : str
        A ``flag`` cell or ``# flag:`` entry: parts separated by ``" | "``, optionally tagged ``"mass: ..."``.
    columns : tuple of str, optional
        Column names (``"mass_fraction"``, ``"rg_fraction"``, ...). Untagged parts are always kept.

    Returns
    -------
    tuple of str
        Kept parts, tags included (``"length: low confidence"``).

    Examples
    --------
    >>> flag_parts("mass: listed 5.70 | length: low confidence | Leg & Foot row", ("mass_fraction",))
    ('mass: listed 5.70', 'Leg & Foot row')
    """
    wanted = None if columns is None else {_short(c) for c in columns}
    kept = []
    for part in (p.strip() for p in text.split(" | ")):
        if not part:
            continue
        m = _FLAG_TAG.match(part)
        if m and m.group(1) in _FLAG_TAGS and wanted is not None and m.group(1) not in wanted:
            continue
        kept.append(part)
    return tuple(kept)


def _range_text(column: str) -> str:
    lo, lo_in, hi, hi_in = _RANGES[column]
    return f"{'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}"


def _in_range(column: str, value: float) -> bool:
    lo, lo_in, hi, hi_in = _RANGES[column]
    return (value >= lo if lo_in else value > lo) and (value <= hi if hi_in else value < hi)


@dataclass(frozen=True)
class SegmentRow:
    """One (segment, sex) row of a segment table; ``None`` where the source gives no value.

    Attributes
    ----------
    segment : str
        snake_case segment (or Fig. 4.1 dimension) name.
    sex : str
        ``"male"``, ``"female"`` or ``"average"``.
    mass_fraction : float or None
        Segment mass / total body mass (dimensionless, [0, 1]).
    com_fraction : float or None
        COM distance from the ``proximal`` end / segment length ([0, 1]).
    rg_fraction : float or None
        Radius of gyration about the COM for sagittal-plane rotation / segment length ((0, 1.5]).
    length_fraction : float or None
        Segment length / stature ((0, 1)).
    proximal, distal : str
        Endpoint names as the source gives them (``""`` when unknown); ``com_fraction`` is measured from
        ``proximal``.
    flag : str
        Confidence note or known problem of this row (``""`` when none).
    line : int
        1-based line number in the file (for messages).
    extras : Mapping[str, float or None]
        Optional numeric columns present in the file (``rg_prox_fraction``, ``length_mm``, ...).
    """

    segment: str
    sex: str
    mass_fraction: float | None
    com_fraction: float | None
    rg_fraction: float | None
    length_fraction: float | None
    proximal: str = ""
    distal: str = ""
    flag: str = ""
    line: int = 0
    extras: Mapping[str, float | None] = field(default_factory=lambda: MappingProxyType({}))

    def value(self, column: str) -> float | None:
        """The value of a numeric column (required or optional), ``None`` if empty or absent."""
        if column in NUMERIC_COLUMNS:
            return getattr(self, column)
        return self.extras.get(column)

    def flags_for(self, *columns: str) -> tuple[str, ...]:
        """Parts of this row's flag that concern ``columns`` (:func:`flag_parts`); all parts if none given."""
        return flag_parts(self.flag, columns or None)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the row (JSON-ready)."""
        out: dict[str, Any] = {
            "segment": self.segment,
            "sex": self.sex,
            **{c: getattr(self, c) for c in NUMERIC_COLUMNS},
            **dict(self.extras),
            "proximal": self.proximal,
            "distal": self.distal,
            "flag": self.flag,
        }
        return out


@dataclass(frozen=True)
class SegmentTable:
    """A validated body-segment parameter table.

    Attributes
    ----------
    name : str
        Shipped name (``"winter2009"``) or, for a user file, its stem.
    citation : str
        Full citation from the header (``""`` if the file has none).
    doi : str
        DOI (or a note that none is known) from the header, ``""`` if absent.
    source : str
        Path the table was read from; used in every message.
    shipped : bool
        True for a table packaged with mocap_id.
    flags : tuple of str
        Table-level flags (``# flag:`` header entries).
    header : Mapping[str, str]
        Every header entry, ``key -> text`` (repeated keys joined by newlines).
    rows : tuple of SegmentRow
        In file order; (segment, sex) pairs are unique.
    """

    name: str
    citation: str
    doi: str
    source: str
    shipped: bool
    flags: tuple[str, ...]
    header: Mapping[str, str]
    rows: tuple[SegmentRow, ...]

    @property
    def label(self) -> str:
        """How the table is named in results: the shipped name, or the user file's path."""
        return self.name if self.shipped else self.source

    @property
    def segments(self) -> tuple[str, ...]:
        """Segment names in file order, without repeats."""
        return tuple(dict.fromkeys(r.segment for r in self.rows))

    def find(self, segment: str, sex: str) -> SegmentRow | None:
        """The row of ``segment`` for ``sex``, or None."""
        for r in self.rows:
            if r.segment == segment and r.sex == sex:
                return r
        return None

    def flags_for(self, *columns: str) -> tuple[str, ...]:
        """Table-level flag parts tagged with one of ``columns``.

        Untagged table flags describe the whole table; they are in :attr:`flags`, not returned here.
        """
        wanted = {_short(c) for c in columns}
        out = []
        for entry in self.flags:
            for part in flag_parts(entry, columns):
                m = _FLAG_TAG.match(part)
                if m and m.group(1) in wanted:
                    out.append(part)
        return tuple(out)

    @property
    def sexes(self) -> tuple[str, ...]:
        """Sexes that appear in the table, in file order."""
        return tuple(dict.fromkeys(r.sex for r in self.rows))

    def sexes_of(self, segment: str) -> tuple[str, ...]:
        """Sexes for which the table has a row of ``segment``."""
        return tuple(r.sex for r in self.rows if r.segment == segment)

    def to_frame(self):
        """A new pandas DataFrame of the rows (one column per field; NaN where empty)."""
        import pandas as pd

        frame = pd.DataFrame([r.to_dict() for r in self.rows])
        frame.attrs["table"] = self.name
        frame.attrs["source"] = self.source
        return frame

    def __len__(self) -> int:
        return len(self.rows)


def shipped_tables() -> tuple[str, ...]:
    """Names accepted by :func:`load_table` for the packaged tables."""
    return SHIPPED_TABLES


def load_table(name_or_path: str | os.PathLike[str] | SegmentTable) -> SegmentTable:
    """Load and validate a segment table: a shipped one by name, or a user CSV by path.

    Parameters
    ----------
    name_or_path : str or path-like or SegmentTable
        ``"plagenhoef1983"``, ``"winter2009"``, ``"deleva1996"`` (see :data:`SHIPPED_TABLES`), or the path of
        a CSV with the same columns. A :class:`SegmentTable` is returned unchanged.

    Returns
    -------
    SegmentTable

    Raises
    ------
    MissingFileError
        The path does not exist (and is not a shipped name).
    InputFileError
        Unreadable file, no header row, ragged rows, duplicate column names.
    MissingFieldError
        A required column is missing.
    ValidationError
        Non-numeric or out-of-range value, unknown sex, bad segment name, duplicated (segment, sex) row.
    """
    if isinstance(name_or_path, SegmentTable):
        return name_or_path
    if isinstance(name_or_path, str) and name_or_path in SHIPPED_TABLES:
        return _load_shipped(name_or_path)
    path = Path(name_or_path)
    if not path.is_file():
        raise MissingFileError(
            f"segment table '{path}' not found: expected an existing CSV file or one of the shipped tables "
            f"{', '.join(SHIPPED_TABLES)}"
        )
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"cannot read segment table '{path}': {exc}") from exc
    return parse_table(text, source=str(path), name=path.stem, shipped=False)


@cache
def _load_shipped(name: str) -> SegmentTable:
    resource = resources.files("mocap_id.anthropometry") / "data" / f"{name}.csv"
    text = resource.read_text(encoding="utf-8")
    return parse_table(text, source=str(resource), name=name, shipped=True)


def _parse_header(lines: list[str]) -> dict[str, list[str]]:
    """``# key: text`` entries of the comment block, continuation lines joined; ``key -> [entry, ...]``."""
    entries: dict[str, list[list[str]]] = {}
    current: list[str] | None = None
    for raw in lines:
        m = _HEADER_KEY.match(raw)
        if m:
            current = [m.group(2).strip()]
            entries.setdefault(m.group(1), []).append(current)
        elif current is not None:
            current.append(raw.lstrip("#").strip())
    return {k: [" ".join(p for p in parts if p) for parts in v] for k, v in entries.items()}


def parse_table(text: str, *, source: str, name: str, shipped: bool = False) -> SegmentTable:
    """Parse and validate the text of a table file (see the module docstring for the format).

    Parameters
    ----------
    text : str
        Whole file content.
    source : str
        Path or label used in messages.
    name : str
        Table name.
    shipped : bool
        Whether this is a packaged table.

    Returns
    -------
    SegmentTable
    """
    lines = text.splitlines()
    i = 0
    header_lines: list[str] = []
    while i < len(lines) and (not lines[i].strip() or lines[i].lstrip().startswith("#")):
        if lines[i].strip():
            header_lines.append(lines[i].strip())
        i += 1
    if i == len(lines):
        raise InputFileError(
            f"segment table '{source}' has no CSV header row: expected a line such as "
            f"'{','.join(REQUIRED_COLUMNS)}' after the '#' comment block"
        )
    header_line_no = i + 1
    columns = [c.strip().lower() for c in next(csv.reader([lines[i]]))]
    seen: set[str] = set()
    for c in columns:
        if c in seen:
            raise InputFileError(
                f"segment table '{source}', line {header_line_no}: column '{c}' appears twice"
            )
        seen.add(c)
    missing = [c for c in REQUIRED_COLUMNS if c not in columns]
    if missing:
        raise MissingFieldError(
            f"segment table '{source}', line {header_line_no}: missing required column(s) "
            f"{', '.join(repr(c) for c in missing)}; expected {', '.join(REQUIRED_COLUMNS)} "
            f"(found {', '.join(columns) or 'none'})"
        )
    known = set(REQUIRED_COLUMNS) | set(TEXT_COLUMNS) | set(OPTIONAL_NUMERIC_COLUMNS)
    unknown = [c for c in columns if c not in known]
    if unknown:
        warnings.warn(
            f"segment table '{source}': ignoring unknown column(s) {', '.join(unknown)}",
            UserWarning,
            stacklevel=3,
        )
    extras_present = [c for c in OPTIONAL_NUMERIC_COLUMNS if c in columns]

    rows: list[SegmentRow] = []
    first_line: dict[tuple[str, str], int] = {}
    for j in range(i + 1, len(lines)):
        raw = lines[j]
        line_no = j + 1
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        cells = next(csv.reader([raw]))
        if len(cells) != len(columns):
            raise InputFileError(
                f"segment table '{source}', line {line_no}: {len(cells)} cells, expected {len(columns)} "
                f"(one per header column: {','.join(columns)})"
            )
        cell = {c: v.strip() for c, v in zip(columns, cells)}
        segment = cell["segment"].lower()
        sex = cell["sex"].lower()
        where = f"segment table '{source}', line {line_no} (segment '{cell['segment']}', sex '{cell['sex']}')"
        if not _SEGMENT_NAME.match(segment):
            raise ValidationError(
                f"{where}, column 'segment': expected a snake_case name such as 'thigh' or 'total_leg', "
                f"got '{cell['segment']}'"
            )
        if sex not in SEXES:
            raise ValidationError(
                f"{where}, column 'sex': expected one of {', '.join(SEXES)}, got '{cell['sex']}'"
            )
        key = (segment, sex)
        if key in first_line:
            raise ValidationError(
                f"{where}: duplicated row, (segment '{segment}', sex '{sex}') already defined on line "
                f"{first_line[key]}; expected one row per (segment, sex)"
            )
        first_line[key] = line_no
        values = {c: _number(cell[c], c, where) for c in (*NUMERIC_COLUMNS, *extras_present)}
        rows.append(
            SegmentRow(
                segment=segment,
                sex=sex,
                mass_fraction=values["mass_fraction"],
                com_fraction=values["com_fraction"],
                rg_fraction=values["rg_fraction"],
                length_fraction=values["length_fraction"],
                proximal=cell.get("proximal", ""),
                distal=cell.get("distal", ""),
                flag=cell.get("flag", ""),
                line=line_no,
                extras=MappingProxyType({c: values[c] for c in extras_present}),
            )
        )
    if not rows:
        raise InputFileError(f"segment table '{source}' has a header row but no data rows")

    entries = _parse_header(header_lines)
    header = MappingProxyType({k: "\n".join(v) for k, v in entries.items()})
    return SegmentTable(
        name=name,
        citation=header.get("citation", ""),
        doi=header.get("doi", ""),
        source=source,
        shipped=shipped,
        flags=tuple(entries.get("flag", ())),
        header=header,
        rows=tuple(rows),
    )


def _number(text: str, column: str, where: str) -> float | None:
    if text == "":
        return None
    try:
        value = float(text)
    except ValueError:
        raise ValidationError(
            f"{where}, column '{column}': expected a number in {_range_text(column)} or an empty cell, "
            f"got '{text}'"
        ) from None
    if not math.isfinite(value) or not _in_range(column, value):
        raise ValidationError(
            f"{where}, column '{column}': expected a number in {_range_text(column)}, got {text}"
        )
    return value
