"""Marker maps from TOML: which markers define the model's landmarks
(:class:`mocap_id.kinematics.markers.MarkerMap`).

Shipped maps (``mocap_id/io/specs/markers_<name>.toml``): ``plugin_gait`` (Plug-in-Gait-style labels; hip
joint centres by the Harrington et al. 2007 regression in the sagittal plane), ``plugin_gait_prosthesis``,
``cast_landmarks``, ``opensim_walk`` and ``opensim_run`` (cluster landmarks located on a static trial, planar global
IK), ``leg2d`` (the six sagittal markers of csu-hmc's ``rawdata.txt``) and ``leg2d_hkat``.
``load_marker_map("plugin_gait")`` or ``load_marker_map("my_lab.toml")``; :func:`choose_marker_map` picks the
shipped map whose labels a trial has. docs/FORMATS.md §Marker map documents the whole schema, including
``[clusters]``, cluster landmarks (``{ cluster = "shank_r", static = ["RLFC", "RMFC"] }``), ``[roles]`` and
``[kinematics]``.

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

from mocap_id._lists import cut
from mocap_id._validate import reject_unknown
from mocap_id.errors import MissingFileError, ValidationError
from mocap_id.io.toml import read_toml
from mocap_id.kinematics.markers import ClusterLandmark, LandmarkDef, MarkerMap, Point, ScaledOffset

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


def _cluster_landmark(v: Mapping[str, Any], where: str, clusters: Mapping[str, tuple[str, ...]]) -> ClusterLandmark:
    reject_unknown(v, {"cluster", "static", "method", "child", "to_floor", "note"}, where)

    def cluster(key: str) -> tuple[str, tuple[str, ...]]:
        name = v.get(key)
        if name not in clusters:
            raise ValidationError(f"{where}: '{key}' must name a cluster of [clusters] "
                                  f"({', '.join(clusters) or 'none defined'}), got {name!r}")
        return name, clusters[name]

    name, members = cluster("cluster")
    method = v.get("method", "static")
    child, child_markers = cluster("child") if method == "score" else ("", ())
    static = None
    if "static" in v:
        static = _landmark(v["static"], f"{where} static", {})
        if isinstance(static, ClusterLandmark):
            raise ValidationError(f"{where}: 'static' is a point on the static trial, not another cluster point")
    to_floor = v.get("to_floor", False)
    if not isinstance(to_floor, bool):
        raise ValidationError(f"{where}: 'to_floor' must be true or false, got {to_floor!r}")
    note = v.get("note", "")
    if not isinstance(note, str):
        raise ValidationError(f"{where}: 'note' must be a string")
    try:
        return ClusterLandmark(cluster=name, markers=members, static=static, method=str(method), child=child,
                               child_markers=child_markers, to_floor=to_floor, note=note)
    except ValidationError as exc:
        raise ValidationError(f"{where}: {exc}") from None


def _landmark(v: Any, where: str, clusters: Mapping[str, tuple[str, ...]]) -> LandmarkDef | ClusterLandmark:
    if isinstance(v, Mapping) and "cluster" in v:
        return _cluster_landmark(v, where, clusters)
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


def _names(v: Any, where: str) -> tuple[str, ...]:
    if not isinstance(v, list) or not v or not all(isinstance(m, str) and m for m in v):
        raise ValidationError(f"{where} must be a non-empty list of marker names, got {v!r}")
    return tuple(v)


def _kinematics(v: Any, source: str) -> tuple[str, dict[str, float], str]:
    if not isinstance(v, Mapping):
        raise ValidationError(f"{source}: [kinematics] must be a table (method, weights)")
    reject_unknown(v, {"method", "weights", "place"}, f"{source} [kinematics]")
    w = v.get("weights", {})
    if not isinstance(w, Mapping):
        raise ValidationError(f"{source} [kinematics]: 'weights' must be a table of marker = weight")
    for k, x in w.items():
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not x >= 0:
            raise ValidationError(f"{source} [kinematics] weights: '{k}' must be a number >= 0, got {x!r}")
    return str(v.get("method", "segment_angles")), {k: float(x) for k, x in w.items()}, str(v.get("place", "trial"))


def marker_map_from_mapping(d: Mapping[str, Any], source: str = "mapping") -> MarkerMap:
    """Validate a parsed TOML table into a :class:`MarkerMap` (schema in the module docstring)."""
    reject_unknown(d, {"name", "description", "references", "foot_offset_rad", "landmarks", "clusters", "roles",
                       "kinematics"}, source)
    for key in ("clusters", "roles"):
        if not isinstance(d.get(key, {}), Mapping):
            raise ValidationError(f"{source}: [{key}] must be a table of name = [marker, ...]")
    clusters = {k: _names(v, f"{source} [clusters] {k}") for k, v in d.get("clusters", {}).items()}
    roles = {k: _names(v, f"{source} [roles] {k}") for k, v in d.get("roles", {}).items()}
    method, weights, place = _kinematics(d.get("kinematics", {}), source)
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
    defs = {k: _landmark(v, f"{source} [landmarks] {k}", clusters) for k, v in lms.items()}
    # MarkerMap validates landmark names and foot offsets; its messages name the source.
    return MarkerMap(
        name=str(d.get("name", Path(source).stem)),
        landmarks=defs,
        foot_offset={k: float(v) for k, v in fo.items()},
        description=str(d.get("description", "")),
        references=tuple(refs),
        source=source,
        clusters=clusters,
        roles=roles,
        kinematics=method,
        ik_weights=weights,
        ik_placement=place,
    )


def choose_marker_map(
    labels: "list[str] | tuple[str, ...] | Mapping[str, Any]", needed: "list[str] | tuple[str, ...]",
    *, default: str = "plugin_gait",
) -> tuple[MarkerMap, dict[str, Any]]:
    """The shipped marker map whose labels a trial has: every shipped map that defines the ``needed`` landmarks is
    tried; those whose required markers are all present match, and the one using the most markers (the most
    specific) wins. With no match, ``default`` is returned (its own error then names what is missing).

    Parameters
    ----------
    labels : sequence of str or Mapping
        The trial's marker labels (a ``Trial.markers`` mapping will do).
    needed : sequence of str
        Landmarks the model needs (:data:`mocap_id.kinematics.markers.LANDMARK_NAMES`).

    Returns
    -------
    (MarkerMap, dict)
        The map, and why: ``{"map", "why", "tried": {name: "lacks ..."}}``.
    """
    from mocap_id.errors import MissingFieldError
    from mocap_id.kinematics.markers import _find, _lookup, _resolve

    present = {k: None for k in labels}
    tried: dict[str, str] = {}
    matches: list[tuple[int, str, MarkerMap, list[str]]] = []
    for name in shipped_marker_maps():
        m = load_marker_map(name)
        if any(n not in m.landmarks for n in needed):
            tried[name] = "does not define the landmarks the model needs"
            continue
        try:
            chosen = _resolve(m, list(needed), present, "")
        except MissingFieldError:
            table_missing = _lacking(m, needed, present)
            tried[name] = f"lacks {len(table_missing)} label(s): {cut(table_missing)}"
            continue
        used = sorted({lab for labs in chosen.values() for lab in labs})
        if m.kinematics == "global_ik":  # the global IK fits every cluster's markers: they are required too
            table = _lookup(present)
            ik = [x for v in m.clusters.values() for x in v]
            absent = [x for x in ik if _find(x, present, table) is None]
            if absent:
                tried[name] = f"lacks {len(absent)} label(s): {cut(absent)}"
                continue
            used = sorted(set(used) | {_find(x, present, table) for x in ik})
        matches.append((len(used), name, m, used))
    if not matches:
        return load_marker_map(default), {"map": default, "why": "no shipped map matches the trial's labels; "
                                          f"'{default}' is the default", "tried": tried}
    matches.sort(key=lambda t: (-t[0], t[1]))
    count, name, m, used = matches[0]
    why = f"all {count} required labels present ({cut(used)})"
    if m.requires_static:
        why += "; its joint centres are located on a static trial"
    others = {n: "matches too, with fewer labels" for _, n, _, _ in matches[1:]}
    return m, {"map": name, "why": why, "tried": {**others, **tried}}


def _lacking(m: MarkerMap, needed: "list[str] | tuple[str, ...]", present: Mapping[str, Any]) -> list[str]:
    """The labels a map needs and the trial lacks: for each point none of whose alternatives is complete, the
    absent labels of its first alternative."""
    from mocap_id.kinematics.markers import _find, _lookup

    table = _lookup(present)
    out: list[str] = []
    for lm in needed:
        for p in m.landmarks[lm].points():
            if not any(all(_find(x, present, table) for x in alt) for alt in p.alternatives):
                out += [x for x in p.alternatives[0] if _find(x, present, table) is None]
    return list(dict.fromkeys(out))
