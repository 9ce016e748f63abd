"""Step 3 of reading (see :mod:`mocap_id.io.c3d`): a :class:`~mocap_id.io.trial.Trial` from what ezc3d read,
and the public reader.

:func:`_build_trial` converts the plain data of :func:`~mocap_id.io.c3d.worker._ezc3d_extract` in the caller:
SI units, NaN for invalid marker samples, force plates (frame from the corners, origin sign, stored-force
convention, COP threshold), events, sensor channels (:data:`SENSOR_CHANNELS`, :func:`load_channel_map`) and
metadata. :func:`read_c3d` chains pre-pass, worker and this conversion; :func:`require_markers` and
:func:`require_channels` check a Trial before use. Apart from the pre-pass and the worker because it works on
numpy data, whichever process ezc3d ran in.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mocap_id._lists import cut
from mocap_id.errors import (
    InputFileError,
    MissingFieldError,
    MissingFileError,
    MocapIdError,
    ValidationError,
)
from mocap_id.io.c3d import worker as _worker
from mocap_id.io.c3d.prepass import _Layout, _prepass
from mocap_id.io.c3d.units import _LENGTH, _analog_unit, _guess_length_unit, _length_factor
from mocap_id.io.c3d.worker import _default_timeout, _ezc3d_extract, _WorkerFailure
from mocap_id.io.trial import Event, ForcePlate, Trial


class C3DWarning(UserWarning):
    """A recoverable problem in a C3D file (duplicate labels, corrected plate origin, guessed unit, ...)."""


#: docs/FORMATS.md §Sensor channels and the SI unit each is expected in once read.
SENSOR_CHANNELS: dict[str, str] = {
    "SOCKET_FX": "N",
    "SOCKET_FY": "N",
    "SOCKET_FZ": "N",
    "SOCKET_MX": "N.m",
    "SOCKET_MY": "N.m",
    "SOCKET_MZ": "N.m",
    "THIGH_ANGLE_Z": "rad",
    "THIGH_GYRO_Z": "rad/s",
    "THIGH_ACC_X": "m/s^2",
    "THIGH_ACC_Y": "m/s^2",
}


# ----------------------------------------------------------------------------------------------------------
# Sensor channel map
# ----------------------------------------------------------------------------------------------------------


def load_channel_map(channel_map: Mapping[str, str] | str | os.PathLike | None) -> dict[str, str]:
    """Validate a channel map (docs/FORMATS.md §Channel map): ``{canonical name: label in the file}``.

    Parameters
    ----------
    channel_map : mapping, path to a TOML file, or None
        A TOML file holds ``SOCKET_FX = "LoadCell.Fx"`` lines at top level or in a ``[channels]`` table.

    Returns
    -------
    dict
        Canonical name -> file label (only the entries given).

    Raises
    ------
    MissingFileError
        The TOML file does not exist.
    InputFileError
        The TOML file cannot be parsed.
    ValidationError
        A key is not a channel of docs/FORMATS.md §Sensor channels or a value is not a non-empty string.
    """
    if channel_map is None:
        return {}
    source = "channel_map"
    if isinstance(channel_map, (str, os.PathLike)):
        p = Path(channel_map)
        source = str(p)
        if not p.exists():
            raise MissingFileError(f"channel map '{p}' does not exist")
        try:
            with open(p, "rb") as fh:
                table: Mapping[str, Any] = tomllib.load(fh)
        except (tomllib.TOMLDecodeError, OSError, UnicodeDecodeError) as exc:
            raise InputFileError(f"channel map '{p}' is not valid TOML: {exc}") from exc
        for key in ("channels", "channel_map"):
            if isinstance(table.get(key), Mapping):
                table = table[key]
                break
    elif isinstance(channel_map, Mapping):
        table = channel_map
    else:
        raise ValidationError(
            f"channel_map must be a mapping or a TOML path, got {type(channel_map).__name__}")
    out: dict[str, str] = {}
    for key, value in table.items():
        canonical = str(key).strip().upper()
        if canonical not in SENSOR_CHANNELS:
            raise ValidationError(
                f"unknown sensor channel '{key}' in {source}; the channels of docs/FORMATS.md §Sensor channels "
                f"are {', '.join(SENSOR_CHANNELS)}")
        if not isinstance(value, str) or not value.strip():
            raise ValidationError(f"{source}: {key} must map to a channel label (a non-empty string), "
                                  f"got {value!r}")
        out[canonical] = value.strip()
    return out


# ----------------------------------------------------------------------------------------------------------
# Conversion to Trial
# ----------------------------------------------------------------------------------------------------------


class _Params:
    """Case-insensitive access to ezc3d's parameter dictionary (C3D names are case-insensitive)."""

    def __init__(self, params: Mapping[str, Mapping[str, Any]]):
        self._g: dict[str, dict[str, Any]] = {}
        for g, group in params.items():
            target = self._g.setdefault(str(g).strip().upper(), {})
            for k, v in group.items():
                target[str(k).strip().upper()] = v.get("value") if isinstance(v, Mapping) else v

    def has(self, group: str, name: str | None = None) -> bool:
        return group in self._g and (name is None or name in self._g[group])

    def group(self, group: str) -> dict[str, Any]:
        return self._g.get(group, {})

    def raw(self, group: str, name: str) -> Any:
        return self._g.get(group, {}).get(name)

    def strings(self, group: str, name: str) -> list[str]:
        v = self.raw(group, name)
        if v is None:
            return []
        if isinstance(v, str):
            return [v.strip()]
        if isinstance(v, np.ndarray):
            return [str(x).strip() for x in v.ravel(order="F")]
        return [str(x).strip() for x in v]

    def numbers(self, group: str, name: str) -> np.ndarray:
        v = self.raw(group, name)
        if v is None or isinstance(v, str) or (isinstance(v, list) and v and isinstance(v[0], str)):
            return np.zeros(0)
        try:
            return np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            return np.zeros(0)

    def number(self, group: str, name: str, default: float | None = None) -> float | None:
        v = self.numbers(group, name).ravel(order="F")
        return float(v[0]) if v.size else default

    def labels(self, group: str, n: int, key: str = "LABELS") -> list[str]:
        """LABELS, LABELS2, LABELS3, ... concatenated (C3D splits lists longer than 255)."""
        out = self.strings(group, key)
        i = 2
        while self.has(group, f"{key}{i}"):
            out += self.strings(group, f"{key}{i}")
            i += 1
        return out[:n]


def _dedupe(labels: Sequence[str], prefix: str) -> tuple[list[str], dict[int, str]]:
    """Make labels unique deterministically: empty -> ``prefix<k>``; repeats -> ``label_2``, ``label_3``..."""
    out: list[str] = []
    renamed: dict[int, str] = {}
    taken = {lab for lab in labels if lab}
    seen: set[str] = set()
    for i, lab in enumerate(labels):
        name = lab if lab else f"{prefix}{i + 1}"
        if name in seen or (not lab and name in taken):
            k = 2
            while f"{name}_{k}" in taken or f"{name}_{k}" in seen:
                k += 1
            name = f"{name}_{k}"
        if name != lab:
            renamed[i] = name
        seen.add(name)
        out.append(name)
    return out, renamed


def _axis_name(v: np.ndarray) -> str | None:
    k = int(np.argmax(np.abs(v)))
    if abs(v[k]) < 0.9:
        return None
    return ("+" if v[k] > 0 else "-") + "XYZ"[k]


def _plate_frame(corners: np.ndarray) -> np.ndarray | None:
    """ezc3d's plate rotation (lab <- plate), columns x, y, z, from corners (4, 3); None if degenerate."""
    ex = corners[0] - corners[1]
    ey = corners[0] - corners[3]
    ez = np.cross(ex, ey)
    ey = np.cross(ez, ex)
    norms = np.array([np.linalg.norm(ex), np.linalg.norm(ey), np.linalg.norm(ez)])
    if not np.all(np.isfinite(norms)) or np.any(norms < 1e-12):
        return None
    return np.column_stack([ex / norms[0], ey / norms[1], ez / norms[2]])


def _corner_problem(corners_m: np.ndarray) -> str | None:
    """Why corners (4, 3) in metres are not a plausible plate outline, or None if they are."""
    if not np.all(np.isfinite(corners_m)):
        return "non-finite values"
    if np.max(np.abs(corners_m)) > 1e3:
        return f"coordinates up to {np.max(np.abs(corners_m)):.3g} m"
    sides = np.linalg.norm(corners_m - np.roll(corners_m, -1, axis=0), axis=1)
    if np.min(sides) < 0.05 or np.max(sides) > 10.0:
        return f"side lengths {np.round(sides, 3).tolist()} m (a plate is 0.05-10 m a side)"
    frame = _plate_frame(corners_m)
    if frame is None:
        return "degenerate (collinear) corners"
    off_plane = abs(float((corners_m[2] - corners_m[0]) @ frame[:, 2]))
    if off_plane > 0.02:
        return f"corners {off_plane:.3f} m out of a plane"
    return None


def _nan_plate(name: str, t: np.ndarray, ptype: int | None, threshold: float) -> ForcePlate:
    nan = np.full((t.size, 3), np.nan)
    return ForcePlate(name=name, time=t, force=nan, cop=nan.copy(), free_moment=nan.copy(), plate_type=ptype,
                      corners=None, threshold_N=threshold)


def _remove_zero_baseline(force: np.ndarray, cop: np.ndarray, free: np.ndarray, corners: np.ndarray,
                          up: np.ndarray, seg: slice):
    """Remove a plate's offset measured over its declared unloaded frames (``FORCE_PLATFORM:ZERO``), as
    Visual3D does: the mean force and the mean moment about the lab origin over those samples are subtracted,
    and the COP and free moment recomputed on the plate surface (through the corners' centroid, normal ``up``).

    ``force``, ``cop`` (m), ``free`` (N·m): (n, 3) lab frame, the wrench written as a force at the COP plus a
    free moment along the normal (ezc3d's outputs), so that the moment about the origin is
    ``cop x force + free``. Returns the corrected three and what was removed (None: nothing, because the ZERO
    samples are not finite)."""
    moment = np.cross(cop, force) + free
    if not (np.isfinite(force[seg]).all() and np.isfinite(moment[seg]).all()) or force[seg].size == 0:
        return force, cop, free, None
    b_force, b_moment = force[seg].mean(axis=0), moment[seg].mean(axis=0)
    f2, m2 = force - b_force, moment - b_moment
    c0 = np.asarray(corners, float).mean(axis=0)
    mc = m2 - np.cross(c0, f2)  # about the plate surface's centre
    fn = f2 @ up
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.cross(up, mc) / fn[:, None]  # the point of the surface where the moment is along the normal
    cop2 = c0 + r
    free2 = ((mc - np.cross(r, f2)) @ up)[:, None] * up[None, :]
    return f2, cop2, free2, {"force_N": b_force.tolist(), "moment_about_origin_Nm": b_moment.tolist(),
                             "samples": [seg.start, seg.stop],
                             "rule": "mean wrench over the FORCE_PLATFORM:ZERO frames subtracted; COP and free "
                                     "moment recomputed on the plate surface (as Visual3D)"}


def _build_trial(path: Path, layout: _Layout, raw: Mapping[str, Any], channel_map: Mapping[str, str],
                 threshold: float, convention: str, notes: list[str], allow_truncated: bool = False) -> Trial:
    src = str(path)
    name = path.name
    P = _Params(raw["params"])
    points = np.asarray(raw["points"], dtype=float)
    residuals = np.asarray(raw["residuals"], dtype=float)
    analogs = np.asarray(raw["analogs"], dtype=float)
    n_frames = int(points.shape[2]) if points.ndim == 3 else 0
    n_points = int(points.shape[1]) if points.ndim == 3 else 0
    per_frame = int(raw["analogs_per_frame"])
    n_analogs = int(analogs.shape[0]) if analogs.ndim == 2 else 0

    if n_frames < layout.frames_promised:
        what = (f"the header promises frames {layout.first_frame}-{layout.last_frame} "
                f"({layout.frames_promised} frames) but ezc3d read {n_frames}")
        if not allow_truncated:
            raise InputFileError(f"'{src}' is truncated or damaged: {what}")
        notes.append(f"'{name}' is truncated: {what}; the {n_frames} frames read are returned "
                     f"(--allow-truncated)")

    # --- rates and time axes
    point_rate = P.number("POINT", "RATE", 0.0) or 0.0
    if not (point_rate > 0 and math.isfinite(point_rate)):
        point_rate = raw["frame_rate"] if raw["frame_rate"] > 0 else 0.0
    analog_rate = P.number("ANALOG", "RATE", 0.0) or 0.0
    if not (point_rate > 0 and math.isfinite(point_rate)):
        if analog_rate > 0 and per_frame > 0:
            point_rate = analog_rate / per_frame
            notes.append(f"'{name}': POINT:RATE and the header rate are 0; frame rate derived as "
                         f"ANALOG:RATE {analog_rate:g} Hz / {per_frame} analog samples per frame = "
                         f"{point_rate:g} Hz")
        elif n_frames > 1:
            raise InputFileError(f"'{src}': POINT:RATE and the header frame rate are 0 or invalid "
                                 f"({point_rate}); the time stamps of its {n_frames} frames are unknown")
        else:
            point_rate = 1.0
    if n_analogs and per_frame > 0:
        expected = point_rate * per_frame
        if not (analog_rate > 0) or abs(analog_rate - expected) > 1e-6 * expected:
            if analog_rate > 0:
                notes.append(f"'{name}': ANALOG:RATE {analog_rate:g} Hz disagrees with {per_frame} samples "
                             f"per {point_rate:g} Hz frame; {expected:g} Hz used (the data layout)")
            analog_rate = expected
    t0 = raw["first_frame"] / point_rate  # ezc3d's first frame is 0-based: frame 1 of the capture is t = 0
    time = t0 + np.arange(n_frames) / point_rate
    n_analog_samples = int(analogs.shape[1]) if n_analogs else 0
    analog_time = t0 + np.arange(n_analog_samples) / analog_rate if n_analogs else np.zeros(0)

    # --- markers
    units_written = P.strings("POINT", "UNITS")
    point_labels_written = P.labels("POINT", n_points)
    point_labels_written += [""] * (n_points - len(point_labels_written))
    labels, renamed = _dedupe(point_labels_written, "POINT")
    if renamed:
        notes.append(f"'{name}': repeated or empty POINT labels renamed: " + ", ".join(
            f"#{i + 1} '{point_labels_written[i]}' -> '{new}'" for i, new in renamed.items()))
    xyz = np.transpose(points, (2, 1, 0)) if n_points else np.zeros((n_frames, 0, 3))  # (T, N, 3)
    invalid = ~np.all(np.isfinite(xyz), axis=2) | np.all(xyz == 0.0, axis=2)
    if residuals.shape == (n_points, n_frames):
        invalid |= (residuals < 0).T
    unit_status = "as written"
    per_point_units: list[str]
    if len(units_written) == n_points and n_points > 1 and len(set(units_written)) > 1:
        per_point_units = units_written
    else:
        per_point_units = [units_written[0] if units_written else ""] * n_points
    factors = np.empty(n_points)
    for i, u in enumerate(per_point_units):
        f = _length_factor(u)
        if f is None:
            valid = xyz[:, i][~invalid[:, i]]
            span = float(np.ptp(valid)) if valid.size else 0.0
            guess = _guess_length_unit(span) if n_points else "m"
            if unit_status == "as written":
                notes.append(f"'{name}': POINT:UNITS is {u!r} (missing or unknown); marker coordinates span "
                             f"{span:.3g} units, so they are read as {guess}")
            unit_status = f"guessed {guess}"
            f = _LENGTH[guess]
        factors[i] = f
    markers: dict[str, np.ndarray] = {}
    for i, lab in enumerate(labels):
        m = xyz[:, i, :] * factors[i]
        m[invalid[:, i]] = np.nan
        markers[lab] = m

    # --- analogs
    analog_labels_written = P.labels("ANALOG", n_analogs)
    analog_labels_written += [""] * (n_analogs - len(analog_labels_written))
    alabels, arenamed = _dedupe(analog_labels_written, "ANALOG")
    if arenamed:
        notes.append(f"'{name}': repeated or empty ANALOG labels renamed: " + ", ".join(
            f"#{i + 1} '{analog_labels_written[i]}' -> '{new}'" for i, new in arenamed.items()))
    aunits_written = P.labels("ANALOG", n_analogs, key="UNITS")
    aunits_written += [""] * (n_analogs - len(aunits_written))
    analog_data: dict[str, np.ndarray] = {}
    analog_units: dict[str, str] = {}
    kept, unknown = {}, {}
    for j, lab in enumerate(alabels):
        unit, factor, status = _analog_unit(aunits_written[j])
        analog_data[lab] = analogs[j] * factor if factor != 1.0 else analogs[j]
        analog_units[lab] = unit
        if status == "kept":
            kept[lab] = unit
        elif status == "unknown":
            unknown[lab] = unit
    if kept:
        notes.append(f"'{name}': analog channels kept in their written units (not SI): "
                     + ", ".join(f"{k} [{v}]" for k, v in kept.items()))

    # --- force platforms
    plate_meta: list[dict[str, Any]] = []
    plates: list[ForcePlate | None] = []
    raw_plates = list(raw["plates"])
    types = [int(x) for x in P.numbers("FORCE_PLATFORM", "TYPE").ravel(order="F")]
    origins_written = P.numbers("FORCE_PLATFORM", "ORIGIN")
    origins_written = origins_written.reshape(3, -1, order="F") if origins_written.size % 3 == 0 and \
        origins_written.size else np.zeros((3, 0))
    channel_idx = P.numbers("FORCE_PLATFORM", "CHANNEL")
    channel_rows = channel_idx.shape[0] if channel_idx.ndim == 2 else 0
    plate_labels = P.strings("FORCE_PLATFORM", "LABELS")
    plate_time = analog_time if analog_time.size else t0 + np.arange(
        max(n_frames * max(per_frame, 1), 0)) / (analog_rate or point_rate)
    signs: list[float | None] = []
    no_point_units = not units_written or _length_factor(units_written[0]) is None
    for i, pr in enumerate(raw_plates):
        pname = f"FP{i + 1}"
        ptype = types[i] if i < len(types) else None
        meta: dict[str, Any] = {"name": pname, "type": ptype,
                                "label": plate_labels[i] if i < len(plate_labels) else ""}
        if channel_rows and i < channel_idx.shape[1]:
            chans = [int(c) for c in channel_idx[:, i]]
            meta["channels"] = [alabels[c - 1] if 0 < c <= n_analogs else f"#{c}" for c in chans]
        if i < origins_written.shape[1]:
            meta["origin_as_written"] = origins_written[:, i].tolist()
        plate_meta.append(meta)
        if not pr.get("ok"):
            meta["error"] = pr.get("error")
            notes.append(f"'{name}': force platform {pname} (type {ptype}) could not be extracted by ezc3d "
                         f"({pr.get('error')}); its force, COP and free moment are NaN")
            plates.append(_nan_plate(pname, plate_time, ptype, threshold))
            signs.append(None)
            continue
        force_raw = np.asarray(pr["force"], dtype=float).T
        if force_raw.shape[0] != plate_time.size:
            plate_time_i = t0 + np.arange(force_raw.shape[0]) / (analog_rate or point_rate)
        else:
            plate_time_i = plate_time
        pos_unit = pr["unit_position"]
        corners_file = np.asarray(pr["corners"], dtype=float).T  # (4, 3), file units
        if no_point_units:  # ezc3d then assumes metres; check against the plate's size
            span = float(np.nanmax(np.abs(corners_file - corners_file.mean(axis=0)))) * 2 \
                if np.all(np.isfinite(corners_file)) else 0.0
            guess = _guess_length_unit(span)
            if guess != "m":
                notes.append(f"'{name}': POINT:UNITS is missing, ezc3d assumes m for plate {pname}, but its "
                             f"corners span {span:.0f} units; plate positions and moments are read as mm")
            pos_unit = guess
            meta["position_unit_guessed"] = guess
        pfac = _length_factor(pos_unit)
        if pfac is None:
            pfac = 1e-3
            notes.append(f"'{name}': plate position unit {pos_unit!r} unknown; read as mm")
        ffac = {"N": 1.0, "kN": 1e3, "lbf": 4.4482216152605}.get(pr["unit_force"].strip(), None)
        # ezc3d says "N" whatever the force channels' ANALOG:UNITS are and does not convert (the first three
        # channels are forces in every plate type): a plate written in kN or lbf is scaled by their unit
        fch = [int(c) for c in channel_idx[:3, i]] if channel_rows >= 3 and i < channel_idx.shape[1] else []
        fun = {aunits_written[c - 1].strip() for c in fch if 0 < c <= n_analogs}
        if ffac == 1.0 and len(fun) == 1 and _analog_unit(next(iter(fun)))[::2] == ("N", "si"):
            ffac = _analog_unit(next(iter(fun)))[1]
        if ffac is None:
            ffac = 1.0
            notes.append(f"'{name}': FORCE_PLATFORM:UNITS {pr['unit_force']!r} unknown; read as N")
        meta["units_as_used_by_ezc3d"] = {"force": pr["unit_force"], "position": pr["unit_position"]}
        corners = corners_file * pfac
        origin_used = np.asarray(pr["origin"], dtype=float) * pfac
        meta["origin_used_m"] = origin_used.tolist()
        if "origin_as_written" in meta:
            meta["origin_as_written_m"] = (np.asarray(meta["origin_as_written"]) * pfac).tolist()
        flipped = ptype in (2, 3, 4) and i < origins_written.shape[1] and origins_written[2, i] > 0
        meta["origin_sign_corrected"] = bool(flipped)
        if flipped:
            notes.append(
                f"'{name}': FORCE_PLATFORM:ORIGIN of {pname} is "
                f"{np.round(origins_written[:, i], 3).tolist()} {pos_unit} with z > 0 (transducer above the "
                f"surface); the C3D convention has z < 0, so it is read negated, as ezc3d does: "
                f"{np.round(origin_used / pfac, 3).tolist()} {pos_unit}")
        problem = _corner_problem(corners)
        meta["corners_as_written"] = corners_file.tolist()
        if problem is not None:
            meta["corners_valid"] = False
            notes.append(f"'{name}': FORCE_PLATFORM:CORNERS of {pname} are not a plate outline ({problem}); "
                         f"its lab-frame force, COP and free moment are unknown and set to NaN")
            plates.append(_nan_plate(pname, plate_time_i, ptype, threshold))
            signs.append(None)
            continue
        meta["corners_valid"] = True
        frame = _plate_frame(corners)
        up = -frame[:, 2]
        meta["up_axis"] = _axis_name(up)
        meta["up_vector"] = up.tolist()
        force_lab = force_raw * ffac
        cop = np.asarray(pr["cop"], dtype=float).T * pfac
        tz = np.asarray(pr["tz"], dtype=float).T * (ffac * pfac)
        plates.append(ForcePlate(name=pname, time=plate_time_i, force=force_lab, cop=cop, free_moment=tz,
                                 plate_type=ptype, corners=corners, threshold_N=threshold))
        vertical = force_lab @ up
        loaded = np.isfinite(vertical) & (np.abs(vertical) >= threshold)
        if convention == "reaction":
            signs.append(1.0)
        elif convention == "action":
            signs.append(-1.0)
        elif loaded.any():
            signs.append(1.0 if np.median(vertical[loaded]) > 0 else -1.0)
        else:
            signs.append(None)
    zero = [int(z) for z in P.numbers("FORCE_PLATFORM", "ZERO").ravel(order="F")[:2]]
    zero_range = None
    if len(zero) == 2 and (zero[0] or zero[1]):
        lo, hi = max(zero[0], 1), zero[1]  # "0,10" means 1-10 (c3d.org); numbered from the first stored frame
        if 1 <= lo <= hi <= n_frames:
            zero_range = (lo, hi)
    decided = [s for s in signs if s is not None]
    fallback = 1.0 if not decided or sum(decided) >= 0 else -1.0
    final_plates: list[ForcePlate] = []
    for i, plate in enumerate(plates):
        meta = plate_meta[i]
        if plate.corners is None:  # NaN plate
            final_plates.append(plate)
            continue
        s = signs[i]
        if s is None:
            s = fallback
            meta["stored_force"] = ("reaction" if s > 0 else "action") + " (assumed: plate never loaded)"
        else:
            meta["stored_force"] = "reaction" if s > 0 else "action"
            if convention != "auto":
                meta["stored_force"] += " (as told by plate_force_convention)"
        force = s * plate.force
        up = np.asarray(meta["up_vector"])
        cop_raw, free_raw = plate.cop, s * plate.free_moment
        if zero_range is not None:  # the declared unloaded frames' mean wrench is the plate's offset
            lo, hi = zero_range
            seg = slice((lo - 1) * max(per_frame, 1), hi * max(per_frame, 1))
            meta["baseline_vertical_N"] = float(np.median(force[seg] @ up)) if np.isfinite(force[seg]).all() \
                else None
            force, cop_raw, free_raw, removed = _remove_zero_baseline(force, cop_raw, free_raw, plate.corners, up,
                                                                      seg)
            meta["zero_baseline"] = removed or "not removed: non-finite samples in the FORCE_PLATFORM:ZERO frames"
        vertical = force @ up
        unloaded = ~(np.abs(vertical) >= threshold)
        cop = cop_raw.copy()
        cop[unloaded] = np.nan
        free = free_raw.copy()
        free[unloaded] = 0.0
        final_plates.append(ForcePlate(name=plate.name, time=plate.time, force=force, cop=cop,
                                       free_moment=free, plate_type=plate.plate_type, corners=plate.corners,
                                       threshold_N=threshold))
        if zero_range is not None and not isinstance(meta.get("zero_baseline"), dict):
            lo, hi = zero_range
            seg = vertical[(lo - 1) * max(per_frame, 1):hi * max(per_frame, 1)]
            if seg.size and np.all(np.isfinite(seg)):
                baseline = float(np.median(seg))
                meta["baseline_vertical_N"] = baseline
                if threshold > 0 and abs(baseline) >= 0.5 * threshold:
                    notes.append(
                        f"'{name}': {plate.name} reads {baseline:.1f} N vertical during FORCE_PLATFORM:ZERO "
                        f"frames {lo}-{hi}, which the file declares unloaded: a baseline offset that is not "
                        f"removed (ezc3d does not apply ZERO), so the unloaded plate can exceed "
                        f"plate_threshold_N = {threshold:g} N and give noise COPs; a threshold of "
                        f"{abs(baseline) + threshold:.0f} N avoids them")
        if convention == "auto" and signs[i] is not None and np.any(vertical[~unloaded] < 0):
            frac = float(np.mean(vertical[~unloaded] < 0))
            if frac > 0.05:
                notes.append(f"'{name}': {pname} has {100 * frac:.0f} % of its loaded samples pulling the "
                             f"body down; check the plate's sign convention")

    # --- sensor channels (docs/FORMATS.md §Sensor channels)
    found: dict[str, str] = {}
    missing_mapped: list[str] = []
    lower = {k.strip().lower(): k for k in analog_data}
    for canonical in SENSOR_CHANNELS:
        wanted = channel_map.get(canonical, canonical)
        key = wanted if wanted in analog_data else lower.get(wanted.strip().lower())
        if key is None:
            if canonical in channel_map:
                missing_mapped.append(f"{canonical} -> '{wanted}'")
            continue
        found[canonical] = key
    if missing_mapped:
        notes.append(f"'{name}': mapped sensor channels not found among its analogs: "
                     + ", ".join(missing_mapped))
    for canonical, key in found.items():
        if key != canonical:
            if canonical in analog_data and canonical not in found.values():
                notes.append(f"'{name}': analog '{canonical}' is replaced by '{key}' (channel_map)")
            analog_data[canonical] = analog_data.pop(key)
            analog_units[canonical] = analog_units.pop(key)
        if analog_units[canonical] != SENSOR_CHANNELS[canonical]:
            notes.append(f"'{name}': sensor channel {canonical} ('{key}') is in {analog_units[canonical]!r}; "
                         f"docs/FORMATS.md §Sensor channels expects {SENSOR_CHANNELS[canonical]}; kept as is")

    # --- events
    events: list[Event] = []
    events_from = None
    used = int(P.number("EVENT", "USED", 0) or 0)
    if used > 0:
        times = P.numbers("EVENT", "TIMES")
        if times.ndim == 2 and times.shape[0] == 2:
            secs = 60.0 * times[0] + times[1]
        elif times.ndim == 1 and times.size == 2 * used:
            secs = 60.0 * times[0::2] + times[1::2]
        else:
            secs = times.ravel(order="F")
        elabels = P.strings("EVENT", "LABELS")
        contexts = P.strings("EVENT", "CONTEXTS")
        n_ev = min(used, secs.size)
        if n_ev < used:
            notes.append(f"'{name}': EVENT:USED is {used} but EVENT:TIMES holds {secs.size}")
        for k in range(n_ev):
            if not math.isfinite(secs[k]):
                continue
            events.append(Event(label=elabels[k] if k < len(elabels) else "",
                                context=contexts[k] if k < len(contexts) else "", time=float(secs[k])))
        events_from = "EVENT"
    elif raw["header_events"]:
        for lab, t in raw["header_events"]:
            if (lab.strip() or t) and math.isfinite(t):
                events.append(Event(label=lab.strip(), context="", time=float(t)))
        events_from = "header" if events else None
    events.sort(key=lambda ev: ev.time)

    # --- metadata
    manufacturer = {k.lower(): (" ".join(P.strings("MANUFACTURER", k)) if P.strings("MANUFACTURER", k)
                                else P.numbers("MANUFACTURER", k).ravel().tolist())
                    for k in P.group("MANUFACTURER")}
    rot = raw["rotations_shape"]
    plate_channel_labels = {lab for m in plate_meta for lab in m.get("channels", [])}
    metadata: dict[str, Any] = {
        "file": src,
        "format": "C3D",
        "ezc3d_version": raw["ezc3d_version"],
        "processor": layout.processor_name,
        "data_format": "float" if layout.float_data else "integer",
        "point_rate_Hz": point_rate,
        "analog_rate_Hz": analog_rate if n_analogs else None,
        "analog_samples_per_frame": per_frame,
        "first_frame": layout.first_frame,
        "last_frame": layout.last_frame,
        "frames_promised": layout.frames_promised,
        "frames_read": n_frames,
        "first_frame_read": raw["first_frame"] + 1,
        "last_frame_read": raw["first_frame"] + n_frames,
        "point_units": units_written if len(units_written) != 1 else units_written[0],
        "point_units_status": unit_status,
        "n_points": n_points,
        "n_analogs": n_analogs,
        "point_labels_as_written": point_labels_written,
        "point_label_renames": {point_labels_written[i]: new for i, new in renamed.items()},
        "analog_labels_as_written": analog_labels_written,
        "analog_units_as_written": dict(zip(alabels, aunits_written)),
        "analog_units_not_si": kept,
        "analog_units_unknown": unknown,
        "analogs_not_on_plates": [lab for lab in alabels if lab not in plate_channel_labels],
        "n_plates": len(final_plates),
        "plate_types": [p.plate_type for p in final_plates],
        "plate_origins_m": [m.get("origin_used_m") for m in plate_meta],
        "plates": plate_meta,
        "axis_hints": {
            "X_SCREEN": (P.strings("POINT", "X_SCREEN") or [None])[0],
            "Y_SCREEN": (P.strings("POINT", "Y_SCREEN") or [None])[0],
            "plate_up": sorted({m["up_axis"] for m in plate_meta if m.get("up_axis")}) or None,
        },
        "manufacturer": manufacturer,
        "events_from": events_from,
        "sensor_channels": found,
        "rotations": {"count": rot[2], "frames": rot[3]} if len(rot) == 4 and rot[2] else None,
        "groups": sorted(P._g),
        "warnings": notes,
    }
    if P.has("FPLOC"):
        metadata["notes"] = ["FPLOC group present (undocumented Vicon plate-location fix-up); not applied"]
    return Trial(source=src, time=time, markers=markers, analog_time=analog_time, analogs=analog_data,
                 analog_units=analog_units, force_plates=tuple(final_plates), events=tuple(events),
                 metadata=metadata)


# ----------------------------------------------------------------------------------------------------------
# Public reader
# ----------------------------------------------------------------------------------------------------------


def read_c3d(
    path: str | os.PathLike,
    *,
    channel_map: Mapping[str, str] | str | os.PathLike | None = None,
    plate_threshold_N: float = 20.0,
    timeout_s: float | None = None,
    isolate: bool = True,
    plate_force_convention: Literal["auto", "reaction", "action"] = "auto",
    allow_truncated: bool = False,
) -> Trial:
    """Read a C3D file into a :class:`~mocap_id.io.trial.Trial` (lab axes, SI units).

    Parameters
    ----------
    path : str or path-like
        The C3D file.
    channel_map : mapping, TOML path or None
        docs/FORMATS.md §Sensor channels as ``{canonical: label in the file}``, e.g.
        ``{"SOCKET_FX": "LoadCell.Fx"}``; channels not mapped are looked for under their canonical names
        (case-insensitive). Found channels appear in ``analogs`` under the canonical name;
        ``metadata["sensor_channels"]`` says which.
    plate_threshold_N : float
        N. Below this vertical load the COP is NaN and the free moment 0 (the force is kept as measured).
    timeout_s : float or None
        s. Longest time ezc3d may take; default 20 s + 2 s per MB of file.
    isolate : bool
        True (default): ezc3d runs in the persistent worker process, so a segfault or hang cannot take the
        caller down. False: in-process, a little faster, for trusted files only.
    plate_force_convention : {"auto", "reaction", "action"}
        What the file's plate channels hold. "auto" decides per plate so that the loaded samples push the body
        up (the ground cannot pull); "reaction" takes the channels as the force on the body, "action" as the
        force on the plate.
    allow_truncated : bool
        False (default): a file holding fewer frames than its header promises is refused. True: the frames
        that are there are returned, with a warning (``metadata["frames_promised"]`` vs ``["frames_read"]``).

    Returns
    -------
    Trial
        ``time`` (n,) s from frame 1 of the capture (``(first_frame - 1) / rate``, the time base of
        ``EVENT:TIMES``); ``markers`` (n, 3) m, NaN where the residual is negative, the sample is all zero or
        non-finite; ``analogs`` (m,) scaled by ezc3d (``(raw - OFFSET) * SCALE * GEN_SCALE``) and converted
        to SI where the unit is known (N, N.m, m, rad, rad/s, m/s^2; mV and unknown units kept as written);
        ``force_plates`` with the force on the body by the ground, COP and free moment in the lab frame;
        ``events`` from ``EVENT`` or, failing that, the header; ``metadata`` with what the file said.

    Raises
    ------
    MissingFileError
        The file does not exist.
    InputFileError
        Not a C3D file, empty, truncated, refused by ezc3d, or ezc3d crashed or timed out on it.
    ValidationError
        A bad argument (threshold, timeout, channel map).

    Warns
    -----
    C3DWarning
        Recoverable problems: renamed duplicate labels, corrected plate origins, guessed units, plates that
        could not be used (their arrays are NaN), sensor channels in unexpected units. They are also listed in
        ``metadata["warnings"]``.
    """
    p = Path(path)
    if not (isinstance(plate_threshold_N, (int, float)) and plate_threshold_N >= 0
            and math.isfinite(plate_threshold_N)):
        raise ValidationError(f"plate_threshold_N must be a finite number >= 0 N, got {plate_threshold_N!r}")
    if timeout_s is not None and not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
        raise ValidationError(f"timeout_s must be > 0 s or None, got {timeout_s!r}")
    if plate_force_convention not in ("auto", "reaction", "action"):
        raise ValidationError(f"plate_force_convention must be 'auto', 'reaction' or 'action', got "
                              f"{plate_force_convention!r}")
    cmap = load_channel_map(channel_map)
    layout = _prepass(p, allow_truncated)
    if isolate:
        try:
            limit = float(timeout_s or _default_timeout(layout.size))
            kind, payload = _worker._WORKER.request(str(p.resolve()), limit)
        except _WorkerFailure as exc:
            raise InputFileError(str(exc)) from None
        if kind != "ok":
            etype, msg = payload
            raise InputFileError(f"ezc3d could not read '{p}': {etype}: {ezc3d_message(msg)}")
        raw = payload
    else:
        try:
            raw = _ezc3d_extract(str(p))
        except Exception as exc:
            raise InputFileError(f"ezc3d could not read '{p}': {type(exc).__name__}: {ezc3d_message(exc)}") from exc
    notes: list[str] = []
    try:
        trial = _build_trial(p, layout, raw, cmap, float(plate_threshold_N), plate_force_convention, notes,
                             allow_truncated)
    except MocapIdError:
        raise
    except Exception as exc:  # malformed content that ezc3d accepted: still the file's problem
        raise InputFileError(f"'{p}' was read by ezc3d but its content could not be interpreted: "
                             f"{type(exc).__name__}: {ezc3d_message(exc)}") from exc
    for note in notes:
        warnings.warn(note, C3DWarning, stacklevel=2)
    return trial


def require_markers(trial: Trial, names: Sequence[str] | None = None) -> Mapping[str, np.ndarray]:
    """Return the trial's markers, or raise if kinematics cannot be computed from it.

    Parameters
    ----------
    trial : Trial
    names : sequence of str, optional
        Markers that must be present with at least one valid sample.

    Raises
    ------
    MissingFieldError
        The trial has no marker data (e.g. a rotations-only or forces-only C3D), or a named marker is absent
        or entirely NaN.
    """
    if not trial.markers:
        extra = ""
        rot = trial.metadata.get("rotations") if trial.metadata else None
        if rot:
            extra = f"; it holds {rot['count']} rotation (segment pose) channels, which mocap_id does not use"
        raise MissingFieldError(
            f"'{trial.source}' has no marker (point) data (POINT:USED is 0){extra}: kinematics need markers")
    if names:
        absent = [n for n in names if n not in trial.markers]
        empty = [n for n in names if n in trial.markers and not np.isfinite(trial.markers[n]).any()]
        if absent or empty:
            parts = []
            if absent:
                parts.append("missing: " + cut(absent, 12))
            if empty:
                parts.append("no valid sample: " + cut(empty, 12))
            raise MissingFieldError(f"markers needed for kinematics are unavailable in '{trial.source}' "
                                    f"({'; '.join(parts)}); it has {len(trial.markers)} markers: {cut(trial.markers, 12)}")
    return trial.markers


def require_channels(trial: Trial, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Return the named analog channels (e.g. docs/FORMATS.md §Sensor channels ``SOCKET_FX``), or raise
    ``MissingFieldError``."""
    absent = [n for n in names if n not in trial.analogs]
    if absent:
        raise MissingFieldError(
            f"analog channels {cut(absent, 12)} not found in '{trial.source}' (map them with channel_map); "
            f"its {len(trial.analogs)} channels are {cut(trial.analogs, 12)}")
    return {n: trial.analogs[n] for n in names}


_EZC3D_ADVICE = re.compile(r"\s*If you want to ignore this error, set ignoreBadFormatting to true\.?", re.IGNORECASE)


def ezc3d_message(exc: object, limit: int = 300) -> str:
    """An ezc3d error for a user's message: its advice to set ezc3d's ``ignoreBadFormatting`` removed (no CLI
    option sets it: a file ezc3d calls non-standard is refused), control characters escaped, cut to ``limit``.

    Parameters
    ----------
    exc : object
        The exception (or its text).
    limit : int
        Longest text kept, characters.

    Returns
    -------
    str
    """
    text = _EZC3D_ADVICE.sub("", str(exc)).strip()
    text = "".join(ch if 32 <= ord(ch) < 127 or ch.isprintable() else ascii(ch)[1:-1] for ch in text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"
