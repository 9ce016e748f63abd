"""Delimited text trials (tab/comma/whitespace tables of markers and plate channels), read as a spec says.

A *spec* (a TOML file, a dict, or the name of a shipped one in ``mocap_id/io/specs/``) says how to read one
family of files: delimiter, header layout, time base, units, how marker columns are named, and which columns
are a force plate. The reader converts to SI at this edge, keeps the file's lab axes (no rotation: that is the
sagittal-frame step's job), and records what the file and the spec said in ``Trial.metadata``.

Spec schema (every key optional unless marked *required*)::

    description = "free text"

    [file]
    delimiter = "tab"          # "tab" | "comma" | "semicolon" | "whitespace" | "auto" (from 1st data line)
    header_rows = 1            # lines at the top before the data (comment lines included)
    label_row = 1              # 1-based header line holding the column labels; 0 = none (refer by number)
    axis_row = 0               # 1-based header line of per-column axis labels (Winter's N S X Y); 0 = none
    comment = "%"              # stripped from the start of header lines; data lines starting with it skipped
    quote = '"'                # quote character around labels (Winter's files: "'")
    missing = ["-9999"]        # extra cell texts meaning "missing sample" (empty cells and NaN always are)

    [time]                     # exactly one of column / rate_hz (required)
    column = "TimeStamp"       # time column
    unit = "s"                 # "s" | "ms"
    uniform = false            # true: stamps are rounded in the file; use the least-squares uniform grid
    rate_hz = 100.0            # when the file has no time column ...
    start_s = 0.0              # ... time of the first row

    [frames]
    column = "FRAME"           # frame numbers, kept in metadata["frames"]

    [units]                    # what the file's numbers are in
    length = "m"               # "m" | "cm" | "mm"       (markers, COP)
    force = "N"                # "N" | "kN"
    moment = "N.m"             # "N.m" | "N.mm" | "kN.m"  (also written N·m, Nm, N·mm, Nmm)

    [lab]                      # the file's lab axes, recorded in metadata (not rotated)
    vertical = "y"             # "x" | "y" | "z" (a leading + or - allowed); required when there are plates
    forward = "x"

    [markers]
    names = ["RSHO", "RHEE"]   # default: every label for which the column template matches all axes
    column = "{label}.Pos{axis}"   # column name of one coordinate; default "{label}:{axis}" with an axis_row
    axes = { X = "x", Y = "y" }    # file axis label -> lab axis (required); lab axes not listed: 0 (planar)

    [[plates]]                 # one table per force plate
    name = "FP2"               # required
    applied = "ground_on_body" # (required) the columns are the force ON the body BY the ground
                               # ("ground_on_body") or of the body ON the plate ("body_on_ground": negated)
    force = { x = "FP2.ForX", y = "FP2.ForY" }   # lab axis -> column (required); absent components are 0
    moment_about_origin = { z = "FP2.MomZ" }     # EITHER the wrench's moment about the lab origin ...
    cop = { x = "COPx" }                         # ... OR the centre of pressure (length unit) ...
    free_moment = { y = "Tz" }                   # ... with the free moment about it (optional, default 0)
    surface_m = 0.0            # height of the plate surface on the vertical axis, in m
    threshold_N = 20.0         # COP is NaN where |vertical force| < threshold

Columns are named by their label, by ``"{label}:{axis}"`` when the file has an axis row (a label that spans a
single column can also be named alone, e.g. Winter's ``"TIME"``), or by their 1-based number (an integer).

Force plates given as a moment about the origin
-----------------------------------------------
Some files (leg2d's ``FP2.MomZ``) give the plate wrench as force ``F`` and moment ``M_O`` **about the lab
origin**, not about the COP. The reader converts it to the :class:`~mocap_id.io.trial.ForcePlate`
form — force, COP on the plate surface, free moment — exactly: with ``v`` the vertical axis and
``(a, b, v)`` a cyclic (right-handed) permutation of ``(x, y, z)``, the point ``P`` on the surface
``P_v = h`` and the free moment ``T`` along ``v`` that satisfy ``M_O = P × F + T e_v`` are::

    P_b = (M_a + h F_b) / F_v,   P_a = (h F_a − M_b) / F_v,   T_v = M_v − P_a F_b + P_b F_a

This is the definition of the COP (the point of the surface about which the horizontal moment vanishes), not
an approximation. For 2-D sagittal data (y vertical, only ``M_z``, ``h = 0``) it reduces to
``COP_x = M_z / F_y`` and ``T = 0``: in a plane the free moment (about the vertical axis) is simply not
measured. Where the plate is unloaded (``|F_v| < threshold``) the COP is NaN and the free moment 0. The wrench
about the origin, in SI and on the body, stays in ``metadata["plates"][name]["wrench_about_origin"]``.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mocap_id.errors import (
    DataQualityError,
    InputFileError,
    MissingFieldError,
    MissingFileError,
    ValidationError,
)
from mocap_id.io._text import check_time_column
from mocap_id.io.trial import ForcePlate, Trial

__all__ = ["load_spec", "read_delimited", "shipped_specs"]

_DELIMITERS = {"tab": "\t", "comma": ",", "semicolon": ";", "whitespace": None, "auto": None}
_LENGTH = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_FORCE = {"N": 1.0, "kN": 1e3}
_MOMENT = {
    "N.m": 1.0,
    "N·m": 1.0,
    "Nm": 1.0,
    "N*m": 1.0,
    "N.mm": 1e-3,
    "N·mm": 1e-3,
    "Nmm": 1e-3,
    "N*mm": 1e-3,
    "kN.m": 1e3,
    "kN·m": 1e3,
    "kNm": 1e3,
}
_TIME = {"s": 1.0, "ms": 1e-3}
_AXES = ("x", "y", "z")

_ALLOWED = {
    "": {"description", "file", "time", "frames", "units", "lab", "markers", "plates"},
    "file": {"delimiter", "header_rows", "label_row", "axis_row", "comment", "quote", "missing"},
    "time": {"column", "unit", "uniform", "rate_hz", "start_s"},
    "frames": {"column"},
    "units": {"length", "force", "moment"},
    "lab": {"vertical", "forward"},
    "markers": {"names", "column", "axes"},
    "plate": {
        "name",
        "applied",
        "force",
        "moment_about_origin",
        "cop",
        "free_moment",
        "surface_m",
        "threshold_N",
    },
}


# ------------------------------------------------------------------------------------------------------------
# spec loading and checking
# ------------------------------------------------------------------------------------------------------------


def shipped_specs() -> list[str]:
    """Names of the specs shipped in ``mocap_id/io/specs/`` (e.g. ``"leg2d"``, ``"winter_table_a1"``)."""
    folder = resources.files("mocap_id.io") / "specs"
    return sorted(
        p.name[:-5]
        for p in folder.iterdir()
        if p.name.endswith(".toml") and not p.name.startswith("opensim_")
    )


def load_spec(spec: Mapping[str, Any] | str | os.PathLike) -> tuple[dict[str, Any], str]:
    """Load a delimited-file spec and check its keys and values.

    Parameters
    ----------
    spec : mapping, str or path-like
        A dict in the schema of this module's docstring; a path to a TOML file; or the name of a shipped spec
        (a str without ``.toml`` and without a path separator, e.g. ``"leg2d"``).

    Returns
    -------
    spec : dict
        The spec (a copy; not normalised).
    source : str
        Where it came from, used in messages and metadata.

    Raises
    ------
    MissingFileError
        A TOML file or shipped name that does not exist.
    InputFileError
        A TOML file that does not parse.
    ValidationError
        An unknown section or key, an unknown delimiter or unit, a value of the wrong type or range.
    """
    if isinstance(spec, Mapping):
        data, source = _deepcopy(spec), "dict spec"
    else:
        text = str(spec)
        if isinstance(spec, os.PathLike) or text.endswith(".toml") or "/" in text or os.sep in text:
            fp = Path(spec)
            if not fp.is_file():
                raise MissingFileError(f"spec file '{fp}' does not exist")
            raw, source = fp.read_bytes(), str(fp)
        else:
            res = resources.files("mocap_id.io") / "specs" / f"{text}.toml"
            if not res.is_file():
                raise MissingFileError(
                    f"no shipped spec named {text!r}; shipped: {', '.join(shipped_specs())}"
                )
            raw, source = res.read_bytes(), f"mocap_id.io/specs/{text}.toml"
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputFileError(f"spec '{source}' is not valid TOML: {exc}") from None
    _check_spec(data, source)
    return data, source


def _deepcopy(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _deepcopy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_deepcopy(v) for v in obj]
    return obj


def _bad(source: str, where: str, msg: str) -> ValidationError:
    return ValidationError(f"spec '{source}' {where}: {msg}")


def _check_keys(d: Any, allowed: set[str], source: str, where: str) -> None:
    if not isinstance(d, Mapping):
        raise _bad(source, where, f"expected a table, got {type(d).__name__}")
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise _bad(source, where, f"unknown keys {unknown}; allowed: {sorted(allowed)}")


def _check_int(v: Any, source: str, where: str, lo: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise _bad(source, where, f"{v!r} is not an integer >= {lo}")


def _check_ref(v: Any, source: str, where: str) -> None:
    if isinstance(v, bool) or not ((isinstance(v, str) and v) or (isinstance(v, int) and v >= 1)):
        raise _bad(source, where, f"{v!r} is not a column label or a 1-based column number")


def _check_components(d: Any, source: str, where: str) -> None:
    _check_keys(d, set(_AXES), source, where)
    for ax, ref in d.items():
        _check_ref(ref, source, f"{where}.{ax}")


def _axis_index(text: Any, source: str, where: str) -> int:
    if not isinstance(text, str) or text.lstrip("+-") not in _AXES or len(text) > 2:
        raise _bad(source, where, f"{text!r} is not a lab axis; expected 'x', 'y' or 'z' (optionally signed)")
    return _AXES.index(text.lstrip("+-"))


def _check_spec(s: Any, source: str) -> None:
    _check_keys(s, _ALLOWED[""], source, "(top level)")
    f = s.get("file", {})
    _check_keys(f, _ALLOWED["file"], source, "[file]")
    delim = f.get("delimiter", "auto")
    if delim not in _DELIMITERS:
        raise _bad(source, "[file] delimiter", f"{delim!r} is not one of {', '.join(_DELIMITERS)}")
    header_rows = f.get("header_rows", 1)
    _check_int(header_rows, source, "[file] header_rows", 0)
    label_row = f.get("label_row", 1 if header_rows >= 1 else 0)
    _check_int(label_row, source, "[file] label_row", 0)
    axis_row = f.get("axis_row", 0)
    _check_int(axis_row, source, "[file] axis_row", 0)
    for key, row in (("label_row", label_row), ("axis_row", axis_row)):
        if row > header_rows:
            raise _bad(source, f"[file] {key}", f"{row} is beyond header_rows = {header_rows}")
    if axis_row and not label_row:
        raise _bad(source, "[file] axis_row", "an axis row needs a label row (label_row >= 1)")
    if axis_row and axis_row == label_row:
        raise _bad(source, "[file] axis_row", "must differ from label_row")
    for key in ("comment", "quote"):
        if key in f and (not isinstance(f[key], str) or not f[key] or (key == "quote" and len(f[key]) != 1)):
            raise _bad(
                source, f"[file] {key}", f"{f[key]!r} is not a {'character' if key == 'quote' else 'prefix'}"
            )
    if "missing" in f and (
        not isinstance(f["missing"], list) or not all(isinstance(m, str) for m in f["missing"])
    ):
        raise _bad(source, "[file] missing", "expected a list of strings")

    t = s.get("time")
    if t is None:
        raise _bad(source, "[time]", 'missing: give column = "<time column>" or rate_hz = <Hz>')
    _check_keys(t, _ALLOWED["time"], source, "[time]")
    if ("column" in t) == ("rate_hz" in t):
        raise _bad(source, "[time]", "give exactly one of column and rate_hz")
    if "column" in t:
        _check_ref(t["column"], source, "[time] column")
        if "start_s" in t:
            raise _bad(source, "[time] start_s", "only with rate_hz")
    else:
        r = t["rate_hz"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (r > 0 and math.isfinite(r)):
            raise _bad(source, "[time] rate_hz", f"{r!r} is not a rate > 0 Hz")
        if "uniform" in t:
            raise _bad(source, "[time] uniform", "only with column (rate_hz is uniform already)")
        if not isinstance(t.get("start_s", 0.0), (int, float)) or isinstance(t.get("start_s", 0.0), bool):
            raise _bad(source, "[time] start_s", f"{t['start_s']!r} is not a number of seconds")
    if t.get("unit", "s") not in _TIME:
        raise _bad(source, "[time] unit", f"{t['unit']!r} is not one of {', '.join(_TIME)}")
    if not isinstance(t.get("uniform", False), bool):
        raise _bad(source, "[time] uniform", f"{t['uniform']!r} is not true/false")

    fr = s.get("frames", {})
    _check_keys(fr, _ALLOWED["frames"], source, "[frames]")
    if "column" in fr:
        _check_ref(fr["column"], source, "[frames] column")

    u = s.get("units", {})
    _check_keys(u, _ALLOWED["units"], source, "[units]")
    for key, table in (("length", _LENGTH), ("force", _FORCE), ("moment", _MOMENT)):
        if key in u and u[key] not in table:
            raise _bad(source, f"[units] {key}", f"{u[key]!r} is not one of {', '.join(table)}")

    lab = s.get("lab", {})
    _check_keys(lab, _ALLOWED["lab"], source, "[lab]")
    for key in lab:
        _axis_index(lab[key], source, f"[lab] {key}")

    m = s.get("markers")
    if m is not None:
        _check_keys(m, _ALLOWED["markers"], source, "[markers]")
        if "axes" not in m:
            raise _bad(source, "[markers]", 'axes = { <file axis label> = "x"|"y"|"z", ... } is required')
        axes = m["axes"]
        if not isinstance(axes, Mapping) or not axes:
            raise _bad(source, "[markers] axes", "expected a non-empty table file axis label -> lab axis")
        seen = {}
        for k, v in axes.items():
            if v not in _AXES:
                raise _bad(
                    source,
                    f"[markers] axes.{k}",
                    f"{v!r} is not 'x', 'y' or 'z' (readers do not rotate or "
                    "flip axes; that is the sagittal-frame step)",
                )
            if v in seen:
                raise _bad(source, "[markers] axes", f"lab axis {v!r} is given by both {seen[v]!r} and {k!r}")
            seen[v] = k
        if "names" in m and (
            not isinstance(m["names"], list)
            or not m["names"]
            or not all(isinstance(n, str) and n for n in m["names"])
        ):
            raise _bad(source, "[markers] names", "expected a non-empty list of marker labels")
        if "column" in m:
            col = m["column"]
            if not isinstance(col, str) or "{label}" not in col or "{axis}" not in col:
                raise _bad(source, "[markers] column", f"{col!r} must contain {{label}} and {{axis}}")
        elif not f.get("axis_row", 0):
            raise _bad(source, "[markers] column", 'required without an axis row, e.g. "{label}.Pos{axis}"')

    plates = s.get("plates", [])
    if not isinstance(plates, list):
        raise _bad(source, "[[plates]]", "expected an array of tables")
    names = set()
    for k, pl in enumerate(plates):
        where = f"[[plates]] #{k + 1}"
        _check_keys(pl, _ALLOWED["plate"], source, where)
        name = pl.get("name")
        if not isinstance(name, str) or not name:
            raise _bad(source, where, 'name = "..." is required')
        if name in names:
            raise _bad(source, where, f"plate name {name!r} is used twice")
        names.add(name)
        where = f"[[plates]] {name!r}"
        if pl.get("applied") not in ("ground_on_body", "body_on_ground"):
            raise _bad(
                source,
                f"{where} applied",
                f"{pl.get('applied')!r}; expected 'ground_on_body' (the columns "
                "are the reaction on the body) or 'body_on_ground' (what the plate feels; negated)",
            )
        if "force" not in pl:
            raise _bad(source, where, "force = { x = ..., y = ..., z = ... } is required")
        _check_components(pl["force"], source, f"{where} force")
        if not pl["force"]:
            raise _bad(source, f"{where} force", "needs at least one component")
        has_m, has_cop = "moment_about_origin" in pl, "cop" in pl
        if has_m == has_cop:
            raise _bad(source, where, "give exactly one of moment_about_origin and cop")
        if has_m and "free_moment" in pl:
            raise _bad(
                source, f"{where} free_moment", "only with cop (it is computed from moment_about_origin)"
            )
        for key in ("moment_about_origin", "cop", "free_moment"):
            if key in pl:
                _check_components(pl[key], source, f"{where} {key}")
        for key in ("surface_m", "threshold_N"):
            v = pl.get(key, 0.0)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or (key == "threshold_N" and v < 0)
            ):
                raise _bad(
                    source,
                    f"{where} {key}",
                    f"{v!r} is not a {'force >= 0 N' if key == 'threshold_N' else 'finite height in m'}",
                )
    if plates and "vertical" not in lab:
        raise _bad(
            source, "[lab] vertical", "required when the spec has plates (COP threshold and surface plane)"
        )


# ------------------------------------------------------------------------------------------------------------
# the table
# ------------------------------------------------------------------------------------------------------------


@dataclass
class _Table:
    path: Path
    source: str  # spec source, for messages
    names: list[str]  # display name per column
    lookup: dict[str, list[int]]  # name or alias -> column indices
    spans: dict[str, list[str]]  # multi-column label -> its axis labels (for a helpful message)
    data: np.ndarray  # (n, width) float
    line_numbers: list[int] = field(default_factory=list)
    used: set[int] = field(default_factory=set)

    def col(self, ref: str | int, what: str) -> np.ndarray:
        """Column values by label or 1-based number; raises MissingFieldError naming the spec and the file."""
        width = self.data.shape[1]
        if isinstance(ref, int):
            if not 1 <= ref <= width:
                raise MissingFieldError(
                    f"spec '{self.source}' {what}: column {ref} does not exist; "
                    f"'{self.path}' has {width} columns"
                )
            j = ref - 1
        else:
            idx = self.lookup.get(ref)
            if idx is None:
                hint = ""
                if ref in self.spans:
                    hint = f"; {ref!r} spans {len(self.spans[ref])} columns: name one as " + " or ".join(
                        f"'{ref}:{a}'" for a in self.spans[ref]
                    )
                shown = ", ".join(repr(n) for n in self.names[:40]) + (" ..." if len(self.names) > 40 else "")
                raise MissingFieldError(
                    f"spec '{self.source}' {what}: column {ref!r} is not in '{self.path}'{hint}"
                    f" (columns: {shown})"
                )
            if len(idx) > 1:
                raise InputFileError(
                    f"'{self.path}': column label {ref!r} (spec '{self.source}' {what}) appears "
                    f"{len(idx)} times, at columns {[i + 1 for i in idx]}; refer to it by number"
                )
            j = idx[0]
        self.used.add(j)
        return self.data[:, j]


def _tokenize_header(line: str, delim: str | None, quote: str) -> list[str]:
    if delim is None:
        q = re.escape(quote)
        return [
            m.group(1) if m.group(1) is not None else m.group(2)
            for m in re.finditer(rf"{q}([^{q}]*){q}|(\S+)", line)
        ]
    cells = [c.strip() for c in line.split(delim)]
    return [c[1:-1] if len(c) >= 2 and c[0] == c[-1] == quote else c for c in cells]


def _split_data(line: str, delim: str | None) -> list[str]:
    return line.split() if delim is None else line.split(delim)


def _build_names(
    labels: list[str] | None,
    axes: list[str] | None,
    width: int,
    marker_axes: set[str],
    path: Path,
    label_line: int,
    axis_line: int,
) -> tuple[list[str], dict[str, list[int]], dict[str, list[str]]]:
    lookup: dict[str, list[int]] = {}
    spans: dict[str, list[str]] = {}
    if labels is None:
        names = [str(j + 1) for j in range(width)]
        return names, lookup, spans
    if axes is None:
        labels = list(labels)
        while len(labels) > width and not labels[-1]:
            labels.pop()
        if len(labels) != width:
            raise InputFileError(
                f"'{path}' line {label_line} has {len(labels)} column labels but the data rows have "
                f"{width} fields"
            )
        for j, lab in enumerate(labels):
            if lab:
                lookup.setdefault(lab, []).append(j)
        return labels, lookup, spans
    axes = list(axes)
    while len(axes) > width and not axes[-1]:
        axes.pop()
    if len(axes) != width:
        raise InputFileError(
            f"'{path}' line {axis_line} has {len(axes)} axis labels but the data rows have {width} fields"
        )
    trimmed = list(labels)
    while len(trimmed) > width and not trimmed[-1]:
        trimmed.pop()
    group_label: list[str] = []
    if len(trimmed) == width:  # labels aligned with columns, a label's extra columns left empty (TRC-like)
        current = ""
        for lab in trimmed:
            current = lab or current
            group_label.append(current)
    else:  # compact label row (Winter's): one label per group of axis columns
        labs = [lab for lab in trimmed if lab]
        groups: list[list[int]] = []
        for j, ax in enumerate(axes):
            prev_in = groups and axes[groups[-1][-1]] in marker_axes
            if not groups or ax not in marker_axes or not prev_in or ax in {axes[i] for i in groups[-1]}:
                groups.append([j])
            else:
                groups[-1].append(j)
        if len(groups) != len(labs):
            raise InputFileError(
                f"'{path}' line {label_line} has {len(labs)} labels but the axis row (line {axis_line}) "
                f"forms {len(groups)} column groups ({' '.join(axes)}); expected one label per group"
            )
        for lab, g in zip(labs, groups):
            group_label.extend([lab] * len(g))
    names = []
    members: dict[str, list[int]] = {}
    for j, (lab, ax) in enumerate(zip(group_label, axes)):
        name = f"{lab}:{ax}"
        names.append(name)
        lookup.setdefault(name, []).append(j)
        members.setdefault(lab, []).append(j)
    for lab, idx in members.items():
        if len(idx) == 1:
            lookup.setdefault(lab, []).append(idx[0])
        else:
            spans[lab] = [axes[i] for i in idx]
    return names, lookup, spans


def _read_table(path: Path, spec: Mapping[str, Any], source: str) -> tuple[_Table, str]:
    if not path.exists():
        raise MissingFileError(f"delimited file '{path}' does not exist")
    if not path.is_file():
        raise InputFileError(f"delimited path '{path}' is not a file")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    f = spec.get("file", {})
    header_rows = f.get("header_rows", 1)
    label_row = f.get("label_row", 1 if header_rows >= 1 else 0)
    axis_row = f.get("axis_row", 0)
    comment = f.get("comment")
    quote = f.get("quote", '"')
    missing = {"", "nan", *(m.strip().lower() for m in f.get("missing", []))}
    if len(lines) < header_rows:
        raise InputFileError(
            f"'{path}' has {len(lines)} lines; spec '{source}' expects {header_rows} header rows"
        )
    data_lines = [
        (i + 1, ln)
        for i, ln in enumerate(lines[header_rows:], start=header_rows)
        if ln.strip() and not (comment and ln.lstrip().startswith(comment))
    ]
    if not data_lines:
        raise InputFileError(
            f"'{path}' has no data rows after its {header_rows} header rows (spec '{source}')"
        )
    delim_name = f.get("delimiter", "auto")
    if delim_name == "auto":
        first = data_lines[0][1]
        delim_name = (
            "tab"
            if "\t" in first
            else "comma"
            if "," in first
            else "semicolon"
            if ";" in first
            else "whitespace"
        )
    delim = _DELIMITERS[delim_name]

    def header_line(row: int) -> list[str]:
        ln = lines[row - 1]
        if comment and ln.lstrip().startswith(comment):
            ln = ln.lstrip()[len(comment) :]
        return _tokenize_header(ln, delim, quote)

    rows = [_split_data(ln, delim) for _, ln in data_lines]

    def trimmed(cells: list[str]) -> list[str]:
        cells = list(cells)
        while cells and not cells[-1]:
            cells.pop()  # a trailing delimiter
        return cells

    # the width comes from the header when it has one (the row naming every column), else from the first row
    if axis_row:
        width, width_from = len(trimmed(header_line(axis_row))), f"the axis labels on line {axis_row}"
    elif label_row:
        width, width_from = len(trimmed(header_line(label_row))), f"the column labels on line {label_row}"
    else:
        width, width_from = len(rows[0]), f"line {data_lines[0][0]}"
    for (ln_no, _), cells in zip(data_lines, rows):
        while len(cells) > width and not cells[-1].strip():
            cells.pop()
        if len(cells) != width:
            raise InputFileError(
                f"'{path}' line {ln_no} has {len(cells)} fields, expected {width} (as {width_from}; "
                f"delimiter {delim_name})"
            )
    marker_axes = set((spec.get("markers") or {}).get("axes", {})) or {"X", "Y", "Z"}
    names, lookup, spans = _build_names(
        header_line(label_row) if label_row else None,
        header_line(axis_row) if axis_row else None,
        width,
        marker_axes,
        path,
        label_row,
        axis_row,
    )
    try:
        data = np.array([[math.nan if c.strip().lower() in missing else float(c) for c in r] for r in rows])
    except ValueError:
        for (ln_no, _), r in zip(data_lines, rows):
            for j, c in enumerate(r):
                if c.strip().lower() in missing:
                    continue
                try:
                    float(c)
                except ValueError:
                    raise InputFileError(
                        f"'{path}' line {ln_no}, column {j + 1} ({names[j]!r}): {c.strip()!r} is "
                        "not a number (expected a decimal number or a missing-sample marker)"
                    ) from None
        raise  # pragma: no cover
    table = _Table(
        path=path,
        source=source,
        names=names,
        lookup=lookup,
        spans=spans,
        data=data,
        line_numbers=[ln for ln, _ in data_lines],
    )
    return table, delim_name


# ------------------------------------------------------------------------------------------------------------
# the reader
# ------------------------------------------------------------------------------------------------------------


def _components(table: _Table, refs: Mapping[str, Any], what: str, n: int) -> tuple[np.ndarray, list[int]]:
    out = np.zeros((n, 3))
    given = []
    for ax, ref in refs.items():
        k = _AXES.index(ax)
        out[:, k] = table.col(ref, f"{what}.{ax}")
        given.append(k)
    return out, given


def _uniform_grid(t: np.ndarray, path: Path, source: str) -> tuple[np.ndarray, dict[str, float]]:
    k = np.arange(t.size, dtype=float)
    dt, t0 = np.polyfit(k, t, 1)
    fit = t0 + dt * k
    resid = float(np.max(np.abs(fit - t)))
    if resid > 0.1 * dt:
        raise DataQualityError(
            f"'{path}': spec '{source}' [time] uniform = true, but the time stamps are not a "
            f"uniform grid: they differ from the best uniform one (dt = {dt:.6g} s) by up to "
            f"{resid:.3g} s > 0.1 dt"
        )
    return fit, {"dt_s": float(dt), "t0_s": float(t0), "max_residual_s": resid}


def read_delimited(path: str | os.PathLike, spec: Mapping[str, Any] | str | os.PathLike) -> Trial:
    """Read a delimited text trial as described by ``spec``.

    Parameters
    ----------
    path : str or path-like
        The data file.
    spec : mapping, str or path-like
        A dict or a TOML file in the schema of this module's docstring, or the name of a shipped spec
        (``"leg2d"`` for csu-hmc's ``rawdata.txt``, ``"winter_table_a1"`` for Winter's Table A.1).

    Returns
    -------
    Trial
        ``time`` (n,) s; ``markers`` name -> (n, 3) m in the file's lab axes (a lab axis that no file axis
        maps to is 0; a sample with any missing coordinate is NaN); ``force_plates`` (force on the body by the
        ground, N; COP m, NaN below threshold; free moment N·m about the COP). ``metadata``:
        ``format="delimited"``, ``spec`` (its source), ``delimiter`` (as resolved), ``units`` (what the file
        was in), ``planar`` (True when markers/forces span two lab axes), ``plane`` (e.g. ``"xy"``),
        ``lab_axes`` (file axis label -> lab axis), ``vertical_axis``, ``forward_axis``, ``frames`` (if
        given), ``time_fit`` and ``time_raw_s`` (with ``uniform = true``), ``plates`` (per plate: columns,
        ``applied``, ``input``, ``surface_m``, ``wrench_about_origin`` when given that way) and
        ``unused_columns``.

    Raises
    ------
    MissingFileError
        The data file (or a spec file) does not exist.
    InputFileError
        Rows of a different width than the first, labels that do not match the data width, a non-numeric cell,
        a time column that is not finite and increasing (each naming the line), or a spec TOML that does not
        parse.
    MissingFieldError
        A column named by the spec is absent.
    ValidationError
        A bad spec (unknown key, delimiter or unit, ...).
    DataQualityError
        ``uniform = true`` but the stamps are far from any uniform grid.
    """
    spec_d, source = load_spec(spec)
    p = Path(path)
    table, delim_name = _read_table(p, spec_d, source)
    n = table.data.shape[0]
    units = {"length": "m", "force": "N", "moment": "N.m", **spec_d.get("units", {})}
    lscale, fscale, mscale = _LENGTH[units["length"]], _FORCE[units["force"]], _MOMENT[units["moment"]]
    metadata: dict[str, Any] = {
        "format": "delimited",
        "spec": source,
        "delimiter": delim_name,
        "units": dict(units),
    }
    if "description" in spec_d:
        metadata["spec_description"] = spec_d["description"]

    # time
    t_spec = spec_d["time"]
    if "column" in t_spec:
        time = table.col(t_spec["column"], "[time] column") * _TIME[t_spec.get("unit", "s")]
        metadata["time_unit"] = t_spec.get("unit", "s")
        check_time_column(time, table.line_numbers, f"'{p}'")
        if t_spec.get("uniform", False) and n > 2:
            metadata["time_raw_s"] = time.copy()
            time, metadata["time_fit"] = _uniform_grid(time, p, source)
    else:
        time = float(t_spec.get("start_s", 0.0)) + np.arange(n) / float(t_spec["rate_hz"])
        metadata["rate_hz_from_spec"] = float(t_spec["rate_hz"])
    fr = spec_d.get("frames", {})
    if "column" in fr:
        frames = table.col(fr["column"], "[frames] column")
        if not np.all(np.isfinite(frames)) or np.any(frames != np.round(frames)):
            raise InputFileError(f"'{p}': frame column {fr['column']!r} holds values that are not integers")
        metadata["frames"] = frames.astype(int)
        metadata["first_frame"] = int(frames[0])

    lab = spec_d.get("lab", {})
    metadata["vertical_axis"] = lab.get("vertical")
    metadata["forward_axis"] = lab.get("forward")
    covered: set[int] = set()

    # markers
    markers: dict[str, np.ndarray] = {}
    m_spec = spec_d.get("markers")
    if m_spec is not None:
        axes: Mapping[str, str] = m_spec["axes"]
        template = m_spec.get("column", "{label}:{axis}")
        names = m_spec.get("names")
        if names is None:
            rx = re.compile(
                "^"
                + re.escape(template)
                .replace(re.escape("{label}"), "(?P<label>.+?)")
                .replace(re.escape("{axis}"), "(?P<axis>" + "|".join(re.escape(a) for a in axes) + ")")
                + "$"
            )
            found: dict[str, set[str]] = {}
            for name in table.lookup:
                mt = rx.match(name)
                if mt:
                    found.setdefault(mt["label"], set()).add(mt["axis"])
            names = [lab_ for lab_, axs in found.items() if axs == set(axes)]
            if not names:
                raise MissingFieldError(
                    f"spec '{source}' [markers]: no columns of '{p}' match {template!r} for axes {list(axes)}"
                )
        for name in names:
            xyz = np.zeros((n, 3))
            for file_ax, lab_ax in axes.items():
                ref = template.format(label=name, axis=file_ax)
                xyz[:, _AXES.index(lab_ax)] = table.col(ref, f"[markers] {name!r} axis {file_ax}") * lscale
            xyz[np.isnan(xyz).any(axis=1)] = np.nan
            markers[name] = xyz
        covered.update(_AXES.index(v) for v in axes.values())
        metadata["lab_axes"] = dict(axes)

    # plates
    plates = []
    plate_meta: dict[str, Any] = {}
    for pl in spec_d.get("plates", []):
        name = pl["name"]
        what = f"[[plates]] {name!r}"
        v = _axis_index(lab["vertical"], source, "[lab] vertical")
        sign = 1.0 if pl["applied"] == "ground_on_body" else -1.0
        h = float(pl.get("surface_m", 0.0))
        thr = float(pl.get("threshold_N", 20.0))
        force, fk = _components(table, pl["force"], f"{what} force", n)
        force *= sign * fscale
        covered.update(fk)
        loaded = np.abs(force[:, v]) >= thr  # NaN force -> not loaded
        meta: dict[str, Any] = {
            "applied": pl["applied"],
            "columns": {
                k: dict(pl[k]) for k in ("force", "moment_about_origin", "cop", "free_moment") if k in pl
            },
            "surface_m": h,
            "vertical_axis": _AXES[v],
            "threshold_N": thr,
        }
        if "moment_about_origin" in pl:
            moment, _ = _components(table, pl["moment_about_origin"], f"{what} moment_about_origin", n)
            moment *= sign * mscale
            a, b = (v + 1) % 3, (v + 2) % 3
            cop = np.full((n, 3), np.nan)
            free = np.zeros((n, 3))
            fv = np.where(loaded, force[:, v], np.nan)
            pb = (moment[:, a] + h * force[:, b]) / fv
            pa = (h * force[:, a] - moment[:, b]) / fv
            cop[:, a], cop[:, b], cop[:, v] = pa, pb, h
            cop[~loaded] = np.nan
            free[:, v] = np.where(loaded, moment[:, v] - pa * force[:, b] + pb * force[:, a], 0.0)
            meta["input"] = "moment_about_origin"
            meta["wrench_about_origin"] = {"force": force.copy(), "moment": moment}
            meta["conversion"] = (
                "COP on the surface (vertical coordinate = surface_m) and free moment along the "
                "vertical from M_O = COP x F + T e_v; exact (COP definition). Unloaded frames: COP "
                "NaN, free moment 0."
            )
        else:
            cop, ck = _components(table, pl["cop"], f"{what} cop", n)
            cop *= lscale
            if v not in ck:
                cop[:, v] = h
            cop[~loaded] = np.nan
            free, _ = _components(table, pl.get("free_moment", {}), f"{what} free_moment", n)
            free *= sign * mscale
            meta["input"] = "cop"
        plates.append(
            ForcePlate(
                name=name,
                time=time.copy(),
                force=force,
                cop=cop,
                free_moment=free,
                plate_type=None,
                corners=None,
                threshold_N=thr,
            )
        )
        plate_meta[name] = meta
    if plates:
        metadata["plates"] = plate_meta
    metadata["planar"] = len(covered) == 2
    metadata["plane"] = "".join(_AXES[k] for k in sorted(covered)) if len(covered) == 2 else None
    metadata["unused_columns"] = [table.names[j] for j in range(len(table.names)) if j not in table.used]
    return Trial(source=str(p), time=time, markers=markers, force_plates=tuple(plates), metadata=metadata)
