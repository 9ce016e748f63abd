"""Planar recursive Newton–Euler, vectorized across frames.

The sagittal model is a small tree of planar joints (prismatic x/y along the parent's axes, revolute ±z), so
one forward and one backward pass over the joints, each a handful of numpy operations on ``(n_frames,)``
arrays, computes inverse dynamics for every frame at once. This is the same recursion Pinocchio's ``rnea``
runs per frame (tests compare the two to ~1e-12 N·m, and both to OpenSim and biorbd); doing it across frames
removes the per-frame Python overhead that dominates a loop of ``pinocchio.rnea`` calls.

Conventions are those of :mod:`mocap_id.model.spec`: world x forward, y up, gravity (0, −g); a joint frame sits
at ``placement`` in its parent joint frame; every body is given in its joint frame. Generalized forces are
``τ_i = S_iᵀ f_i`` with ``f_i`` the wrench transmitted from the parent to the subtree of joint i.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.model.tree import PlanarTree


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the planar cross product a × b for (..., 2) arrays."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class TreeKinematics:
    """World kinematics of every joint frame, per frame. Lists indexed by joint, each entry an (n,) array
    (contiguous 1-D arrays keep the recursion fast): angle ``th``, origin ``ox, oy``, angular velocity ``om``,
    origin velocity ``vx, vy``, angular acceleration ``al``, origin (classical) acceleration ``ax, ay``, and
    the axis ``ex, ey`` of prismatic joints (None for revolute)."""

    th: list
    ox: list
    oy: list
    om: list
    vx: list
    vy: list
    al: list
    ax: list
    ay: list
    ex: list
    ey: list

    def origin(self, joint: int) -> np.ndarray:
        """World position (n, 2) of a joint frame's origin, m."""
        return np.column_stack([self.ox[joint], self.oy[joint]])

    def point(self, joint: int, local: np.ndarray) -> np.ndarray:
        """World position (n, 2) of a point fixed in a joint frame."""
        c, s = np.cos(self.th[joint]), np.sin(self.th[joint])
        return np.column_stack([self.ox[joint] + c * local[0] - s * local[1],
                                self.oy[joint] + s * local[0] + c * local[1]])

    def frame_state(self, joint: int, local: np.ndarray) -> tuple[np.ndarray, ...]:
        """Pose (n, 3), velocity (n, 3) and classical acceleration (n, 3) of a frame (x, y, angle) fixed in a
        joint frame — the LOCAL_WORLD_ALIGNED quantities."""
        th, w, al = self.th[joint], self.om[joint], self.al[joint]
        c, s = np.cos(th), np.sin(th)
        rx, ry = c * local[0] - s * local[1], s * local[0] + c * local[1]
        pose = np.column_stack([self.ox[joint] + rx, self.oy[joint] + ry, th])
        vel = np.column_stack([self.vx[joint] - w * ry, self.vy[joint] + w * rx, w])
        w2 = w * w
        acc = np.column_stack([self.ax[joint] - al * ry - w2 * rx, self.ay[joint] + al * rx - w2 * ry, al])
        return pose, vel, acc


def forward_kinematics(tree: PlanarTree, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> TreeKinematics:
    """Forward pass: world pose, velocity and acceleration of every joint frame for all frames at once."""
    n, nj = q.shape
    qT, vT, aT = (np.ascontiguousarray(x.T) for x in (q, v, a))
    z = np.zeros(n)
    K = {k: [None] * nj for k in ("th", "ox", "oy", "om", "vx", "vy", "al", "ax", "ay", "ex", "ey")}
    for i in range(nj):
        p = tree.parent[i]
        if p >= 0:
            thp, oxp, oyp, omp = K["th"][p], K["ox"][p], K["oy"][p], K["om"][p]
            vxp, vyp, alp, axp, ayp = K["vx"][p], K["vy"][p], K["al"][p], K["ax"][p], K["ay"][p]
        else:
            thp = oxp = oyp = omp = vxp = vyp = alp = axp = ayp = z
        px, py, pang = tree.placement[i]
        if p >= 0 and (px or py):
            c, s = np.cos(thp), np.sin(thp)
            rx, ry = c * px - s * py, s * px + c * py
        else:
            rx, ry = np.full(n, px), np.full(n, py)
        base = thp + pang
        if tree.kind[i] == 2:
            sg = tree.sign[i]
            K["th"][i] = base + sg * qT[i]
            K["om"][i] = omp + sg * vT[i]
            K["al"][i] = alp + sg * aT[i]
            K["vx"][i] = vxp - omp * ry
            K["vy"][i] = vyp + omp * rx
            w2 = omp * omp
            K["ax"][i] = axp - alp * ry - w2 * rx
            K["ay"][i] = ayp + alp * rx - w2 * ry
        else:
            if np.ndim(base) == 0 or not np.any(base):
                ex, ey = (np.ones(n), z) if tree.kind[i] == 0 else (z, np.ones(n))
            else:
                cb, sb = np.cos(base), np.sin(base)
                ex, ey = (cb, sb) if tree.kind[i] == 0 else (-sb, cb)
            K["ex"][i], K["ey"][i] = ex, ey
            qi, vi, ai = qT[i], vT[i], aT[i]
            rx, ry = rx + ex * qi, ry + ey * qi
            K["th"][i] = base if np.ndim(base) else np.full(n, float(base))
            K["om"][i] = omp
            K["al"][i] = alp
            K["vx"][i] = vxp - omp * ry + ex * vi
            K["vy"][i] = vyp + omp * rx + ey * vi
            w2 = omp * omp
            K["ax"][i] = axp - alp * ry - w2 * rx - 2 * omp * ey * vi + ex * ai
            K["ay"][i] = ayp + alp * rx - w2 * ry + 2 * omp * ex * vi + ey * ai
        K["ox"][i] = oxp + rx
        K["oy"][i] = oyp + ry
    return TreeKinematics(**K)


@dataclass(frozen=True)
class BodyWrench:
    """A wrench on the body of ``joint``: force (n, 2) world at ``point`` (n, 2) plus free moment (n,)."""

    joint: int
    force: np.ndarray
    point: np.ndarray
    moment: np.ndarray


def rnea(tree: PlanarTree, kin: TreeKinematics, wrenches=()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Backward pass. Returns τ (n, nj), the transmitted forces f (n, nj, 2) in world axes and the moments
    m (n, nj) about each joint origin: the wrench by the parent on the subtree of each joint."""
    nj = len(kin.th)
    n = kin.th[0].shape[0]
    G = tree.gravity
    fx, fy, mo = [np.zeros(n) for _ in range(nj)], [np.zeros(n) for _ in range(nj)], [np.zeros(n) for _ in range(nj)]
    for i in range(nj):
        m, I = tree.mass[i], tree.izz[i]
        if m == 0.0 and I == 0.0:
            continue
        c, s = np.cos(kin.th[i]), np.sin(kin.th[i])
        cx, cy = tree.com[i]
        rx, ry = c * cx - s * cy, s * cx + c * cy
        w2 = kin.om[i] ** 2
        al = kin.al[i]
        Fx = m * (kin.ax[i] - al * ry - w2 * rx)
        Fy = m * (kin.ay[i] + al * rx - w2 * ry + G)
        fx[i], fy[i] = Fx, Fy
        mo[i] = I * al + rx * Fy - ry * Fx
    for w in wrenches:
        j = w.joint
        Fx, Fy = w.force[:, 0], w.force[:, 1]
        fx[j] = fx[j] - Fx
        fy[j] = fy[j] - Fy
        mo[j] = mo[j] - (w.moment + (w.point[:, 0] - kin.ox[j]) * Fy - (w.point[:, 1] - kin.oy[j]) * Fx)
    tau = np.empty((n, nj))
    for i in range(nj - 1, -1, -1):
        p = tree.parent[i]
        if tree.kind[i] == 2:
            tau[:, i] = tree.sign[i] * mo[i]
        else:
            tau[:, i] = kin.ex[i] * fx[i] + kin.ey[i] * fy[i]
        if p >= 0:
            fx[p] = fx[p] + fx[i]
            fy[p] = fy[p] + fy[i]
            mo[p] = mo[p] + mo[i] + (kin.ox[i] - kin.ox[p]) * fy[i] - (kin.oy[i] - kin.oy[p]) * fx[i]
    return tau, np.stack([np.array(fx).T, np.array(fy).T], axis=-1), np.array(mo).T


def point_wrench_generalized(tree: PlanarTree, kin: TreeKinematics, joint: int, force: np.ndarray,
                             point: np.ndarray, moment: np.ndarray) -> np.ndarray:
    """Jᵀ W: generalized force (n, nj) of a world wrench applied to the body of ``joint`` at ``point``."""
    n, nj = kin.th[0].shape[0], len(kin.th)
    out = np.zeros((n, nj))
    Fx, Fy = force[:, 0], force[:, 1]
    for j in tree.ancestors(joint):
        if tree.kind[j] == 2:
            out[:, j] = tree.sign[j] * (moment + (point[:, 0] - kin.ox[j]) * Fy - (point[:, 1] - kin.oy[j]) * Fx)
        else:
            out[:, j] = kin.ex[j] * Fx + kin.ey[j] * Fy
    return out
