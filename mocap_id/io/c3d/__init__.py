"""Read and write C3D files with ezc3d, guarded so that a hostile file cannot crash or freeze the caller.

Reading happens in three steps:

1. **Pre-pass** (pure Python, about a millisecond): the 512-byte header and the parameter section are
   checked against the C3D layout (key byte 0x50, parameter block, processor type 84/85/86, data start,
   every parameter record inside its own bounds, ANALOG:RATE/SCALE/OFFSET present when there are analogs)
   and the file size is compared with the frames the header promises. A renamed text file, an empty or a
   truncated file is refused here with an :class:`~mocap_id.errors.InputFileError` that says what is wrong
   ("the header promises frames 1-487 ... but the file holds 240"); ezc3d 1.7 would silently read the 240.
2. **ezc3d** runs in a persistent worker process: a fresh interpreter started once with ``subprocess`` and
   reused (no ``fork`` of a parent that may hold pinocchio and BLAS threads; no ``multiprocessing`` spawn,
   which re-imports the caller's ``__main__``). Each request has a timeout; a segfault or a hang of ezc3d
   becomes an ``InputFileError`` ("ezc3d crashed (signal 11, SIGSEGV) reading ...") and the next call starts
   a new worker. ``isolate=False`` reads in-process, for trusted files.
3. **Conversion** to :class:`~mocap_id.io.trial.Trial` in the caller: SI units, NaN for invalid marker
   samples, force on the body by the ground, COP NaN below a load threshold, events, SPEC §10 sensor
   channels, and metadata recording what the file said.

Force-platform conventions (checked against ezc3d's ``src/modules/ForcePlatforms.cpp``, c3d.org's
FORCE_PLATFORM:ORIGIN page and the files in ``../shared/data``):

* The plate frame comes from ``FORCE_PLATFORM:CORNERS``: x = c1 - c2, y = c1 - c4, z = x × y. With the C3D
  corner numbering this z axis points *down into the plate*; every plate in the shared files agrees.
* ezc3d moves the channel moments to the centre of the plate surface with ``M_c = M_o + F × ORIGIN``, so
  ``ORIGIN`` is the vector from the transducer origin to the centre of the working surface, in plate axes.
  The transducer lies below the surface and z points down, so its z is negative (c3d.org: "the sign entered
  in ORIGIN(3) will be negative"). When z > 0, ezc3d silently negates the whole vector (types 1-4). This
  reader reports that case (:class:`C3DWarning`, ``metadata["plates"][i]["origin_sign_corrected"]``) and
  keeps ezc3d's correction. ``Sample02_pc_real.c3d`` (Vicon-style), ``Qualisys.c3d`` and ``BTS.c3d`` do it.
* ezc3d returns the force *as stored in the channels*, rotated to the lab. Manufacturers differ: the
  AMTI-style type 2/4 files here store the reaction (vertical component up when loaded), the Kistler type-3
  file the action (down). ``plate_force_convention="auto"`` decides per plate from the data, since the
  ground can only push: the sign makes the loaded samples point along the plate's upward normal (-z).
  The decision is recorded per plate.
"""

from __future__ import annotations

import math
import os
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mocap_id.errors import (
    InputFileError,
    MissingFieldError,
    MissingFileError,
    MocapIdError,
    ValidationError,
)
from mocap_id.io.atomic import atomic_write
from mocap_id.io.c3d import worker as _worker
from mocap_id.io.c3d.prepass import _Layout, _prepass
from mocap_id.io.c3d.worker import (
    _default_timeout,
    _ezc3d_add_points,
    _ezc3d_extract,
    _WorkerFailure,
    shutdown_reader,
    warm_up_reader,
)
from mocap_id.io.trial import Event, ForcePlate, Trial

__all__ = [
    "SENSOR_CHANNELS",
    "C3DWarning",
    "load_channel_map",
    "read_c3d",
    "require_channels",
    "require_markers",
    "shutdown_reader",
    "warm_up_reader",
    "write_c3d",
    "write_c3d_with_points",
]


class C3DWarning(UserWarning):
    """A recoverable problem in a C3D file (duplicate labels, corrected plate origin, guessed unit, ...)."""


#: SPEC §10 sensor channels and the SI unit each is expected in once read.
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
# Units
# ----------------------------------------------------------------------------------------------------------

_LENGTH = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "dm": 0.1, "in": 0.0254, "inch": 0.0254,
           "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
           "millimeter": 1e-3, "millimeters": 1e-3, "millimetre": 1e-3, "millimetres": 1e-3}

# written unit -> (SI unit, factor); keys are compared after stripping blanks, case matters where it must
_ANALOG_UNITS: dict[str, tuple[str, float]] = {
    **{k: ("N", 1.0) for k in ("N", "n", "nt", "Nt", "NT", "newton", "Newton", "newtons", "Newtons")},
    "kN": ("N", 1e3),
    "lbf": ("N", 4.4482216152605),
    **{k: ("N.m", 1.0) for k in ("Nm", "N.m", "N*m", "N·m", "N-m", "Nxm", "ntm", "NM")},
    **{k: ("N.m", 1e-3) for k in ("Nmm", "N.mm", "N*mm", "N·mm", "N-mm", "ntmm", "NMM", "Nxmm")},
    "kNm": ("N.m", 1e3),
    **{k: ("m", v) for k, v in _LENGTH.items()},
    **{k: ("rad", math.pi / 180.0) for k in ("deg", "degree", "degrees", "°", "Deg")},
    "rad": ("rad", 1.0),
    **{k: ("rad/s", math.pi / 180.0) for k in ("deg/s", "°/s", "dps", "deg.s-1")},
    **{k: ("rad/s", 1.0) for k in ("rad/s", "rad.s-1")},
    **{k: ("m/s^2", 1.0) for k in ("m/s^2", "m/s2", "m/s²", "m.s-2", "m/s/s")},
    "g": ("m/s^2", 9.80665),
    "V": ("V", 1.0),
    "v": ("V", 1.0),
}
# Units kept as written (not converted) although a conversion is obvious: the brief keeps mV as recorded.
_KEPT_UNITS = {"mV", "uV", "µV", "microV"}


def _analog_unit(written: str) -> tuple[str, float, str]:
    """Map a written analog unit to ``(unit in the Trial, factor, status)``; status is si|kept|unknown."""
    key = written.strip()
    if key in _ANALOG_UNITS:
        si, factor = _ANALOG_UNITS[key]
        return si, factor, "si"
    if key in _KEPT_UNITS:
        return key, 1.0, "kept"
    return key, 1.0, "unknown"


def _length_factor(unit: str) -> float | None:
    return _LENGTH.get(unit.strip().lower()) if unit.strip() else None


def _guess_length_unit(span: float) -> str:
    """Guess mm or m from the extent of a set of coordinates (lab or plate), in file units.

    A gait lab or force plate spans 0.2-20 m; in mm that is 200-20000. Anything above 20 units is mm.
    """
    return "mm" if span > 20.0 else "m"


# ----------------------------------------------------------------------------------------------------------
# Sensor channel map
# ----------------------------------------------------------------------------------------------------------


def load_channel_map(channel_map: Mapping[str, str] | str | os.PathLike | None) -> dict[str, str]:
    """Validate a SPEC §10 channel map: ``{canonical name: label in the file}``.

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
        A key is not a SPEC §10 channel or a value is not a non-empty string.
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
                f"unknown sensor channel '{key}' in {source}; SPEC §10 channels are "
                f"{', '.join(SENSOR_CHANNELS)}")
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
                     f"(allow_truncated=True)")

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
        vertical = force @ up
        unloaded = ~(np.abs(vertical) >= threshold)
        cop = plate.cop.copy()
        cop[unloaded] = np.nan
        free = s * plate.free_moment
        free[unloaded] = 0.0
        final_plates.append(ForcePlate(name=plate.name, time=plate.time, force=force, cop=cop,
                                       free_moment=free, plate_type=plate.plate_type, corners=plate.corners,
                                       threshold_N=threshold))
        if zero_range is not None:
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

    # --- sensor channels (SPEC §10)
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
                         f"SPEC §10 expects {SENSOR_CHANNELS[canonical]}; kept as is")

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
        SPEC §10 sensor channels as ``{canonical: label in the file}``, e.g. ``{"SOCKET_FX": "LoadCell.Fx"}``;
        channels not mapped are looked for under their canonical names (case-insensitive). Found channels
        appear in ``analogs`` under the canonical name; ``metadata["sensor_channels"]`` says which.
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
            raise InputFileError(f"ezc3d could not read '{p}': {etype}: {msg}")
        raw = payload
    else:
        try:
            raw = _ezc3d_extract(str(p))
        except Exception as exc:
            raise InputFileError(f"ezc3d could not read '{p}': {type(exc).__name__}: {exc}") from exc
    notes: list[str] = []
    try:
        trial = _build_trial(p, layout, raw, cmap, float(plate_threshold_N), plate_force_convention, notes,
                             allow_truncated)
    except MocapIdError:
        raise
    except Exception as exc:  # malformed content that ezc3d accepted: still the file's problem
        raise InputFileError(f"'{p}' was read by ezc3d but its content could not be interpreted: "
                             f"{type(exc).__name__}: {exc}") from exc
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
                parts.append("missing: " + ", ".join(absent))
            if empty:
                parts.append("no valid sample: " + ", ".join(empty))
            raise MissingFieldError(f"markers needed for kinematics are unavailable in '{trial.source}' "
                                    f"({'; '.join(parts)}); it has {', '.join(list(trial.markers)[:40])}")
    return trial.markers


def require_channels(trial: Trial, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Return the named analog channels (e.g. SPEC §10 ``SOCKET_FX``), or raise ``MissingFieldError``."""
    absent = [n for n in names if n not in trial.analogs]
    if absent:
        raise MissingFieldError(
            f"analog channels {', '.join(absent)} not found in '{trial.source}' (map them with channel_map); "
            f"its channels are {', '.join(list(trial.analogs)[:60]) or 'none'}")
    return {n: trial.analogs[n] for n in names}


# ----------------------------------------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------------------------------------


def _set_int_parameter(c: Any, group: str, name: str, values: Sequence[int] | np.ndarray) -> None:
    """Store an INT parameter (C3D type 2) in an ``ezc3d.c3d`` object.

    ``c.add_parameter`` turns Python ints into floats, which readers refuse for FORCE_PLATFORM:USED, TYPE, ...
    (see reference/ezc3d-notes.md). This goes through ezc3d's low-level Parameter (``ezc3d.ezc3d``) and the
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
