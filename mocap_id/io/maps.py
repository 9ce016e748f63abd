"""Marker maps from TOML: which markers define the model's landmarks
(:class:`mocap_id.kinematics.markers.MarkerMap`).

Shipped maps (``mocap_id/io/specs/markers_<name>.toml``): ``plugin_gait`` (Plug-in-Gait-style labels; hip
joint centres by the Harrington et al. 2007 regression in the sagittal plane) and ``leg2d`` (the six sagittal
markers of csu-hmc's ``rawdata.txt``). ``load_marker_map("plugin_gait")`` or
``load_marker_map("my_lab.toml")``.

Schema (lengths in m, angles in rad)::

    name = "my_lab"
    description = "..."
    references = ["Harrington ME et al. (2007) J Biomech 40:595-602, doi:10.1016/j.jbiomech.2006.02.003"]

    [foot_offset_rad]          # optional: heel -> toe marker line above the sole, per foot (l, r,
    r = 0.0                    # prosthesis_l, prosthesis_r)

    [landmarks]
    knee_r = "RKNE"                               # a marker
    shoulder = { any = [["RSHO", "LSHO"], "C7"] } # first alternative whose markers all exist; a list = mean

    [landmarks.hip_r]                             # a point plus an offset
    origin = ["RASI", "LASI"]
    frame = "axis"                                # "world" (x fwd, y up, z right) or "axis" (e1, e2, e3)
    axis = [{ any = [["RPSI", "LPSI"], "SACR"] }, ["RASI", "LASI"]]   # e1 from -> to, sagittal projection
    offset_m = [-0.0099, -0.0109, 0.0073]
    note = "where the numbers come from"
    [[landmarks.hip_r.scaled]]                    # + coefficients x median |to - from| over the trial
    from = "RASI"
    to = "LASI"
    coefficients = [0.0, -0.30, 0.33]
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from mocap_id._validate import reject_unknown
from mocap_id.errors import MissingFileError, ValidationError
from mocap_id.io.toml import read_toml
from mocap_id.kinematics.markers import LandmarkDef, MarkerMap, Point, ScaledOffset

__all__ = ["load_marker_map", "marker_map_from_mapping", "shipped_marker_maps"]

_PREFIX = "markers_"


def shipped_marker_maps() -> tuple[str, ...]:
    """Names of the maps packaged with mocap_id."""
    specs = resources.files("mocap_id.io") / "specs"
    return tuple(
        sorted(
            p.name[len(_PREFIX) : -5]
            for p in specs.iterdir()
            if p.name.startswith(_PREFIX) and p.name.endswith(".toml")
        )
    )


def load_marker_map(name_or_path: str | Path) -> MarkerMap:
    """Read a marker map: a shipped name (``"plugin_gait"``, ``"leg2d"``) or a TOML file path.

    Raises
    ------
    MissingFileError
        Neither a shipped map nor an existing file.
    InputFileError
        Not valid TOML.
    ValidationError, MissingFieldError
        A bad map (unknown landmark or key, malformed point or offset); the message names file and field.
    """
    text = str(name_or_path)
    p = Path(text)
    if p.suffix.lower() == ".toml" or p.exists() or "/" in text or "\\" in text:
        if not p.is_file():
            raise MissingFileError(
                f"marker map file '{p}' does not exist (shipped maps: {', '.join(shipped_marker_maps())})"
            )
        return marker_map_from_mapping(read_toml(p, "marker map"), source=str(p))
    shipped = shipped_marker_maps()
    if text not in shipped:
        raise MissingFileError(
            f"no shipped marker map '{text}' and no such file; shipped maps: "
            f"{', '.join(shipped)} (or give a path to a .toml file)"
        )
    res = resources.files("mocap_id.io") / "specs" / f"{_PREFIX}{text}.toml"
    with resources.as_file(res) as path:
        return marker_map_from_mapping(read_toml(path, "marker map"), source=f"mocap_id.io/specs/{res.name}")


def _point(v: Any, where: str) -> Point:
    if isinstance(v, Mapping):
        reject_unknown(v, {"any"}, where)
        alts = v.get("any")
        if not isinstance(alts, list) or not alts:
            raise ValidationError(
                f"{where}: 'any' must be a non-empty list of alternatives (a marker name or a "
                f"list of names), got {alts!r}"
            )
        try:
            return Point.any(*alts)
        except ValidationError as exc:
            raise ValidationError(f"{where}: {exc}") from None
    try:
        return Point.of(v)
    except ValidationError as exc:
        raise ValidationError(f"{where}: {exc}") from None


def _vec3(v: Any, where: str) -> tuple[float, float, float]:
    if (
        not isinstance(v, list)
        or len(v) != 3
        or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)
    ):
        raise ValidationError(f"{where} must be a list of 3 numbers, got {v!r}")
    return float(v[0]), float(v[1]), float(v[2])


def _landmark(v: Any, where: str) -> LandmarkDef:
    if not (isinstance(v, Mapping) and "origin" in v):
        return LandmarkDef(origin=_point(v, where))
    reject_unknown(v, {"origin", "frame", "axis", "offset_m", "scaled", "note"}, where)
    axis = None
    if "axis" in v:
        a = v["axis"]
        if not isinstance(a, list) or len(a) != 2:
            raise ValidationError(f"{where}: 'axis' must be [from, to] (two points), got {a!r}")
        axis = (_point(a[0], f"{where} axis[0]"), _point(a[1], f"{where} axis[1]"))
    scaled = []
    raw = v.get("scaled", [])
    if not isinstance(raw, list):
        raise ValidationError(f"{where}: 'scaled' must be an array of tables ([[...scaled]]), got {raw!r}")
    for i, s in enumerate(raw):
        w = f"{where} scaled[{i}]"
        if not isinstance(s, Mapping):
            raise ValidationError(f"{w} must be a table with from, to, coefficients")
        reject_unknown(s, {"from", "to", "coefficients"}, w)
        for key in ("from", "to", "coefficients"):
            if key not in s:
                raise ValidationError(f"{w}: required field '{key}' is missing")
        scaled.append(
            ScaledOffset(
                _point(s["from"], f"{w} from"),
                _point(s["to"], f"{w} to"),
                _vec3(s["coefficients"], f"{w} coefficients"),
            )
        )
    frame = v.get("frame", "axis" if axis is not None else "world")
    note = v.get("note", "")
    if not isinstance(note, str):
        raise ValidationError(f"{where}: 'note' must be a string")
    try:
        return LandmarkDef(
            origin=_point(v["origin"], f"{where} origin"),
            offset=_vec3(v.get("offset_m", [0.0, 0.0, 0.0]), f"{where} offset_m"),
            frame=frame,
            axis=axis,
            scaled=tuple(scaled),
            note=note,
        )
    except ValidationError as exc:
        raise ValidationError(f"{where}: {exc}") from None


def marker_map_from_mapping(d: Mapping[str, Any], source: str = "mapping") -> MarkerMap:
    """Validate a parsed TOML table into a :class:`MarkerMap` (schema in the module docstring)."""
    reject_unknown(d, {"name", "description", "references", "foot_offset_rad", "landmarks"}, source)
    lms = d.get("landmarks")
    if not isinstance(lms, Mapping) or not lms:
        raise ValidationError(f"{source}: [landmarks] must be a non-empty table of landmark definitions")
    refs = d.get("references", [])
    if not isinstance(refs, list) or not all(isinstance(r, str) for r in refs):
        raise ValidationError(f"{source}: 'references' must be a list of strings")
    fo = d.get("foot_offset_rad", {})
    if not isinstance(fo, Mapping):
        raise ValidationError(f"{source}: [foot_offset_rad] must be a table")
    for k, v in fo.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValidationError(f"{source} [foot_offset_rad]: '{k}' must be a number (rad), got {v!r}")
    defs = {k: _landmark(v, f"{source} [landmarks] {k}") for k, v in lms.items()}
    # MarkerMap validates landmark names and foot offsets; its messages name the source.
    return MarkerMap(
        name=str(d.get("name", Path(source).stem)),
        landmarks=defs,
        foot_offset={k: float(v) for k, v in fo.items()},
        description=str(d.get("description", "")),
        references=tuple(refs),
        source=source,
    )
