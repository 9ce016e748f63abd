"""Reading TRC marker files (OpenSim / Motion Analysis) into a Trial, markers in metres.

Apart from the Storage readers because TRC has its own layout (five header lines, marker and axis labels);
:func:`~mocap_id.io.opensim.writers.write_trc` writes it.
"""

from __future__ import annotations

import math
import os
import warnings
from typing import Any

import numpy as np

from mocap_id.errors import InputFileError
from mocap_id.io._text import check_time_column
from mocap_id.io.opensim._common import _parse_rows, _read_lines, _split_tabs, cut_list, gap_report, printable
from mocap_id.io.trial import Trial

#: Length units a TRC ``Units`` field may hold, and their factor to metres.
TRC_LENGTH_UNITS: dict[str, float] = {
    "m": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "metre": 1.0,
    "metres": 1.0,
    "cm": 1e-2,
    "centimeter": 1e-2,
    "centimeters": 1e-2,
    "mm": 1e-3,
    "millimeter": 1e-3,
    "millimeters": 1e-3,
}

_TRC_REQUIRED_KEYS = ("DataRate", "NumFrames", "NumMarkers", "Units")


def read_trc(path: str | os.PathLike) -> Trial:
    """Read an OpenSim / Motion Analysis TRC marker file.

    Parameters
    ----------
    path : str or path-like
        The ``.trc`` file.

    Returns
    -------
    Trial
        ``time`` (n,) s from the ``Time`` column; ``markers`` name -> (n, 3) array in m (converted from the
        header's ``Units``: mm, cm or m), NaN where a sample is missing (an empty or ``NaN`` cell; if any of a
        marker's three cells is missing the whole sample is NaN). ``metadata`` holds ``format="TRC"``,
        ``units`` (as written), ``length_scale_to_m``, ``data_rate_hz``, ``camera_rate_hz``, ``frames`` (int
        array (n,), the ``Frame#`` column), ``first_frame``, ``last_frame``, ``header`` (every key/value of
        lines 2-3 as text) and ``file_name`` (field 4 of line 1).

    Raises
    ------
    MissingFileError
        The file does not exist.
    InputFileError
        A malformed header (line 1 not ``PathFileType``; line 3 with a different number of fields than the
        keys on line 2; a non-numeric ``DataRate``/``NumFrames``/``NumMarkers``; unknown ``Units``; marker
        labels on line 4 that do not match ``NumMarkers``), a data row of the wrong width, a non-numeric cell,
        a missing or decreasing time stamp, or a ``NumFrames`` that does not match the rows present. Each
        message names the file and line.

    Notes
    -----
    A warning is issued (not an error) when ``DataRate`` and the rate of the time stamps differ by more than
    1 %: the time stamps are what the trial uses.
    """
    p, lines = _read_lines(path, "TRC")
    if len(lines) < 5:
        raise InputFileError(
            f"TRC '{p}' has {len(lines)} lines; a TRC file needs at least 5 header lines "
            "(PathFileType, header keys, header values, marker labels, axis labels)"
        )
    first = lines[0].split("\t")
    # OpenSim reads line 1 word by word: "PathFileType\t4", "PathFileType  4" (spaces) are the same header
    words = lines[0].split()
    if not words or words[0] != "PathFileType":
        raise InputFileError(
            f"TRC '{p}' line 1 starts with {printable(words[0] if words else '')}, expected 'PathFileType' "
            "(a TRC marker file begins 'PathFileType  4  (X/Y/Z)  <name>')"
        )
    # Lines 2 and 3 are whitespace-separated words as OpenSim reads them (some writers put two tabs between
    # values); the keys and the values have no spaces in them.
    keys = lines[1].split()
    values = lines[2].split()
    if len(values) != len(keys):
        raise InputFileError(
            f"TRC header line 3 has {len(values)} values, expected {len(keys)} (one per key on line 2: "
            f"{cut_list(keys)}) in '{p}'"
        )
    header = dict(zip(keys, values))
    for k in _TRC_REQUIRED_KEYS:
        if k not in header:
            raise InputFileError(
                f"TRC header line 2 of '{p}' has no {k!r} key; expected the keys "
                "DataRate CameraRate NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame "
                f"OrigNumFrames, found {cut_list([printable(k, 20) for k in keys])}"
            )

    def _num(key: str, kind: type) -> Any:
        text = header[key]
        try:
            return int(text) if kind is int else float(text)
        except ValueError:
            raise InputFileError(
                f"TRC header line 3 of '{p}': {key}={printable(text)} is not "
                f"{'an integer' if kind is int else 'a number'}"
            ) from None

    data_rate = _num("DataRate", float)
    if not (math.isfinite(data_rate) and data_rate > 0):
        raise InputFileError(
            f"TRC header line 3 of '{p}': DataRate={header['DataRate']!r}, expected a rate > 0 Hz"
        )
    camera_rate = _num("CameraRate", float) if "CameraRate" in header else math.nan
    n_frames = _num("NumFrames", int)
    n_markers = _num("NumMarkers", int)
    if n_frames < 0 or n_markers < 0:
        raise InputFileError(
            f"TRC header line 3 of '{p}': NumFrames={n_frames}, NumMarkers={n_markers}; expected counts >= 0"
        )
    units = header["Units"]
    if units.lower() not in TRC_LENGTH_UNITS:
        raise InputFileError(f"TRC header line 3 of '{p}': Units={printable(units)}, expected one of mm, cm, m")
    scale = TRC_LENGTH_UNITS[units.lower()]

    label_cells = lines[3].split("\t")
    if len(label_cells) < 2 or label_cells[0].strip() != "Frame#" or label_cells[1].strip() != "Time":
        raise InputFileError(
            f"TRC '{p}' line 4 starts with {printable(' '.join(c.strip() for c in label_cells[:2]))}, "
            "expected 'Frame#' and 'Time' followed by the marker labels"
        )
    names = [c.strip() for c in label_cells[2:] if c.strip()]
    if len(names) != n_markers:
        raise InputFileError(
            f"TRC '{p}' line 4 has {len(names)} marker labels, expected NumMarkers={n_markers} (line 3)"
        )
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputFileError(f"TRC '{p}' line 4: marker labels {cut_list([printable(d) for d in dup])} appear "
                             "more than once")
    axis_cells = [c.strip() for c in lines[4].split("\t") if c.strip()]
    if len(axis_cells) != 3 * n_markers:
        raise InputFileError(
            f"TRC '{p}' line 5 has {len(axis_cells)} coordinate labels (X1 Y1 Z1 ...), expected "
            f"3 x NumMarkers = {3 * n_markers}"
        )

    width = 2 + 3 * n_markers
    col_labels = ["Frame#", "Time"] + [f"{n}.{a}" for n in names for a in "XYZ"]
    rows: list[list[str]] = []
    line_numbers: list[int] = []
    for i in range(5, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        cells = _split_tabs(line)
        while len(cells) > width and not cells[-1].strip():
            cells.pop()  # a trailing tab some writers add
        if len(cells) != width:
            last = all(not ln.strip() for ln in lines[i + 1:])
            cut = (f"; the file ends there: cut mid-row? (header line 3 says NumFrames={n_frames}, "
                   f"{len(rows)} complete rows precede it)") if last and len(cells) < width else ""
            raise InputFileError(
                f"TRC '{p}' line {i + 1} has {len(cells)} fields, expected {width} (Frame#, Time and 3 "
                f"coordinates for each of the {n_markers} markers on line 4){cut}"
            )
        rows.append(cells)
        line_numbers.append(i + 1)
    if len(rows) != n_frames:
        raise InputFileError(
            f"TRC '{p}': header line 3 says NumFrames={n_frames} but {len(rows)} data rows follow "
            f"(expected {n_frames}, found {len(rows)}); "
            + ("the file is cut short (truncated copy?)" if len(rows) < n_frames else "edited file?")
        )
    data = _parse_rows(rows, line_numbers, col_labels, p, "TRC")
    frames_f, time = data[:, 0], data[:, 1]
    if rows:
        check_time_column(time, line_numbers, f"TRC '{p}'")
        badf = np.flatnonzero(~np.isfinite(frames_f) | (frames_f != np.round(frames_f)))
        if badf.size:
            raise InputFileError(
                f"TRC '{p}' line {line_numbers[badf[0]]}: Frame# {printable(rows[badf[0]][0].strip())} is "
                "not an integer"
            )
        _check_time_jumps(time, frames_f, line_numbers, p)
    frames = frames_f.astype(int)
    markers: dict[str, np.ndarray] = {}
    gaps: dict[str, int] = {}
    for k, name in enumerate(names):
        xyz = data[:, 2 + 3 * k : 5 + 3 * k] * scale
        missing = np.isnan(xyz).any(axis=1)
        xyz[missing] = np.nan
        markers[name] = xyz
        gaps[name] = int(missing.sum())
    for sentence in gap_report(gaps, len(rows), "markers"):
        warnings.warn(f"TRC '{p}': {sentence}", stacklevel=2)
    if time.size > 1:
        rate_from_time = 1.0 / float(np.median(np.diff(time)))
        if abs(rate_from_time - data_rate) > 0.01 * data_rate:
            warnings.warn(
                f"TRC '{p}': DataRate={data_rate:g} Hz but the time stamps give {rate_from_time:.6g} Hz; "
                "the time stamps are used",
                stacklevel=2,
            )
    metadata = {
        "format": "TRC",
        "file_name": first[3].strip() if len(first) > 3 else "",
        "units": units,
        "point_units": units,  # as the file said (the key the C3D reader uses too)
        "point_rate_Hz": data_rate,
        "length_scale_to_m": scale,
        "data_rate_hz": data_rate,
        "camera_rate_hz": camera_rate,
        "frames": frames,
        "first_frame": int(frames[0]) if frames.size else None,
        "last_frame": int(frames[-1]) if frames.size else None,
        "header": header,
        "missing_samples": {k: v for k, v in gaps.items() if v},
    }
    return Trial(source=str(p), time=time, markers=markers, metadata=metadata)


def _check_time_jumps(time: np.ndarray, frames: np.ndarray, line_numbers: list[int], p: Any) -> None:
    """Refuse a jump in time between rows whose frame numbers are consecutive: one of the two columns is wrong.

    A step more than 1.5 times the median step where ``Frame#`` goes up by exactly 1 is such a jump (a dropped
    frame shows in both columns and is kept: the time stamps are what the trial uses).
    """
    if time.size < 3:
        return
    dt = np.diff(time)
    step = float(np.median(dt))
    bad = np.flatnonzero((dt > 1.5 * step) & (np.diff(frames) == 1))
    if bad.size:
        k = int(bad[0]) + 1
        raise InputFileError(
            f"TRC '{p}' line {line_numbers[k]}: time jumps by {float(dt[k - 1]):.6g} s (the median step is "
            f"{step:.6g} s) while Frame# goes from {int(frames[k - 1])} to {int(frames[k])}; the time column and "
            f"the frame numbers disagree ({bad.size} such jump{'s' if bad.size > 1 else ''})"
        )
