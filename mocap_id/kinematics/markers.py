"""Marker map: which markers define each landmark of the sagittal model, and the landmarks of a trial.

A :class:`MarkerMap` names, for each model landmark (:data:`LANDMARK_NAMES`: ``hip_r``, ``knee_r``,
``ankle_r``, ``heel_r``, ``toe_r``, ``shoulder``, the socket and prosthesis points ...), a
:class:`LandmarkDef`: a marker, the mean of several markers, or either of those plus an offset — in world
axes, or along a two-point axis of the body (e.g. the pelvis' PSIS → ASIS line), with terms proportional to a
measured distance (pelvis width, depth) for regression-based joint centres. Alternatives (``Point.any``) let
one map serve labs that use RPSI/LPSI or a single sacral marker.

:func:`landmarks` evaluates a map on a trial's markers: it finds the markers (exact label, else the label
without a ``Subject:`` prefix, case-insensitive), fills short gaps, refuses long and leading/trailing ones,
and returns each landmark as an ``(n, 3)`` array in world axes (x forward, y up, z right;
docs/NOTATION.md §Conventions).

Gap filling: a gap of at most ``max_gap`` frames is filled by a **cubic spline** (scipy ``CubicSpline``,
not-a-knot ends) through all valid samples of that marker, evaluated at the gap frames only — linear when the
marker has fewer than 4 valid samples. Each filled marker raises one :class:`GapFilledWarning` naming the
frames.

Maps are pure data here; reading them from TOML is :func:`mocap_id.io.maps.load_marker_map`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from mocap_id._lists import cut
from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.kinematics.clusters import rebuild
from mocap_id.kinematics.defaults import MAX_GAP_FRAMES
from mocap_id.kinematics.frame import SagittalFrame, normalize_label

__all__ = [
    "GapFilledWarning",
    "LANDMARK_NAMES",
    "ClusterLandmark",
    "LandmarkDef",
    "MarkerMap",
    "Point",
    "ScaledOffset",
    "fill_gaps",
    "landmarks",
    "usable_frames",
]


class GapFilledWarning(UserWarning):
    """Short marker gaps were filled by interpolation (the message names marker and frames)."""


def _sided(*stems: str) -> tuple[str, ...]:
    return tuple(f"{s}_{side}" for s in stems for side in ("l", "r"))


#: Landmarks a map may define. Human legs: hip/knee/ankle joint centres, heel and toe on the foot's sole line
#: (``foot_<s>_heel``/``_toe`` of the model). ``shoulder``: top of the HAT (its pitch is the hip → shoulder
#: line). ``pelvis_origin``: optional reference (e.g. mid-ASIS), not used for coordinates. Human–prosthesis
#: trials: ``socket_<s>`` (socket frame origin) and ``socket_axis_<s>`` (a point distal to it on the socket's
#: long axis, the socket frame's −y), ``pknee_<s>``, ``pankle_<s>``, ``pheel_<s>``, ``ptoe_<s>``.
LANDMARK_NAMES: tuple[str, ...] = (
    _sided("hip", "knee", "ankle", "heel", "toe")
    + ("shoulder", "pelvis_origin")
    + _sided("socket", "socket_axis", "pknee", "pankle", "pheel", "ptoe")
)

#: How a map's landmarks become joint coordinates: ``segment_angles`` (each segment's angle from two of its
#: landmarks, :func:`mocap_id.kinematics.coordinates.coordinates_from_landmarks`) or ``global_ik`` (a weighted
#: least-squares fit of the planar model to every cluster marker, :mod:`mocap_id.kinematics.planar_ik`).
KINEMATICS_METHODS = ("segment_angles", "global_ik")
#: Cluster names a ``global_ik`` map may use: the model segment each cluster's markers are fixed in (``pelvis`` and
#: ``trunk`` are both on the model's HAT).
IK_SEGMENTS = ("pelvis", "trunk", "thigh_l", "thigh_r", "shank_l", "shank_r", "foot_l", "foot_r")
#: Body roles of marker labels for axis detection.
ROLE_NAMES = ("pelvis", "pelvis_anterior", "pelvis_posterior", "feet", "heel", "toe", "upper")

#: Keys of :attr:`MarkerMap.foot_offset`.
FOOT_OFFSET_KEYS = ("l", "r", "prosthesis_l", "prosthesis_r")


@dataclass(frozen=True)
class Point:
    """A point given by markers: the mean of the markers of the first alternative whose markers all exist.

    ``Point.of("RASI")``, ``Point.of(["RASI", "LASI"])`` (mean), ``Point.any(["RPSI", "LPSI"], "SACR",
    "VSAC")``.
    """

    alternatives: tuple[tuple[str, ...], ...]

    def __post_init__(self) -> None:
        if not self.alternatives or any(
            not alt or not all(isinstance(m, str) and m for m in alt) for alt in self.alternatives
        ):
            raise ValidationError(
                f"a point needs one or more alternatives of one or more marker names, got "
                f"{self.alternatives!r}"
            )

    @staticmethod
    def of(spec: "str | Sequence[str] | Point") -> "Point":
        """The point of a marker name, a list of names (their mean) or a :class:`Point` (returned as is)."""
        if isinstance(spec, Point):
            return spec
        if isinstance(spec, str):
            return Point(((spec,),))
        if isinstance(spec, Sequence) and all(isinstance(s, str) for s in spec):
            return Point((tuple(spec),))
        raise ValidationError(
            f"a point is a marker name, a list of marker names (their mean) or Point.any(...); got {spec!r}"
        )

    @staticmethod
    def any(*specs: "str | Sequence[str]") -> "Point":
        """The point of the first of ``specs`` whose markers all exist (each a name or a list of names)."""
        return Point(tuple(Point.of(s).alternatives[0] for s in specs))

    def describe(self) -> str:
        """Readable form, e.g. ``"mean(RPSI, LPSI) or SACR"``."""
        def one(alt: tuple[str, ...]) -> str:
            return alt[0] if len(alt) == 1 else f"mean({', '.join(alt)})"

        return " or ".join(one(a) for a in self.alternatives)

    def marker_names(self) -> tuple[str, ...]:
        """Every marker named, in order of first appearance."""
        return tuple(dict.fromkeys(m for alt in self.alternatives for m in alt))


@dataclass(frozen=True)
class ScaledOffset:
    """An offset term proportional to a body dimension: ``coefficients`` × (median over the trial of the 3-D
    distance between ``start`` and ``end``), in the landmark's offset axes."""

    start: Point
    end: Point
    coefficients: tuple[float, float, float]


@dataclass(frozen=True)
class LandmarkDef:
    """How one landmark is computed from markers.

    ``position = origin + Σ_k c_k e_k`` with ``c = offset + Σ scaled.coefficients × distance``.

    Attributes
    ----------
    origin : Point
    offset : tuple of 3 float
        m. Constant part of the offset.
    frame : {"world", "axis"}
        Axes of the offset. ``"world"``: world x (forward), y (up), z (right). ``"axis"``: e1 = the sagittal
        projection of ``axis`` (start → end) normalised, e2 = e1 rotated +90° about world z (up when e1 points
        forward), e3 = world z (right): a body-fixed offset in the sagittal plane that follows the segment's
        tilt.
    axis : tuple of two Points, optional
        Required for ``frame="axis"``.
    scaled : tuple of ScaledOffset
    note : str
        Where the definition comes from (regression, paper), shown in reports.
    """

    origin: Point
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame: str = "world"
    axis: tuple[Point, Point] | None = None
    scaled: tuple[ScaledOffset, ...] = ()
    note: str = ""

    def __post_init__(self) -> None:
        if self.frame not in ("world", "axis"):
            raise ValidationError(f"landmark offset frame must be 'world' or 'axis', got {self.frame!r}")
        if self.frame == "axis" and self.axis is None:
            raise ValidationError("a landmark with frame='axis' needs axis=(start, end)")
        for vec in [self.offset] + [s.coefficients for s in self.scaled]:
            if len(vec) != 3 or not all(np.isfinite(float(c)) for c in vec):
                raise ValidationError(f"landmark offsets are 3 finite numbers (m or per m), got {vec!r}")

    @staticmethod
    def marker(spec: "str | Sequence[str] | Point", **kw: Any) -> "LandmarkDef":
        """A landmark at the point ``spec`` (:meth:`Point.of`), other fields from ``kw``."""
        return LandmarkDef(origin=Point.of(spec), **kw)

    @property
    def has_offset(self) -> bool:
        """True when the landmark is offset from its origin (a constant or a scaled offset)."""
        return any(self.offset) or bool(self.scaled)

    def points(self) -> list[Point]:
        """Every point the landmark reads: origin, axis ends, scaled-offset ends."""
        pts = [self.origin]
        if self.axis is not None:
            pts += list(self.axis)
        for s in self.scaled:
            pts += [s.start, s.end]
        return pts

    def describe(self) -> str:
        """Readable form: the origin, its offset per axis and the axis it is taken along."""
        text = self.origin.describe()
        if self.has_offset:
            parts = [f"{self.offset[i]:+g} m" for i in range(3)]
            for s in self.scaled:
                parts = [
                    p + (f" {c:+g}·|{s.start.describe()}→{s.end.describe()}|" if c else "")
                    for p, c in zip(parts, s.coefficients)
                ]
            axes = ("x", "y", "z") if self.frame == "world" else ("e1", "e2", "e3")
            text += " + (" + ", ".join(f"{a}: {p}" for a, p in zip(axes, parts)) + ")"
            if self.axis is not None:
                text += f", e1 along {self.axis[0].describe()} → {self.axis[1].describe()}"
        return text


@dataclass(frozen=True)
class ClusterLandmark:
    """A landmark fixed in a segment's marker cluster, located on a static trial and rebuilt in every frame from
    the cluster's least-squares rigid pose (:mod:`mocap_id.kinematics.clusters`).

    Attributes
    ----------
    cluster : str
        Name of the cluster in :attr:`MarkerMap.clusters`.
    markers : tuple of str
        The cluster's markers (3 or more, seen in the static trial and in the trial).
    static : LandmarkDef, optional
        Where the point is on the static trial (a marker, a mean such as the mid-point of the condyles, or a
        formula); required unless ``method == "score"``.
    method : {"static", "score"}
        ``"score"``: the functional joint centre (SCoRE, Ehrig et al. 2006) between this cluster and ``child``
        over the trial itself, no static point.
    child : str
        For ``"score"``: the other segment's cluster (e.g. the thigh for a hip fixed in the pelvis).
    child_markers : tuple of str
    to_floor : bool
        Put the static point on the floor (world y = 0 of the static trial; the lab's origin is on the floor):
        heel and toe points of the sole line from heel and toe markers.
    note : str
    """

    cluster: str
    markers: tuple[str, ...]
    static: LandmarkDef | None = None
    method: str = "static"
    child: str = ""
    child_markers: tuple[str, ...] = ()
    to_floor: bool = False
    note: str = ""

    def __post_init__(self) -> None:
        if self.method not in ("static", "score"):
            raise ValidationError(f"cluster landmark method must be 'static' or 'score', got {self.method!r}")
        if len(set(self.markers)) < 3:
            raise ValidationError(f"cluster '{self.cluster}' needs 3 or more distinct markers, got "
                                  f"{list(self.markers)}")
        if self.method == "static" and self.static is None:
            raise ValidationError(f"a landmark fixed in cluster '{self.cluster}' needs 'static' (where it is on the "
                                  "static trial) or method = \"score\"")
        if self.method == "score" and len(set(self.child_markers)) < 3:
            raise ValidationError("method = \"score\" needs 'child', a cluster of 3 or more markers")

    has_offset = False

    def points(self) -> list[Point]:
        """The cluster markers the trial must have (the static point is read on the static trial only)."""
        return [Point.of(m) for m in (*self.markers, *self.child_markers)]

    def static_points(self) -> list[Point]:
        """The points the static trial must have."""
        return [Point.of(m) for m in self.markers] + (self.static.points() if self.static is not None else [])

    def describe(self) -> str:
        """Readable form: the cluster and how the point was located."""
        where = (f"functional centre (SCoRE) against cluster {self.child}" if self.method == "score"
                 else f"located on the static trial at {self.static.describe()}"  # type: ignore[union-attr]
                 + (" projected on the floor" if self.to_floor else ""))
        return f"fixed in cluster {self.cluster} ({', '.join(self.markers)}), {where}"


@dataclass(frozen=True)
class MarkerMap:
    """Landmark definitions for one marker set.

    Attributes
    ----------
    name : str
    landmarks : Mapping[str, LandmarkDef]
        Keys from :data:`LANDMARK_NAMES`.
    foot_offset : Mapping[str, float]
        rad, per foot (keys ``l``, ``r``, ``prosthesis_l``, ``prosthesis_r``): the angle of the heel → toe
        marker line above the sole (toe higher: +). The foot's absolute angle is the heel → toe direction
        minus this. 0 when the heel marker is placed at the toe marker's height above the sole (Plug-in Gait,
        leg2d); measure it on a static trial otherwise
        (:func:`mocap_id.kinematics.coordinates.foot_offsets_from_static`).
    description : str
    references : tuple of str
    source : str
        Where the map came from (file path, ``"code"``).
    """

    name: str
    landmarks: Mapping[str, LandmarkDef]
    foot_offset: Mapping[str, float] = field(default_factory=dict)
    description: str = ""
    references: tuple[str, ...] = ()
    source: str = "code"
    clusters: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    roles: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    kinematics: str = "segment_angles"
    ik_weights: Mapping[str, float] = field(default_factory=dict)
    ik_placement: str = "trial"

    def __post_init__(self) -> None:
        if self.kinematics not in KINEMATICS_METHODS:
            raise ValidationError(f"marker map '{self.name}' ({self.source}): kinematics must be one of "
                                  f"{', '.join(KINEMATICS_METHODS)}, got {self.kinematics!r}")
        if self.ik_placement not in ("trial", "static"):
            raise ValidationError(f"marker map '{self.name}' ({self.source}): kinematics.place must be 'trial' or "
                                  f"'static', got {self.ik_placement!r}")
        bad_roles = sorted(set(self.roles) - set(ROLE_NAMES))
        if bad_roles:
            raise ValidationError(f"marker map '{self.name}' ({self.source}): unknown role(s) {', '.join(bad_roles)}; "
                                  f"expected some of {', '.join(ROLE_NAMES)}")
        if self.kinematics == "global_ik":
            odd = sorted(set(self.clusters) - set(IK_SEGMENTS))
            if odd:
                raise ValidationError(f"marker map '{self.name}' ({self.source}): global_ik places each cluster's "
                                      f"markers on the segment it is named after; unknown segment(s) "
                                      f"{', '.join(odd)}; expected some of {', '.join(IK_SEGMENTS)}")
        unknown = sorted(set(self.landmarks) - set(LANDMARK_NAMES))
        if unknown:
            raise ValidationError(
                f"marker map '{self.name}' ({self.source}): unknown landmark(s) "
                f"{', '.join(unknown)}; expected some of {', '.join(LANDMARK_NAMES)}"
            )
        bad = sorted(set(self.foot_offset) - set(FOOT_OFFSET_KEYS))
        if bad:
            raise ValidationError(
                f"marker map '{self.name}' ({self.source}): unknown foot_offset key(s) "
                f"{', '.join(bad)}; expected some of {', '.join(FOOT_OFFSET_KEYS)}"
            )
        for k, v in self.foot_offset.items():
            if not (isinstance(v, (int, float)) and np.isfinite(v) and abs(v) < np.pi / 2):
                raise ValidationError(
                    f"marker map '{self.name}' ({self.source}): foot_offset {k} must be an "
                    f"angle in rad with |angle| < pi/2, got {v!r}"
                )
        for k, d in self.landmarks.items():
            if not isinstance(d, (LandmarkDef, ClusterLandmark)):
                raise ValidationError(
                    f"marker map '{self.name}': landmark {k} must be a LandmarkDef or ClusterLandmark, got {d!r}"
                )

    @property
    def requires_static(self) -> bool:
        """True when a landmark is located on a static trial (a cluster point with a static definition)."""
        return any(isinstance(d, ClusterLandmark) and d.method == "static" for d in self.landmarks.values())

    def role_labels(self) -> dict[str, tuple[str, ...]]:
        """Marker labels per body role for axis detection (:func:`mocap_id.kinematics.frame.detect_sagittal_frame`):
        the map's ``roles`` table, completed from its landmarks — ``heel``/``toe`` the heel and toe markers,
        ``feet`` those plus the ankle markers and foot clusters, ``pelvis`` the hip landmarks' markers and the
        pelvis cluster, ``upper`` the shoulder's markers; ``pelvis_anterior``/``pelvis_posterior`` the ends of a
        hip formula's axis."""
        def names(lm: str, static: bool = True) -> list[str]:
            d = self.landmarks.get(lm)
            if d is None:
                return []
            if isinstance(d, ClusterLandmark):
                if static and d.static is not None:
                    return list(d.static.origin.marker_names())
                return list(d.markers)
            return [m for p in d.points() for m in p.marker_names()]

        out: dict[str, list[str]] = {k: [] for k in ROLE_NAMES}
        for s in ("l", "r"):
            out["heel"] += names(f"heel_{s}")
            out["toe"] += names(f"toe_{s}")
            out["feet"] += names(f"heel_{s}") + names(f"toe_{s}") + names(f"ankle_{s}")
            out["pelvis"] += names(f"hip_{s}", static=False)
            d = self.landmarks.get(f"hip_{s}")
            if isinstance(d, LandmarkDef) and d.axis is not None:
                out["pelvis_posterior"] += list(d.axis[0].marker_names())
                out["pelvis_anterior"] += list(d.axis[1].marker_names())
        out["upper"] += names("shoulder")
        out["feet"] += [m for k, v in self.clusters.items() if k.startswith("foot") for m in v]
        out["pelvis"] += list(self.clusters.get("pelvis", ()))
        for k, v in self.roles.items():
            out[k] = list(v)
        return {k: tuple(dict.fromkeys(v)) for k, v in out.items() if v}

    def with_landmarks(self, **defs: "LandmarkDef | str | Sequence[str]") -> "MarkerMap":
        """A copy with landmarks replaced or added (a marker name or list of names is a plain mean)."""
        new = dict(self.landmarks)
        for k, d in defs.items():
            new[k] = d if isinstance(d, LandmarkDef) else LandmarkDef.marker(d)
        return replace(self, landmarks=new, name=f"{self.name} (modified)")

    def marker_names(self, names: Iterable[str] | None = None) -> tuple[str, ...]:
        """Every marker label any alternative of the (selected) landmarks mentions."""
        sel = self.landmarks if names is None else {k: self.landmarks[k] for k in names}
        return tuple(dict.fromkeys(m for d in sel.values() for p in d.points() for m in p.marker_names()))

    def describe(self) -> dict[str, str]:
        """Landmark → human-readable definition (for reports)."""
        return {k: d.describe() for k, d in self.landmarks.items()}


# ------------------------------------------------------------------------------------------------------------
# evaluation


def _lookup(markers: Mapping[str, Any]) -> dict[str, str]:
    """Normalised label → label in the trial (first one wins)."""
    out: dict[str, str] = {}
    for k in markers:
        out.setdefault(normalize_label(k), k)
        out.setdefault(k.rsplit(":", 1)[-1].lower(), k)
    return out


def _find(label: str, markers: Mapping[str, Any], table: dict[str, str]) -> str | None:
    if label in markers:
        return label
    return table.get(label.rsplit(":", 1)[-1].lower()) or table.get(normalize_label(label))


def _select(names: Sequence[str] | None, marker_map: MarkerMap) -> list[str]:
    if names is None:
        return list(marker_map.landmarks)
    absent = [n for n in names if n not in marker_map.landmarks]
    if absent:
        raise MissingFieldError(
            f"marker map '{marker_map.name}' does not define landmark(s) {', '.join(absent)}; "
            f"it defines {', '.join(marker_map.landmarks) or 'none'}"
        )
    return list(names)


def _resolve(
    marker_map: MarkerMap, names: list[str], markers: Mapping[str, Any], source: str
) -> dict[tuple[str, ...], tuple[str, ...]]:
    """Map each used alternative (as written) to trial labels; raise MissingFieldError listing what is
    missing."""
    table = _lookup(markers)
    chosen: dict[tuple[str, ...], tuple[str, ...]] = {}
    problems: list[str] = []
    missing_labels: list[str] = []
    for lm in names:
        for p in marker_map.landmarks[lm].points():
            for alt in p.alternatives:
                found = [_find(m, markers, table) for m in alt]
                if all(found):
                    chosen[p.alternatives] = tuple(found)  # type: ignore[arg-type]
                    break
            else:
                absent = [m for alt in p.alternatives for m in alt if _find(m, markers, table) is None]
                missing_labels += absent
                problems.append(f"{lm} needs {p.describe()}")
    if problems:
        where = f" of trial {source}" if source else ""
        needs = list(dict.fromkeys(problems))  # a landmark may use the same point several times
        shown = "; ".join(needs[:3]) + (f" … and {len(needs) - 3} more" if len(needs) > 3 else "")
        lacking = list(dict.fromkeys(missing_labels))
        raise MissingFieldError(
            f"marker map '{marker_map.name}': {len(lacking)} marker(s) missing{where}: "
            f"{cut(lacking, 8)} ({shown}). The trial has {len(markers)} markers: "
            f"{cut(markers, 8)}. Give a marker map for this marker set (--markers FILE.toml)"
        )
    return chosen


def _ranges(idx: np.ndarray) -> list[tuple[int, int]]:
    """Sorted frame indices → inclusive (first, last) runs."""
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    return [(int(a), int(b)) for a, b in zip(starts, ends)]


def _join(problems: list[str], keep: int = 8) -> str:
    """All problems in one message, the first ``keep`` in full."""
    more = len(problems) - keep
    return "; ".join(problems[:keep]) + (f"; and {more} more problem(s) of the same kind" if more > 0 else "")


def _frames(a: int, b: int) -> str:
    return f"frame {a}" if a == b else f"frames {a}–{b}"


def fill_gaps(
    x: Any,
    *,
    name: str = "marker",
    max_gap: int = MAX_GAP_FRAMES,
    rate: float | None = None,
    source: str = "",
    method: str = "cubic",
) -> np.ndarray:
    """Fill the short gaps of one marker trajectory; refuse long, leading and trailing ones.

    Parameters
    ----------
    x : array_like, shape (n, 3)
        m, NaN (or inf) where missing; a frame is missing if any coordinate is.
    name, source : str
        Marker label and trial, for messages.
    max_gap : int
        Longest gap (frames) that is interpolated.
    rate : float, optional
        Hz, only to state gap durations in messages.
    method : {"cubic", "linear"}
        ``"cubic"``: ``scipy.interpolate.CubicSpline`` (not-a-knot) through all valid samples, evaluated at
        the gap frames; linear if fewer than 4 valid samples.

    Returns
    -------
    ndarray, shape (n, 3)
        A copy, gaps filled.

    Raises
    ------
    DataQualityError
        No valid sample; a leading or trailing gap; a gap longer than ``max_gap`` (message: marker, frames
        (0-based rows), trial, length, ``max_gap``).

    Warns
    -----
    GapFilledWarning
        Once per marker that had gaps filled, naming the frames.
    """
    problems, filled, out = _fill(np.array(x, dtype=float), name, max_gap, rate, source, method)
    if problems:
        raise DataQualityError(_join(problems))
    if filled:
        warnings.warn(filled, GapFilledWarning, stacklevel=2)
    return out


def _fill(
    x: np.ndarray, name: str, max_gap: int, rate: float | None, source: str, method: str
) -> tuple[list[str], str, np.ndarray]:
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValidationError(f"marker {name} must be an (n, 3) array, got shape {x.shape}")
    if not isinstance(max_gap, (int, np.integer)) or max_gap < 0:
        raise ValidationError(f"max_gap must be a whole number of frames >= 0, got {max_gap!r}")
    if method not in ("cubic", "linear"):
        raise ValidationError(f"gap interpolation must be 'cubic' or 'linear', got {method!r}")
    where = f" of trial {source}" if source else ""
    n = x.shape[0]
    ok = np.isfinite(x).all(1)
    if not ok.any():
        return [f"marker {name} has no valid sample in any of the {n} frames{where} (all NaN)"], "", x
    missing = np.flatnonzero(~ok)
    if missing.size == 0:
        return [], "", x
    valid = np.flatnonzero(ok)
    dur = (lambda k: f" ({k / rate:.3g} s at {rate:g} Hz)") if rate else (lambda k: "")
    problems, fill_runs = [], []
    for a, b in _ranges(missing):
        k = b - a + 1
        if a == 0:
            problems.append(
                f"marker {name} missing in {_frames(a, b)}{where}, before its first valid frame "
                f"{valid[0]}: a leading gap cannot be interpolated (crop the trial, e.g. to "
                "usable_frames())"
            )
        elif b == n - 1:
            problems.append(
                f"marker {name} missing in {_frames(a, b)}{where}, after its last valid frame "
                f"{valid[-1]}: a trailing gap cannot be interpolated (crop the trial, e.g. to "
                "usable_frames())"
            )
        elif k > max_gap:
            problems.append(
                f"marker {name} missing in {_frames(a, b)}{where}; gap {k} frames{dur(k)} > max_gap {max_gap}"
            )
        else:
            fill_runs.append((a, b))
    if problems:
        return problems, "", x
    out = x.copy()
    gap_idx = np.concatenate([np.arange(a, b + 1) for a, b in fill_runs])
    used = method if valid.size >= 4 else "linear"
    if used == "cubic":
        from scipy.interpolate import CubicSpline

        out[gap_idx] = CubicSpline(valid, x[valid], axis=0)(gap_idx)
    else:
        for j in range(3):
            out[gap_idx, j] = np.interp(gap_idx, valid, x[valid, j])
    runs = ", ".join(f"{_frames(a, b)} ({b - a + 1})" for a, b in fill_runs)
    return (
        [],
        (
            f"marker {name}{where}: {len(fill_runs)} gap(s) of at most max_gap {max_gap} frames filled by "
            f"{'cubic-spline' if used == 'cubic' else 'linear'} interpolation: {runs}"
        ),
        out,
    )


def usable_frames(
    markers: Mapping[str, Any], marker_map: MarkerMap, names: Sequence[str] | None = None
) -> slice:
    """The frames from the last first-valid to the first last-valid sample over the markers the map uses:
    cropping a trial to them leaves no leading or trailing gap.

    Raises
    ------
    MissingFieldError
        A landmark's markers are absent.
    DataQualityError
        No frame range is valid for all of them.
    """
    sel = _select(names, marker_map)
    chosen = _resolve(marker_map, sel, markers, "")
    first, last, worst = 0, None, ("", "")
    labels = dict.fromkeys(lab for labs in chosen.values() for lab in labs)
    for lab in labels:
        ok = np.flatnonzero(np.isfinite(np.asarray(markers[lab], dtype=float)).all(1))
        if ok.size == 0:
            raise DataQualityError(f"marker {lab} has no valid sample (all NaN)")
        if ok[0] > first:
            first, worst = int(ok[0]), (lab, worst[1])
        if last is None or ok[-1] < last:
            last, worst = int(ok[-1]), (worst[0], lab)
    if last is None or last < first:
        raise DataQualityError(
            f"no frame range is valid for all mapped markers: {worst[0]} starts at frame "
            f"{first}, {worst[1]} ends at frame {last}"
        )
    return slice(first, last + 1)


def landmarks(
    markers: Mapping[str, Any],
    marker_map: MarkerMap,
    *,
    names: Sequence[str] | None = None,
    frame: SagittalFrame | None = None,
    max_gap: int = MAX_GAP_FRAMES,
    rate: float | None = None,
    source: str = "",
    interpolation: str = "cubic",
    calibration: Mapping[str, Any] | None = None,
) -> dict[str, np.ndarray]:
    """Evaluate ``marker_map`` on a trial's markers.

    Parameters
    ----------
    markers : Mapping[str, array_like of shape (n, 3)]
        Marker positions, m, NaN where missing: lab axes if ``frame`` is given, else world axes.
    marker_map : MarkerMap
    names : sequence of str, optional
        Landmarks to compute (default: all the map defines).
    frame : SagittalFrame, optional
        Lab → world rotation applied to the markers first. Required when a selected landmark has an offset
        (offsets are in world or body axes); pass ``SagittalFrame.world()`` for markers already in world axes.
    max_gap : int
        Frames; longer gaps raise (see :func:`fill_gaps`).
    rate : float, optional
        Hz, for gap durations in messages.
    source : str
        Trial name for messages (e.g. ``Trial.source``).
    interpolation : {"cubic", "linear"}
    calibration : Mapping[str, ClusterFit], optional
        Per cluster landmark, its calibration (:func:`calibrate`); required when a selected landmark is a
        :class:`ClusterLandmark` (:func:`mocap_id.kinematics.calibration.calibrate`).

    Returns
    -------
    dict[str, ndarray of shape (n, 3)]
        Landmark → world position (x forward, y up, z right), m.

    Raises
    ------
    MissingFieldError
        A landmark's markers are absent; lists the missing and the available labels.
    DataQualityError
        All-NaN markers, gaps longer than ``max_gap``, leading/trailing gaps (every problem in one message).
    ValidationError
        Offsets without ``frame``; inconsistent array shapes.

    Warns
    -----
    GapFilledWarning
        Per marker with interpolated gaps.
    """
    sel = _select(names, marker_map)
    if frame is None:
        needs = [k for k in sel if marker_map.landmarks[k].has_offset]
        if needs:
            raise ValidationError(
                f"landmark(s) {', '.join(needs)} of marker map '{marker_map.name}' have offsets "
                "in world/body axes: pass frame= (the trial's SagittalFrame), or "
                "SagittalFrame.world() for markers already in world axes"
            )
    chosen = _resolve(marker_map, sel, markers, source)
    labels = dict.fromkeys(lab for labs in chosen.values() for lab in labs)
    shapes = {np.asarray(markers[lab]).shape for lab in labels}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2 or next(iter(shapes))[1] != 3:
        raise ValidationError(f"markers must all be (n, 3) arrays of one length; got shapes {sorted(shapes)}")
    data: dict[str, np.ndarray] = {}
    problems: list[str] = []
    notes: list[str] = []
    for lab in labels:
        x = np.array(markers[lab], dtype=float)
        if frame is not None:
            x = frame.to_world(x)
        p, note, filled = _fill(x, lab, max_gap, rate, source, interpolation)
        problems += p
        if note:
            notes.append(note)
        data[lab] = filled
    if problems:
        raise DataQualityError(_join(problems))
    for note in notes:
        warnings.warn(note, GapFilledWarning, stacklevel=2)

    def point(p: Point) -> np.ndarray:
        labs = chosen[p.alternatives]
        return data[labs[0]] if len(labs) == 1 else np.mean([data[lab] for lab in labs], axis=0)

    out: dict[str, np.ndarray] = {}
    for lm in sel:
        d = marker_map.landmarks[lm]
        if isinstance(d, ClusterLandmark):
            fit = (calibration or {}).get(lm)
            if fit is None:
                raise MissingFieldError(
                    f"marker map '{marker_map.name}': landmark {lm} is {d.describe()}: it needs a static trial "
                    "(--static FILE) to be located")
            out[lm] = rebuild(fit, {m: point(Point.of(m)) for m in fit.labels}, source)
            continue
        pos = point(d.origin).copy()
        if d.has_offset:
            c = np.array(d.offset, dtype=float)
            for s in d.scaled:
                length = float(np.median(np.linalg.norm(point(s.end) - point(s.start), axis=1)))
                c = c + length * np.array(s.coefficients, dtype=float)
            if d.frame == "world":
                pos = pos + c
            else:
                assert d.axis is not None  # checked in LandmarkDef
                a = point(d.axis[1])[:, :2] - point(d.axis[0])[:, :2]
                norm = np.linalg.norm(a, axis=1)
                if np.any(norm < 1e-3):
                    bad = np.flatnonzero(norm < 1e-3)
                    raise DataQualityError(
                        f"landmark {lm}: its axis {d.axis[0].describe()} → {d.axis[1].describe()}"
                        f" is shorter than 1 mm in the sagittal plane in {_frames(bad[0], bad[-1])}"
                        f"{' of trial ' + source if source else ''}"
                    )
                e1 = a / norm[:, None]
                e2 = np.column_stack([-e1[:, 1], e1[:, 0]])
                pos[:, :2] += c[0] * e1 + c[1] * e2
                pos[:, 2] += c[2]
        out[lm] = pos
    return out

