"""Inverse dynamics of the full system and of the equivalent prosthesis subsystem (paper eqs. 11, 18).

Full system (11): ``D(θ) θ̈ + H(θ, θ̇) = B u + Jᵀ(θ) F``. With the socket held at θ_f = 0 the socket rows of
the recursive Newton–Euler generalized forces are the socket wrench ``F_f`` (the wrench by the residual limb on
the prosthesis, in socket-frame axes, moment about the socket origin); the base rows are the residual force and
moment that the measured external loads do not explain (dynamic inconsistency).

Equivalent subsystem (18): ``D̄ θ̄̈ + H̄ = B̄ ū + J̄ᵀ F̄ + J̄_fᵀ F_f`` on a world-axis planar base at the socket.
RNEA gives a joint's torque from the motion of its subtree and the external wrenches on it only
(separable-control-math §1), so given the socket frame's world pose, velocity and acceleration and the same foot
load, ``ū = u_s`` to rounding error and the base rows are ``F_f`` in world axes.

Every function is vectorized over frames: arrays are ``(n_frames, k)``, SI units. Loads on a foot are planar
wrenches *on the foot by the ground*: force (Fx, Fy) in world axes, applied at a point (the COP), plus a free
moment Mz.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import pinocchio as pin

from mocap_id.errors import DataQualityError, ValidationError
from mocap_id.model.build import RigidModel, SystemModels

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# Characteristic length that puts moments and forces on one scale in the double-support minimum-norm split.
DISTRIBUTION_LENGTH_M = 0.2


@dataclass(frozen=True)
class PlanarWrench:
    """A planar wrench on a body, world axes, per frame.

    Attributes
    ----------
    force : ndarray, shape (n, 2)
        (Fx, Fy), N.
    point : ndarray, shape (n, 2)
        Application point (x, y), m (the COP for a ground reaction). NaN rows mean "no load".
    moment : ndarray, shape (n,)
        Free moment about +z at ``point``, N·m.
    """

    force: np.ndarray
    point: np.ndarray
    moment: np.ndarray

    @staticmethod
    def zeros(n: int) -> "PlanarWrench":
        return PlanarWrench(np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n))

    def moment_about(self, origin: np.ndarray) -> np.ndarray:
        """Moment about ``origin`` (n, 2): free moment + (point − origin) × force, N·m."""
        r = np.nan_to_num(self.point) - origin
        return self.moment + r[:, 0] * self.force[:, 1] - r[:, 1] * self.force[:, 0]


@dataclass(frozen=True)
class SocketKinematics:
    """World pose, velocity and classical acceleration of the socket frame: θ̄_B, θ̄̇_B, θ̄̈_B.

    Each array has shape (n, 3): (x, y, rz) in m and rad; (ẋ, ẏ, ω) in m/s, rad/s; (ẍ, ÿ, α) in m/s², rad/s²
    (the acceleration of the origin point, not the spatial acceleration).
    """

    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(frozen=True)
class FullSystemID:
    """Result of full-system inverse dynamics.

    Attributes
    ----------
    names : tuple of str
        Coordinate names (columns of ``tau``).
    tau : ndarray, shape (n, 12)
        Generalized forces: base rows = residual (Fx, Fy in N, world; Mz in N·m about the base origin);
        joint rows = net joint moments (N·m, SPEC §6 signs); socket rows = F_f in socket axes.
    actuated : tuple of str
        Names of the actuated coordinates.
    F_f_socket, F_f_world : ndarray, shape (n, 3)
        Socket wrench by the residual limb on the prosthesis: (Fx, Fy) N and Mz N·m about the socket origin,
        in socket-frame axes (x anterior, y along the pylon) and in world axes.
    residual : ndarray, shape (n, 3)
        Base rows of ``tau``; ~0 where contact wrenches were solved.
    contact : Mapping[str, PlanarWrench]
        Foot side ("l"/"r") → solved contact wrench (world axes, at the COP on the sole line), for the feet
        that were treated as constrained; NaN where the foot was not in contact.
    socket : SocketKinematics
    method : Mapping[str, str]
        What was done (e.g. the double-support distribution).
    """

    names: tuple[str, ...]
    tau: np.ndarray
    actuated: tuple[str, ...]
    F_f_socket: np.ndarray
    F_f_world: np.ndarray
    residual: np.ndarray
    contact: Mapping[str, PlanarWrench]
    socket: SocketKinematics
    method: Mapping[str, str] = field(default_factory=dict)

    def torque(self, name: str) -> np.ndarray:
        return self.tau[:, self.names.index(name)]

    @property
    def u(self) -> np.ndarray:
        """Actuated generalized forces (n, m), columns ``actuated``."""
        return self.tau[:, [self.names.index(n) for n in self.actuated]]


@dataclass(frozen=True)
class SubsystemID:
    """Result of equivalent-subsystem inverse dynamics.

    Attributes
    ----------
    names : tuple of str
        Subsystem joint names (ū columns), e.g. ("knee_r", "ankle_r").
    u_bar : ndarray, shape (n, m_s)
        Prosthesis joint torques ū, N·m.
    F_f_world, F_f_socket : ndarray, shape (n, 3)
        Socket wrench used or solved (world / socket axes).
    foot : PlanarWrench
        Prosthesis-foot ground reaction used or solved (world axes; NaN point where unloaded).
    residual : ndarray, shape (n, 3)
        Consistency residual of the base rows where the sensors over-determine the subsystem
        (RNEA base force − measured F_f; NaN where the subsystem was exactly determined).
    mode : ndarray of str, shape (n,)
        Per frame: "grf" (measured foot load → ū, F_f), "F_f stance" (F_f → ū, F̄), "F_f swing"
        (over-determined: residual reported), "F_f+grf" (over-determined).
    """

    names: tuple[str, ...]
    u_bar: np.ndarray
    F_f_world: np.ndarray
    F_f_socket: np.ndarray
    foot: PlanarWrench
    residual: np.ndarray
    mode: np.ndarray


# ---------------------------------------------------------------------------------------------------------------


def _as_frames(x: np.ndarray, k: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != k:
        raise ValidationError(f"{what}: expected an array of shape (n_frames, {k}), got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        bad = np.unique(np.nonzero(~np.isfinite(a))[0])
        raise DataQualityError(f"{what}: non-finite values in {bad.size} frame(s), first at frame {bad[0]}")
    return a


def _rot(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (n, 2, 2)


def _world_to_local_force(oMi: pin.SE3, F: np.ndarray, p: np.ndarray, Mz: float) -> pin.Force:
    """pin.Force in joint-local axes about the joint origin, for a world force F (2,) at world point p (2,)
    plus a free moment Mz."""
    t = oMi.translation
    mz = Mz + (p[0] - t[0]) * F[1] - (p[1] - t[1]) * F[0]
    R = oMi.rotation
    return pin.Force(R.T @ np.array([F[0], F[1], 0.0]), R.T @ np.array([0.0, 0.0, mz]))


def _planar_jacobian(rm: RigidModel, data: pin.Data, frame: str) -> np.ndarray:
    """(3, nv) Jacobian of (vx, vy, ωz) of a frame origin, world axes (after computeJointJacobians)."""
    J = pin.getFrameJacobian(rm.model, data, rm.frame_id[frame], LWA)
    return J[[0, 1, 5], :]


def _foot_joint(rm: RigidModel, side: str) -> str:
    return f"ankle_{side}"


def socket_kinematics(full: RigidModel, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> SocketKinematics:
    """θ̄_B, θ̄̇_B, θ̄̈_B of the socket frame from full-system states (paper's T(x), Sec. III-B)."""
    n = full.nv
    q, v, a = (_as_frames(x, n, w) for x, w in ((q, "q"), (v, "v"), (a, "a")))
    m, d = full.model, full.data()
    fid = full.frame_id["socket"]
    out = np.empty((3, q.shape[0], 3))
    for k in range(q.shape[0]):
        pin.forwardKinematics(m, d, q[k], v[k], a[k])
        _socket_row(m, d, fid, out, k)
    return SocketKinematics(out[0], out[1], out[2])


def _socket_row(m, d, fid, out, k):
    M = pin.updateFramePlacement(m, d, fid)
    out[0, k] = (M.translation[0], M.translation[1], np.arctan2(M.rotation[1, 0], M.rotation[0, 0]))
    vel = pin.getFrameVelocity(m, d, fid, LWA)
    out[1, k] = (vel.linear[0], vel.linear[1], vel.angular[2])
    acc = pin.getFrameClassicalAcceleration(m, d, fid, LWA)
    out[2, k] = (acc.linear[0], acc.linear[1], acc.angular[2])


def full_system_id(full: RigidModel, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                   loads: Mapping[str, PlanarWrench] | None = None,
                   contact: Mapping[str, np.ndarray] | None = None,
                   share: Mapping[str, np.ndarray] | None = None) -> FullSystemID:
    """Full-system inverse dynamics (paper eq. 11).

    Parameters
    ----------
    full : RigidModel
        The full-system model.
    q, v, a : ndarray, shape (n, 12)
        Coordinates, velocities, accelerations (socket coordinates zero).
    loads : mapping side → PlanarWrench, optional
        Measured ground reactions on the feet ("l", "r"), world axes.
    contact : mapping side → bool ndarray (n,), optional
        Frames in which a foot with no measured load is in flat contact: its wrench is solved from the
        contact constraint (3 unknowns per foot) so that the base rows vanish. Single support is exactly
        determined. Where both feet are unknown (double support without plates) the wrenches are distributed by
        a weighted minimum norm: minimize Σ_k (|F_k|² + (M_k/ℓ)²)/s_k with ℓ = 0.2 m and s_k = ``share[k]``
        (default 0.5 each), subject to the base equations.
    share : mapping side → ndarray (n,), optional
        Load share per foot for double support (e.g. from a smooth-transition assumption), in (0, 1].

    Returns
    -------
    FullSystemID
    """
    n_v = full.nv
    q, v, a = (_as_frames(x, n_v, w) for x, w in ((q, "q"), (v, "v"), (a, "a")))
    n = q.shape[0]
    if not (q.shape == v.shape == a.shape):
        raise ValidationError(f"q, v, a must have the same shape; got {q.shape}, {v.shape}, {a.shape}")
    loads = dict(loads or {})
    contact = {s: np.broadcast_to(np.asarray(c, dtype=bool), (n,)) for s, c in (contact or {}).items()}
    for s in list(loads) + list(contact):
        if s not in ("l", "r"):
            raise ValidationError(f"foot side must be 'l' or 'r', got {s!r}")
    for s, w in loads.items():
        if w.force.shape != (n, 2) or w.point.shape != (n, 2) or w.moment.shape != (n,):
            raise ValidationError(f"load on foot {s}: expected force (n, 2), point (n, 2), moment (n,) with "
                                  f"n = {n}; got {w.force.shape}, {w.point.shape}, {w.moment.shape}")
    overlap = set(loads) & {s for s, c in contact.items() if c.any()}
    if overlap:
        raise ValidationError(f"foot {sorted(overlap)} has both a measured load and a contact constraint")
    m, d = full.model, full.data()
    base = full.indices(("base_x", "base_y", "base_rz"))
    sock = full.indices(("socket_x", "socket_y", "socket_rz"))
    jfoot = {s: full.joint_id[_foot_joint(full, s)] for s in ("l", "r")}
    fid_sock = full.frame_id["socket"]
    fext = pin.StdVec_Force()
    for _ in range(m.njoints):
        fext.append(pin.Force.Zero())
    tau = np.empty((n, n_v))
    sk = np.empty((3, n, 3))
    solved = {s: (np.full((n, 2), np.nan), np.full((n, 2), np.nan), np.full(n, np.nan)) for s in contact}
    shares = {s: np.broadcast_to(np.asarray(share.get(s, 0.5) if share else 0.5, float), (n,)) for s in contact}
    load_arrays = {s: (np.nan_to_num(w.force), w.point, np.nan_to_num(w.moment)) for s, w in loads.items()}
    for k in range(n):
        pin.forwardKinematics(m, d, q[k], v[k], a[k])
        _socket_row(m, d, fid_sock, sk, k)
        for s, (F, P, Mz) in load_arrays.items():
            j = jfoot[s]
            if np.isfinite(P[k]).all():
                fext[j] = _world_to_local_force(d.oMi[j], F[k], P[k], Mz[k])
            else:  # no COP: unloaded foot (the force must be ~0); apply any force at the joint origin
                fext[j] = _world_to_local_force(d.oMi[j], F[k], d.oMi[j].translation[:2], Mz[k])
        t = pin.rnea(m, d, q[k], v[k], a[k], fext).copy()
        active = [s for s, c in contact.items() if c[k]]
        if active:
            pin.computeJointJacobians(m, d, q[k])
            Js = [_planar_jacobian(full, d, f"foot_{s}_sole") for s in active]
            A = np.hstack([J[:, base].T for J in Js])  # (3, 3·n_active): base rows of Σ Jᵀ W
            b = t[base]
            if len(active) == 1:
                W = np.linalg.solve(A, b)
            else:
                wts = np.concatenate([shares[s][k] * np.array([1.0, 1.0, DISTRIBUTION_LENGTH_M ** 2])
                                      for s in active])
                W = wts * (A.T @ np.linalg.solve((A * wts) @ A.T, b))
            for i, s in enumerate(active):
                Wi = W[3 * i:3 * i + 3]
                t -= Js[i].T @ Wi
                sole = d.oMf[full.frame_id[f"foot_{s}_sole"]].translation
                Fx, Fy, Ms = Wi
                # COP on the sole line (at the sole point's height) with zero free moment where |Fy| is
                # large enough; otherwise report the wrench at the sole point.
                if abs(Fy) > 1e-6:
                    solved[s][1][k] = (sole[0] + Ms / Fy, sole[1])
                    solved[s][2][k] = 0.0
                else:
                    solved[s][1][k] = sole[:2]
                    solved[s][2][k] = Ms
                solved[s][0][k] = (Fx, Fy)
        tau[k] = t
        for s in load_arrays:
            fext[jfoot[s]] = pin.Force.Zero()
    F_s = tau[:, sock]
    R = _rot(sk[0][:, 2])
    F_w = np.concatenate([np.einsum("nij,nj->ni", R, F_s[:, :2]), F_s[:, 2:]], axis=1)
    method = {"contact_feet": ",".join(sorted(s for s, c in contact.items() if c.any())) or "none",
              "double_support_distribution": (f"weighted minimum norm of (F, M/{DISTRIBUTION_LENGTH_M} m), "
                                              "weights = load share" if len(contact) > 1 else "n/a"),
              "gravity_m_s2": f"{full.spec.gravity:g}"}
    return FullSystemID(names=full.names, tau=tau, actuated=tuple(full.names[i] for i in full.actuated),
                        F_f_socket=F_s, F_f_world=F_w, residual=tau[:, base],
                        contact={s: PlanarWrench(*solved[s]) for s in contact},
                        socket=SocketKinematics(sk[0], sk[1], sk[2]), method=method)


def subsystem_id(sub: RigidModel, socket: SocketKinematics, q_s: np.ndarray, v_s: np.ndarray, a_s: np.ndarray,
                 F_f_world: np.ndarray | None = None, grf: PlanarWrench | None = None,
                 stance: np.ndarray | None = None) -> SubsystemID:
    """Equivalent-subsystem inverse dynamics (paper eq. 18), needing only what a prosthesis can measure.

    Parameters
    ----------
    sub : RigidModel
        The subsystem model (world-axis planar base at the socket + prosthesis joints).
    socket : SocketKinematics
        θ̄_B, θ̄̇_B, θ̄̈_B (IMU on the thigh, markers on the socket, or the full model's forward kinematics).
    q_s, v_s, a_s : ndarray, shape (n, m_s)
        Prosthesis joint angles, velocities, accelerations (rad, rad/s, rad/s²).
    F_f_world : ndarray, shape (n, 3), optional
        Socket wrench (load cell, or the full system's), world axes.
    grf : PlanarWrench, optional
        Measured prosthesis-foot ground reaction (force plate / instrumented foot), world axes.
    stance : bool ndarray (n,), optional
        Frames in which the prosthesis foot is in flat contact; needed when ``F_f_world`` is given without
        ``grf`` (the foot reaction F̄ is then solved). Default: no stance.

    Returns
    -------
    SubsystemID
        Cases (separable-control-math §1): grf only → ū and F_f; F_f in stance → ū and F̄; F_f in swing or
        F_f with grf → ū, and the base-row residual as a consistency check (never least-squared away).
    """
    if F_f_world is None and grf is None:
        raise ValidationError("subsystem inverse dynamics needs the socket wrench F_f or the prosthesis-foot "
                              "ground reaction (or both)")
    ns = sub.nv - 3
    q_s, v_s, a_s = (_as_frames(x, ns, w) for x, w in ((q_s, "q_s"), (v_s, "v_s"), (a_s, "a_s")))
    n = q_s.shape[0]
    qb = _as_frames(socket.pose, 3, "socket pose")
    vb = _as_frames(socket.velocity, 3, "socket velocity")
    ab = _as_frames(socket.acceleration, 3, "socket acceleration")
    if qb.shape[0] != n:
        raise ValidationError(f"socket kinematics have {qb.shape[0]} frames, joint states {n}")
    Q, V, A = np.hstack([qb, q_s]), np.hstack([vb, v_s]), np.hstack([ab, a_s])
    if F_f_world is not None:
        F_f_world = _as_frames(F_f_world, 3, "F_f")
    st = np.zeros(n, bool) if stance is None else np.broadcast_to(np.asarray(stance, bool), (n,))
    m, d = sub.model, sub.data()
    side = sub.spec.side
    jfoot = sub.joint_id[f"ankle_{side}"]
    fsole = sub.frame_id[f"foot_{side}_sole"]
    fext = pin.StdVec_Force()
    for _ in range(m.njoints):
        fext.append(pin.Force.Zero())
    u = np.empty((n, ns))
    F_out = np.empty((n, 3))
    res = np.full((n, 3), np.nan)
    foot_F = np.full((n, 2), np.nan)
    foot_P = np.full((n, 2), np.nan)
    foot_M = np.full(n, np.nan)
    mode = np.empty(n, dtype=object)
    if grf is not None:
        gF, gP, gM = np.nan_to_num(grf.force), grf.point, np.nan_to_num(grf.moment)
    for k in range(n):
        if grf is not None:
            pin.forwardKinematics(m, d, Q[k])
            P = gP[k] if np.isfinite(gP[k]).all() else d.oMi[jfoot].translation[:2]
            fext[jfoot] = _world_to_local_force(d.oMi[jfoot], gF[k], P, gM[k])
            t = pin.rnea(m, d, Q[k], V[k], A[k], fext)
            u[k] = t[3:]
            foot_F[k], foot_P[k], foot_M[k] = gF[k], P, gM[k]
            if F_f_world is None:
                F_out[k] = t[:3]
                mode[k] = "grf"
            else:
                F_out[k] = F_f_world[k]
                res[k] = t[:3] - F_f_world[k]
                mode[k] = "F_f+grf"
            continue
        t = pin.rnea(m, d, Q[k], V[k], A[k])
        F_out[k] = F_f_world[k]
        if st[k]:
            pin.computeJointJacobians(m, d, Q[k])
            J = pin.getFrameJacobian(m, d, fsole, LWA)[[0, 1, 5], :]
            W = np.linalg.solve(J[:, :3].T, t[:3] - F_f_world[k])
            t = t - J.T @ W
            u[k] = t[3:]
            sole = d.oMf[fsole].translation
            foot_F[k] = W[:2]
            if abs(W[1]) > 1e-6:
                foot_P[k], foot_M[k] = (sole[0] + W[2] / W[1], sole[1]), 0.0
            else:
                foot_P[k], foot_M[k] = sole[:2], W[2]
            mode[k] = "F_f stance"
        else:
            u[k] = t[3:]
            res[k] = t[:3] - F_f_world[k]
            foot_F[k], foot_M[k] = 0.0, 0.0
            mode[k] = "F_f swing"
    R = _rot(qb[:, 2])
    F_sock = np.concatenate([np.einsum("nji,nj->ni", R, F_out[:, :2]), F_out[:, 2:]], axis=1)
    return SubsystemID(names=sub.names[3:], u_bar=u, F_f_world=F_out, F_f_socket=F_sock,
                       foot=PlanarWrench(foot_F, foot_P, foot_M), residual=res, mode=mode.astype(str))


def equivalence(models: SystemModels, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                loads: Mapping[str, PlanarWrench] | None = None,
                contact: Mapping[str, np.ndarray] | None = None) -> tuple[FullSystemID, SubsystemID]:
    """Full-system ID, then the subsystem fed the full system's socket kinematics and ``F_f`` (the equivalence,
    paper Fig. 1, Theorem 2). The prosthesis foot counts as in stance where it carries a measured load or a
    contact constraint; there F̄ is solved from F_f, elsewhere the base rows give the consistency residual.
    Returns both results; ``max|full.torque(j) − sub.u_bar[:, j]|`` is ~1e-13 N·m (SPEC §9: ≤ 1e-9)."""
    full = full_system_id(models.full, q, v, a, loads=loads, contact=contact)
    s_idx = models.full.group("s")
    side = models.side
    n = full.tau.shape[0]
    stance = np.zeros(n, bool)
    if loads and side in loads:
        stance |= np.abs(np.nan_to_num(loads[side].force)).sum(axis=1) > 0
    if contact and side in contact:
        stance |= np.broadcast_to(np.asarray(contact[side], bool), (n,))
    sub = subsystem_id(models.sub, full.socket, np.asarray(q)[:, s_idx], np.asarray(v)[:, s_idx],
                       np.asarray(a)[:, s_idx], F_f_world=full.F_f_world, stance=stance)
    return full, sub
