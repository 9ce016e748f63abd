"""A subject from a scaled OpenSim model (``.osim``): body masses, COMs, inertias and joint locations projected
onto the sagittal model (docs/FORMATS.md §OpenSim model as subject, docs/THEORY.md §Model).

The XML is read with :mod:`defusedxml` (no entity expansion, no DTD, no external reference: a hostile file fails
at once and nothing else is read); OpenSim itself is not needed. The model is posed with every coordinate at 0
(OpenSim 4 layout: ``BodySet``, ``JointSet`` with ``PhysicalOffsetFrame`` parent/child frames; ``CustomJoint``
spatial transforms with ``Constant``, ``LinearFunction``, ``SimmSpline``, ``PolynomialFunction`` and
``MultiplierFunction`` — what ScaleTool writes — ``PinJoint``, ``UniversalJoint``, ``WeldJoint``).

Projection (x forward, y up, the pelvis frame at its zero pose):

* legs: per side, the femur is the pelvis's child body whose subtree holds most bodies, the tibia the femur's
  such child, the foot root (talus) the tibia's. **Thigh** = femur + its other children (patella), **shank** =
  tibia + its other children, **foot** = the foot root's subtree (talus + calcn + toes), **HAT** = everything
  else (pelvis + torso + head + arms). Each lump's mass is the sum, its COM the mass-weighted mean and its Izz
  the bodies' own Izz plus the parallel-axis terms in the x–y plane. The two sides are averaged (the planar
  model has one leg geometry); their difference is reported.
* knee: a coupled knee (Rajagopal's walker knee, gait2392's spline knee) moves the tibia along a path that
  depends on the knee angle. The planar model has a pin: the pin is the point fixed in both femur and tibia
  that best follows that path (least squares over :data:`KNEE_FIT_RANGE_DEG`, the loaded range of walking and
  running); the fit's residual (mm) is reported with the path's own excursion.
* segment axes: the model's thigh axis runs hip → knee pin, its shank axis knee pin → ankle, each slightly
  rotated from OpenSim's femur / tibia frame; the angles (``axis_offsets_rad``) are applied to the IK
  coordinates (:func:`mocap_id.kinematics.ik.coordinates_from_ik`) so the segments sit where OpenSim has them.
* the hip joint centre in the pelvis frame (``hip_offset_m``) is taken for the IK route's base.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from mocap_id.errors import InputFileError, MissingFieldError, MissingFileError, ValidationError

__all__ = ["KNEE_FIT_RANGE_DEG", "read_osim_subject"]

KNEE_FIT_RANGE_DEG = (0.0, 45.0)
"""Knee flexion range (deg) over which the pin knee is fitted to the coupled knee's path: stance in walking
(0–25°) and running (to ~45°), where the ground reaction makes the knee centre matter."""

_MAX_BYTES = 50_000_000  # a full-body model with muscles is a few MB


def _parse(p: Path):
    import defusedxml
    import defusedxml.ElementTree as DET

    if not p.exists():
        raise MissingFileError(f"OpenSim model '{p}' does not exist")
    if not p.is_file():
        raise InputFileError(f"OpenSim model path '{p}' is not a file")
    size = p.stat().st_size
    if size > _MAX_BYTES:
        raise InputFileError(f"OpenSim model '{p}' is {size} bytes (limit {_MAX_BYTES}); is it a model file?")
    try:
        return DET.fromstring(p.read_bytes(), forbid_dtd=True)
    except (defusedxml.DTDForbidden, defusedxml.EntitiesForbidden, defusedxml.ExternalReferenceForbidden) as exc:
        raise InputFileError(f"OpenSim model '{p}' declares a DTD or entities ({type(exc).__name__}); they are "
                             "refused (never expanded or fetched): an OpenSim model has none") from None
    except DET.ParseError as exc:
        raise InputFileError(f"OpenSim model '{p}' is not well-formed XML: {exc}") from None


def _nums(text: str | None, n: int, where: str) -> np.ndarray:
    try:
        v = np.array([float(t) for t in (text or "").split()], float)
    except ValueError:
        raise InputFileError(f"{where}: expected {n} numbers, got {text!r}") from None
    if v.size != n or not np.isfinite(v).all():
        raise InputFileError(f"{where}: expected {n} finite numbers, got {text!r}")
    return v


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _xyz(o: np.ndarray) -> np.ndarray:
    """OpenSim's body-fixed X-Y-Z orientation angles → rotation matrix."""
    return _rot(np.array([1.0, 0, 0]), o[0]) @ _rot(np.array([0, 1.0, 0]), o[1]) @ _rot(np.array([0, 0, 1.0]), o[2])


def _T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _inv(T: np.ndarray) -> np.ndarray:
    R, t = T[:3, :3], T[:3, 3]
    return _T(R.T, -R.T @ t)


class _Function:
    """An OpenSim function of one coordinate (the ones ScaleTool and the gait models write)."""

    def __init__(self, elem: Any, where: str):
        self.kind = elem.tag
        self.where = where
        if self.kind == "Constant":
            self.c = float(_nums(elem.findtext("value"), 1, where)[0])
        elif self.kind == "LinearFunction":
            self.ab = _nums(elem.findtext("coefficients"), 2, where)
        elif self.kind == "PolynomialFunction":
            t = (elem.findtext("coefficients") or "").split()
            self.poly = _nums(" ".join(t), len(t), where)
        elif self.kind in ("SimmSpline", "NaturalCubicSpline"):
            x = (elem.findtext("x") or "").split()
            self.x = _nums(" ".join(x), len(x), where)
            self.y = _nums(elem.findtext("y"), len(x), where)
            from scipy.interpolate import CubicSpline

            self.spline = CubicSpline(self.x, self.y, bc_type="natural")
        elif self.kind == "MultiplierFunction":
            inner = [c for c in elem.find("function") if isinstance(c.tag, str)] if elem.find("function") is not None \
                else []
            if not inner:
                raise InputFileError(f"{where}: MultiplierFunction without a function")
            self.inner = _Function(inner[0], where)
            self.scale = float(_nums(elem.findtext("scale"), 1, where)[0])
        else:
            raise ValidationError(f"{where}: function {self.kind} is not supported (Constant, LinearFunction, "
                                  "PolynomialFunction, SimmSpline, NaturalCubicSpline, MultiplierFunction)")

    def __call__(self, q: float) -> float:
        if self.kind == "Constant":
            return self.c
        if self.kind == "LinearFunction":
            return float(self.ab[0] * q + self.ab[1])
        if self.kind == "PolynomialFunction":
            return float(np.polyval(self.poly, q))
        if self.kind == "MultiplierFunction":
            return self.scale * self.inner(q)
        return float(self.spline(q))


class _Joint:
    def __init__(self, elem: Any, where: str):
        self.name, self.kind = elem.get("name"), elem.tag
        frames = {f.get("name"): f for f in elem.findall("frames/PhysicalOffsetFrame")}

        def frame(tag: str):
            ref = (elem.findtext(tag) or "").strip()
            f = frames.get(ref)
            if f is None:
                # OpenSim 4: the socket names a frame of this joint, or a body directly
                body = ref.split("/")[-1]
                return body, np.eye(4)
            body = (f.findtext("socket_parent") or "").strip().split("/")[-1]
            return body, _T(_xyz(_nums(f.findtext("orientation") or "0 0 0", 3, f"{where} frame {f.get('name')}")),
                            _nums(f.findtext("translation") or "0 0 0", 3, f"{where} frame {f.get('name')}"))

        self.parent, self.X_parent = frame("socket_parent_frame")
        self.child, self.X_child = frame("socket_child_frame")
        if not self.parent or not self.child:
            raise InputFileError(f"{where}: joint {self.name!r} has no parent or child frame (OpenSim 4 format "
                                 "with socket_parent_frame / socket_child_frame expected)")
        self.coords = [c.get("name") for c in elem.findall("coordinates/Coordinate")]
        self.axes: list[tuple[str, np.ndarray, str | None, _Function | None]] = []
        st = elem.find("SpatialTransform")
        if self.kind == "CustomJoint":
            if st is None:
                raise InputFileError(f"{where}: CustomJoint {self.name!r} has no SpatialTransform")
            for ta in st.findall("TransformAxis"):
                cname = (ta.findtext("coordinates") or "").strip() or None
                fn = [c for c in ta if isinstance(c.tag, str) and c.tag not in ("coordinates", "axis")]
                f = _Function(fn[0], f"{where} joint {self.name} {ta.get('name')}") if fn else None
                self.axes.append((ta.get("name") or "", _nums(ta.findtext("axis"), 3, f"{where} {ta.get('name')}"),
                                  cname, f))

    def transform(self, q: dict[str, float]) -> np.ndarray:
        """X_FM: the child frame in the parent frame at coordinates ``q`` (0 where not given)."""
        if self.kind == "PinJoint":
            return _T(_rot(np.array([0, 0, 1.0]), q.get(self.coords[0], 0.0) if self.coords else 0.0), np.zeros(3))
        if self.kind == "UniversalJoint":
            a, b = (q.get(c, 0.0) for c in (self.coords + ["", ""])[:2])
            return _T(_rot(np.array([1.0, 0, 0]), a) @ _rot(np.array([0, 1.0, 0]), b), np.zeros(3))
        if self.kind == "CustomJoint":
            R, t = np.eye(3), np.zeros(3)
            for name, axis, cname, f in self.axes:
                v = 0.0 if f is None else f(q.get(cname, 0.0) if cname else 0.0)
                if name.startswith("rotation"):
                    R = R @ _rot(axis, v)  # successive (body-fixed) rotations
                else:
                    t = t + v * axis / np.linalg.norm(axis)  # translations in the parent frame
            return _T(R, t)
        if self.kind == "WeldJoint":
            return np.eye(4)
        if self.coords:
            raise ValidationError(f"joint {self.name!r}: joint type {self.kind} is not supported by the .osim "
                                  "reader (CustomJoint, PinJoint, UniversalJoint, WeldJoint)")
        return np.eye(4)

    def child_in_parent_body(self, q: dict[str, float]) -> np.ndarray:
        """Pose of the child body's frame in the parent body's frame."""
        return self.X_parent @ self.transform(q) @ _inv(self.X_child)


def _bodies(model: Any, where: str) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for b in model.findall("BodySet/objects/Body"):
        name = b.get("name")
        w = f"{where} body {name}"
        m = float(_nums(b.findtext("mass"), 1, f"{w} mass")[0])
        if m < 0:
            raise ValidationError(f"{w}: negative mass {m:g} kg")
        I6 = _nums(b.findtext("inertia"), 6, f"{w} inertia")
        Ixx, Iyy, Izz, Ixy, Ixz, Iyz = I6
        out[name] = {"mass": m, "com": _nums(b.findtext("mass_center"), 3, f"{w} mass_center"),
                     "I": np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])}
    if not out:
        raise InputFileError(f"{where}: no bodies (Model/BodySet/objects/Body); is it an OpenSim 4 model?")
    return out


def _lump(names: list[str], bodies, pose, origin: np.ndarray) -> dict[str, Any]:
    """Mass, COM (x, y relative to ``origin``, in the ground/pelvis frame at the zero pose), Izz about the COM."""
    m = sum(bodies[n]["mass"] for n in names)
    if m <= 0:
        raise ValidationError(f"bodies {', '.join(names)} have no mass")
    pts = {n: (pose[n] @ np.r_[bodies[n]["com"], 1.0])[:3] for n in names}
    c = sum(bodies[n]["mass"] * pts[n] for n in names) / m
    izz = 0.0
    for n in names:
        R = pose[n][:3, :3]
        izz += (R @ bodies[n]["I"] @ R.T)[2, 2] + bodies[n]["mass"] * float(np.sum((pts[n][:2] - c[:2]) ** 2))
    return {"mass": m, "com": c[:2] - origin[:2], "izz": izz}


def _rot2(v: np.ndarray, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def read_osim_subject(path: str | os.PathLike, *, knee_fit_deg: tuple[float, float] = KNEE_FIT_RANGE_DEG):
    """The :class:`~mocap_id.model.subject.Subject` of a scaled OpenSim model (see the module docstring).

    Returns an able-bodied subject (``side = none``, virtual socket at the right mid-thigh) with absolute
    parameters for the HAT, thigh, shank and foot, ``segment_lengths`` for the foot geometry, the model's total
    mass and a height estimated from the leg (hip height / 0.530, Winter 2009 Fig. 4.1), and in
    ``Subject.opensim`` the hip centre in the pelvis frame, the segment-axis offsets, the knee fit and what was
    lumped.

    Raises
    ------
    MissingFileError, InputFileError
        No such file; not well-formed XML; a DTD or entity declaration (refused); no bodies or joints.
    MissingFieldError
        No pelvis, or a leg chain (femur, tibia, foot) that cannot be found.
    ValidationError
        An unsupported joint type or function on the legs' path.
    """
    from mocap_id.model.subject import SegmentValues, Subject, VirtualSocket

    p = Path(path)
    root = _parse(p)
    model = root if root.tag == "Model" else root.find("Model")
    if model is None:
        raise InputFileError(f"OpenSim model '{p}': no <Model> element (root is <{root.tag}>)")
    where = f"OpenSim model '{p}'"
    bodies = _bodies(model, where)
    joints = [_Joint(j, where) for j in (model.find("JointSet/objects") or [])]
    if not joints:
        raise InputFileError(f"{where}: no joints (Model/JointSet/objects)")
    by_child = {j.child: j for j in joints}
    children: dict[str, list[str]] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j.child)
    if "pelvis" not in bodies:
        raise MissingFieldError(f"{where}: no body named 'pelvis' (the trunk root of OpenSim's gait models)")

    def subtree(b: str) -> list[str]:
        out, todo = [], [b]
        while todo:
            n = todo.pop()
            out.append(n)
            todo += children.get(n, [])
        return out

    # poses at the zero pose, in the pelvis frame
    pose = {"pelvis": np.eye(4)}
    todo = ["pelvis"]
    while todo:
        b = todo.pop()
        for c in children.get(b, []):
            pose[c] = pose[b] @ by_child[c].child_in_parent_body({})
            todo.append(c)

    def main_child(b: str, side: str, what: str) -> str:
        cands = [c for c in children.get(b, []) if c.endswith(f"_{side}") or b != "pelvis"]
        if b == "pelvis":
            cands = [c for c in cands if c.endswith(f"_{side}")]
        if not cands:
            raise MissingFieldError(f"{where}: no {what} body below {b!r} on side {side} (expected a chain pelvis "
                                    "→ femur → tibia → talus/foot with _r/_l names)")
        return max(cands, key=lambda c: len(subtree(c)))

    legs: dict[str, dict[str, Any]] = {}
    for s in ("r", "l"):
        femur = main_child("pelvis", s, "thigh")
        tibia = main_child(femur, s, "shank")
        foot = main_child(tibia, s, "foot")
        legs[s] = {"femur": femur, "tibia": tibia, "foot": foot,
                   "foot_bodies": subtree(foot),
                   "shank_bodies": [b for b in subtree(tibia) if b not in subtree(foot)],
                   "thigh_bodies": [b for b in subtree(femur) if b not in subtree(tibia)]}
    leg_bodies = {b for s in legs.values() for b in subtree(s["femur"])}
    hat_bodies = [b for b in subtree("pelvis") if b not in leg_bodies]
    unattached = [b for b in bodies if b not in pose]
    hip = {s: pose[legs[s]["femur"]][:3, 3] for s in legs}
    H = 0.5 * (hip["r"] + hip["l"])  # the sagittal model's one hip point (the hips differ in z only)

    per_side: dict[str, dict[str, Any]] = {}
    lo, hi = (math.radians(a) for a in knee_fit_deg)
    for s, leg in legs.items():
        knee_j = by_child[leg["tibia"]]
        kc = next((c for c in knee_j.coords), None)
        # the tibia frame in the femur frame along the knee's path
        th = np.linspace(lo, hi, 91)
        d, phi = [], []
        for t in th:
            X = knee_j.child_in_parent_body({kc: t} if kc else {})
            d.append(X[:2, 3])
            phi.append(math.atan2(X[1, 0], X[0, 0]))
        d, phi = np.array(d), np.array(phi)
        # pin: c (femur frame) = d + R(phi) c' (tibia frame) for every angle, least squares in (c', c)
        A = np.zeros((2 * th.size, 4))
        A[0::2, 0], A[0::2, 1] = np.cos(phi), -np.sin(phi)
        A[1::2, 0], A[1::2, 1] = np.sin(phi), np.cos(phi)
        A[0::2, 2], A[1::2, 3] = -1.0, -1.0
        sol, *_ = np.linalg.lstsq(A, -d.reshape(-1), rcond=None)
        c_t, c_f = sol[:2], sol[2:]
        resid = (A @ sol + d.reshape(-1)).reshape(-1, 2)
        ankle_j = by_child[leg["foot"]]
        ankle_t = ankle_j.child_in_parent_body({})[:2, 3]  # the ankle centre in the tibia frame
        hip_f = np.zeros(2)  # the femur frame's origin is the hip centre (its joint's child frame)
        hip_f = (by_child[leg["femur"]].X_child[:2, 3]) if np.any(by_child[leg["femur"]].X_child[:2, 3]) else hip_f
        thigh_v, shank_v = c_f - hip_f, ankle_t - c_t
        a_t = math.atan2(thigh_v[0], -thigh_v[1])  # + : the knee lies ahead of the femur's −y axis
        a_s = math.atan2(shank_v[0], -shank_v[1])
        # lumps, each in its own body's frame (the zero pose aligns them with the pelvis frame)
        femur_pose = pose[leg["femur"]]
        tibia_pose = pose[leg["tibia"]]
        foot_pose = pose[leg["foot"]]
        th_l = _lump(leg["thigh_bodies"], bodies, pose, femur_pose[:3, 3] + np.r_[hip_f, 0.0])
        sh_l = _lump(leg["shank_bodies"], bodies, pose, (tibia_pose @ np.r_[c_t, 0.0, 1.0])[:3])
        ft_l = _lump(leg["foot_bodies"], bodies, pose, foot_pose[:3, 3])
        # the sole: the heel at the calcaneus frame origin, the toe tip a quarter of the heel–MTP distance beyond
        # the toes' frame origin (an assumption: the model has no toe-tip point)
        fb = leg["foot_bodies"]
        calcn = next((b for b in fb if b.startswith("calcn")), fb[-1])
        toes = next((b for b in fb if b.startswith("toe")), None)
        heel = pose[calcn][:2, 3] - foot_pose[:2, 3]
        mtp = (pose[toes][:2, 3] - foot_pose[:2, 3]) if toes else heel + np.array([0.2, 0.0])
        toe = mtp + 0.25 * (mtp - heel)
        per_side[s] = {
            "thigh": {"mass": th_l["mass"], "com": _rot2(th_l["com"], -a_t), "izz": th_l["izz"],
                      "length": float(np.linalg.norm(thigh_v))},
            "shank": {"mass": sh_l["mass"], "com": _rot2(sh_l["com"], -a_s), "izz": sh_l["izz"],
                      "length": float(np.linalg.norm(shank_v))},
            "foot": {"mass": ft_l["mass"], "com": ft_l["com"], "izz": ft_l["izz"],
                     "length": float(toe[0] - heel[0])},
            "ankle_height": float(-heel[1]), "heel": float(-heel[0]),
            "axis": {"thigh": a_t, "shank": a_s},
            "knee_fit": {"coordinate": kc, "range_deg": list(knee_fit_deg),
                         "pin_in_femur_m": [float(v) for v in c_f], "pin_in_tibia_m": [float(v) for v in c_t],
                         "path_excursion_mm": float(1000 * np.ptp(np.linalg.norm(d - d[0], axis=1))),
                         "residual_rms_mm": float(1000 * np.sqrt(np.mean(np.sum(resid ** 2, axis=1)))),
                         "residual_max_mm": float(1000 * np.max(np.linalg.norm(resid, axis=1)))},
        }
    hat = _lump(hat_bodies, bodies, pose, H)
    shoulders = [pose[b][:3, 3] for b in hat_bodies if b.startswith("humerus")]
    hat_len = float(np.linalg.norm((np.mean(shoulders, axis=0) - H)[:2])) if shoulders else 0.288 * 1.75
    total = sum(b["mass"] for n, b in bodies.items() if n in pose)

    def avg(seg: str, key: str):
        a, b = per_side["r"][seg][key], per_side["l"][seg][key]
        return 0.5 * (np.asarray(a) + np.asarray(b))

    asym = max(abs(per_side["r"][g]["mass"] - per_side["l"][g]["mass"]) / per_side["r"][g]["mass"]
               for g in ("thigh", "shank", "foot"))
    src = f"OpenSim model {p}"
    segs = {"hat": SegmentValues(hat["mass"], tuple(float(v) for v in hat["com"]), hat["izz"], hat_len,
                                 source=f"{src}: {' + '.join(hat_bodies)} lumped")}
    for g, key in (("thigh", "thigh_bodies"), ("shank", "shank_bodies"), ("foot", "foot_bodies")):
        names = " + ".join(legs["r"][key])
        segs[g] = SegmentValues(float(avg(g, "mass")), tuple(float(v) for v in avg(g, "com")), float(avg(g, "izz")),
                                float(avg(g, "length")),
                                source=f"{src}: {names} lumped (and the _l side; mean of both sides)")
    ankle_h = float(0.5 * (per_side["r"]["ankle_height"] + per_side["l"]["ankle_height"]))
    heel_d = float(0.5 * (per_side["r"]["heel"] + per_side["l"]["heel"]))
    hip_height = segs["thigh"].length_m + segs["shank"].length_m + ankle_h
    height = hip_height / 0.530  # Winter (2009) Fig. 4.1: greater trochanter at 0.530 H
    lumped = {"hat": hat_bodies, "thigh": legs["r"]["thigh_bodies"] + legs["l"]["thigh_bodies"],
              "shank": legs["r"]["shank_bodies"] + legs["l"]["shank_bodies"],
              "foot": legs["r"]["foot_bodies"] + legs["l"]["foot_bodies"]}
    osim = {
        "model_file": str(p), "model_name": model.get("name") or p.stem,
        "hip_offset_m": [float(H[0]), float(H[1])],
        "axis_offsets_rad": {g: float(np.mean([per_side[s]["axis"][g] for s in "rl"])) for g in ("thigh", "shank")},
        "knee_fit": {s: per_side[s]["knee_fit"] for s in "rl"},
        "lumped": lumped, "not_attached": unattached,
        "total_mass_kg": total, "side_mass_difference_max": asym,
        "height_estimate": "hip height (thigh + shank + ankle height) / 0.530 (Winter 2009 Fig. 4.1); used only "
                           "where a height fraction is still needed",
        "not_represented": "out-of-plane coordinates and offsets (hip adduction/rotation, the oblique ankle and "
                           "subtalar axes, the walker knee's coupled ab/adduction and rotation), the knee path "
                           "beyond the fitted pin (residual_rms_mm), muscles",
    }
    kf = per_side["r"]["knee_fit"]
    return Subject(height_m=round(min(max(height, 0.5), 2.5), 3), mass_kg=total, sex="average", side=None,
                   segment_lengths={"ankle_height": ankle_h, "heel": heel_d},
                   virtual_socket=VirtualSocket(), segments=segs, opensim=osim,
                   id=str(model.get("name") or p.stem),
                   source=f"{p} (OpenSim model; knee pin fitted over {knee_fit_deg[0]:g}-{knee_fit_deg[1]:g} deg: "
                          f"path {kf['path_excursion_mm']:.1f} mm, residual {kf['residual_rms_mm']:.2f} mm RMS)")
