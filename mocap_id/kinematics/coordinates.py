"""Landmarks (world sagittal plane) → the model's generalized coordinates q (docs/THEORY.md §Model,
docs/NOTATION.md §Conventions).

Every revolute joint's coordinate is the difference between the world orientation of its segment frame and
that of its parent, with the joint's sense (knee about −z): ``q_J = sign_J · (φ_J − φ_parent − placement_J)``.
A segment frame's world orientation φ comes from two landmarks on it: the angle of the world vector a → b
minus the angle the same vector has in the segment's own frame, taken from the :class:`ModelSpec` (its joint
placements and frames). For the human segments that gives the docs/NOTATION.md definitions:

* ``base_x, base_y``: hip joint centre (the mean of the ``hip_l``/``hip_r`` landmarks present; the model has
  one hip point);
* ``base_rz``: HAT pitch, ``atan2(−dx, dy)`` of hip → ``shoulder`` (0 upright, + tilts backward);
* a limb's absolute angle φ = ``atan2(dx, −dy)`` of proximal → distal joint (0 hanging down, + distal end
  forward); ``hip = φ_thigh − base_rz``, ``knee = φ_thigh − φ_shank`` (flexion +), ``ankle = φ_foot −
  φ_shank`` (dorsiflexion +) with φ_foot = ``atan2(dy, dx)`` of heel → toe **minus the foot offset** (the heel
  → toe marker line's angle above the sole: 0 for Plug-in Gait and leg2d, else from a static trial);
* socket coordinates 0 (the fixed joint).

Layouts, following the ModelSpec and the ``legs`` present:

* **human–prosthesis** (amputee spec): the residual hip from the socket landmarks (``socket_<s>`` →
  ``socket_axis_<s>``, the socket frame's −y axis): ``hip_s = φ_socket − base_rz``; the prosthesis knee and
  ankle from ``pknee_<s>``, ``pankle_<s>``, ``pheel_<s>``, ``ptoe_<s>`` against the prosthesis geometry;
* **virtual socket** (able-bodied spec, socket at the hip, in the thigh or in the shank): the anatomical
  angles;
* **single leg** (``legs=("r",)``, e.g. leg2d): the other leg's coordinates are NaN and listed in
  ``missing`` — never invented; the subsystem coordinates (socket world pose + that leg's joints) are complete
  when the leg is the socket side.

The inverse, :func:`landmarks_from_coordinates`, runs Pinocchio's forward kinematics on the same spec (tests
use it for exact round trips).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.model.spec import SIDES, ModelSpec, subsystem_spec

__all__ = [
    "JointCoordinates",
    "coordinates_from_landmarks",
    "foot_offsets_from_static",
    "landmarks_from_coordinates",
    "segment_length_variation",
    "segment_lengths_from_static",
]

_SOCKET_AXIS_POINT = (
    0.0,
    -0.1,
)  # where socket_axis_<s> sits in the socket frame (only its direction matters)


@dataclass(frozen=True)
class JointCoordinates:
    """Model coordinates computed from landmarks.

    Attributes
    ----------
    names : tuple of str
        ``ModelSpec.coordinate_names`` (docs/NOTATION.md names, model order).
    q : ndarray, shape (n, len(names))
        m and rad; NaN in the ``missing`` columns.
    layout : {"human-prosthesis", "virtual-socket", "single-leg"}
    socket : str
        Where the socket is (e.g. ``"right thigh at 0.5"``, ``"right hip"``).
    legs : tuple of str
        Legs whose landmarks were used (``"l"``, ``"r"``).
    missing : tuple of str
        Coordinates the landmarks cannot give (single-leg layouts); NaN in ``q``.
    socket_world : ndarray, shape (n, 3)
        World pose of the socket frame (x m, y m, orientation rad): the subsystem base θ̄_B.
    subsystem_names : tuple of str
        ``socket_world_x, socket_world_y, socket_world_rz`` and the subsystem joints.
    subsystem_q : ndarray, shape (n, len(subsystem_names))
    segment_angles : Mapping[str, ndarray of shape (n,)]
        World orientation (rad) of each revolute joint's frame, by joint name.
    length_variation : Mapping[str, float]
        m, per landmark pair used ("hip_r-knee_r"): max |distance(t) − its mean| over the trial — the
        markers' skin motion and joint-centre error seen as a rigid segment stretching (data quality).
    foot_offset : Mapping[str, float]
        rad, the foot offsets subtracted.
    notes : tuple of str
    """

    names: tuple[str, ...]
    q: np.ndarray
    layout: str
    socket: str
    legs: tuple[str, ...]
    missing: tuple[str, ...]
    socket_world: np.ndarray
    subsystem_names: tuple[str, ...]
    subsystem_q: np.ndarray
    segment_angles: Mapping[str, np.ndarray] = field(default_factory=dict)
    length_variation: Mapping[str, float] = field(default_factory=dict)
    foot_offset: Mapping[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for a in (self.q, self.socket_world, self.subsystem_q, *self.segment_angles.values()):
            a.flags.writeable = False

    def column(self, name: str) -> np.ndarray:
        """One coordinate's time series, (n,)."""
        if name in self.names:
            return self.q[:, self.names.index(name)]
        if name in self.subsystem_names:
            return self.subsystem_q[:, self.subsystem_names.index(name)]
        raise MissingFieldError(
            f"no coordinate '{name}'; have {', '.join(self.names + self.subsystem_names)}"
        )


# ------------------------------------------------------------------------------------------------------------
# model geometry


def _spec(spec_or_model: Any) -> ModelSpec:
    spec = getattr(spec_or_model, "spec", spec_or_model)
    if not isinstance(spec, ModelSpec):
        raise ValidationError(f"expected a ModelSpec or RigidModel, got {type(spec_or_model).__name__}")
    if "base_rz" not in spec.coordinate_names or "socket_rz" not in spec.coordinate_names:
        raise ValidationError(
            f"model '{spec.name}' is not a full-system model (base_*, socket_* coordinates); "
            "coordinates are computed for the full system, the subsystem's follow from it"
        )
    return spec


def _is_amputee(spec: ModelSpec) -> bool:
    return "prosthesis" in spec.metadata


def _frame_point(spec: ModelSpec, frame: str, extra: tuple[float, float] = (0.0, 0.0)) -> tuple[str, tuple]:
    f = spec.frame(frame)
    return f.joint, (f.position[0] + extra[0], f.position[1] + extra[1])


def _landmark_points(spec: ModelSpec) -> dict[str, tuple[str, tuple[float, float]]]:
    """Landmark name → (joint whose frame it is fixed in, position in that frame, m)."""
    s = spec.side
    pts: dict[str, tuple[str, tuple[float, float]]] = {
        "hip": _frame_point(spec, "hip"),
        "shoulder": _frame_point(spec, "shoulder"),
    }
    for side in SIDES:
        pts[f"hip_{side}"] = (f"hip_{side}", (0.0, 0.0))
        if _is_amputee(spec) and side == s:
            pts[f"socket_{side}"] = _frame_point(spec, "socket")
            pts[f"socket_axis_{side}"] = _frame_point(spec, "socket", _SOCKET_AXIS_POINT)
            pre = "p"
        else:
            pre = ""
        pts[f"{pre}knee_{side}"] = (f"knee_{side}", (0.0, 0.0))
        pts[f"{pre}ankle_{side}"] = (f"ankle_{side}", (0.0, 0.0))
        pts[f"{pre}heel_{side}"] = _frame_point(spec, f"foot_{side}_heel")
        pts[f"{pre}toe_{side}"] = _frame_point(spec, f"foot_{side}_toe")
    return pts


def _measurements(spec: ModelSpec) -> dict[str, tuple[str, str, str | None]]:
    """Revolute joint → (landmark a, landmark b, foot-offset key or None): its segment frame's orientation is
    measured by the world vector a → b."""
    s = spec.side
    out: dict[str, tuple[str, str, str | None]] = {"base_rz": ("hip", "shoulder", None)}
    for side in SIDES:
        if _is_amputee(spec) and side == s:
            out[f"hip_{side}"] = (f"socket_{side}", f"socket_axis_{side}", None)
            out[f"knee_{side}"] = (f"pknee_{side}", f"pankle_{side}", None)
            out[f"ankle_{side}"] = (f"pheel_{side}", f"ptoe_{side}", f"prosthesis_{side}")
        else:
            out[f"hip_{side}"] = (f"hip_{side}", f"knee_{side}", None)
            out[f"knee_{side}"] = (f"knee_{side}", f"ankle_{side}", None)
            out[f"ankle_{side}"] = (f"heel_{side}", f"toe_{side}", side)
    return out


def _in_frame(spec: ModelSpec, target: str, joint: str, local: tuple[float, float]) -> tuple[float, float]:
    """Position of a point fixed in ``joint``'s frame, expressed in ``target``'s frame, with the socket
    (fixed) joints in between at zero. Only valid when every joint between is fixed or the point is its
    origin."""
    x, y = local
    cur = joint
    while cur != target:
        j = spec.joint(cur)
        if j.group != "f" and (x, y) != (0.0, 0.0):
            raise RuntimeError(f"internal: {joint} point is not rigid in the frame of {target}")  # a bug
        px, py, pa = j.placement
        c, sn = math.cos(pa), math.sin(pa)
        x, y = px + c * x - sn * y, py + sn * x + c * y
        if j.parent is None:
            raise RuntimeError(f"internal: {target} is not an ancestor of {joint}")  # a bug
        cur = j.parent
    return x, y


def _side_of(joint: str) -> str | None:
    return (
        joint[-1] if joint[-2:] in ("_l", "_r") and joint.split("_")[0] in ("hip", "knee", "ankle") else None
    )


def _socket_text(spec: ModelSpec) -> str:
    sock = spec.metadata.get("socket", {})
    side, seg, frac = sock.get("side", spec.side), sock.get("segment", "?"), sock.get("fraction")
    if _is_amputee(spec):
        return f"{side} transfemoral socket (residual thigh fraction {frac:g})"
    return f"{side} {seg}" + (f" at {frac:g}" if seg != "hip" and frac is not None else "")


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _planar_poses(spec: ModelSpec, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """World pose (x, y, θ) of every joint frame, vectorised over frames (planar FK of the spec)."""
    poses: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    n = q.shape[0]
    for i, j in enumerate(spec.joints):
        if j.parent is None:
            ox, oy, th = np.zeros(n), np.zeros(n), np.zeros(n)
        else:
            ox, oy, th = poses[j.parent]
        px, py, pa = j.placement
        c, s = np.cos(th), np.sin(th)
        ox, oy, th = ox + c * px - s * py, oy + s * px + c * py, th + pa
        qi = q[:, i]
        if j.kind == "px":
            ox, oy = ox + qi * np.cos(th), oy + qi * np.sin(th)
        elif j.kind == "py":
            ox, oy = ox - qi * np.sin(th), oy + qi * np.cos(th)
        else:
            th = th + j.axis_sign * qi
        poses[j.name] = (ox, oy, th)
    return poses


# ------------------------------------------------------------------------------------------------------------
# landmarks -> q


def _xy(landmarks: Mapping[str, Any], name: str) -> np.ndarray:
    a = np.asarray(landmarks[name], dtype=float)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise ValidationError(
            f"landmark {name} must be an (n, 2) or (n, 3) array of world positions, got shape {a.shape}"
        )
    return a[:, :2]


def coordinates_from_landmarks(
    landmarks: Mapping[str, Any],
    spec_or_model: Any,
    *,
    legs: Sequence[str] = SIDES,
    foot_offset: Mapping[str, float] | None = None,
    source: str = "",
) -> JointCoordinates:
    """Model coordinates q from world-frame landmarks (see the module docstring for definitions and layouts).

    Parameters
    ----------
    landmarks : Mapping[str, array_like of shape (n, 2) or (n, 3)]
        World positions (x forward, y up[, z right]), m, e.g. from
        :func:`mocap_id.kinematics.markers.landmarks`; only x and y are used. Must be finite (fill gaps
        first).
    spec_or_model : ModelSpec or RigidModel
        The full-system model: its layout (amputee or virtual socket, side) and geometry.
    legs : sequence of {"l", "r"}
        Legs with landmarks. One leg = the single-leg layout (the other leg's coordinates are NaN).
    foot_offset : Mapping[str, float], optional
        rad per foot (``l``, ``r``, ``prosthesis_l``, ``prosthesis_r``): heel → toe marker line above the
        sole, subtracted from the foot's angle (``MarkerMap.foot_offset``; default 0).
    source : str
        Trial name for messages.

    Returns
    -------
    JointCoordinates

    Raises
    ------
    MissingFieldError
        A needed landmark is absent (lists the missing landmarks, the coordinates needing them, and the
        landmarks available).
    DataQualityError
        Non-finite landmark samples, or a landmark pair that coincides (zero-length segment).
    ValidationError
        Bad ``legs``, ``foot_offset`` keys or array shapes; a model that is not a full system.
    """
    spec = _spec(spec_or_model)
    legs_t = tuple(dict.fromkeys(legs))
    if not legs_t or any(side not in SIDES for side in legs_t):
        raise ValidationError(f"legs must be some of 'l', 'r'; got {legs!r}")
    fo = dict(foot_offset or {})
    bad = sorted(set(fo) - {"l", "r", "prosthesis_l", "prosthesis_r"})
    if bad:
        raise ValidationError(
            f"foot_offset keys must be l, r, prosthesis_l, prosthesis_r; got {', '.join(bad)}"
        )
    where = f" of trial {source}" if source else ""
    names = spec.coordinate_names
    meas = _measurements(spec)
    points = _landmark_points(spec)

    # what is needed, per coordinate
    hips = [f"hip_{side}" for side in legs_t if f"hip_{side}" in landmarks]
    # one leg without a trunk marker: the HAT is taken upright (base_rz = 0). The subsystem below the socket does
    # not depend on it (its world pose is the thigh's, base_rz + hip), so neither do its moments.
    upright = len(legs_t) == 1 and "shoulder" not in landmarks
    need: dict[str, list[str]] = {
        "base_x": hips or [f"hip_{legs_t[0]}"],
        "base_y": hips or [f"hip_{legs_t[0]}"],
        "base_rz": (hips or [f"hip_{legs_t[0]}"]) + ([] if upright else ["shoulder"]),
    }
    active: list[str] = []
    for j in spec.joints:
        side = _side_of(j.name)
        if side is not None and side in legs_t:
            a, b, _ = meas[j.name]
            need[j.name] = [a, b]
            active.append(j.name)
    absent = {c: [lm for lm in lms if lm not in landmarks] for c, lms in need.items()}
    absent = {c: v for c, v in absent.items() if v}
    if absent:
        lms = list(dict.fromkeys(lm for v in absent.values() for lm in v))
        raise MissingFieldError(
            f"landmarks missing{where} for model '{spec.name}': {', '.join(lms)} (needed by "
            f"{', '.join(absent)}); available: {', '.join(landmarks) or 'none'}. A trial with one leg's "
            "markers only: pass legs=('r',) or ('l',)"
        )
    used = list(dict.fromkeys(hips + ([] if upright else ["shoulder"]) + [lm for c in active for lm in need[c]]))
    xy = {lm: _xy(landmarks, lm) for lm in used}
    n_set = {a.shape[0] for a in xy.values()}
    if len(n_set) != 1:
        raise ValidationError(f"landmarks have different numbers of frames: {sorted(n_set)}")
    n = n_set.pop()
    for lm, a in xy.items():
        badf = np.flatnonzero(~np.isfinite(a).all(1))
        if badf.size:
            raise DataQualityError(
                f"landmark {lm}{where} is not finite in {badf.size} frame(s) (first {badf[0]}, "
                f"last {badf[-1]}): fill or crop the marker gaps first (markers.landmarks)"
            )

    q = np.full((n, len(names)), np.nan)
    orient: dict[str, np.ndarray] = {}
    hip = np.mean([xy[h] for h in hips], axis=0)
    variation: dict[str, float] = {}
    missing: list[str] = []
    for i, j in enumerate(spec.joints):
        parent = orient.get(j.parent, np.zeros(n)) if j.parent is not None else np.zeros(n)
        pa = j.placement[2]
        if j.name in ("base_x", "base_y"):
            if j.placement != (0.0, 0.0, 0.0):
                raise ValidationError(f"model '{spec.name}': {j.name} must be placed at the world origin")
            q[:, i] = hip[:, 0 if j.name == "base_x" else 1]
            orient[j.name] = parent + pa
            continue
        if j.group == "f":  # the socket fixed joint, held at zero
            q[:, i] = 0.0
            orient[j.name] = parent + pa
            continue
        if j.name == "base_rz" and upright:
            q[:, i] = 0.0
            orient[j.name] = parent + pa
            continue
        if j.name != "base_rz" and j.name not in active:
            missing.append(j.name)
            orient[j.name] = np.full(n, np.nan)
            continue
        a, b, fkey = meas[j.name]
        pa_xy = _in_frame(spec, j.name, *points["hip" if a == "hip" else a])
        pb_xy = _in_frame(spec, j.name, *points[b])
        ref = math.atan2(pb_xy[1] - pa_xy[1], pb_xy[0] - pa_xy[0]) + (fo.get(fkey, 0.0) if fkey else 0.0)
        wa = hip if a == "hip" else xy[a]
        w = xy[b] - wa
        length = np.hypot(w[:, 0], w[:, 1])
        if np.any(length < 1e-6):
            k = np.flatnonzero(length < 1e-6)
            raise DataQualityError(
                f"landmarks {a} and {b}{where} coincide in frame(s) {k[0]}..{k[-1]}: the "
                f"orientation of {j.segment or j.name} is undefined"
            )
        variation[f"{a}-{b}"] = float(np.max(np.abs(length - length.mean())))
        phi = np.arctan2(w[:, 1], w[:, 0]) - ref
        qi = np.unwrap(j.axis_sign * _wrap(phi - parent - pa))
        q[:, i] = qi
        orient[j.name] = parent + pa + j.axis_sign * qi

    sub = subsystem_spec(spec)
    sub_names = sub.coordinate_names
    poses = _planar_poses(spec, np.nan_to_num(q, nan=0.0))
    sx, sy, sth = poses[spec.frame("socket").joint]
    fx, fy = spec.frame("socket").position
    socket_world = np.column_stack(
        [sx + np.cos(sth) * fx - np.sin(sth) * fy, sy + np.sin(sth) * fx + np.cos(sth) * fy, sth]
    )
    # The socket pose depends on every coordinate from the base to the socket: NaN if any of them is missing.
    chain = []
    cur: str | None = spec.frame("socket").joint
    while cur is not None:
        chain.append(cur)
        cur = spec.joint(cur).parent
    if any(c in missing for c in chain):
        socket_world[:] = np.nan
    sub_q = np.column_stack([socket_world] + [q[:, names.index(c)] for c in sub_names[3:]])

    amputee = _is_amputee(spec)
    layout = "single-leg" if len(legs_t) == 1 else ("human-prosthesis" if amputee else "virtual-socket")
    notes = [f"model '{spec.name}': socket {_socket_text(spec)}"]
    if missing:
        notes.append(
            f"single-leg trial ({', '.join(legs_t)}): no landmarks for {', '.join(missing)}; they are NaN, "
            "not estimated"
        )
    if upright:
        notes.append("base_rz = 0: no shoulder landmark on this one-leg trial, the HAT is taken upright; hip is the "
                     "thigh's world angle, and the subsystem's moments do not depend on it")
    if len(hips) == 2:
        notes.append("base_x, base_y: mean of the hip_l and hip_r landmarks (the model has one hip point)")
    return JointCoordinates(
        names=names,
        q=q,
        layout=layout,
        socket=_socket_text(spec),
        legs=legs_t,
        missing=tuple(missing),
        socket_world=socket_world,
        subsystem_names=sub_names,
        subsystem_q=sub_q,
        segment_angles={k: v for k, v in orient.items() if spec.joint(k).kind == "rz"},
        length_variation=variation,
        foot_offset=fo,
        notes=tuple(notes),
    )


# ------------------------------------------------------------------------------------------------------------
# static trials and data quality


_PAIRS = (("thigh", "hip", "knee"), ("shank", "knee", "ankle"))


def _sides(landmarks: Mapping[str, Any], *names: str) -> list[str]:
    return [s for s in SIDES if all(f"{n}_{s}" in landmarks for n in names)]


def _dist(landmarks: Mapping[str, Any], a: str, b: str) -> np.ndarray:
    return np.linalg.norm(_xy(landmarks, b) - _xy(landmarks, a), axis=1)


def _hip(landmarks: Mapping[str, Any]) -> np.ndarray | None:
    hips = [_xy(landmarks, f"hip_{s}") for s in SIDES if f"hip_{s}" in landmarks]
    return np.mean(hips, axis=0) if hips else None


def segment_lengths_from_static(
    landmarks: Mapping[str, Any],
    *,
    foot_offset: Mapping[str, float] | None = None,
    floor: float | None = None,
) -> dict[str, float]:
    """Segment lengths for :attr:`Subject.segment_lengths` from a static standing trial (sagittal distances,
    means over frames, averaged over the sides present).

    Parameters
    ----------
    landmarks : Mapping[str, array_like of shape (n, 2) or (n, 3)]
        World positions, m (finite).
    foot_offset : Mapping[str, float], optional
        rad per side, as in :func:`coordinates_from_landmarks` (the heel → toe line above the sole).
    floor : float, optional
        World y of the floor, m. Given: ``ankle_height`` = ankle above the floor; else above the heel → toe
        marker line (markers taken as on the sole).

    Returns
    -------
    dict
        Some of ``thigh`` (hip–knee), ``shank`` (knee–ankle), ``hat`` (hip–shoulder, hip = mean of the hips),
        ``foot`` (heel–toe along the sole), ``heel`` (heel behind the ankle along the sole), ``ankle_height``:
        whichever the landmarks allow. m.
    """
    fo = foot_offset or {}
    out: dict[str, float] = {}
    for key, a, b in _PAIRS:
        sides = _sides(landmarks, a, b)
        if sides:
            out[key] = float(np.mean([_dist(landmarks, f"{a}_{s}", f"{b}_{s}").mean() for s in sides]))
    hip = _hip(landmarks)
    if hip is not None and "shoulder" in landmarks:
        out["hat"] = float(np.linalg.norm(_xy(landmarks, "shoulder") - hip, axis=1).mean())
    feet, heels, heights = [], [], []
    for s in _sides(landmarks, "heel", "toe"):
        heel, toe = _xy(landmarks, f"heel_{s}"), _xy(landmarks, f"toe_{s}")
        d = toe - heel
        ang = np.arctan2(d[:, 1], d[:, 0]) - fo.get(s, 0.0)
        u = np.column_stack([np.cos(ang), np.sin(ang)])  # sole direction
        nrm = np.column_stack([-u[:, 1], u[:, 0]])
        feet.append(float(np.mean(np.sum(d * u, axis=1))))
        if f"ankle_{s}" in landmarks:
            r = _xy(landmarks, f"ankle_{s}") - heel
            heels.append(float(np.mean(np.sum(r * u, axis=1))))
            heights.append(
                float(np.mean(_xy(landmarks, f"ankle_{s}")[:, 1] - floor))
                if floor is not None
                else float(np.mean(np.sum(r * nrm, axis=1)))
            )
    if feet:
        out["foot"] = float(np.mean(feet))
    if heels:
        out["heel"] = float(np.mean(heels))
        out["ankle_height"] = float(np.mean(heights))
    return out


def foot_offsets_from_static(landmarks: Mapping[str, Any]) -> dict[str, float]:
    """Foot offsets (rad) from a static standing trial, soles flat on the floor: the mean angle of the heel →
    toe line above the horizontal, per foot (``l``, ``r``; ``prosthesis_l``/``_r`` from
    ``pheel``/``ptoe``)."""
    out: dict[str, float] = {}
    for s in SIDES:
        for key, heel, toe in ((s, f"heel_{s}", f"toe_{s}"), (f"prosthesis_{s}", f"pheel_{s}", f"ptoe_{s}")):
            if heel in landmarks and toe in landmarks:
                d = _xy(landmarks, toe) - _xy(landmarks, heel)
                out[key] = float(np.mean(np.arctan2(d[:, 1], d[:, 0])))
    return out


def segment_length_variation(
    landmarks: Mapping[str, Any], pairs: Iterable[tuple[str, str]] | None = None
) -> dict[str, float]:
    """Max |distance(t) − mean distance| (m) of landmark pairs on one rigid segment: skin motion and
    joint-centre error as seen by a rigid-segment model. Default pairs: hip–shoulder, hip–knee, knee–ankle,
    heel–toe per side, and the prosthesis pairs, whichever are present. Keys ``"a-b"``."""
    if pairs is None:
        pairs = [
            (f"{a}_{s}", f"{b}_{s}")
            for s in SIDES
            for a, b in (
                ("hip", "knee"),
                ("knee", "ankle"),
                ("heel", "toe"),
                ("socket", "pknee"),
                ("pknee", "pankle"),
                ("pheel", "ptoe"),
            )
        ]
        pairs = [p for p in pairs if p[0] in landmarks and p[1] in landmarks]
        if _hip(landmarks) is not None and "shoulder" in landmarks:
            pairs.insert(0, ("hip", "shoulder"))
    out = {}
    for a, b in pairs:
        if a == "hip":
            hip = _hip(landmarks)
            if hip is None:
                raise MissingFieldError("segment_length_variation: no hip_l/hip_r landmark for 'hip'")
            d = np.linalg.norm(_xy(landmarks, b) - hip, axis=1)
        else:
            for lm in (a, b):
                if lm not in landmarks:
                    raise MissingFieldError(
                        f"segment_length_variation: no landmark '{lm}'; have {', '.join(landmarks)}"
                    )
            d = _dist(landmarks, a, b)
        out[f"{a}-{b}"] = float(np.max(np.abs(d - d.mean())))
    return out


# ------------------------------------------------------------------------------------------------------------
# q -> landmarks (Pinocchio forward kinematics; the inverse used by tests)


def landmarks_from_coordinates(
    spec_or_model: Any, q: Any, *, legs: Sequence[str] = SIDES
) -> dict[str, np.ndarray]:
    """World landmarks (n, 3) of the model at coordinates ``q`` (n, nq) by Pinocchio forward kinematics.

    Landmarks: ``hip_<s>`` (hip joint origins), ``shoulder`` (frame ``shoulder``), per leg in ``legs``:
    ``knee_<s>``/``ankle_<s>`` (joint origins), ``heel_<s>``/``toe_<s>`` (frames ``foot_<s>_heel``/``_toe``);
    for the prosthesis side of an amputee model ``socket_<s>`` (frame ``socket``), ``socket_axis_<s>`` (0.1 m
    along the socket frame's −y), ``pknee_<s>``, ``pankle_<s>``, ``pheel_<s>``, ``ptoe_<s>``. z = 0.
    """
    import pinocchio as pin

    from mocap_id.model.build import RigidModel, build

    spec = _spec(spec_or_model)
    rm = spec_or_model if isinstance(spec_or_model, RigidModel) else build(spec)
    qq = np.atleast_2d(np.asarray(q, dtype=float))
    if qq.shape[1] != rm.model.nq or not np.isfinite(qq).all():
        raise ValidationError(f"q must be a finite (n, {rm.model.nq}) array, got shape {qq.shape}")
    data = rm.model.createData()
    s = spec.side
    joints: dict[str, str] = {f"hip_{side}": f"hip_{side}" for side in SIDES}
    frames: dict[str, tuple[str, tuple[float, float]]] = {"shoulder": ("shoulder", (0.0, 0.0))}
    for side in legs:
        pre = "p" if _is_amputee(spec) and side == s else ""
        joints[f"{pre}knee_{side}"] = f"knee_{side}"
        joints[f"{pre}ankle_{side}"] = f"ankle_{side}"
        frames[f"{pre}heel_{side}"] = (f"foot_{side}_heel", (0.0, 0.0))
        frames[f"{pre}toe_{side}"] = (f"foot_{side}_toe", (0.0, 0.0))
        if pre:
            frames[f"socket_{side}"] = ("socket", (0.0, 0.0))
            frames[f"socket_axis_{side}"] = ("socket", _SOCKET_AXIS_POINT)
    out = {k: np.zeros((qq.shape[0], 3)) for k in (*joints, *frames)}
    for i, qi in enumerate(qq):
        pin.framesForwardKinematics(rm.model, data, qi)
        for k, jn in joints.items():
            out[k][i] = data.oMi[rm.joint_id[jn]].translation
        for k, (fn, local) in frames.items():
            out[k][i] = data.oMf[rm.frame_id[fn]].act(np.array([local[0], local[1], 0.0]))
    return out
