"""OpenSim inverse-kinematics coordinates → the model's generalized coordinates q
(docs/THEORY.md §Pipeline item 3, docs/NOTATION.md §Conventions).

An OpenSim IK result (``*_ik.mot``) already holds joint angles; what differs from the project's q is where the
floating base is, what the trunk angle is relative to, and the zero of the foot. This module maps them
explicitly, at the edge (docs/NOTATION.md §Foreign conventions), for the gait2392 and Rajagopal families of
models:

* ``base_x, base_y`` — the model's base is the **hip joint centre**, OpenSim's ``pelvis_tx, pelvis_ty`` locate
  the pelvis origin (mid-ASIS level in these models, well above and ahead of the hips). The hip centre in
  ground is ``(pelvis_tx, pelvis_ty) + R(pelvis_tilt) · (dx, dy)`` with ``(dx, dy)`` the hip joints'
  location in the pelvis frame (:data:`HIP_OFFSETS_M`; the *scaled* model's value is the right one). The
  sagittal model has one hip point: the two OpenSim hips differ only in z (±0.0835 m in gait2392), so they
  coincide in x–y.
* ``base_rz`` — the HAT (head-arms-trunk) pitch, 0 upright, + leaning back. OpenSim splits it between the
  pelvis and the torso: ``base_rz = pelvis_tilt + Σ lumbar`` (``lumbar_extension`` by default). Both are
  rotations about OpenSim's ground / pelvis z axis, which points to the subject's right like the project's
  +z, so a positive value has the same sense as base_rz (checked against OpenSim itself in
  ``tests/test_ik.py``). Without a lumbar column the HAT moves with the pelvis (said in the notes).
* ``hip_<s>`` — OpenSim's ``hip_flexion`` is the thigh relative to the **pelvis**; the project's hip is the
  thigh relative to the **HAT**: ``hip = hip_flexion − Σ lumbar``, so that the thigh's world angle
  ``base_rz + hip = pelvis_tilt + hip_flexion`` is OpenSim's.
* ``knee_<s>`` — as the coordinate map gave it (the gait2392 map already flips OpenSim's extension-positive
  knee to flexion +).
* ``ankle_<s>`` — OpenSim's ``ankle_angle`` is 0 with the foot in the model's default pose, taken here as the
  project's zero (sole level with the shank vertical). It is an assumption about the model's foot geometry
  (roughly true of gait2392 and Rajagopal). Where it does not hold, ``foot_angle_offset`` (rad, per side) is
  the sole's toe-down angle below level at OpenSim's ankle zero with the shank vertical, and is subtracted:
  ``ankle = ankle_angle − offset`` — the same sense as the landmark path's ``foot_offset`` (a reference
  line's angle above the sole, subtracted; here the reference is OpenSim's level default foot). gait2392's
  ankle axis is oblique; its angle is used as the sagittal dorsiflexion.
* the socket fixed joint: ``socket_*`` = 0. On a human–prosthesis model the prosthesis knee and ankle come
  from the mapped ``knee_<s>``/``ankle_<s>`` columns (a coordinate map renames an OpenSim prosthesis model's
  columns to these; they are taken as the model's joint coordinates, same zero and sense) and the residual
  hip from ``hip_<s>``; an able-bodied model with a virtual socket takes the anatomical angles.
* a single leg (``legs=("r",)``): the other leg's coordinates are NaN and listed in ``missing`` — never
  invented.

Out-of-plane coordinates (``pelvis_list``, ``pelvis_rotation``, hip adduction and rotation, ``pelvis_tz``, …)
are ignored, as the tool is sagittal-plane only. Their effect on the hip-centre midpoint is second order
(about 1 mm at 10° of pelvis list and rotation); a subject facing away from +x (|pelvis_rotation| > 45°) is
warned about, because pelvis_tilt is then no longer a rotation about the subject's mediolateral axis.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.kinematics.coordinates import (
    JointCoordinates,
    _is_amputee,
    _planar_poses,
    _side_of,
    _socket_text,
    _spec,
)
from mocap_id.model.spec import SIDES, subsystem_spec

__all__ = ["GENERIC_HEIGHT_M", "HIP_OFFSETS_M", "coordinates_from_ik", "scaled_hip_offset"]

#: Hip joint centre in the (unscaled) pelvis frame, (x, y) m, per OpenSim model family, keyed like the shipped
#: coordinate maps of :func:`mocap_id.io.opensim.read_mot`: gait2392 / gait2354 / gait10dof18musc
#: ``hip_r`` location_in_parent (−0.0707, −0.0661, 0.0835); Rajagopal2015 (and LaiUhlrich2022)
#: (−0.0563, −0.0785, 0.0773). The z component is ± per side and drops out of the sagittal midpoint.
#: A scaled model's pelvis scales these: pass its own values for a subject.
HIP_OFFSETS_M: Mapping[str, tuple[float, float]] = {
    "opensim_gait2392": (-0.0707, -0.0661),
    "opensim_rajagopal": (-0.0563, -0.0785),
}

#: Stature, m, of the subject each generic model represents (its unscaled pelvis): gait2392 1.80 m (Delp et al.
#: 1990, Anderson & Pandy 1999, as documented with OpenSim's gait models); Rajagopal et al. (2016) 1.70 m.
#: Without a scaled model, :func:`scaled_hip_offset` scales the hip offset by the subject's height over this.
GENERIC_HEIGHT_M: Mapping[str, float] = {"opensim_gait2392": 1.80, "opensim_rajagopal": 1.70}


def scaled_hip_offset(model_family: str, height_m: float) -> tuple[tuple[float, float], str]:
    """The generic model's hip offset (:data:`HIP_OFFSETS_M`) scaled by ``height_m`` / the generic subject's
    stature (:data:`GENERIC_HEIGHT_M`), and a note saying so. A height ratio is what scaling from height and
    mass can give; a model scaled from markers (its pelvis width and depth) is closer (pass its own offset)."""
    (dx, dy), _ = _hip_offset(model_family)
    k = float(height_m) / GENERIC_HEIGHT_M[model_family]
    return (dx * k, dy * k), (f"the {model_family} generic offset ({dx:g}, {dy:g}) m scaled by height "
                              f"{float(height_m):.3f} / {GENERIC_HEIGHT_M[model_family]:.2f} m")

_DEFAULT_MAP = "opensim_gait2392"  # mocap_id.io.opensim.DEFAULT_COORDINATE_MAP (not imported: core, no I/O)
_PELVIS = ("pelvis_tx", "pelvis_ty", "pelvis_tilt")
_FACING_LIMIT_RAD = math.radians(45.0)


def _hip_offset(hip_offset_m: Any) -> tuple[tuple[float, float], str]:
    if isinstance(hip_offset_m, str):
        if hip_offset_m not in HIP_OFFSETS_M:
            raise ValidationError(
                f"hip_offset_m={hip_offset_m!r}: expected one of {', '.join(map(repr, HIP_OFFSETS_M))} or an "
                "(x, y) offset in m of the hip joint centre in the pelvis frame"
            )
        return HIP_OFFSETS_M[hip_offset_m], f"the {hip_offset_m} default"
    try:
        dx, dy = (float(v) for v in hip_offset_m)
    except (TypeError, ValueError):
        raise ValidationError(
            f"hip_offset_m={hip_offset_m!r}: expected an (x, y) offset in m of the hip joint centre in the "
            f"pelvis frame, or one of {', '.join(map(repr, HIP_OFFSETS_M))}"
        ) from None
    if not (math.isfinite(dx) and math.isfinite(dy)):
        raise ValidationError(f"hip_offset_m={hip_offset_m!r}: expected finite values in m")
    return (dx, dy), "given"


def coordinates_from_ik(
    coords: Mapping[str, Any],
    spec_or_model: Any,
    *,
    hip_offset_m: tuple[float, float] | str = _DEFAULT_MAP,
    lumbar: Sequence[str] = ("lumbar_extension",),
    foot_angle_offset: Mapping[str, float] | None = None,
    legs: Sequence[str] = SIDES,
    pelvis: tuple[str, str, str] = _PELVIS,
    source: str = "",
    axis_offsets: Mapping[str, float] | None = None,
    hip_offset_note: str | None = None,
) -> JointCoordinates:
    """Model coordinates q from OpenSim IK coordinates (see the module docstring for the definitions).

    Parameters
    ----------
    coords : Mapping[str, array_like of shape (n,)]
        ``Trial.coordinates`` of :func:`mocap_id.io.opensim.read_mot`: rad and m, joint angles already renamed
        and sign-flipped by the coordinate map (``hip_r``, ``knee_r``, ``ankle_r``, ``hip_l``, …), the
        unmapped columns under their file names (``pelvis_tx``, ``pelvis_ty``, ``pelvis_tilt``,
        ``lumbar_extension``, …). Other keys (``time``, arm coordinates) are ignored.
    spec_or_model : ModelSpec or RigidModel
        The full-system model: its layout (amputee or virtual socket, side) and coordinate order.
    hip_offset_m : (float, float) or str
        Hip joint centre (x, y) in the pelvis frame, m, or a key of :data:`HIP_OFFSETS_M`
        (``"opensim_gait2392"``, the default, or ``"opensim_rajagopal"`` — the same names as the coordinate
        maps). A scaled model's offset is its generic one times the pelvis scale factors.
    lumbar : sequence of str
        Columns whose sum is the trunk's extension relative to the pelvis (rad, + backward about +z). Those
        present are used; ``()`` or none present: the HAT moves with the pelvis.
    foot_angle_offset : Mapping[str, float], optional
        rad per side (``"l"``, ``"r"``): the sole's toe-down angle below level at OpenSim's ankle zero with
        the shank vertical, subtracted from the ankle angle (``ankle = ankle_angle − offset``). Default 0
        (the model's default foot pose is taken as sole level).
    legs : sequence of {"l", "r"}
        Legs with coordinates. One leg = the single-leg layout (the other leg's coordinates NaN).
    pelvis : (str, str, str)
        Names of the pelvis x translation (m), y translation (m) and tilt (rad) columns.
    source : str
        Trial name for messages.
    axis_offsets : Mapping[str, float], optional
        rad, ``"thigh"`` and ``"shank"``: the angle of the model's segment axis (hip → knee, knee → ankle) from
        OpenSim's femur / tibia frame, + counter-clockwise about +z (x forward, y up), as a scaled model's
        reader gives them (:func:`mocap_id.io.opensim.osim_model.read_osim_subject`). Applied so each model
        segment lies where OpenSim's body does: hip += a_thigh, knee += a_thigh − a_shank (knee about −z),
        ankle −= a_shank (the foot keeps the talus frame). Default 0.
    hip_offset_note : str, optional
        Where ``hip_offset_m`` came from, for the notes (default: "given" or the family's name).

    Returns
    -------
    JointCoordinates
        ``q`` (n, nq) in the model's order; ``socket_world`` and ``subsystem_q`` as for landmarks;
        ``segment_angles`` (world angle of every revolute joint frame); ``length_variation`` empty (no
        markers); ``foot_offset`` the foot angle offsets subtracted, per side with an ankle; ``notes`` say
        which hip offset and lumbar columns were used and which columns were not.

    Raises
    ------
    MissingFieldError
        A required column is absent (lists the missing columns, the coordinates needing them, and the columns
        available; hints at the coordinate map when OpenSim's own joint names are present).
    DataQualityError
        A used column has non-finite samples.
    ValidationError
        Bad ``legs``, ``foot_offset`` keys, ``hip_offset_m`` or array shapes; a model that is not a full
        system, or with a coordinate this mapping does not know.

    Warns
    -----
    UserWarning
        ``pelvis_rotation`` present with a circular mean beyond ±45°: the subject does not face +x.
    """
    if not isinstance(coords, Mapping):
        raise ValidationError(
            f"coords must map column names to (n,) arrays (e.g. read_mot(...).coordinates), got "
            f"{type(coords).__name__}"
        )
    spec = _spec(spec_or_model)
    legs_t = tuple(dict.fromkeys(legs))
    if not legs_t or any(side not in SIDES for side in legs_t):
        raise ValidationError(f"legs must be some of 'l', 'r'; got {legs!r}")
    fo = {str(k): float(v) for k, v in dict(foot_angle_offset or {}).items()}
    bad = sorted(set(fo) - set(SIDES))
    if bad or not all(math.isfinite(v) for v in fo.values()):
        raise ValidationError(
            "foot_angle_offset must map 'l'/'r' to finite angles in rad; got "
            f"{dict(foot_angle_offset or {})!r}"
        )
    (dx, dy), offset_from = _hip_offset(hip_offset_m)
    if hip_offset_note:
        offset_from = hip_offset_note
    ax = {str(k): float(v) for k, v in dict(axis_offsets or {}).items()}
    if set(ax) - {"thigh", "shank"} or not all(math.isfinite(v) and abs(v) < 0.5 for v in ax.values()):
        raise ValidationError(f"axis_offsets must map 'thigh'/'shank' to finite angles below 0.5 rad; got "
                              f"{dict(axis_offsets or {})!r}")
    a_t, a_s = ax.get("thigh", 0.0), ax.get("shank", 0.0)
    if isinstance(lumbar, str):
        lumbar = (lumbar,)
    if len(pelvis) != 3 or not all(isinstance(c, str) for c in pelvis):
        raise ValidationError(f"pelvis must name the (x, y, tilt) columns; got {pelvis!r}")
    where = f" of trial {source}" if source else ""
    names = spec.coordinate_names
    tx_c, ty_c, tilt_c = pelvis

    # what is needed, per coordinate
    need: dict[str, list[str]] = {"base_x": [tx_c, tilt_c], "base_y": [ty_c, tilt_c], "base_rz": [tilt_c]}
    active: list[str] = []
    for j in spec.joints:
        if j.name in need or j.group == "f":
            continue
        side = _side_of(j.name)
        if side is None or j.kind != "rz":
            raise ValidationError(
                f"model '{spec.name}': coordinate {j.name} has no OpenSim IK counterpart in this mapping "
                "(expected base_*, socket_*, hip_/knee_/ankle_<l|r>)"
            )
        if side in legs_t:
            need[j.name] = [j.name]
            active.append(j.name)
    absent = {c: [col for col in cols if col not in coords] for c, cols in need.items()}
    absent = {c: v for c, v in absent.items() if v}
    if absent:
        wanted = {col for v in absent.values() for col in v}
        cols = [col for col in dict.fromkeys([tx_c, ty_c, tilt_c, *active]) if col in wanted]
        hint = ""
        raw = [c for c in cols if c.split("_")[0] in ("hip", "knee", "ankle")]
        if any(
            f"{c.split('_')[0]}_{'flexion' if c.startswith('hip') else 'angle'}_{c[-1]}" in coords
            for c in raw
        ):
            hint = (
                " — OpenSim's own joint names are present: read the file with read_mot and a coordinate map "
                "(opensim_gait2392 or opensim_rajagopal) so they become hip_<s>, knee_<s>, ankle_<s>"
            )
        elif raw:
            hint = ". A trial with one leg's coordinates only: pass legs=('r',) or ('l',)"
        raise MissingFieldError(
            f"IK coordinates missing{where} for model '{spec.name}': {', '.join(cols)} (needed by "
            f"{', '.join(absent)}); available: {', '.join(coords) or 'none'}{hint}"
        )
    lumbar_used = [c for c in lumbar if c in coords]
    lumbar_absent = [c for c in lumbar if c not in coords]
    used = list(dict.fromkeys([tx_c, ty_c, tilt_c, *lumbar_used, *active]))
    arr: dict[str, np.ndarray] = {}
    for c in used:
        a = np.asarray(coords[c], dtype=float)
        if a.ndim != 1:
            raise ValidationError(f"IK coordinate {c}{where} must be a (n,) array, got shape {a.shape}")
        arr[c] = a
    n_set = {a.shape[0] for a in arr.values()}
    if len(n_set) != 1:
        lengths = ", ".join(f"{c} {a.shape[0]}" for c, a in arr.items())
        raise ValidationError(f"IK coordinates{where} have different numbers of frames: {lengths}")
    n = n_set.pop()
    for c, a in arr.items():
        badf = np.flatnonzero(~np.isfinite(a))
        if badf.size:
            raise DataQualityError(
                f"IK coordinate {c}{where} is not finite in {badf.size} frame(s) (first {badf[0]}, last "
                f"{badf[-1]}); expected a complete IK result (crop or fill the frames first)"
            )
    if "pelvis_rotation" in coords:
        rot = np.asarray(coords["pelvis_rotation"], dtype=float)
        rot = rot[np.isfinite(rot)]
        facing = float(np.angle(np.mean(np.exp(1j * rot)))) if rot.size else 0.0  # circular: ±180° alike
        if abs(facing) > _FACING_LIMIT_RAD:
            warnings.warn(
                f"IK coordinates{where}: mean pelvis_rotation is {math.degrees(facing):.0f} "
                "deg — the subject does not face OpenSim's +x, so pelvis_tilt is not the sagittal pitch and "
                "the sagittal projection is wrong; rotate the IK's ground frame so that x is the direction "
                "of progression",
                stacklevel=2,
            )

    tilt = arr[tilt_c]
    lumb = np.sum([arr[c] for c in lumbar_used], axis=0) if lumbar_used else np.zeros(n)
    c_t, s_t = np.cos(tilt), np.sin(tilt)
    hip_x = arr[tx_c] + c_t * dx - s_t * dy
    hip_y = arr[ty_c] + s_t * dx + c_t * dy
    ankle_offset: dict[str, float] = {}

    q = np.full((n, len(names)), np.nan)
    orient: dict[str, np.ndarray] = {}
    missing: list[str] = []
    for i, j in enumerate(spec.joints):
        parent = orient[j.parent] if j.parent is not None else np.zeros(n)
        pa = j.placement[2]
        if j.name in ("base_x", "base_y"):
            if j.placement != (0.0, 0.0, 0.0):
                raise ValidationError(f"model '{spec.name}': {j.name} must be placed at the world origin")
            q[:, i] = hip_x if j.name == "base_x" else hip_y
        elif j.name == "base_rz":
            q[:, i] = tilt + lumb
        elif j.group == "f":  # the socket fixed joint, held at zero
            q[:, i] = 0.0
        elif j.name not in active:
            missing.append(j.name)
        else:
            joint, side = j.name.split("_")[0], j.name[-1]
            v = arr[j.name]
            if joint == "hip":
                v = v - lumb + a_t
            elif joint == "knee":
                v = v + a_t - a_s
            elif joint == "ankle":
                ankle_offset[side] = fo.get(side, 0.0)
                v = v - ankle_offset[side] - a_s
            q[:, i] = v
        orient[j.name] = parent + pa + (j.axis_sign * q[:, i] if j.kind == "rz" else 0.0)

    sub_names = subsystem_spec(spec).coordinate_names
    poses = _planar_poses(spec, np.nan_to_num(q, nan=0.0))
    sock = spec.frame("socket")
    sx, sy, sth = poses[sock.joint]
    fx, fy = sock.position
    socket_world = np.column_stack(
        [sx + np.cos(sth) * fx - np.sin(sth) * fy, sy + np.sin(sth) * fx + np.cos(sth) * fy, sth]
    )
    chain: list[str] = []
    cur: str | None = sock.joint
    while cur is not None:
        chain.append(cur)
        cur = spec.joint(cur).parent
    if any(c in missing for c in chain):
        socket_world[:] = np.nan
    sub_q = np.column_stack([socket_world] + [q[:, names.index(c)] for c in sub_names[3:]])

    layout = (
        "single-leg" if len(legs_t) == 1 else ("human-prosthesis" if _is_amputee(spec) else "virtual-socket")
    )
    notes = [
        f"model '{spec.name}': socket {_socket_text(spec)}",
        (
            f"base_x, base_y: hip joint centre = ({tx_c}, {ty_c}) + R({tilt_c}) · ({dx:g}, {dy:g}) m "
            f"({offset_from} hip offset in the pelvis frame); the two OpenSim hips coincide in the sagittal "
            "plane"
        ),
    ]
    if a_t or a_s:
        notes.append(f"segment axes from the model: thigh {math.degrees(a_t):+.2f} deg, shank "
                     f"{math.degrees(a_s):+.2f} deg from OpenSim's femur / tibia frames (hip += thigh, knee += "
                     "thigh − shank, ankle −= shank)")
    if lumbar_used:
        notes.append(
            f"base_rz = {tilt_c} + {' + '.join(lumbar_used)} (HAT pitch); hip = hip_flexion − "
            f"{' − '.join(lumbar_used)} (thigh relative to the HAT)"
        )
    else:
        notes.append(
            f"no lumbar column ({', '.join(lumbar) or 'none asked'}): the HAT moves with the pelvis, "
            f"base_rz = {tilt_c} and hip = hip_flexion"
        )
    if lumbar_used and lumbar_absent:
        notes.append(f"lumbar columns absent and not used: {', '.join(lumbar_absent)}")
    if ankle_offset:
        notes.append(
            "ankle: OpenSim's ankle_angle 0 (the model's default foot pose) taken as sole level; offsets "
            "subtracted " + ", ".join(f"{s} {v:g} rad" for s, v in sorted(ankle_offset.items()))
        )
    if missing:
        notes.append(
            f"single-leg trial ({', '.join(legs_t)}): no IK coordinates for {', '.join(missing)}; they are "
            "NaN, not estimated"
        )
    unused = [c for c in coords if c not in used and c != "time"]
    if unused:
        notes.append(f"columns not used (out of plane or not part of the model): {', '.join(unused)}")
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
        length_variation={},
        foot_offset=dict(ankle_offset),
        notes=tuple(notes),
    )
