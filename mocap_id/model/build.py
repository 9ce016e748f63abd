"""Pinocchio models generated from a :class:`~mocap_id.model.spec.ModelSpec`.

Model/Data split (Pinocchio's habit): :class:`RigidModel` holds the immutable ``pin.Model`` and index maps,
built once; a ``pin.Data`` is scratch space created per computation — copy what you keep.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pinocchio as pin

from mocap_id.model.spec import ModelSpec
from mocap_id.model.tree import PlanarTree

_Z = np.array([0.0, 0.0, 1.0])


def _joint_model(kind: str, sign: int):
    if kind == "px":
        return pin.JointModelPX()
    if kind == "py":
        return pin.JointModelPY()
    if kind == "rz":
        return pin.JointModelRZ() if sign > 0 else pin.JointModelRevoluteUnaligned(-_Z)
    raise ValueError(kind)


def _se2(x: float, y: float, angle: float) -> pin.SE3:
    return pin.SE3(pin.utils.rotate("z", angle), np.array([x, y, 0.0]))


def _inertia(body) -> pin.Inertia:
    if body.mass == 0.0 and body.izz == 0.0:
        return pin.Inertia.Zero()
    # Planar model: only Izz enters the sagittal dynamics; Ixx, Iyy are set equal to it so the 3-D inertia is
    # physically valid (triangle inequality) for engines that check it.
    return pin.Inertia(body.mass, np.array([body.com[0], body.com[1], 0.0]), np.diag([body.izz] * 3))


@dataclass(frozen=True)
class RigidModel:
    """A Pinocchio model with the project's names and index maps.

    Attributes
    ----------
    spec : ModelSpec
    model : pinocchio.Model
        nq == nv (PX → PY → RZ bases), coordinates in ``spec.coordinate_names`` order.
    names : tuple of str
    index : Mapping[str, int]
        Coordinate name → index in q / v / τ.
    joint_id : Mapping[str, int]
        Coordinate name → Pinocchio joint id.
    frame_id : Mapping[str, int]
        Frame name → Pinocchio frame id.
    actuated : ndarray of int
        Indices of the actuated coordinates (columns of B), in coordinate order.
    B : ndarray, shape (nv, m)
        Actuation matrix (selection, unit gear ratio: torques are joint-side net moments).
    """

    spec: ModelSpec
    model: pin.Model
    names: tuple[str, ...]
    index: Mapping[str, int]
    joint_id: Mapping[str, int]
    frame_id: Mapping[str, int]
    actuated: np.ndarray
    B: np.ndarray
    tree: PlanarTree

    @property
    def nv(self) -> int:
        """Number of generalized velocities (= nq)."""
        return self.model.nv

    def data(self) -> pin.Data:
        """A new Pinocchio ``Data`` (scratch space) for this model."""
        return self.model.createData()

    def indices(self, names) -> np.ndarray:
        """Indices (int array) of coordinates ``names`` in q / v / τ."""
        return np.array([self.index[n] for n in names], dtype=int)

    def group(self, group: str) -> np.ndarray:
        """Indices of θ_l ("l"), θ_f ("f") or θ_s ("s")."""
        return self.indices(self.spec.group_names(group))


def build(spec: ModelSpec) -> RigidModel:
    """Build the Pinocchio model of ``spec`` (gravity along −y, docs/NOTATION.md §Conventions)."""
    m = pin.Model()
    m.name = spec.name
    m.gravity = pin.Motion(np.array([0.0, -spec.gravity, 0.0]), np.zeros(3))
    jid: dict[str, int] = {}
    jframe: dict[str, int] = {}
    for j in spec.joints:
        parent = 0 if j.parent is None else jid[j.parent]
        jid[j.name] = m.addJoint(parent, _joint_model(j.kind, j.axis_sign), _se2(*j.placement), j.name)
        jframe[j.name] = m.addJointFrame(jid[j.name], 0 if j.parent is None else jframe[j.parent])
        m.appendBodyToJoint(jid[j.name], _inertia(j.body), pin.SE3.Identity())
    fid: dict[str, int] = {}
    for f in spec.frames:
        j = jid[f.joint]
        fid[f.name] = m.addFrame(pin.Frame(f.name, j, jframe[f.joint], _se2(*f.position, 0.0),
                                           pin.FrameType.OP_FRAME))
    names = spec.coordinate_names
    index = {n: m.joints[jid[n]].idx_v for n in names}
    if [index[n] for n in names] != list(range(len(names))) or m.nq != m.nv:
        raise RuntimeError("internal: coordinate order does not match Pinocchio's")  # a bug, not user input
    actuated = np.array([index[j.name] for j in spec.joints if j.actuated], dtype=int)
    B = np.zeros((m.nv, actuated.size))
    B[actuated, np.arange(actuated.size)] = 1.0
    return RigidModel(spec=spec, model=m, names=names, index=index, joint_id=jid, frame_id=fid,
                      actuated=actuated, B=B, tree=PlanarTree.from_spec(spec))


@dataclass(frozen=True)
class SystemModels:
    """The full system and its equivalent subsystem, built from one subject and prosthesis."""

    full: RigidModel
    sub: RigidModel

    @property
    def side(self) -> str:
        """Side of the prosthesis (or virtual socket), ``"l"`` or ``"r"``."""
        return self.full.spec.side


def build_models(subject=None, prosthesis=None) -> SystemModels:
    """Full-system and subsystem models for ``subject`` (a :class:`Subject`; default: the paper's) and
    ``prosthesis`` (a :class:`Prosthesis`, required for an amputee). Loading from files is
    :func:`mocap_id.load_models`'s job (this module does no file I/O)."""
    from mocap_id.errors import ValidationError
    from mocap_id.model.spec import full_system_spec, subsystem_spec
    from mocap_id.model.subject import default_subject

    subj = default_subject() if subject is None else subject
    if subj.is_amputee and prosthesis is None:
        raise ValidationError("an amputee model needs a prosthesis: load one with "
                              "mocap_id.load_prosthesis('ampro3'), or use mocap_id.load_models()")
    full = full_system_spec(subj, prosthesis if subj.is_amputee else None)
    return SystemModels(full=build(full), sub=build(subsystem_spec(full)))
