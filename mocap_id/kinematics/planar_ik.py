"""Global inverse kinematics on the sagittal model: per frame, the planar coordinates that minimise the weighted
squared distances between the model's markers and the measured ones (the planar counterpart of OpenSim's
InverseKinematicsTool; Lu & O'Connor 1999 "global optimisation").

Each marker of a segment's cluster is fixed in that segment's frame, at its place on the static trial with the
model posed from the static trial's landmarks (:func:`place_markers`). :func:`solve` then minimises, in every
frame,

    Σ_i w_i ‖p_i(q) − m_i‖²     (sagittal components, m²)

over the model's free coordinates (base x, y, pitch; hips, knees, ankles), with Levenberg–Marquardt steps on the
analytic Jacobian (revolute joint k: ``∂p/∂q_k = s_k ẑ × (p − o_k)``; prismatic: its axis), all frames at once,
started from the per-segment-angle solution (each frame's own warm start: closer than the previous frame's
solution). Fixed joints (the virtual socket) stay at their start values.

References: Lu TW, O'Connor JJ (1999) Bone position estimation from skin marker co-ordinates using global
optimisation with joint constraints. J Biomech 32(2):129-134, doi:10.1016/S0021-9290(98)00158-4. Delp SL et al.
(2007) OpenSim. IEEE Trans Biomed Eng 54(11):1940-1950, doi:10.1109/TBME.2007.901024.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from mocap_id.dynamics.planar import forward_kinematics
from mocap_id.errors import DataQualityError, ValidationError

__all__ = ["IKResult", "place_markers", "segment_joint", "solve"]

#: The model joint whose body carries each cluster segment (``pelvis`` and ``trunk`` are on the HAT).
_SEGMENT_JOINT = {"pelvis": "base_rz", "trunk": "base_rz", "thigh": "hip", "shank": "knee", "foot": "ankle"}


def segment_joint(segment: str) -> str:
    """The coordinate name whose joint frame carries ``segment`` (``thigh_r`` → ``hip_r``, ``pelvis`` →
    ``base_rz``)."""
    stem, _, side = segment.partition("_")
    if stem not in _SEGMENT_JOINT or (stem in ("pelvis", "trunk")) != (side == ""):
        raise ValidationError(f"no model segment '{segment}' for global IK; expected pelvis, trunk, thigh_<s>, "
                              "shank_<s>, foot_<s>")
    j = _SEGMENT_JOINT[stem]
    return j if not side else f"{j}_{side}"


@dataclass(frozen=True)
class IKResult:
    """Planar global IK over a trial.

    Attributes
    ----------
    q : ndarray, shape (n, nq)
        m and rad, the model's coordinates.
    rms_m : ndarray, shape (n,)
        Weighted RMS marker residual per frame, m.
    max_m : Mapping[str, float]
        Per marker, its largest residual over the trial, m.
    iterations : int
    markers : tuple of str
    """

    q: np.ndarray
    rms_m: np.ndarray
    max_m: Mapping[str, float]
    iterations: int
    markers: tuple[str, ...]


def _points(tree, kin, placed):
    return {m: kin.point(j, local) for m, (j, local) in placed.items()}


def place_markers(tree, q: np.ndarray, data: Mapping[str, np.ndarray], bodies: Mapping[str, int]
                  ) -> dict[str, tuple[int, np.ndarray]]:
    """Fix each marker in its body's frame: its median position in that frame over the frames of ``q``.

    Parameters
    ----------
    tree : PlanarTree
    q : ndarray, shape (n, nq)
        The model posed on the static trial (or any trial), m and rad.
    data : Mapping[str, ndarray of shape (n, 2)]
        Marker positions in the same frames (world sagittal plane), m.
    bodies : Mapping[str, int]
        Marker → joint index of the body it is on.

    Returns
    -------
    dict[str, (int, ndarray of shape (2,))]
        Marker → (joint index, position in that joint frame, m).
    """
    z = np.zeros_like(q)
    kin = forward_kinematics(tree, q, z, z)
    out = {}
    for m, j in bodies.items():
        d = np.asarray(data[m], float) - np.column_stack([kin.ox[j], kin.oy[j]])
        c, s = np.cos(kin.th[j]), np.sin(kin.th[j])
        local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
        ok = np.isfinite(local).all(1)
        if not ok.any():
            raise DataQualityError(f"global IK: marker {m} is never seen where the model is posed")
        out[m] = (j, np.median(local[ok], axis=0))
    return out


def solve(tree, q0: np.ndarray, data: Mapping[str, np.ndarray], placed: Mapping[str, tuple[int, np.ndarray]],
          weights: Mapping[str, float], free: Sequence[int], *, max_iter: int = 50, tol: float = 1e-10) -> IKResult:
    """Weighted least-squares planar IK in every frame (module docstring).

    Parameters
    ----------
    tree : PlanarTree
    q0 : ndarray, shape (n, nq)
        Start (the per-segment-angle coordinates), m and rad.
    data : Mapping[str, ndarray of shape (n, 2)]
        Measured marker positions (world sagittal plane), m; NaN frames are left out of that marker's term.
    placed : Mapping[str, (int, ndarray of shape (2,))]
        From :func:`place_markers`.
    weights : Mapping[str, float]
        Per marker (missing: 1); 0 leaves a marker out.
    free : sequence of int
        Coordinate indices solved for.
    max_iter : int
    tol : float
        Stop when every frame's step is below this (m or rad).

    Returns
    -------
    IKResult
    """
    names = [m for m in placed if weights.get(m, 1.0) > 0]
    if len(names) < 3:
        raise ValidationError(f"global IK needs 3 or more weighted markers, got {names}")
    q = np.array(q0, float)
    n = q.shape[0]
    free = list(free)
    M = np.stack([np.asarray(data[m], float) for m in names], axis=1)  # (n, k, 2)
    seen = np.isfinite(M).all(2)
    w = np.sqrt(np.array([weights.get(m, 1.0) for m in names]))[None, :] * seen  # (n, k)
    M = np.nan_to_num(M)
    anc = {m: set(tree.ancestors(placed[m][0])) for m in names}

    def residual_jacobian(qq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = np.zeros_like(qq)
        kin = forward_kinematics(tree, qq, z, z)
        P = np.stack([kin.point(*placed[m]) for m in names], axis=1)  # (n, k, 2)
        r = (P - M) * w[:, :, None]
        J = np.zeros((n, len(names), 2, len(free)))
        for i, m in enumerate(names):
            for c, k in enumerate(free):
                if k not in anc[m]:
                    continue
                if tree.kind[k] == 2:
                    J[:, i, 0, c] = -tree.sign[k] * (P[:, i, 1] - kin.oy[k])
                    J[:, i, 1, c] = tree.sign[k] * (P[:, i, 0] - kin.ox[k])
                else:
                    J[:, i, 0, c], J[:, i, 1, c] = kin.ex[k], kin.ey[k]
        J *= w[:, :, None, None]
        return r.reshape(n, -1), J.reshape(n, -1, len(free))

    lam = np.full(n, 1e-3)
    done = np.zeros(n, bool)
    r, J = residual_jacobian(q)
    cost = np.sum(r**2, axis=1)
    it = 0
    for it in range(1, max_iter + 1):
        JtJ = np.einsum("nki,nkj->nij", J, J)
        g = np.einsum("nki,nk->ni", J, r)
        A = JtJ + lam[:, None, None] * (np.eye(len(free))[None] * (np.einsum("nii->ni", JtJ)[:, :, None] + 1e-9))
        dq = -np.linalg.solve(A, g[:, :, None])[:, :, 0]
        trial = q.copy()
        trial[:, free] += dq
        r2, J2 = residual_jacobian(trial)
        c2 = np.sum(r2**2, axis=1)
        better = c2 <= cost
        q[better] = trial[better]
        r[better], J[better], cost[better] = r2[better], J2[better], c2[better]
        lam = np.where(better, lam * 0.3, lam * 10.0)
        # a frame is done when its accepted step is below tol or no step lowers its cost any more
        done = (better & (np.abs(dq).max(axis=1) < tol)) | (lam > 1e10) | done
        if done.all():
            break
    wsum = np.maximum(np.sum(w**2, axis=1), 1e-300)
    rms = np.sqrt(cost / wsum)
    z = np.zeros_like(q)
    kin = forward_kinematics(tree, q, z, z)
    err = {m: float(np.nanmax(np.where(seen[:, i], np.linalg.norm(kin.point(*placed[m]) - M[:, i], axis=1), np.nan),
                               initial=0.0))
           for i, m in enumerate(names)}
    return IKResult(q=q, rms_m=rms, max_m=err, iterations=it, markers=tuple(names))
