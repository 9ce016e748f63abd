"""Writing C3D: :func:`write_c3d` (a Trial as a new file, plates as type 2) and :func:`write_c3d_with_points`
(a copy of a file that was read, with points added, ezc3d running in the worker).

Apart from reading: the writers share with it only the plate frame from the corners
(:func:`~mocap_id.io.c3d.reader._plate_frame`, the convention both directions must agree on), the pre-pass of
the source file and the worker.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mocap_id.errors import InputFileError, ValidationError
from mocap_id.io.atomic import atomic_write
from mocap_id.io.c3d import worker as _worker
from mocap_id.io.c3d.prepass import _prepass
from mocap_id.io.c3d.reader import C3DWarning, _corner_problem, _plate_frame
from mocap_id.io.c3d.worker import _default_timeout, _ezc3d_add_points, _WorkerFailure
from mocap_id.io.trial import Trial


def _set_int_parameter(c: Any, group: str, name: str, values: Sequence[int] | np.ndarray) -> None:
    """Store an INT parameter (C3D type 2) in an ``ezc3d.c3d`` object.

    ``c.add_parameter`` turns Python ints into floats, which readers refuse for FORCE_PLATFORM:USED, TYPE, ...
    (see docs/FORMATS.md §C3D input). This goes through ezc3d's low-level Parameter (``ezc3d.ezc3d``) and the
    Parameters mapper's ``add_parameter``: the one place that touches ezc3d below its public Python layer.
    """
    import ezc3d

    arr = np.asarray(values, dtype=np.int64)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    param = ezc3d.ezc3d.Parameter(name)
    param.set(ezc3d.ezc3d.VecInt([int(v) for v in arr.reshape(-1, order="F")]), list(arr.shape))
    c["parameters"].add_parameter(group, param)


def _uniform_rate(t: np.ndarray, what: str) -> float:
    if t.size < 2:
        raise ValidationError(f"{what} needs at least 2 time stamps to define a rate, got {t.size}")
    dt = np.diff(t)
    step = float(np.median(dt))
    if not (step > 0) or np.max(np.abs(dt - step)) > 1e-6 * step + 1e-9:
        raise ValidationError(f"{what} must be uniformly sampled to be written as C3D (steps from "
                              f"{dt.min():.6g} to {dt.max():.6g} s)")
    return 1.0 / step


def write_c3d(
    path: str | os.PathLike,
    trial: Trial,
    *,
    point_units: Literal["mm", "m"] = "mm",
    plate_origins: Sequence[Sequence[float]] | None = None,
) -> Path:
    """Write a :class:`~mocap_id.io.trial.Trial` as C3D, so that ``read_c3d(write_c3d(p, trial))`` ≈ trial.

    Markers, analogs, force plates (as **type-2** platforms) and events are written; the file is replaced
    atomically (temporary file in the same folder, then ``os.replace``), so a crash never leaves a
    half-written file at ``path``.

    Parameters
    ----------
    path : str or path-like
        Destination.
    trial : Trial
        Uniformly sampled ``time``; ``markers`` (n, 3) in m (NaN = missing, written with residual -1);
        ``analogs`` on ``analog_time`` (m = k·n samples, k integer); ``force_plates`` each with ``corners``
        (4, 3) m in the lab frame in C3D order (the reader recomputes the plate axes from them), ``force``
        (m, 3) N on the body by the ground, ``cop`` (m, 3) m on the plate surface (NaN where unloaded) and
        ``free_moment`` (m, 3) N·m about the COP along the plate normal, sampled on ``analog_time``.
    point_units : {"mm", "m"}
        POINT:UNITS to write; plate corners, origins and moment channels follow it (N·mm or N·m).
    plate_origins : sequence of (3,) in m, optional
        FORCE_PLATFORM:ORIGIN per plate in the plate frame (C3D convention: transducer origin to the
        surface centre, z <= 0). Default (0, 0, 0).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValidationError
        The trial cannot be written (non-uniform time, analog samples not k per frame, plate without
        corners, wrong shapes, ...).
    InputFileError
        The destination cannot be written.

    Notes
    -----
    Plate channels FX<i> FY<i> FZ<i> MX<i> MY<i> MZ<i> are written in the plate frame as the force on the body
    (the AMTI-style reaction storage of the type-2 files in the shared data), moments about the transducer
    origin. Values are stored as 32-bit floats, so a round trip is exact to about 1e-7 relative.
    """
    import ezc3d

    dest = Path(path)
    if not isinstance(trial, Trial):
        raise ValidationError(f"write_c3d needs a Trial, got {type(trial).__name__}")
    if point_units not in ("mm", "m"):
        raise ValidationError(f"point_units must be 'mm' or 'm', got {point_units!r}")
    scale = 1000.0 if point_units == "mm" else 1.0
    moment_unit = "Nmm" if point_units == "mm" else "Nm"
    time = np.asarray(trial.time, dtype=float)
    rate = _uniform_rate(time, f"trial '{trial.source}' time")
    n = time.size
    first_frame0 = round(time[0] * rate)
    if abs(first_frame0 - time[0] * rate) > 1e-3:
        raise ValidationError(f"trial '{trial.source}': time[0] = {time[0]} s is not a whole number of "
                              f"frames at {rate:g} Hz; C3D time stamps are (frame - 1) / rate")

    # ---- markers
    labels = list(trial.markers)
    pts = np.zeros((4, len(labels), n))
    res = np.zeros((1, len(labels), n))
    for i, lab in enumerate(labels):
        m = np.asarray(trial.markers[lab], dtype=float)
        if m.shape != (n, 3):
            raise ValidationError(f"marker '{lab}' has shape {m.shape}, expected ({n}, 3)")
        bad = ~np.all(np.isfinite(m), axis=1)
        pts[:3, i, :] = np.where(bad[:, None], 0.0, m * scale).T
        pts[3, i, :] = 1.0
        res[0, i, bad] = -1.0

    # ---- analog time base
    plates = list(trial.force_plates)
    atime = np.asarray(trial.analog_time, dtype=float)
    if atime.size == 0 and plates:
        atime = np.asarray(plates[0].time, dtype=float)
    if atime.size:
        arate = _uniform_rate(atime, f"trial '{trial.source}' analog_time")
        k = round(arate / rate)
        if k < 1 or abs(k * rate - arate) > 1e-6 * arate or atime.size != k * n \
                or abs(atime[0] - time[0]) > 0.5 / arate:
            raise ValidationError(
                f"trial '{trial.source}': analogs must hold k = analog rate / frame rate samples per frame "
                f"starting at time[0]; got {atime.size} samples at {arate:g} Hz for {n} frames at "
                f"{rate:g} Hz")
    else:
        k, arate = 1, rate
    m_samples = atime.size

    # ---- plate channels
    if plate_origins is not None and len(plate_origins) != len(plates):
        raise ValidationError(f"plate_origins has {len(plate_origins)} entries for {len(plates)} plates")
    a_labels: list[str] = []
    a_units: list[str] = []
    a_data: list[np.ndarray] = []
    corners_param = np.zeros((3, 4, len(plates)))
    origin_param = np.zeros((3, len(plates)))
    channel_param = np.zeros((6, len(plates)), dtype=np.int64)
    notes: list[str] = []
    for ip, plate in enumerate(plates):
        tag = f"plate {plate.name!r} of trial '{trial.source}'"
        if plate.corners is None:
            raise ValidationError(f"{tag} has no corners; a type-2 plate needs FORCE_PLATFORM:CORNERS")
        corners = np.asarray(plate.corners, dtype=float)
        F = np.asarray(plate.force, dtype=float)
        cop = np.asarray(plate.cop, dtype=float)
        T = np.asarray(plate.free_moment, dtype=float)
        if corners.shape != (4, 3) or _corner_problem(corners) is not None:
            why = _corner_problem(corners) if corners.shape == (4, 3) else "wrong shape"
            raise ValidationError(f"{tag}: corners must be a (4, 3) plate outline in m, got "
                                  f"{corners.shape}: {why}")
        for arr, what in ((F, "force"), (cop, "cop"), (T, "free_moment")):
            if arr.shape != (m_samples, 3):
                raise ValidationError(f"{tag}: {what} has shape {arr.shape}, expected ({m_samples}, 3) on "
                                      f"the analog time base")
        R = _plate_frame(corners)
        if R is None:
            raise ValidationError(f"{tag}: degenerate corners")
        loaded = np.all(np.isfinite(cop), axis=1) & np.all(np.isfinite(F), axis=1)
        if loaded.any() and np.median(F[loaded] @ R[:, 2]) > 0:
            # The force on the body points along the corner-derived z: the corners run the other way round
            # (z up). Reorder them so that z points into the plate, as C3D and the reader expect.
            corners = corners[[0, 3, 2, 1]]
            R = _plate_frame(corners)
            notes.append(f"{tag}: corners reordered (0, 3, 2, 1) so that the plate z axis points into "
                         f"the plate")
        centre = corners.mean(axis=0)
        normal = R[:, 2]
        Fz = np.where(np.isfinite(F), F, 0.0)
        r = np.where(loaded[:, None], cop - centre, 0.0)
        off = np.abs(r @ normal)
        if off.size and off.max() > 1e-3:
            notes.append(f"{tag}: COP up to {off.max() * 1e3:.1f} mm off the plate surface; projected "
                         f"onto it")
        r = r - np.outer(r @ normal, normal)
        Tn = np.where(np.isfinite(T), T, 0.0) @ normal
        M_centre = np.cross(r, Fz) + np.outer(Tn, normal)  # lab axes, about the surface centre
        F_plate = Fz @ R  # R^T F: plate axes
        M_plate = M_centre @ R
        origin = np.zeros(3) if plate_origins is None else np.asarray(plate_origins[ip], dtype=float)
        if origin.shape != (3,):
            raise ValidationError(f"{tag}: plate origin must be 3 numbers (m), got {origin.shape}")
        M_origin = M_plate - np.cross(F_plate, origin)  # inverse of ezc3d's M_c = M_o + F × ORIGIN
        base = len(a_labels)
        for j, comp in enumerate("XYZ"):
            a_labels.append(f"F{comp}{ip + 1}")
            a_units.append("N")
            a_data.append(F_plate[:, j])
        for j, comp in enumerate("XYZ"):
            a_labels.append(f"M{comp}{ip + 1}")
            a_units.append(moment_unit)
            a_data.append(M_origin[:, j] * scale)
        channel_param[:, ip] = np.arange(base + 1, base + 7)
        corners_param[:, :, ip] = corners.T * scale
        origin_param[:, ip] = origin * scale
    for lab in trial.analogs:
        if lab in a_labels:
            notes.append(f"trial '{trial.source}': analog '{lab}' is replaced by the plate channel of that "
                         f"name")
            continue
        data = np.asarray(trial.analogs[lab], dtype=float)
        if data.shape != (m_samples,):
            raise ValidationError(f"analog '{lab}' has shape {data.shape}, expected ({m_samples},)")
        a_labels.append(lab)
        a_units.append(trial.analog_units.get(lab, ""))
        a_data.append(data)

    # ---- assemble
    c = ezc3d.c3d()
    par = c["parameters"]
    c["header"]["points"]["first_frame"] = first_frame0
    par["POINT"]["RATE"]["value"] = [float(rate)]
    par["POINT"]["LABELS"]["value"] = labels
    par["POINT"]["UNITS"]["value"] = [point_units]
    c["data"]["points"] = pts
    c["data"]["meta_points"] = {"residuals": res, "camera_masks": np.zeros((7, len(labels), n), dtype=bool)}
    par["ANALOG"]["RATE"]["value"] = [float(arate if a_labels else rate)]
    par["ANALOG"]["LABELS"]["value"] = a_labels
    n_cols = m_samples if a_labels else 0
    c["data"]["analogs"] = np.array(a_data, dtype=float).reshape(1, len(a_labels), n_cols)
    if a_labels:
        c.add_parameter("ANALOG", "UNITS", a_units)
        c.add_parameter("ANALOG", "SCALE", np.ones(len(a_labels)))
    if plates:
        _set_int_parameter(c, "FORCE_PLATFORM", "USED", [len(plates)])
        _set_int_parameter(c, "FORCE_PLATFORM", "TYPE", [2] * len(plates))
        _set_int_parameter(c, "FORCE_PLATFORM", "ZERO", [0, 0])  # no baseline zeroing: data are final
        _set_int_parameter(c, "FORCE_PLATFORM", "CHANNEL", channel_param)
        c.add_parameter("FORCE_PLATFORM", "CORNERS", corners_param)
        c.add_parameter("FORCE_PLATFORM", "ORIGIN", origin_param)
    if trial.events:
        ev = list(trial.events)
        _set_int_parameter(c, "EVENT", "USED", [len(ev)])
        c.add_parameter("EVENT", "TIMES", np.array([[0.0] * len(ev), [float(e.time) for e in ev]]))
        c.add_parameter("EVENT", "LABELS", [e.label for e in ev])
        c.add_parameter("EVENT", "CONTEXTS", [e.context for e in ev])
        c.add_parameter("EVENT", "DESCRIPTIONS", [e.source for e in ev])
        _set_int_parameter(c, "EVENT", "ICON_IDS", [0] * len(ev))
        _set_int_parameter(c, "EVENT", "GENERIC_FLAGS", [0] * len(ev))
    c.add_parameter("MANUFACTURER", "COMPANY", ["mocap_id"])
    c.add_parameter("MANUFACTURER", "SOFTWARE", ["mocap_id.io.c3d"])

    # ---- atomic write: same folder, then replace (the .c3d suffix: ezc3d appends one otherwise)
    if not dest.parent.exists():
        raise InputFileError(f"cannot write '{dest}': folder '{dest.parent}' does not exist")
    try:
        atomic_write(dest, lambda tmp: c.write(tmp), "C3D", suffix=".tmp.c3d")
    except OSError as exc:
        raise InputFileError(f"cannot write '{dest}': {exc}") from exc
    except (RuntimeError, ValueError, TypeError) as exc:
        raise ValidationError(f"ezc3d refused to write trial '{trial.source}' to '{dest}': {exc}") from exc
    for note in notes:
        warnings.warn(note, C3DWarning, stacklevel=2)
    return dest


def write_c3d_with_points(
    source: str | os.PathLike,
    dest: str | os.PathLike,
    points: Mapping[str, np.ndarray],
    *,
    descriptions: Mapping[str, str] | None = None,
    parameters: Sequence[tuple[str, str, Sequence[str], Literal["append", "set", "replace"]]] = (),
    expected_frames: int,
    expected_points: int,
    timeout_s: float | None = None,
    isolate: bool = True,
) -> Path:
    """Write a copy of the C3D file ``source`` to ``dest`` with ``points`` appended; everything else is kept.

    The original points (with their residuals and camera masks), analogs, force-platform and event parameters
    and every other parameter are written back as ezc3d reads them (values as 32-bit floats: a file stored as
    scaled integers comes back as float data with its SCALE applied). ezc3d runs in the guarded worker process
    (``isolate=True``), like :func:`read_c3d`, so a file that changed since it was read cannot crash the caller.
    ``dest`` is replaced atomically.

    Parameters
    ----------
    source, dest : path-like
        The C3D file the analysis read, and the copy to write (``dest`` must differ from ``source``).
    points : mapping of label -> ndarray, shape (n_frames, 3)
        In the units the caller states in ``parameters``; a frame with any NaN component is written as
        (0, 0, 0) with residual -1 (the C3D mark for an invalid sample), a valid one with residual 0.
    descriptions : mapping of label -> str, optional
        POINT:DESCRIPTIONS entries of the new points.
    parameters : sequence of (group, name, values, mode)
        String parameters to write. mode "append" extends a list already in the file (POINT:ANGLES, ...);
        "set" writes the value, or checks that the file's value is the same (POINT:ANGLE_UNITS, ...);
        "replace" writes it whatever the file had.
    expected_frames, expected_points : int
        Frames and points the analysis read from ``source``; a file that no longer has them is refused.
    timeout_s : float, optional
        s; default 20 s + 2 s per MB.
    isolate : bool
        False runs ezc3d in-process (trusted files only).

    Returns
    -------
    Path
        ``dest``.

    Raises
    ------
    InputFileError
        ``source`` is missing, not a C3D file, changed since it was read, or ezc3d failed on it.
    ValidationError
        Bad points (shape, labels already in the file, more than 255 labels).
    """
    src, dst = Path(source), Path(dest)
    if src.resolve() == dst.resolve():
        raise ValidationError(f"the C3D copy '{dst}' would overwrite its source file")
    layout = _prepass(src)
    labels = list(points)
    n = int(expected_frames)
    values = np.zeros((3, len(labels), n))
    for i, lab in enumerate(labels):
        arr = np.asarray(points[lab], dtype=float)
        if arr.shape != (n, 3):
            raise ValidationError(f"point '{lab}' has shape {arr.shape}, expected ({n}, 3)")
        values[:, i, :] = arr.T
    bad_labels = [lab for lab in labels if not lab or len(lab) > 32 or not lab.isascii()]
    if bad_labels:
        raise ValidationError(f"C3D point labels must be 1-32 ASCII characters: {bad_labels}")
    if expected_points + len(labels) > 255:
        raise ValidationError(f"'{src}' has {expected_points} points; adding {len(labels)} would exceed the 255 "
                              f"labels one POINT:LABELS parameter holds (LABELS2 is not written)")
    desc = descriptions or {}
    long = [f"{g}:{nm}" for g, nm, vals, _mode in parameters if any(len(str(v)) > 255 for v in vals)]
    long += [f"description of {lab}" for lab in labels if len(str(desc.get(lab, ""))) > 255]
    if long:
        raise ValidationError(f"C3D strings hold at most 255 characters: {', '.join(long)}")
    spec = {"frames": n, "n_points": int(expected_points), "labels": labels,
            "descriptions": [str(desc.get(lab, "")) for lab in labels], "values": values,
            "parameters": [(g, nm, [str(v) for v in vals], mode) for g, nm, vals, mode in parameters]}
    limit = float(timeout_s or _default_timeout(layout.size))

    def write(tmp: str) -> None:
        payload = (str(src.resolve()), tmp, spec)
        if isolate:
            try:
                kind, reply = _worker._WORKER.request(str(src), limit, kind="add_points", payload=payload,
                                              what="copying")
            except _WorkerFailure as exc:
                raise InputFileError(str(exc)) from None
            if kind != "ok":
                etype, msg = reply
                raise InputFileError(f"cannot write the C3D copy of '{src}': {etype}: {msg}")
        else:
            try:
                _ezc3d_add_points(*payload)
            except Exception as exc:
                raise InputFileError(f"cannot write the C3D copy of '{src}': {type(exc).__name__}: {exc}") \
                    from exc

    try:
        return atomic_write(dst, write, "C3D", suffix=".tmp.c3d")
    except OSError as exc:
        raise InputFileError(f"cannot write '{dst}': {exc}") from exc
