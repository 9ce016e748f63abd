"""The project's model for independent rigid-body engines: OpenSim (Simbody) and biorbd (RBDL).

Both are generated from the same :class:`~mocap_id.model.spec.ModelSpec` as the Pinocchio model
(:mod:`mocap_id.model.build`), so the three engines see the same bodies, placements and gravity and must agree
on inverse dynamics to rounding error (docs/FORMATS.md §Tolerances row "independent engines": ≤ 1e-8 N·m).
They serve as cross-checks of the project's dynamics (``tests/test_peers.py``) and as a baseline in
``benchmarks/id_throughput.py``; the ``.osim`` / ``.bioMod`` writers let OpenSim and biorbd users load the
very model the tool used.

How the spec's joints are reproduced (the Pinocchio model: PX / PY translate along the *parent* joint frame's
x / y axes, RZ rotates about +z, or about −z when ``axis_sign = −1``; every joint frame sits at ``placement``
= (x, y, angle) in its parent's joint frame and carries one body):

* A **PX → PY → RZ triple** (massless translations with identity placements, rotation about +z) becomes one
  joint with three coordinates whose translations are along the placement frame's axes: OpenSim
  ``PlanarJoint`` with its parent offset frame at the PX placement (state order (rz, tx, ty), mapped back to
  (x, y, rz)); biorbd one segment with ``RT`` = the placement, ``translations xy`` and ``rotations z`` (dof
  order tx, ty, rz). This covers the floating base at the root (translations in ground axes) and the socket
  joint in the middle of the tree (translations along the residual thigh's axes).
* Any other **PX / PY** joint: OpenSim ``SliderJoint`` (translation along the joint frames' common x axis; for
  PY both joint frames are turned by +90° about z so that x is the parent's y); biorbd ``translations x`` or
  ``translations y``.
* **RZ about +z**: OpenSim ``PinJoint``; biorbd ``rotations z``.
* **RZ about −z** (the knee, docs/NOTATION.md §Conventions "flexion +"): OpenSim ``PinJoint`` whose parent and
  child joint frames are both turned by 180° about x, so the pin axis is the body's −z and the OpenSim
  coordinate *is* the project's (same value, same sign, nothing to map); biorbd ``rotations z`` with the
  opposite sense: q, q̇, q̈ are negated on the way in and the generalized force on the way out (the
  ``// mocap_id dofs`` header line records the sign).

Each spec joint's body gets mass, COM and inertia about the COM with Ixx = Iyy = Izz (as the Pinocchio model).
Ground reactions on a foot (the body of joint ``ankle_<side>``) are planar wrenches by the ground in world
axes — force (Fx, Fy) at a point plus a free moment Mz (:class:`~mocap_id.dynamics.inverse.PlanarWrench`). In
OpenSim they are ``PrescribedForce`` components named ``ground_reaction_<side>`` (force and point in ground,
torque = free moment) whose constant values are set per frame; in biorbd ``ExternalForceSet.add`` (global
frame, at the point). A frame with no application point (NaN) applies the force at the foot joint origin, as
the project does.

OpenSim and biorbd are optional: they are imported inside the functions, and a missing one raises
:class:`PeerEngineMissingError` (an ``ImportError`` and a :class:`~mocap_id.errors.MocapIdError`).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from mocap_id.errors import InputFileError, MissingFileError, MocapIdError, ValidationError
from mocap_id.io.atomic import atomic_write, atomic_write_text
from mocap_id.model.spec import JointSpec, ModelSpec

__all__ = [
    "PeerEngineMissingError",
    "to_opensim",
    "opensim_inverse_dynamics",
    "opensim_coordinate_order",
    "write_osim",
    "to_biomod_text",
    "biorbd_inverse_dynamics",
    "write_biomod",
]

FOOT_JOINT = "ankle_{side}"
OPENSIM_FORCE = "ground_reaction_{side}"
_SIDES = ("l", "r")


class PeerEngineMissingError(MocapIdError, ImportError):
    """An optional engine (opensim, biorbd) is not installed."""


def _import_opensim():
    try:
        import opensim
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise PeerEngineMissingError("OpenSim is not installed: `pip install opensim` (4.6 or later) to "
                                     f"build and solve OpenSim models ({e})") from e
    return opensim


def _import_biorbd():
    try:
        import biorbd
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise PeerEngineMissingError("biorbd is not installed: `pip install biorbd` (1.12 or later) to build "
                                     f"and solve biorbd models ({e})") from e
    return biorbd


# ---------------------------------------------------------------------------------------------------------------
# Engine-independent grouping of the spec's joints


@dataclass(frozen=True)
class _Group:
    """One engine joint: a PX → PY → RZ triple ("planar") or a single spec joint ("px", "py", "rz")."""

    kind: str
    joints: tuple[JointSpec, ...]
    body_name: str          # name of the engine body this group moves
    parent_body: str | None  # engine body of the parent, None for ground

    @property
    def last(self) -> JointSpec:
        return self.joints[-1]

    @property
    def placement(self) -> tuple[float, float, float]:
        return self.joints[0].placement

    @property
    def name(self) -> str:
        if self.kind != "planar":
            return self.last.name
        prefix = os.path.commonprefix([j.name for j in self.joints]).rstrip("_")
        return prefix or f"{self.last.name}_planar"


def _massless(j: JointSpec) -> bool:
    return j.body.mass == 0.0 and j.body.izz == 0.0


def _groups(spec: ModelSpec, combine_planar: bool = True) -> list[_Group]:
    """Spec joints grouped into engine joints, in spec order of each group's first joint."""
    for j in spec.joints:
        if j.kind not in ("px", "py", "rz"):
            raise ValidationError(f"model '{spec.name}': joint {j.name} has kind {j.kind!r}; "
                                  "expected px, py or rz")
        if j.kind == "rz" and j.axis_sign not in (1, -1):
            raise ValidationError(f"model '{spec.name}': joint {j.name} has axis_sign {j.axis_sign!r}; "
                                  "expected +1 or -1")
    children: dict[str | None, list[JointSpec]] = {}
    for j in spec.joints:
        children.setdefault(j.parent, []).append(j)
    framed = {f.joint for f in spec.frames}
    triple_of: dict[str, tuple[JointSpec, JointSpec, JointSpec]] = {}
    if combine_planar:
        for x in spec.joints:
            if x.kind != "px" or not _massless(x) or x.name in framed:
                continue
            cx = children.get(x.name, [])
            if len(cx) != 1 or cx[0].kind != "py" or cx[0].placement != (0.0, 0.0, 0.0):
                continue
            y = cx[0]
            cy = children.get(y.name, [])
            if not _massless(y) or y.name in framed or len(cy) != 1:
                continue
            z = cy[0]
            if z.kind != "rz" or z.axis_sign != 1 or z.placement != (0.0, 0.0, 0.0):
                continue
            triple_of[x.name] = (x, y, z)
    inner = {j.name for t in triple_of.values() for j in t[1:]}
    body_of: dict[str, str] = {}
    used: set[str] = {"ground"}
    groups: list[_Group] = []
    for j in spec.joints:
        if j.name in inner:
            continue
        joints = triple_of.get(j.name, (j,))
        last = joints[-1]
        name = re.sub(r"[^A-Za-z0-9_]", "_", last.segment) if last.segment else f"{last.name}_link"
        if name in used:
            name = f"{name}_{last.name}"
        used.add(name)
        for jj in joints:
            body_of[jj.name] = name
        parent = None if j.parent is None else body_of[j.parent]
        groups.append(_Group("planar" if len(joints) == 3 else j.kind, joints, name, parent))
    return groups


def _foot_bodies(spec: ModelSpec, groups: list[_Group]) -> dict[str, str]:
    names = {j.name for j in spec.joints}
    out = {}
    for side in _SIDES:
        foot = FOOT_JOINT.format(side=side)
        if foot in names:
            out[side] = next(g.body_name for g in groups if any(jj.name == foot for jj in g.joints))
    return out


def _frames(x: Any, k: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != k:
        raise ValidationError(f"{what}: expected an array of shape (n_frames, {k}), got {np.shape(x)}")
    return a


def _states(q, v, a, n_coords: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q, v, a = _frames(q, n_coords, "q"), _frames(v, n_coords, "v"), _frames(a, n_coords, "a")
    if not (q.shape == v.shape == a.shape):
        raise ValidationError(f"q, v, a must have the same shape; got {q.shape}, {v.shape}, {a.shape}")
    return q, v, a


def _load_arrays(loads, n: int, feet: Mapping[str, Any]) -> dict[str, tuple[np.ndarray, ...]]:
    """side → (force (n, 2), point (n, 2), NaN rows = no point, moment (n,)); NaN forces/moments zeroed."""
    out = {}
    for side, w in dict(loads or {}).items():
        if side not in feet:
            have = ", ".join(sorted(feet)) or "none"
            raise ValidationError(f"load on foot {side!r}: the model has no joint "
                                  f"{FOOT_JOINT.format(side=side)} (feet: {have})")
        F, P, M = np.asarray(w.force, float), np.asarray(w.point, float), np.asarray(w.moment, float)
        if F.shape != (n, 2) or P.shape != (n, 2) or M.shape != (n,):
            raise ValidationError(f"load on foot {side}: expected force (n, 2), point (n, 2), moment (n,) "
                                  f"with n = {n}; got {F.shape}, {P.shape}, {M.shape}")
        out[side] = (np.nan_to_num(F), P, np.nan_to_num(M))
    return out


def to_opensim(spec: ModelSpec, foot_loads: bool = True, combine_planar: bool = True):
    """Build ``spec`` as an ``opensim.Model`` in code (see the module docstring for the joint mapping).

    Parameters
    ----------
    spec : ModelSpec
    foot_loads : bool
        Add a zero ``PrescribedForce`` ``ground_reaction_<side>`` on each foot body (force and point in
        ground, torque = free moment), which :func:`opensim_inverse_dynamics` sets per frame.
    combine_planar : bool
        Reproduce PX → PY → RZ triples as one ``PlanarJoint`` (default). ``False`` builds every spec joint as
        its own ``SliderJoint`` / ``PinJoint`` (same dynamics). Simbody refuses two massless moving bodies
        in a row, so this only works where the translations carry mass.

    Returns
    -------
    opensim.Model
        Not yet initialized. Coordinates carry the project's names (docs/NOTATION.md §Conventions) and senses;
        bodies are named after the spec's segments (``<joint>_link`` for massless links). Gravity (0, −g, 0).
    """
    osim = _import_opensim()
    groups = _groups(spec, combine_planar)
    model = osim.Model()
    model.setName(re.sub(r"[^A-Za-z0-9_.-]+", "_", spec.name).strip("_") or "mocap_id_model")
    model.setGravity(osim.Vec3(0.0, -spec.gravity, 0.0))
    bodies: dict[str, Any] = {}
    for g in groups:
        b = g.last.body
        body = osim.Body(g.body_name, b.mass, osim.Vec3(b.com[0], b.com[1], 0.0),
                         osim.Inertia(b.izz, b.izz, b.izz, 0.0, 0.0, 0.0))
        model.addBody(body)
        bodies[g.body_name] = body
        parent = model.getGround() if g.parent_body is None else bodies[g.parent_body]
        x, y, ang = g.placement
        loc, zero = osim.Vec3(x, y, 0.0), osim.Vec3(0.0)
        if g.kind == "planar":
            joint = osim.PlanarJoint(g.name, parent, loc, osim.Vec3(0.0, 0.0, ang), body, zero, zero)
            coords = {0: g.joints[2], 1: g.joints[0], 2: g.joints[1]}  # PlanarJoint order: rz, tx, ty
        elif g.kind == "px":
            joint = osim.SliderJoint(g.name, parent, loc, osim.Vec3(0.0, 0.0, ang), body, zero, zero)
            coords = {0: g.last}
        elif g.kind == "py":
            # Slider along x of both joint frames; turning both by +90° about z makes it the parent's y.
            joint = osim.SliderJoint(g.name, parent, loc, osim.Vec3(0.0, 0.0, ang + math.pi / 2), body, zero,
                                     osim.Vec3(0.0, 0.0, math.pi / 2))
            coords = {0: g.last}
        elif g.last.axis_sign > 0:
            joint = osim.PinJoint(g.name, parent, loc, osim.Vec3(0.0, 0.0, ang), body, zero, zero)
            coords = {0: g.last}
        else:
            # Axis −z: both joint frames turned by π about x (body-fixed XYZ angles): parent frame
            # Rz(ang)·Rx(π) = Rx(π)·Rz(−ang), child Rx(π); then X_PB = Rz(ang)·Rz(−q).
            joint = osim.PinJoint(g.name, parent, loc, osim.Vec3(math.pi, 0.0, -ang), body, zero,
                                  osim.Vec3(math.pi, 0.0, 0.0))
            coords = {0: g.last}
        for i, js in coords.items():
            c = joint.upd_coordinates(i)
            c.setName(js.name)
            if js.kind == "rz":
                c.setRangeMin(-2 * math.pi)
                c.setRangeMax(2 * math.pi)
            else:
                c.setRangeMin(-100.0)
                c.setRangeMax(100.0)
        model.addJoint(joint)
    if foot_loads:
        for side, bname in _foot_bodies(spec, groups).items():
            pf = osim.PrescribedForce(OPENSIM_FORCE.format(side=side), bodies[bname])
            pf.setForceFunctions(osim.Constant(0.0), osim.Constant(0.0), osim.Constant(0.0))
            pf.setPointFunctions(osim.Constant(0.0), osim.Constant(0.0), osim.Constant(0.0))
            pf.setTorqueFunctions(osim.Constant(0.0), osim.Constant(0.0), osim.Constant(0.0))
            pf.setForceIsInGlobalFrame(True)
            pf.setPointIsInGlobalFrame(True)
            model.addForce(pf)
    try:
        model.finalizeConnections()
    except RuntimeError as e:
        raise ValidationError(f"model '{spec.name}' cannot be built in OpenSim: {e}. Simbody refuses a "
                              "chain of massless bodies on moving joints (build with combine_planar=True, or "
                              "give the links mass)") from e
    return model


def opensim_coordinate_order(osim_model) -> tuple[str, ...]:
    """Coordinate names in the project's order for a model from :func:`to_opensim`: joints in model order,
    a ``PlanarJoint``'s (rz, tx, ty) reordered to (tx, ty, rz)."""
    _import_opensim()
    names: list[str] = []
    js = osim_model.getJointSet()
    for i in range(js.getSize()):
        j = js.get(i)
        cn = [j.get_coordinates(k).getName() for k in range(j.numCoordinates())]
        if j.getConcreteClassName() == "PlanarJoint":
            cn = [cn[1], cn[2], cn[0]]
        names.extend(cn)
    return tuple(names)


def _opensim_indices(osim, model, state, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Position of each named coordinate in Simbody's Q and U vectors (found by setting it to 1)."""
    cs = model.getCoordinateSet()
    nq, nu = state.getNQ(), state.getNU()
    if len(names) != nq or nq != nu:
        raise ValidationError(f"OpenSim model '{model.getName()}' has nq = {nq}, nu = {nu}; {len(names)} "
                              "coordinate names given")
    qi, ui = [], []
    for nm in names:
        if not cs.contains(nm):
            raise ValidationError(f"OpenSim model '{model.getName()}' has no coordinate {nm!r}")
        c = cs.get(nm)
        state.setQ(osim.Vector(nq, 0.0))
        state.setU(osim.Vector(nu, 0.0))
        c.setValue(state, 1.0, False)
        c.setSpeedValue(state, 1.0)
        Q, U = state.getQ().to_numpy(), state.getU().to_numpy()
        if np.count_nonzero(Q) != 1 or np.count_nonzero(U) != 1 or Q.max() != 1.0 or U.max() != 1.0:
            raise ValidationError(f"OpenSim coordinate {nm!r} does not map to one generalized coordinate")
        qi.append(int(np.argmax(Q)))
        ui.append(int(np.argmax(U)))
    return np.array(qi), np.array(ui)


def opensim_inverse_dynamics(osim_model, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                             loads: Mapping[str, Any] | None = None,
                             names: Sequence[str] | None = None) -> np.ndarray:
    """Generalized forces from OpenSim's ``InverseDynamicsSolver``, in the project's coordinate order and
    signs.

    Parameters
    ----------
    osim_model : opensim.Model
        From :func:`to_opensim` (with ``foot_loads=True`` when ``loads`` are given). It is initialized here.
    q, v, a : ndarray, shape (n, nv)
        Coordinates, velocities, accelerations in the order ``names`` (m, rad; per s; per s²).
    loads : mapping side → PlanarWrench, optional
        Ground reactions on the feet, world axes (set into the ``ground_reaction_<side>`` PrescribedForces).
    names : sequence of str, optional
        Coordinate order of q, v, a and of the result; default :func:`opensim_coordinate_order` (the spec's
        order for every model the project builds).

    Returns
    -------
    ndarray, shape (n, nv)
        τ = M(q) q̈ + C(q, q̇) − G(q) − (applied loads), N or N·m, per frame. Includes gravity and every force
        in the model.
    """
    osim = _import_opensim()
    state = osim_model.initSystem()
    names = tuple(names) if names is not None else opensim_coordinate_order(osim_model)
    qi, ui = _opensim_indices(osim, osim_model, state, names)
    nv = len(names)
    q, v, a = _states(q, v, a, nv)
    n = q.shape[0]
    fs = osim_model.getForceSet()
    pfs = {}
    for side in _SIDES:
        fname = OPENSIM_FORCE.format(side=side)
        if fs.contains(fname):
            pfs[side] = osim.PrescribedForce.safeDownCast(osim_model.updForceSet().get(fname))
    la = _load_arrays(loads, n, pfs)
    consts = {}
    for side in la:
        pf = pfs[side]
        f, p, t = pf.upd_forceFunctions(), pf.upd_pointFunctions(), pf.upd_torqueFunctions()
        consts[side] = [osim.Constant.safeDownCast(fn.get(i))
                        for fn, i in ((f, 0), (f, 1), (p, 0), (p, 1), (t, 2))]  # Fx, Fy, px, py, Mz
        if any(c is None for c in consts[side]):
            raise ValidationError(f"OpenSim force {OPENSIM_FORCE.format(side=side)} is not made of Constant "
                                  "functions (build the model with to_opensim)")
    Q = np.empty((n, nv))
    U = np.empty((n, nv))
    UD = np.empty((n, nv))
    Q[:, qi], U[:, ui], UD[:, ui] = q, v, a
    solver = osim.InverseDynamicsSolver(osim_model)
    out = np.empty((n, nv))
    vec = osim.Vector.createFromMat  # copies a float64 array (cheaper than osim.Vector(list))
    for k in range(n):
        state.setQ(vec(Q[k]))
        state.setU(vec(U[k]))
        osim_model.realizeVelocity(state)
        for side, (F, P, M) in la.items():
            fx, fy, px, py, mz = consts[side]
            if np.isfinite(P[k]).all():
                x, y = P[k]
            else:  # no application point: at the foot joint origin, as the project does
                o = pfs[side].getFrame().getPositionInGround(state)
                x, y = o.get(0), o.get(1)
            fx.setValue(float(F[k, 0]))
            fy.setValue(float(F[k, 1]))
            px.setValue(float(x))
            py.setValue(float(y))
            mz.setValue(float(M[k]))
        out[k] = solver.solve(state, vec(UD[k])).to_numpy()
    for side in la:  # leave the model's loads at zero
        for c in consts[side]:
            c.setValue(0.0)
    return out[:, ui]


def write_osim(spec: ModelSpec, path: str | os.PathLike) -> Path:
    """Write ``spec`` as an OpenSim model file (``.osim``), atomically.

    The file has the project's coordinate names and senses (knee + in flexion, unlike OpenSim's gait models)
    and no loads: add ground reactions with OpenSim's ExternalLoads (applied to the foot bodies, expressed in
    ground).
    """
    model = to_opensim(spec, foot_loads=False)

    def write(tmp: str) -> None:
        if not model.printToXML(tmp):
            raise InputFileError(f"OpenSim could not write the model to '{tmp}'")

    return atomic_write(path, write, "OpenSim model")


# ---------------------------------------------------------------------------------------------------------------
# biorbd

_HDR_COORDS = "// mocap_id coordinates:"
_HDR_DOFS = "// mocap_id dofs:"
_HDR_FEET = "// mocap_id feet:"


def _num(x: float) -> str:
    return repr(float(x))


def to_biomod_text(spec: ModelSpec, combine_planar: bool = True) -> str:
    """``spec`` as bioMod text (biorbd model format version 4; see the module docstring for the mapping).

    Comment lines ``// mocap_id coordinates: …`` (project order), ``// mocap_id dofs: name:sign …`` (biorbd's
    dof order and the sense of each dof relative to the project's) and ``// mocap_id feet: side=segment …``
    let :func:`biorbd_inverse_dynamics` map states and loads; biorbd ignores them.
    """
    groups = _groups(spec, combine_planar)
    dofs: list[str] = []
    body: list[str] = []
    for g in groups:
        x, y, ang = g.placement
        b = g.last.body
        lines = [f"segment {g.body_name}"]
        if g.parent_body is not None:
            lines.append(f"    parent {g.parent_body}")
        lines += ["    RTinMatrix 0", f"    RT 0 0 {_num(ang)} xyz {_num(x)} {_num(y)} 0"]
        if g.kind == "planar":
            lines += ["    translations xy", "    rotations z"]
            dofs += [f"{g.joints[0].name}:+1", f"{g.joints[1].name}:+1", f"{g.joints[2].name}:+1"]
        elif g.kind == "px":
            lines.append("    translations x")
            dofs.append(f"{g.last.name}:+1")
        elif g.kind == "py":
            lines.append("    translations y")
            dofs.append(f"{g.last.name}:+1")
        else:
            lines.append("    rotations z")  # biorbd rotates about +z; a −z joint is mapped by its sign
            dofs.append(f"{g.last.name}:{'+1' if g.last.axis_sign > 0 else '-1'}")
        i = _num(b.izz)
        lines += [f"    mass {_num(b.mass)}", f"    com {_num(b.com[0])} {_num(b.com[1])} 0", "    inertia",
                  f"        {i} 0 0", f"        0 {i} 0", f"        0 0 {i}", "endsegment", ""]
        body += lines
    feet = " ".join(f"{s}={n}" for s, n in _foot_bodies(spec, groups).items())
    head = ["version 4", "",
            f"// generated by mocap_id from ModelSpec {spec.name!r}",
            f"{_HDR_COORDS} {' '.join(spec.coordinate_names)}",
            f"{_HDR_DOFS} {' '.join(dofs)}",
            f"{_HDR_FEET} {feet}", "",
            f"gravity 0 {_num(-spec.gravity)} 0", ""]
    return "\n".join(head + body)


def write_biomod(spec: ModelSpec, path: str | os.PathLike) -> Path:
    """Write :func:`to_biomod_text` to ``path`` atomically."""
    text = to_biomod_text(spec)
    return atomic_write_text(path, text, "bioMod model")


def _biomod_mapping(text: str, source: str) -> tuple[list[str], list[str], np.ndarray, dict[str, str]]:
    found: dict[str, str] = {}
    for line in text.splitlines():
        s = line.strip()
        for key in (_HDR_COORDS, _HDR_DOFS, _HDR_FEET):
            if s.startswith(key):
                found[key] = s[len(key):].strip()
    if _HDR_COORDS not in found or _HDR_DOFS not in found:
        raise InputFileError(f"bioMod model {source}: no '{_HDR_COORDS}' / '{_HDR_DOFS}' header lines; "
                             "expected a model written by mocap_id.io.peer_models.to_biomod_text")
    coords = found[_HDR_COORDS].split()
    dofs, signs = [], []
    for tok in found[_HDR_DOFS].split():
        name, _, sign = tok.rpartition(":")
        if name not in coords or sign not in ("+1", "-1"):
            raise InputFileError(f"bioMod model {source}: bad dof entry {tok!r} in the mocap_id header")
        dofs.append(name)
        signs.append(float(sign))
    if sorted(dofs) != sorted(coords):
        raise InputFileError(f"bioMod model {source}: header dofs {dofs} do not match coordinates {coords}")
    feet = dict(tok.split("=", 1) for tok in found.get(_HDR_FEET, "").split())
    return coords, dofs, np.array(signs), feet


def biorbd_inverse_dynamics(model_path_or_text: str | os.PathLike, q: np.ndarray, v: np.ndarray,
                            a: np.ndarray, loads: Mapping[str, Any] | None = None) -> np.ndarray:
    """Generalized forces from biorbd's ``InverseDynamics`` (RBDL), in the project's coordinate order and
    signs.

    Parameters
    ----------
    model_path_or_text : str or path
        A ``.bioMod`` file written by :func:`write_biomod`, or the text of :func:`to_biomod_text` (written to
        a temporary file, as biorbd reads models from files only).
    q, v, a : ndarray, shape (n, nv)
        States in the project's order (the ``// mocap_id coordinates`` header).
    loads : mapping side → PlanarWrench, optional
        Ground reactions on the feet, world axes:
        ``ExternalForceSet.add(foot, [0, 0, Mz, Fx, Fy, 0], point)``.

    Returns
    -------
    ndarray, shape (n, nv)
    """
    biorbd = _import_biorbd()
    src = os.fspath(model_path_or_text)
    if "\n" in src:  # model text (a path has no line break)
        text, source = src, "(text)"
        fd, tmp = tempfile.mkstemp(prefix="mocap_id_", suffix=".bioMod")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            model = biorbd.Model(tmp)
        finally:
            os.unlink(tmp)
    else:
        p = Path(src)
        if not p.is_file():
            raise MissingFileError(f"bioMod model '{p}' does not exist")
        text, source = p.read_text(encoding="utf-8"), f"'{p}'"
        model = biorbd.Model(str(p))
    coords, dofs, signs, feet = _biomod_mapping(text, source)
    if model.nbQ() != len(dofs) or model.nbQdot() != len(dofs):
        raise InputFileError(f"bioMod model {source}: biorbd reads {model.nbQ()} dofs, the header lists "
                             f"{len(dofs)}")
    nv = len(coords)
    q, v, a = _states(q, v, a, nv)
    n = q.shape[0]
    la = _load_arrays(loads, n, feet)
    idx = np.array([coords.index(d) for d in dofs])
    Q, V, A = q[:, idx] * signs, v[:, idx] * signs, a[:, idx] * signs
    seg_index = {}
    for side in la:
        seg_index[side] = model.getBodyBiorbdId(feet[side])
        if seg_index[side] < 0:
            raise InputFileError(f"bioMod model {source}: no segment {feet[side]!r} for foot {side}")
    tau_b = np.empty((n, nv))
    wrench = np.zeros(6)
    point = np.zeros(3)
    for k in range(n):
        fs = model.externalForceSet()
        for side, (F, P, M) in la.items():
            if np.isfinite(P[k]).all():
                point[:2] = P[k]
            else:  # no application point: at the foot segment origin, as the project does
                point[:] = model.globalJCS(Q[k], seg_index[side]).trans().to_array()
                point[2] = 0.0
            wrench[2], wrench[3], wrench[4] = M[k], F[k, 0], F[k, 1]
            fs.add(feet[side], wrench.copy(), point.copy())
        tau_b[k] = model.InverseDynamics(Q[k], V[k], A[k], fs).to_array()
    tau = np.empty((n, nv))
    tau[:, idx] = tau_b * signs
    return tau
