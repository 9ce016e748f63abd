"""A model's joint tree as per-joint arrays: what the vectorized planar recursion of
:mod:`mocap_id.dynamics.planar` runs on.

It is the model's structure (kinds, signs, parents, placements, bodies, frames), not an algorithm, so it lives
with the model and is built once with it (:class:`mocap_id.model.build.RigidModel` keeps one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.model.spec import ModelSpec

_KIND = {"px": 0, "py": 1, "rz": 2}


@dataclass(frozen=True)
class PlanarTree:
    """Per-joint arrays of a :class:`ModelSpec` for the vectorized recursion (index = coordinate index)."""

    names: tuple[str, ...]
    kind: np.ndarray        # 0 px, 1 py, 2 rz
    sign: np.ndarray        # ±1 (revolute sense)
    parent: np.ndarray      # parent joint index, −1 = world
    placement: np.ndarray   # (nj, 3): x, y, angle in the parent joint frame
    mass: np.ndarray
    com: np.ndarray         # (nj, 2) in the joint frame
    izz: np.ndarray
    gravity: float
    frames: dict            # frame name -> (joint index, local (2,))

    @staticmethod
    def from_spec(spec: ModelSpec) -> "PlanarTree":
        """The per-joint arrays of ``spec``."""
        idx = {j.name: i for i, j in enumerate(spec.joints)}
        return PlanarTree(
            names=spec.coordinate_names,
            kind=np.array([_KIND[j.kind] for j in spec.joints]),
            sign=np.array([float(j.axis_sign) for j in spec.joints]),
            parent=np.array([-1 if j.parent is None else idx[j.parent] for j in spec.joints]),
            placement=np.array([j.placement for j in spec.joints], float),
            mass=np.array([j.body.mass for j in spec.joints], float),
            com=np.array([j.body.com for j in spec.joints], float),
            izz=np.array([j.body.izz for j in spec.joints], float),
            gravity=spec.gravity,
            frames={f.name: (idx[f.joint], np.array(f.position, float)) for f in spec.frames},
        )

    def ancestors(self, joint: int) -> list[int]:
        """Joint indices from ``joint`` up to the root (inclusive)."""
        out = []
        while joint >= 0:
            out.append(joint)
            joint = int(self.parent[joint])
        return out
