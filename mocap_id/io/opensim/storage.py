"""Reading OpenSim Storage files (``.sto``/``.mot``, version 1): raw columns (:func:`read_sto`), joint
coordinates through a coordinate map (:func:`read_mot`, :func:`load_coordinate_map` and the shipped maps in
``mocap_id/io/specs``) and ground reactions (:func:`read_grf_mot`).

Together because the coordinate and ground-reaction readers are built on :func:`read_sto`; apart from the TRC
reader (another layout) and from the writers (:mod:`mocap_id.io.opensim.writers`).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
import warnings
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from mocap_id.errors import InputFileError, MissingFieldError, MissingFileError, ValidationError
from mocap_id.io._text import check_time_column
from mocap_id.io.opensim._common import (
    _is_translation,
    _parse_rows,
    _read_lines,
    _split_tabs,
    gap_report,
    printable,
)
from mocap_id.io.trial import ForcePlate, Trial

_OLD_HEADER_RE = re.compile(r"(?P<key>name|datacolumns|datarows|range)[ \t]+(?P<value>.*)", re.IGNORECASE)

#: Name of the shipped map used when ``read_mot(coordinate_map=None)``.
DEFAULT_COORDINATE_MAP = "opensim_gait2392"


# ------------------------------------------------------------------------------------------------------------
# STO / MOT
# ------------------------------------------------------------------------------------------------------------


def read_sto(path: str | os.PathLike) -> tuple[dict[str, Any], np.ndarray, dict[str, np.ndarray]]:
    """Read an OpenSim Storage (``.sto``/``.mot``, version 1 header) as raw columns, no unit conversion.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    header : dict
        ``name`` (the first line when it is not ``key=value``), every ``key=value`` of the header (values as
        text, keys as written), ``text`` (other header lines) and ``endheader_line`` (1-based).
    time : ndarray, shape (n,)
        The ``time`` column, s.
    columns : dict of str -> ndarray, shape (n,)
        The other columns in file order, exactly as written (degrees stay degrees).

    Raises
    ------
    MissingFileError
        The file does not exist.
    InputFileError
        No ``endheader`` line; no label line; a first column that is not ``time``; duplicate labels;
        ``nColumns`` or ``nRows`` that do not match the labels or rows present; a row of the wrong width; a
        non-numeric cell; a ``DataType`` other than double; time stamps that are not finite or do not
        increase.
    """
    p, lines = _read_lines(path, "STO/MOT")
    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise InputFileError(
            f"STO/MOT '{p}' has no 'endheader' line in its {len(lines)} lines; expected an OpenSim Storage "
            "header (name, version=1, nRows=..., nColumns=..., inDegrees=yes|no, endheader) before the "
            "column labels"
        )
    header: dict[str, Any] = {"name": "", "text": [], "endheader_line": end + 1}
    keys_lower: dict[str, str] = {}
    for i in range(end):
        ln = lines[i].strip()
        if not ln:
            continue
        old = _OLD_HEADER_RE.fullmatch(ln)
        if "=" in ln:
            k, v = ln.split("=", 1)
            header[k.strip()] = v.strip()
            keys_lower[k.strip().lower()] = v.strip()
        elif old:  # the older Storage header: "name X", "datacolumns N", "datarows N", "range t0 t1"
            k, v = old["key"], old["value"].strip()
            if k.lower() == "name":
                header["name"] = v
            else:
                header[k] = v
                keys_lower[k.lower()] = v
            header["header_style"] = "datacolumns/datarows (older Storage header)"
        elif i == 0:
            header["name"] = ln
        else:
            header["text"].append(ln)
    dtype = keys_lower.get("datatype", "double")
    if dtype.lower() != "double":
        raise InputFileError(f"STO/MOT '{p}' header says DataType={dtype}; only tables of doubles are read")
    i = end + 1
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise InputFileError(
            f"STO/MOT '{p}' has nothing after 'endheader' (line {end + 1}); expected a line of "
            "column labels starting with 'time'"
        )
    label_line = i + 1
    labels = [c.strip() for c in _split_tabs(lines[i])]
    while labels and not labels[-1]:
        labels.pop()
    if not labels or labels[0].lower() != "time":
        raise InputFileError(
            f"STO/MOT '{p}' line {label_line}: first column label is "
            f"{labels[0] if labels else ''!r}, expected 'time'"
        )
    if any(not lab for lab in labels):
        raise InputFileError(
            f"STO/MOT '{p}' line {label_line}: empty column label at column {labels.index('') + 1}"
        )
    dup = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dup:
        raise InputFileError(f"STO/MOT '{p}' line {label_line}: column labels {dup} appear more than once")
    for key, shown in (("ncolumns", "nColumns"), ("datacolumns", "datacolumns")):
        if key not in keys_lower:
            continue
        n_columns = _header_count(keys_lower[key], shown, p)
        if n_columns != len(labels):
            raise InputFileError(
                f"STO/MOT '{p}': header says {shown}={n_columns} but line {label_line} has "
                f"{len(labels)} column labels (time included)"
            )
    width = len(labels)
    rows: list[list[str]] = []
    line_numbers: list[int] = []
    for j in range(i + 1, len(lines)):
        ln = lines[j]
        if not ln.strip():
            continue
        cells = _split_tabs(ln)
        while len(cells) > width and not cells[-1].strip():
            cells.pop()
        if len(cells) != width:
            last = all(not rest.strip() for rest in lines[j + 1:])
            cut = (f"; the file ends there: cut mid-row? ({len(rows)} complete rows precede it)"
                   if last and len(cells) < width else "")
            raise InputFileError(
                f"STO/MOT '{p}' line {j + 1} has {len(cells)} fields, expected {width} (one per "
                f"column label on line {label_line}){cut}"
            )
        rows.append(cells)
        line_numbers.append(j + 1)
    for key, shown in (("nrows", "nRows"), ("datarows", "datarows")):
        if key not in keys_lower:
            continue
        n_rows = _header_count(keys_lower[key], shown, p)
        if n_rows != len(rows):
            raise InputFileError(
                f"STO/MOT '{p}': header says {shown}={n_rows} but {len(rows)} data rows follow "
                f"line {label_line} (expected {n_rows}, found {len(rows)}); "
                + ("the file is cut short (truncated copy?)" if len(rows) < n_rows else "edited file?")
            )
    data = _parse_rows(rows, line_numbers, labels, p, "STO/MOT")
    time = data[:, 0].copy()
    if time.size:
        check_time_column(time, line_numbers, f"STO/MOT '{p}'")
    columns = {lab: data[:, k].copy() for k, lab in enumerate(labels) if k > 0}
    gaps = {lab: int(np.isnan(v).sum()) for lab, v in columns.items()}
    header["missing_samples"] = {k: v for k, v in gaps.items() if v}
    for sentence in gap_report(gaps, len(rows), "columns"):
        warnings.warn(f"STO/MOT '{p}': {sentence}", stacklevel=2)
    if time.size > 2:
        dt = np.diff(time)
        step = float(np.median(dt))
        jumps = np.flatnonzero(dt > 1.5 * step)
        if jumps.size:
            k = int(jumps[0]) + 1
            header["time_jumps"] = int(jumps.size)
            warnings.warn(
                f"STO/MOT '{p}' line {line_numbers[k]}: time jumps by {float(dt[k - 1]):.6g} s (the median step "
                f"is {step:.6g} s; {jumps.size} such jump{'s' if jumps.size > 1 else ''}): samples are missing "
                "there, the time stamps are used as written",
                stacklevel=2,
            )
    return header, time, columns


def _header_count(text: str, key: str, p: Path) -> int:
    if not re.fullmatch(r"[0-9]+", text.strip(), re.ASCII):
        raise InputFileError(f"STO/MOT '{p}' header: {key}={printable(text)} is not a count (expected digits 0-9)")
    return int(text)


def _header_in_degrees(header: Mapping[str, Any], p: Path | None = None) -> bool | None:
    """``inDegrees`` of a Storage header: True / False, None when there is no such line; a value other than
    yes/no (true/false, 1/0) is an error naming it."""
    for k, v in header.items():
        if k.lower() == "indegrees" and isinstance(v, str):
            if v.lower() in ("yes", "true", "1"):
                return True
            if v.lower() in ("no", "false", "0"):
                return False
            raise InputFileError(f"MOT/STO '{p}' header: inDegrees={printable(v)} is not a valid value "
                                 "(expected inDegrees=yes or inDegrees=no)")
    return None


def _shipped_map_path(name: str):
    return resources.files("mocap_id.io") / "specs" / f"{name}.toml"


def load_coordinate_map(
    coordinate_map: Mapping[str, Any] | str | os.PathLike | None = None,
) -> tuple[dict[str, dict[str, Any]], str]:
    """Load and check a coordinate map: project coordinate name -> file column, sign and kind.

    Parameters
    ----------
    coordinate_map : mapping, str, path-like or None
        ``None``: the shipped default (:data:`DEFAULT_COORDINATE_MAP`, OpenSim gait2392 names). A mapping or a
        TOML file ``{ knee_r = { column = "knee_angle_r", sign = -1 }, hip_r = "hip_flexion_r", ... }``: each
        entry is a column name (sign +1) or a table with ``column`` (required), ``sign`` (+1 or -1, default
        +1) and ``kind`` (``"rotation"`` or ``"translation"``; default from the column name: ``*_tx|_ty|_tz``
        are translations). A str without a path separator or ``.toml`` suffix names a shipped map
        (``"opensim_gait2392"``, ``"opensim_rajagopal"``).

    Returns
    -------
    entries : dict
        name -> ``{"column": str, "sign": int, "kind": "rotation" | "translation"}``.
    source : str
        Where the map came from (for the metadata).

    Raises
    ------
    MissingFileError
        A named TOML file or shipped map does not exist.
    InputFileError
        A TOML file that does not parse.
    ValidationError
        An entry without ``column``, a sign other than +1/-1, an unknown key or kind, two names mapped from
        the same column.
    """
    if coordinate_map is None:
        coordinate_map = DEFAULT_COORDINATE_MAP
    if isinstance(coordinate_map, Mapping):
        raw, source = dict(coordinate_map), "dict"
    else:
        text = str(coordinate_map)
        is_file = (
            isinstance(coordinate_map, os.PathLike) or text.endswith(".toml") or os.sep in text or "/" in text
        )
        if is_file:
            fp = Path(coordinate_map)
            if not fp.is_file():
                raise MissingFileError(f"coordinate map file '{fp}' does not exist")
            source = str(fp)
            data = fp.read_bytes()
        else:
            res = _shipped_map_path(text)
            if not res.is_file():
                raise MissingFileError(
                    f"no shipped coordinate map named {text!r} (expected "
                    "'opensim_gait2392' or 'opensim_rajagopal', or a path to a .toml file)"
                )
            source = f"mocap_id.io/specs/{text}.toml"
            data = res.read_bytes()
        try:
            raw = tomllib.loads(data.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputFileError(f"coordinate map '{source}' is not valid TOML: {exc}") from None
    entries: dict[str, dict[str, Any]] = {}
    used: dict[str, str] = {}
    for name, entry in raw.items():
        if isinstance(entry, str):
            entry = {"column": entry}
        if not isinstance(entry, Mapping):
            raise ValidationError(
                f"coordinate map{_where(source)}: entry {name!r} must be a column name or a table "
                f"{{ column = ..., sign = ±1 }}, got {entry!r}"
            )
        unknown = set(entry) - {"column", "sign", "kind"}
        if unknown:
            raise ValidationError(
                f"coordinate map{_where(source)}: entry {name!r} has unknown keys "
                f"{sorted(unknown)}; expected column, sign, kind"
            )
        column = entry.get("column")
        if not isinstance(column, str) or not column:
            raise ValidationError(
                f'coordinate map{_where(source)}: entry {name!r} needs column = "<file column>"'
            )
        sign = entry.get("sign", 1)
        if isinstance(sign, bool) or sign not in (1, -1):
            raise ValidationError(
                f"coordinate map{_where(source)}: entry {name!r} has sign = {sign!r}, expected 1 or -1"
            )
        kind = entry.get("kind", "translation" if _is_translation(column) else "rotation")
        if kind not in ("rotation", "translation"):
            raise ValidationError(
                f"coordinate map{_where(source)}: entry {name!r} has kind = {kind!r}, expected "
                "'rotation' or 'translation'"
            )
        if column in used:
            raise ValidationError(
                f"coordinate map{_where(source)}: column {column!r} is mapped twice "
                f"({used[column]!r} and {name!r})"
            )
        used[column] = name
        entries[str(name)] = {"column": column, "sign": int(sign), "kind": kind}
    return entries, source


def _where(source: str) -> str:
    return f" '{source}'" if source and source != "dict" else ""


def read_mot(
    path: str | os.PathLike,
    *,
    coordinate_map: Mapping[str, Any] | str | os.PathLike | None = None,
    in_degrees: bool | None = None,
) -> Trial:
    """Read an OpenSim coordinates file (IK output ``.mot`` or a ``.sto``) into SI joint coordinates.

    Parameters
    ----------
    path : str or path-like
    coordinate_map : mapping, str, path-like or None
        How file columns become project coordinates (docs/NOTATION.md names; see :func:`load_coordinate_map`).
        ``None`` (default): the shipped ``opensim_gait2392`` map — ``hip_flexion_* -> hip_*`` (+1),
        ``knee_angle_* -> knee_*`` (**-1**: gait2392's knee angle is + in extension, the project's knee is +
        in flexion), ``ankle_angle_* -> ankle_*`` (+1, both dorsiflexion +). For Rajagopal-family models (same
        column names, but knee_angle + in flexion) pass ``"opensim_rajagopal"``. Entries of a shipped map
        whose column is absent are skipped and listed in ``metadata["coordinate_map_absent"]``; a user's map
        (dict or TOML file) is strict: a mapped column that is absent raises :class:`MissingFieldError`.
        ``{}`` maps nothing (every column under its file name).
    in_degrees : bool or None
        Only for files whose header has no ``inDegrees`` line: say how their angles are written. Must agree
        with the header when both are given.

    Returns
    -------
    Trial
        ``time`` (n,) s; ``coordinates``: every mapped coordinate under its project name (column × sign, in
        rad or m) and every unmapped column under its file name (rad or m). Rotational columns are converted
        to rad when the file is in degrees; translations (kind ``translation``, or names ending ``_tx``,
        ``_ty``, ``_tz``) stay in m. ``metadata``: ``format`` (``"MOT"``/``"STO"``), ``header``,
        ``in_degrees`` (as the file said), ``translation_columns``, ``coordinate_map`` (the entries applied),
        ``coordinate_map_source``, ``coordinate_map_absent``, ``unmapped_columns``.

    Raises
    ------
    MissingFileError, InputFileError
        See :func:`read_sto`; also a header without ``inDegrees`` when ``in_degrees`` is not given.
    MissingFieldError
        A column named by an explicit ``coordinate_map`` is absent.
    ValidationError
        A bad map, or ``in_degrees`` contradicting the header.

    Warns
    -----
    UserWarning
        With the default (gait2392) map, when the mapped knee angle is mostly < -5° (hyperextended): the file
        probably comes from a Rajagopal-family model whose knee_angle is already + in flexion.
    """
    header, time, columns = read_sto(path)
    p = Path(path)
    file_deg = _header_in_degrees(header, p)
    if file_deg is None:
        if in_degrees is None:
            raise InputFileError(
                f"MOT/STO '{p}' header (lines 1-{header['endheader_line']}) has no "
                "'inDegrees=yes|no' line; pass in_degrees=True or False to say how its angles are "
                "written"
            )
        file_deg = bool(in_degrees)
    elif in_degrees is not None and bool(in_degrees) != file_deg:
        raise ValidationError(
            f"read_mot('{p}'): in_degrees={in_degrees} contradicts the header "
            f"inDegrees={'yes' if file_deg else 'no'}"
        )
    entries, source = load_coordinate_map(coordinate_map)
    is_default = coordinate_map is None
    shipped = source.startswith("mocap_id.io/specs/")  # generic maps: entries without a column are skipped
    absent = [name for name, e in entries.items() if e["column"] not in columns]
    if absent and not shipped:
        missing = ", ".join(f"{name} <- {entries[name]['column']!r}" for name in absent)
        raise MissingFieldError(
            f"MOT/STO '{p}': coordinate map{_where(source) or ' (dict)'} names columns that "
            f"are absent: {missing}; the file has {', '.join(columns) or 'no data columns'}"
        )
    applied = {name: e for name, e in entries.items() if name not in absent}
    kind_of = {e["column"]: e["kind"] for e in applied.values()}
    translations = [
        c
        for c in columns
        if kind_of.get(c, "translation" if _is_translation(c) else "rotation") == "translation"
    ]
    factor = math.pi / 180.0 if file_deg else 1.0
    si = {c: (v if c in translations else v * factor) for c, v in columns.items()}
    coords: dict[str, np.ndarray] = {}
    for name, e in applied.items():
        coords[name] = e["sign"] * si[e["column"]]
    mapped_cols = {e["column"] for e in applied.values()}
    unmapped = [c for c in columns if c not in mapped_cols]
    for c in unmapped:
        if c in coords:
            raise ValidationError(
                f"read_mot('{p}'): unmapped column {c!r} has the same name as a mapped "
                "coordinate; rename one in the coordinate map"
            )
        coords[c] = si[c]
    if is_default:
        for name in ("knee_r", "knee_l"):
            if name in coords and coords[name].size:
                q = coords[name][np.isfinite(coords[name])]
                if q.size and np.mean(q < math.radians(-5.0)) > 0.5:
                    warnings.warn(
                        f"MOT '{p}': with the default gait2392 map {name} is below -5 deg (hyperextended) in "
                        f"{100 * np.mean(q < math.radians(-5.0)):.0f} % of frames; if the file comes from a "
                        "Rajagopal-family model (knee_angle + in flexion) pass "
                        "coordinate_map='opensim_rajagopal'",
                        stacklevel=2,
                    )
    metadata = {
        "format": p.suffix.lstrip(".").upper() or "STO",
        "header": header,
        "in_degrees": file_deg,
        "angle_unit_in_file": "deg" if file_deg else "rad",
        "translation_columns": translations,
        "coordinate_map": applied,
        "coordinate_map_source": source,
        "coordinate_map_absent": absent,
        "unmapped_columns": unmapped,
    }
    return Trial(source=str(p), time=time, coordinates=coords, metadata=metadata)


# ------------------------------------------------------------------------------------------------------------
# GRF MOT
# ------------------------------------------------------------------------------------------------------------

# <prefix>ground_force_<infix>v|p<axis>, <prefix>ground_torque_<infix><axis> (also ground_moment_)
_GRF_RE = re.compile(
    r"^(?P<pre>(?:[A-Za-z0-9]+_)*?)ground_(?P<kind>force|torque|moment)_(?P<mid>(?:[A-Za-z0-9]+_)?)"
    r"(?P<q>[vp]?)(?P<ax>[xyz])$"
)
_FEET = {"r": "right", "right": "right", "l": "left", "left": "left"}


def _grf_sets(labels: Iterable[str]) -> dict[str, dict[str, dict[str, str]]]:
    """Group GRF column labels into sets: set name -> {"v"|"p"|"t": {axis: column}}."""
    sets: dict[str, dict[str, dict[str, str]]] = {}
    for lab in labels:
        m = _GRF_RE.match(lab)
        if not m:
            continue
        kind, q = m["kind"], m["q"]
        if kind == "force" and not q:
            continue
        if kind != "force" and q:  # e.g. "ground_torque_vx": not a torque component
            continue
        slot = q if kind == "force" else "t"
        name = (
            m["pre"].strip("_") + ("_" if m["pre"] and m["mid"] else "") + m["mid"].strip("_")
        ) or "ground"
        sets.setdefault(name, {}).setdefault(slot, {})[m["ax"]] = lab
    return sets


def read_grf_mot(
    path: str | os.PathLike,
    *,
    feet: Mapping[str, str] | None = None,
    threshold_N: float = 20.0,
    vertical_axis: str = "y",
) -> Trial:
    """Read an OpenSim ground-reaction file (``*_grf.mot``): one :class:`ForcePlate` per column set.

    A column set is ``<prefix>ground_force_v{x,y,z}`` (force on the body, N),
    ``<prefix>ground_force_p{x,y,z}`` (point of application = COP, m) and optionally
    ``<prefix>ground_torque_{x,y,z}`` (free moment about that point, N·m; ``ground_moment_`` accepted).
    Prefixes such as ``1_``, ``r_``, ``l_`` (or an infix, ``ground_force_r_vx``) distinguish the sets.

    Parameters
    ----------
    path : str or path-like
    feet : mapping of str -> str, optional
        Set name -> foot (``"right"``/``"left"``, or ``"r"``/``"l"``), stored in ``metadata["plate_feet"]``.
        Default: sets named ``r``/``l``/``right``/``left`` are assigned to that foot, others are unassigned.
    threshold_N : float
        COP is NaN where the vertical force magnitude is below this (N).
    vertical_axis : {"x", "y", "z"}
        Lab axis that is vertical (OpenSim: y).

    Returns
    -------
    Trial
        ``time`` (n,) s, ``force_plates`` in file order of their first column, named by the set (the prefix
        without its underscore; ``"ground"`` for the unprefixed set): ``force`` (n, 3) N (ground on body, as
        OpenSim's external loads are), ``cop`` (n, 3) m (NaN below threshold), ``free_moment`` (n, 3) N·m
        (zeros when the set has no torque columns, listed in ``metadata["sets_without_torque"]``).
        Columns that belong to no set are kept in ``analogs`` (``analog_units`` ``""``: unknown).
        ``metadata``: ``format="GRF MOT"``, ``header``, ``plate_columns``, ``plate_feet``, ``vertical_axis``.

    Raises
    ------
    MissingFileError, InputFileError
        See :func:`read_sto`; also a file without any ``ground_force_v*`` set.
    MissingFieldError
        A set with some but not all of its v/p (or torque) columns, or a ``feet`` key naming no set.
    ValidationError
        A ``feet`` value that is not a foot, a bad ``vertical_axis`` or a negative ``threshold_N``.
    """
    if vertical_axis not in ("x", "y", "z"):
        raise ValidationError(f"read_grf_mot: vertical_axis={vertical_axis!r}, expected 'x', 'y' or 'z'")
    if not (threshold_N >= 0):
        raise ValidationError(f"read_grf_mot: threshold_N={threshold_N!r}, expected a force >= 0 N")
    header, time, columns = read_sto(path)
    p = Path(path)
    sets = _grf_sets(columns)
    sets = {k: v for k, v in sets.items() if "v" in v or "p" in v}
    if not sets:
        raise InputFileError(
            f"GRF MOT '{p}' has no ground_force_vx/vy/vz columns (with an optional prefix such "
            f"as '1_', 'r_', 'l_'); columns: {', '.join(columns)}"
        )
    order = {c: i for i, c in enumerate(columns)}
    names = sorted(sets, key=lambda s: min(order[c] for slot in sets[s].values() for c in slot.values()))
    n = time.shape[0]
    v_idx = "xyz".index(vertical_axis)
    plates = []
    used: set[str] = set()
    plate_columns: dict[str, dict[str, list[str]]] = {}
    no_torque = []
    for name in names:
        s = sets[name]
        cols: dict[str, list[str]] = {}
        for slot, what in (("v", "ground_force_v"), ("p", "ground_force_p"), ("t", "ground_torque_")):
            if slot == "t" and slot not in s:
                no_torque.append(name)
                continue
            got = s.get(slot, {})
            missing = [a for a in "xyz" if a not in got]
            if missing:
                raise MissingFieldError(
                    f"GRF MOT '{p}': force set {name!r} lacks {what}{{{','.join(missing)}}} "
                    f"columns (has {', '.join(c for sl in s.values() for c in sl.values())})"
                )
            cols[slot] = [got[a] for a in "xyz"]
            used.update(cols[slot])
        force = np.column_stack([columns[c] for c in cols["v"]])
        cop = np.column_stack([columns[c] for c in cols["p"]])
        free = np.column_stack([columns[c] for c in cols["t"]]) if "t" in cols else np.zeros((n, 3))
        unloaded = ~(np.abs(force[:, v_idx]) >= threshold_N)
        cop = cop.copy()
        cop[unloaded] = np.nan
        plates.append(
            ForcePlate(
                name=name,
                time=time.copy(),
                force=force,
                cop=cop,
                free_moment=free,
                plate_type=None,
                corners=None,
                threshold_N=float(threshold_N),
            )
        )
        plate_columns[name] = cols
    plate_feet: dict[str, str] = {}
    if feet is None:
        for name in names:
            if name.lower() in _FEET:
                plate_feet[name] = _FEET[name.lower()]
    else:
        for key, foot in feet.items():
            if key not in sets:
                raise MissingFieldError(
                    f"GRF MOT '{p}': feet names force set {key!r}, which the file does not have "
                    f"(sets: {', '.join(repr(s) for s in names)})"
                )
            if not isinstance(foot, str) or foot.lower() not in _FEET:
                raise ValidationError(
                    f"read_grf_mot('{p}'): feet[{key!r}]={foot!r}, expected 'right' or 'left'"
                )
            plate_feet[key] = _FEET[foot.lower()]
    others = {c: v for c, v in columns.items() if c not in used}
    metadata = {
        "format": "GRF MOT",
        "header": header,
        "plate_columns": plate_columns,
        "plate_feet": plate_feet,
        "sets_without_torque": no_torque,
        "vertical_axis": vertical_axis,
        "units": {"force": "N", "point": "m", "torque": "N·m"},
    }
    return Trial(
        source=str(p),
        time=time,
        force_plates=tuple(plates),
        analog_time=time.copy() if others else np.zeros(0),
        analogs=others,
        analog_units={c: "" for c in others},
        metadata=metadata,
    )
