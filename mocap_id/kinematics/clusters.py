"""Points fixed in a segment's marker cluster: located on a static trial, rebuilt in every frame of a trial from the
cluster's pose (docs/FORMATS.md §Marker maps "cluster landmarks").

A marker map may say that a joint centre (or any landmark) is a point fixed in a *cluster* — three or more markers
on one segment (thigh wand, shank plate, the pelvis' ASIS/PSIS) — and how to find it on the static trial: a marker
or mean of markers there (the mid-point of the femoral condyles, a joint-centre marker the lab computed), a formula
of markers, or ``"sphere_fit"`` (the functional hip: the point of the thigh cluster that moves least relative to
the pelvis cluster). :func:`calibrate` expresses each such point in its cluster's reference shape (the cluster's
markers on the static trial, median over its frames); :func:`rebuild` puts it back in every frame of a trial from
the cluster's least-squares rigid pose.

The rigid pose is the Söderkvist & Wedin (1993) / Kabsch (1976) solution: with the reference points ``a_i`` and the
observed ``b_i`` centred on their centroids, ``H = Σ a_i b_iᵀ = U S Vᵀ`` and ``R = V diag(1, 1, det(V Uᵀ)) Uᵀ``
— the determinant term keeps ``R`` a rotation (never a reflection) even for noisy or nearly planar clusters.

References: Söderkvist I, Wedin PÅ (1993) Determining the movements of the skeleton using well-configured markers.
J Biomech 26(12):1473-1477, doi:10.1016/0021-9290(93)90098-Y. Kabsch W (1976) Acta Cryst A32:922-923,
doi:10.1107/S0567739476001873. Ehrig RM et al. (2006) A survey of formal methods for determining the centre of
rotation of ball joints. J Biomech 39(15):2798-2809, doi:10.1016/j.jbiomech.2005.10.002 (SCoRE).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from mocap_id.errors import DataQualityError, ValidationError

__all__ = ["ClusterFit", "rigid_fit", "rebuild", "score_centre"]

#: A cluster whose markers span less than this (m, smallest singular value of the centred reference) is degenerate
#: (collinear markers): its rotation about that line is undetermined.
MIN_SPREAD_M = 0.005


@dataclass(frozen=True)
class ClusterFit:
    """One calibrated cluster point.

    Attributes
    ----------
    cluster : str
        Cluster name in the map.
    labels : tuple of str
        The cluster's marker labels (as in the trials).
    reference : ndarray, shape (m, 3)
        The markers on the static trial (median over its frames), world axes of the static trial, m.
    point : ndarray, shape (3,)
        The landmark in the same axes, m.
    how : str
        How the point was located (for results).
    weights : tuple of float
        Per cluster marker, its weight in the rigid fit (empty: all 1).
    static_rms_m : float
        RMS distance of the static trial's markers from the reference shape over its frames, m (skin motion and
        noise while standing).
    """

    cluster: str
    labels: tuple[str, ...]
    reference: np.ndarray
    point: np.ndarray
    how: str
    static_rms_m: float
    weights: tuple[float, ...] = ()


def rigid_fit(reference: np.ndarray, observed: np.ndarray, weights: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted least-squares rigid transformations of ``reference`` onto ``observed`` per frame (Söderkvist &
    Wedin 1993): minimises ``Σ_i w_i ‖R a_i + t − b_i‖²``.

    Parameters
    ----------
    reference : ndarray, shape (m, 3)
        m >= 3 points, m.
    observed : ndarray, shape (n, m, 3)
        The same points in n frames, m; a frame with a non-finite coordinate uses the markers it has (at least 3),
        else gives NaN.
    weights : ndarray, shape (m,), optional
        Per point, >= 0 (default 1): bony landmarks can be trusted more than skin markers on soft tissue.

    Returns
    -------
    R : ndarray, shape (n, 3, 3)
        Rotations (det +1) with ``observed ≈ R @ reference + t``.
    t : ndarray, shape (n, 3)
    rms : ndarray, shape (n,)
        RMS residual distance per frame, m.
    """
    A = np.asarray(reference, float)
    B = np.asarray(observed, float)
    if A.ndim != 2 or A.shape[1] != 3 or A.shape[0] < 3 or B.shape[1:] != A.shape:
        raise ValidationError(f"rigid_fit: reference (m >= 3, 3) and observed (n, m, 3) expected, got {A.shape}, "
                              f"{B.shape}")
    n = B.shape[0]
    W = np.ones(A.shape[0]) if weights is None else np.asarray(weights, float)
    ok = np.isfinite(B).all(axis=2) & (W > 0)[None, :]  # (n, m)
    R = np.full((n, 3, 3), np.nan)
    t = np.full((n, 3), np.nan)
    rms = np.full(n, np.nan)
    for pattern in {tuple(row) for row in ok}:
        use = np.array(pattern, bool)
        if use.sum() < 3:
            continue
        rows = np.flatnonzero((ok == use).all(axis=1))
        a = A[use]
        b = B[np.ix_(rows, np.flatnonzero(use))]  # (k, u, 3)
        w = W[use] / W[use].sum()
        ca, cb = w @ a, np.einsum("u,kuj->kj", w, b)
        H = np.einsum("u,ui,kuj->kij", w, a - ca, b - cb[:, None, :])
        U, _, Vt = np.linalg.svd(H)
        V, Ut = np.transpose(Vt, (0, 2, 1)), np.transpose(U, (0, 2, 1))
        D = np.tile(np.eye(3), (rows.size, 1, 1))
        D[:, 2, 2] = np.sign(np.linalg.det(V @ Ut))  # -1 turns the best reflection into the best rotation
        Rk = V @ D @ Ut
        tk = cb - np.einsum("kij,j->ki", Rk, ca)
        R[rows], t[rows] = Rk, tk
        res = b - (np.einsum("kij,uj->kui", Rk, a) + tk[:, None, :])
        rms[rows] = np.sqrt(np.sum(res**2, axis=2) @ w)
    return R, t, rms


def check_spread(reference: np.ndarray, name: str, source: str) -> None:
    """Refuse a collinear (or coincident) cluster: its pose is undetermined."""
    c = np.asarray(reference, float) - np.mean(reference, axis=0)
    sv = np.linalg.svd(c, compute_uv=False)
    if sv.size < 2 or sv[1] < MIN_SPREAD_M:
        raise DataQualityError(f"cluster '{name}' on {source}: its markers are (nearly) on one line (spread "
                               f"{sv[1] if sv.size > 1 else 0.0:.4f} m < {MIN_SPREAD_M} m): its rotation cannot be "
                               "found; add a marker off that line to the cluster")


def rebuild(fit: ClusterFit, data: Mapping[str, np.ndarray], source: str = "") -> np.ndarray:
    """The calibrated point in every frame: ``R @ point + t`` from the cluster's rigid fit.

    Parameters
    ----------
    fit : ClusterFit
    data : Mapping[str, ndarray of shape (n, 3)]
        The trial's markers (gaps already filled), in the axes the point is wanted in, m.

    Returns
    -------
    ndarray, shape (n, 3)
        m.

    Raises
    ------
    DataQualityError
        A frame where fewer than 3 of the cluster's markers are seen.
    """
    obs = np.stack([np.asarray(data[lab], float) for lab in fit.labels], axis=1)
    R, t, _ = rigid_fit(fit.reference, obs, np.array(fit.weights) if fit.weights else None)
    bad = ~np.isfinite(t).all(axis=1)
    if bad.any():
        k = np.flatnonzero(bad)
        raise DataQualityError(f"cluster '{fit.cluster}' ({', '.join(fit.labels)}){' of trial ' + source if source else ''}: "
                               f"fewer than 3 markers seen in {k.size} frame(s) (first {k[0]}): its pose is unknown "
                               "there")
    return np.einsum("nij,j->ni", R, fit.point) + t


def score_centre(parent_ref: np.ndarray, parent_obs: np.ndarray, child_ref: np.ndarray,
                 child_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Functional joint centre by SCoRE (Ehrig et al. 2006): the point fixed in both clusters whose two images
    agree best over a movement (the hip from the pelvis and thigh clusters over a walking trial).

    Solves ``min Σ_k ‖R_p,k c_p + t_p,k − R_c,k c_c − t_c,k‖²`` for ``c_p`` (in the parent's reference axes) and
    ``c_c`` (in the child's) by linear least squares.

    Returns
    -------
    c_parent, c_child : ndarray, shape (3,)
        m, in the reference axes of each cluster.
    rms : float
        m, RMS distance between the two images over the frames used (how well the joint behaves as a ball joint).
    """
    Rp, tp, _ = rigid_fit(parent_ref, parent_obs)
    Rc, tc, _ = rigid_fit(child_ref, child_obs)
    ok = np.isfinite(tp).all(1) & np.isfinite(tc).all(1)
    if ok.sum() < 10:
        raise DataQualityError(f"SCoRE joint centre: only {int(ok.sum())} frame(s) see both clusters; at least 10 "
                               "are needed")
    A = np.concatenate([Rp[ok], -Rc[ok]], axis=2).reshape(-1, 6)
    b = (tc[ok] - tp[ok]).reshape(-1)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[-1] < 1e-6 * sv[0]:
        raise DataQualityError("SCoRE joint centre: the movement does not rotate the joint enough in more than one "
                               "plane to locate its centre")
    res = (A @ x - b).reshape(-1, 3)
    return x[:3], x[3:], float(np.sqrt(np.mean(np.sum(res**2, axis=1))))


def median_shape(data: Mapping[str, np.ndarray], labels: Sequence[str], name: str, source: str) -> np.ndarray:
    """The cluster's reference shape: each marker's median position over the static trial's frames (m, 3)."""
    out = []
    for lab in labels:
        x = np.asarray(data[lab], float)
        ok = np.isfinite(x).all(1)
        if not ok.any():
            raise DataQualityError(f"cluster '{name}': marker {lab} is never seen in the static trial {source}")
        out.append(np.median(x[ok], axis=0))
    ref = np.array(out)
    check_spread(ref, name, source)
    return ref
