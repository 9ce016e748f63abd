"""Writing OpenSim files: TRC markers (:func:`write_trc`) and Storage tables (:func:`write_sto`,
:func:`write_mot`), in SI units, replaced atomically.

Apart from the readers: the writers share only the number format and the translation-column rule of
:mod:`mocap_id.io.opensim._common` with them, and need none of the parsing.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from mocap_id.errors import ValidationError
from mocap_id.io.atomic import atomic_write_text
from mocap_id.io.opensim._common import _fmt, _is_translation
from mocap_id.io.trial import Trial

_STO_RESERVED_KEYS = {"version", "nrows", "ncolumns", "indegrees", "endheader"}


# ------------------------------------------------------------------------------------------------------------
# TRC
# ------------------------------------------------------------------------------------------------------------


def write_trc(path: str | os.PathLike, trial: Trial) -> Path:
    """Write a trial's markers as a TRC file in metres, readable by OpenSim.

    Parameters
    ----------
    path : str or path-like
        Destination ``.trc`` file (replaced atomically if it exists).
    trial : Trial
        ``trial.time`` (n,) s and ``trial.markers`` name -> (n, 3) m. Frame numbers come from
        ``trial.metadata["frames"]`` when it has n entries, else 1..n. NaN samples are written as ``NaN``.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValidationError
        No markers, a marker array that is not (n, 3), a marker name with a tab or line break, fewer than two
        time stamps (no rate), or time stamps that do not increase.
    MissingFileError
        The destination folder does not exist.
    """
    time = np.asarray(trial.time, dtype=float)
    n = time.shape[0] if time.ndim == 1 else -1
    if n < 2:
        raise ValidationError(
            f"write_trc('{path}'): trial '{trial.source}' needs a 1-D time axis with at least 2 "
            f"samples to state DataRate, got shape {time.shape}"
        )
    if not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise ValidationError(
            f"write_trc('{path}'): trial '{trial.source}' time stamps must be finite and increase"
        )
    if not trial.markers:
        raise ValidationError(f"write_trc('{path}'): trial '{trial.source}' has no markers to write")
    names = list(trial.markers)
    arrays = []
    for name in names:
        if not name or any(ch in name for ch in "\t\r\n"):
            raise ValidationError(
                f"write_trc('{path}'): marker name {name!r} is empty or has a tab or line break"
            )
        xyz = np.asarray(trial.markers[name], dtype=float)
        if xyz.shape != (n, 3):
            raise ValidationError(
                f"write_trc('{path}'): marker {name!r} has shape {xyz.shape}, expected ({n}, 3)"
            )
        arrays.append(xyz)
    frames = trial.metadata.get("frames") if trial.metadata else None
    frames = np.asarray(frames, dtype=int) if frames is not None and len(frames) == n else np.arange(1, n + 1)
    rate = 1.0 / float(np.median(np.diff(time)))
    data = np.hstack(arrays)
    out = [
        f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate:.10g}\t{rate:.10g}\t{n}\t{len(names)}\tm\t{rate:.10g}\t{int(frames[0])}\t{n}",
        "Frame#\tTime\t" + "\t".join(f"{name}\t\t" for name in names),
        "\t\t" + "\t".join(f"X{k}\tY{k}\tZ{k}" for k in range(1, len(names) + 1)),
        "",
    ]
    for i in range(n):
        out.append(f"{int(frames[i])}\t{_fmt(time[i])}\t" + "\t".join(_fmt(v) for v in data[i].tolist()))
    return atomic_write_text(path, "\n".join(out) + "\n", "TRC")


# ------------------------------------------------------------------------------------------------------------
# STO / MOT
# ------------------------------------------------------------------------------------------------------------


def write_sto(
    path: str | os.PathLike,
    time: np.ndarray,
    columns: Mapping[str, np.ndarray],
    *,
    in_degrees: bool = False,
    name: str | None = None,
    metadata: Mapping[str, Any] | None = None,
    translations: Iterable[str] = (),
) -> Path:
    """Write an OpenSim Storage file (version 1 header, tab-separated) that OpenSim reads back.

    Parameters
    ----------
    path : str or path-like
        Destination (``.sto``; :func:`write_mot` for ``.mot``), replaced atomically if it exists.
    time : array_like, shape (n,)
        Seconds, finite and increasing.
    columns : mapping of str -> array_like of shape (n,)
        Column label -> values **in SI units** (rad, m, N, N·m), written in the mapping's order after
        ``time``.
    in_degrees : bool
        ``False`` (default): values are written as given and the header says ``inDegrees=no``. ``True``:
        rotational columns are converted rad -> deg and the header says ``inDegrees=yes`` (what OpenSim's IK
        writes); translations (labels ending ``_tx``, ``_ty``, ``_tz`` or listed in ``translations``) stay in
        m.
    name : str, optional
        First header line (the table's name); default: the file's stem.
    metadata : mapping of str -> str-able, optional
        Extra ``key=value`` header lines (e.g. ``{"source": "walk01.c3d"}``).
    translations : iterable of str
        Extra column labels to treat as translations when ``in_degrees`` is True.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValidationError
        Time not 1-D finite increasing; a column of another length; a label that is empty, ``time``,
        duplicated or has a tab/line break; a metadata key that is reserved (version, nRows, nColumns,
        inDegrees, endheader) or has ``=``/line breaks, or a value with a line break.
    MissingFileError
        The destination folder does not exist.
    """
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or not np.all(np.isfinite(t)) or (t.size > 1 and np.any(np.diff(t) <= 0)):
        raise ValidationError(
            f"write_sto('{path}'): time must be a 1-D array of finite, increasing seconds, got "
            f"shape {t.shape}"
        )
    n = t.shape[0]
    trans = set(translations)
    labels: list[str] = []
    arrays: list[np.ndarray] = []
    for label, values in columns.items():
        if (
            not isinstance(label, str)
            or not label.strip()
            or any(ch in label for ch in "\t\r\n")
            or label.strip() != label
        ):
            raise ValidationError(
                f"write_sto('{path}'): column label {label!r} is empty, padded or has a tab or line break"
            )
        if label.lower() == "time":
            raise ValidationError(
                f"write_sto('{path}'): 'time' is written from the time argument; remove it from columns"
            )
        v = np.asarray(values, dtype=float)
        if v.shape != (n,):
            raise ValidationError(
                f"write_sto('{path}'): column {label!r} has shape {v.shape}, expected ({n},) like time"
            )
        if in_degrees and not (label in trans or _is_translation(label)):
            v = np.degrees(v)
        labels.append(label)
        arrays.append(v)
    extra = []
    for k, v in (metadata or {}).items():
        k = str(k)
        sv = str(v)
        if not k or k.strip().lower() in _STO_RESERVED_KEYS or any(ch in k for ch in "=\r\n\t"):
            raise ValidationError(
                f"write_sto('{path}'): metadata key {k!r} is reserved or has '=', a tab or a line break"
            )
        if any(ch in sv for ch in "\r\n"):
            raise ValidationError(f"write_sto('{path}'): metadata value for {k!r} has a line break")
        extra.append(f"{k}={sv}")
    title = Path(path).stem if name is None else str(name)
    if (
        "=" in title
        or any(ch in title for ch in "\r\n")
        or title.strip().lower() == "endheader"
        or not title.strip()
    ):
        raise ValidationError(f"write_sto('{path}'): name {title!r} must be one non-empty line without '='")
    out = [
        title,
        "version=1",
        f"nRows={n}",
        f"nColumns={len(labels) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        *extra,
        "endheader",
        "\t".join(["time", *labels]),
    ]
    data = np.column_stack([t, *arrays]) if arrays else t[:, None]
    out.extend("\t".join(_fmt(x) for x in row) for row in data.tolist())
    return atomic_write_text(path, "\n".join(out) + "\n", "STO/MOT")


def write_mot(
    path: str | os.PathLike,
    time: np.ndarray,
    columns: Mapping[str, np.ndarray],
    *,
    in_degrees: bool = False,
    name: str | None = None,
    metadata: Mapping[str, Any] | None = None,
    translations: Iterable[str] = (),
) -> Path:
    """Write an OpenSim ``.mot`` file: the same Storage format as :func:`write_sto` (see there)."""
    return write_sto(
        path, time, columns, in_degrees=in_degrees, name=name, metadata=metadata, translations=translations
    )
