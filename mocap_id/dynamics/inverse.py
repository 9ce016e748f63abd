"""Inverse dynamics of the full system and of the equivalent prosthesis subsystem (paper eqs. 11, 18).

Full system (11): ``D(θ) θ̈ + H(θ, θ̇) = B u + Jᵀ(θ) F``. With the socket held at θ_f = 0 the socket rows of
the recursive Newton–Euler generalized forces are the socket wrench ``F_f`` (the wrench by the residual limb on
the prosthesis, in socket-frame axes, moment about the socket origin); the base rows are the residual force and
moment that the measured external loads do not explain (dynamic inconsistency).

Equivalent subsystem (18): ``D̄ θ̄̈ + H̄ = B̄ ū + J̄ᵀ F̄ + J̄_fᵀ F_f`` on a world-axis planar base at the socket.
RNEA gives a joint's torque from the motion of its subtree and the external wrenches on it only
(docs/THEORY.md §Subtree equivalence), so given the socket frame's world pose, velocity and acceleration and
the same foot load, ``ū = u_s`` to rounding error and the base rows are ``F_f`` in world axes.

Every function is vectorized over frames: arrays are ``(n_frames, k)``, SI units. Loads on a foot are planar
wrenches *on the foot by the ground*: force (Fx, Fy) in world axes, applied at a point (the COP), plus a free
moment Mz.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from mocap_id.dynamics.planar import (
    BodyWrench,
    TreeKinematics,
    forward_kinematics,
    point_wrench_generalized,
    rnea,
)
from mocap_id.errors import DataQualityError, ValidationError
from mocap_id.model.build import RigidModel, SystemModels
from mocap_id.model.tree import PlanarTree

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
        """A zero wrench over ``n`` frames."""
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
        joint rows = net joint moments (N·m, docs/NOTATION.md signs); socket rows = F_f in socket axes.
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
    joint_wrench : ndarray, shape (n, 12, 3)
        Per joint, the wrench by the parent on the subtree below it: (Fx, Fy) N in world axes and Mz N·m about
        the joint origin (joint reaction forces; for a revolute joint Mz is ± its torque).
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
    joint_wrench: np.ndarray
    method: Mapping[str, str] = field(default_factory=dict)

    def torque(self, name: str) -> np.ndarray:
        """Generalized force of coordinate ``name``, shape (n,): N·m for joints (base: N, N·m)."""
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


def _rotate(angle: np.ndarray, xy: np.ndarray, inverse: bool = False) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    if inverse:
        s = -s
    return np.column_stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]])


def _check_load(w: PlanarWrench, n: int, what: str) -> None:
    if w.force.shape != (n, 2) or w.point.shape != (n, 2) or w.moment.shape != (n,):
        raise ValidationError(f"{what}: expected force (n, 2), point (n, 2), moment (n,) with n = {n}; got "
                              f"{w.force.shape}, {w.point.shape}, {w.moment.shape}")


def _loaded(w: PlanarWrench) -> np.ndarray:
    """Frames in which a measured load is present (any non-zero force or moment)."""
    return (np.abs(np.nan_to_num(w.force)).sum(axis=1) + np.abs(np.nan_to_num(w.moment))) > 0


def _body_wrench(joint: int, w: PlanarWrench, kin: TreeKinematics) -> BodyWrench:
    """A measured load as a body wrench; where the point is NaN (no COP) the force acts at the joint origin."""
    P = np.where(np.isfinite(w.point), w.point, kin.origin(joint))
    return BodyWrench(joint, np.nan_to_num(w.force), P, np.nan_to_num(w.moment))


def _solve_contacts(tree: PlanarTree, kin: TreeKinematics, b: np.ndarray, soles: list[tuple[int, np.ndarray]],
                    active: np.ndarray, share: np.ndarray) -> np.ndarray:
    """Contact wrenches W (n, n_feet, 3) = (Fx, Fy, M at the sole point) such that the base rows of Σ Jᵀ W
    equal ``b`` (n, 3), for the feet ``active`` (n, n_feet) in each frame.

    For a PX → PY → RZ world base the base rows of Jᵀ W are (Fx, Fy, M + (p − o_base) × F), so single support
    has the closed form F = b[:2], M = b[2] − (p − o) × F; with several active feet, the weighted minimum norm
    of (F, M/ℓ) with weights ``share`` (n, n_feet) is solved per frame.
    """
    n, nf = active.shape
    W = np.zeros((n, nf, 3))
    o = kin.origin(2)  # base_rz origin = world position of the base (the root PX → PY → RZ chain)
    pts = np.stack([kin.point(j, loc) for j, loc in soles], axis=1)  # (n, nf, 2)
    count = active.sum(axis=1)
    one = count == 1
    if one.any():
        k = np.argmax(active[one], axis=1)
        rows = np.nonzero(one)[0]
        r = pts[rows, k] - o[rows]
        F = b[rows, :2]
        W[rows, k, 0], W[rows, k, 1] = F[:, 0], F[:, 1]
        W[rows, k, 2] = b[rows, 2] - (r[:, 0] * F[:, 1] - r[:, 1] * F[:, 0])
    many = count > 1
    if many.any():
        rows = np.nonzero(many)[0]
        A = np.zeros((rows.size, 3, 3 * nf))
        wts = np.zeros((rows.size, 3 * nf))
        for f in range(nf):
            r = pts[rows, f] - o[rows]
            A[:, 0, 3 * f] = 1.0
            A[:, 1, 3 * f + 1] = 1.0
            A[:, 2, 3 * f] = -r[:, 1]
            A[:, 2, 3 * f + 1] = r[:, 0]
            A[:, 2, 3 * f + 2] = 1.0
            s = share[rows, f] * active[rows, f]
            wts[:, 3 * f:3 * f + 3] = s[:, None] * np.array([1.0, 1.0, DISTRIBUTION_LENGTH_M ** 2])
        AS = A * wts[:, None, :]
        lam = np.linalg.solve(AS @ np.transpose(A, (0, 2, 1)), b[rows][:, :, None])
        sol = (np.transpose(AS, (0, 2, 1)) @ lam)[:, :, 0]
        W[rows] = sol.reshape(rows.size, nf, 3)
    return W


def _cop(W: np.ndarray, sole: np.ndarray, active: np.ndarray) -> PlanarWrench:
    """A sole-point wrench (Fx, Fy, M) expressed at the COP on the sole line (zero free moment) where the
    normal force is non-negligible, else at the sole point; NaN where the foot is not in contact."""
    F = np.where(active[:, None], W[:, :2], np.nan)
    strong = active & (np.abs(W[:, 1]) > 1e-6)
    P = np.where(active[:, None], sole, np.nan)
    P[strong, 0] = sole[strong, 0] + W[strong, 2] / W[strong, 1]
    M = np.where(active, np.where(strong, 0.0, W[:, 2]), np.nan)
    return PlanarWrench(F, P, M)


_SOCKET_ANGLE: dict[int, tuple[weakref.ref, tuple[float, np.ndarray]]] = {}


def socket_angle_row(full: RigidModel) -> tuple[float, np.ndarray]:
    """(θ₀, c) with the socket frame's world orientation ``θ₀ + c @ q`` (rad): the planar chain adds its joints'
    placement angles and ±q of its revolute joints, so the angle is affine in q (unwrapped, as
    :func:`socket_kinematics` reports it). Computed once per model from :func:`socket_kinematics` and cached
    against that model object only (a weak reference: another model, e.g. Model 2, gets its own entry; a model
    that is garbage-collected drops its entry)."""
    key = id(full)
    hit = _SOCKET_ANGLE.get(key)
    if hit is not None and hit[0]() is full:
        return hit[1]
    n = full.nv
    z = np.zeros((1, n))
    th0 = float(socket_kinematics(full, z, z, z).pose[0, 2])
    row = np.array([float(socket_kinematics(full, e[None], z, z).pose[0, 2]) - th0 for e in np.eye(n)])
    row.setflags(write=False)
    _SOCKET_ANGLE[key] = (weakref.ref(full, lambda _, k=key: _SOCKET_ANGLE.pop(k, None)), (th0, row))
    return th0, row


def socket_kinematics(full: RigidModel, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> SocketKinematics:
    """θ̄_B, θ̄̇_B, θ̄̈_B of the socket frame from full-system states (paper's T(x), Sec. III-B)."""
    n = full.nv
    q, v, a = (_as_frames(x, n, w) for x, w in ((q, "q"), (v, "v"), (a, "a")))
    kin = forward_kinematics(full.tree, q, v, a)
    return SocketKinematics(*kin.frame_state(*full.tree.frames["socket"]))


def full_system_id(full: RigidModel, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                   loads: Mapping[str, PlanarWrench] | None = None,
                   contact: Mapping[str, np.ndarray] | None = None,
                   share: Mapping[str, np.ndarray] | None = None,
                   off_plates: str = "contact_constraints") -> FullSystemID:
    """Full-system inverse dynamics (paper eq. 11), all frames at once.

    Parameters
    ----------
    full : RigidModel
        The full-system model.
    q, v, a : ndarray, shape (n, 12)
        Coordinates, velocities, accelerations (socket coordinates zero).
    loads : mapping side → PlanarWrench, optional
        Measured ground reactions on the feet ("l", "r"), world axes. A NaN point means no COP (unloaded).
    contact : mapping side → bool ndarray (n,), optional
        Frames in which a foot **without a measured load in that frame** is in flat contact: its wrench is
        solved from the contact constraint (3 unknowns per foot) so that the base rows vanish. Single support is
        exactly determined. Where both feet are unknown (double support without plates) the wrenches are
        distributed by a weighted minimum norm: minimize Σ_k (|F_k|² + (M_k/ℓ)²)/s_k with ℓ = 0.2 m and
        s_k = ``share[k]`` (default 0.5 each), subject to the base equations.
    share : mapping side → ndarray (n,), optional
        Load share per foot for double support (e.g. from a smooth-transition assumption), in (0, 1].
    off_plates : {"contact_constraints", "estimate"}
        How the ``contact`` feet get their wrench: the paper's two-sided constraint solve above (default), or
        :func:`mocap_id.dynamics.ground_estimate.estimate_contacts` — heel and toe forces with non-negative normal
        force inside the friction cone that explain the base rows as well as possible (the rest stays in
        ``residual``), double support shared by ``share`` (smooth transition).

    Returns
    -------
    FullSystemID
    """
    if off_plates not in ("contact_constraints", "estimate"):
        raise ValidationError(f"off_plates must be 'contact_constraints' or 'estimate', got {off_plates!r}")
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
        _check_load(w, n, f"load on foot {s}")
        if s in contact:
            both = contact[s] & _loaded(w)
            if both.any():
                raise ValidationError(f"foot {s} has both a measured load and a contact constraint in "
                                      f"{int(both.sum())} frame(s), first at frame {int(np.argmax(both))}")
    tree = full.tree
    kin = forward_kinematics(tree, q, v, a)
    jfoot = {s: full.index[f"ankle_{s}"] for s in ("l", "r")}
    tau, f, mo = rnea(tree, kin, [_body_wrench(jfoot[s], w, kin) for s, w in loads.items()])
    sides = sorted(contact)
    solved: dict[str, PlanarWrench] = {}
    if sides:
        active = np.column_stack([contact[s] for s in sides])
        shr = np.column_stack([np.broadcast_to(np.asarray((share or {}).get(s, 0.5), float), (n,))
                               for s in sides])
        soles = [tree.frames[f"foot_{s}_sole"] for s in sides]
        base = full.indices(("base_x", "base_y", "base_rz"))
        if off_plates == "estimate":
            from mocap_id.dynamics.ground_estimate import estimate_contacts

            feet = [(soles[k][0], tree.frames[f"foot_{s}_heel"][1], tree.frames[f"foot_{s}_toe"][1], soles[k][1])
                    for k, s in enumerate(sides)]
            est = estimate_contacts(tree, kin, tau, np.asarray(base), np.asarray(full.actuated), feet, active, shr,
                                    weight_N=full.spec.total_mass * full.spec.gravity)
            W = est.wrench
        else:
            est = None
            W = _solve_contacts(tree, kin, tau[:, base], soles, active, shr)
        extra = []
        for k, s in enumerate(sides):
            sole = kin.point(*soles[k])
            Wk = np.where(active[:, k, None], W[:, k], 0.0)
            extra.append(BodyWrench(jfoot[s], Wk[:, :2], sole, Wk[:, 2]))
            solved[s] = _cop(W[:, k], sole, active[:, k])
            if est is not None:  # the estimate's COP on the heel-toe segment (zero free moment there)
                at = active[:, k] & np.isfinite(est.cop[:, k, 0])
                P = np.where(at[:, None], est.cop[:, k], solved[s].point)
                Mf = np.where(at, 0.0, solved[s].moment)
                solved[s] = PlanarWrench(solved[s].force, P, Mf)
        tau, f, mo = rnea(tree, kin, [_body_wrench(jfoot[s], w, kin) for s, w in loads.items()] + extra)
    sock = full.indices(("socket_x", "socket_y", "socket_rz"))
    pose, vel, acc = kin.frame_state(*tree.frames["socket"])
    F_s = tau[:, sock]
    F_w = np.column_stack([_rotate(pose[:, 2], F_s[:, :2]), F_s[:, 2]])
    if off_plates == "estimate":
        from mocap_id.dynamics.ground_estimate import FRICTION_COEFFICIENT

        off = (f"estimated: heel and toe forces, normal force >= 0, inside the friction cone (mu = "
               f"{FRICTION_COEFFICIENT:g}), least-squares fit of the base rows (non-negative least squares); what "
               "they cannot explain stays in the residual")
        dist = ("smooth transition (Ren, Jones & Howard 2008): each foot's force follows its load share of the "
                "total, weighted below the base rows" if len(sides) > 1 else "n/a")
    else:
        off = "contact constraints (two-sided, flat foot): the solved wrench zeroes the base rows"
        dist = (f"weighted minimum norm of (F, M/{DISTRIBUTION_LENGTH_M} m), weights = load share"
                if len(sides) > 1 else "n/a")
    method = {"contact_feet": ",".join(s for s in sides if contact[s].any()) or "none",
              "ground_reactions_off_plates": off,
              "double_support_distribution": dist,
              "gravity_m_s2": f"{full.spec.gravity:g}",
              "recursion": "planar Newton-Euler vectorized over frames (checked against pinocchio.rnea)"}
    return FullSystemID(names=full.names, tau=tau, actuated=tuple(full.names[i] for i in full.actuated),
                        F_f_socket=F_s, F_f_world=F_w, residual=tau[:, full.indices(("base_x", "base_y",
                                                                                      "base_rz"))],
                        contact=solved, socket=SocketKinematics(pose, vel, acc),
                        joint_wrench=np.concatenate([f, mo[:, :, None]], axis=2), method=method)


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
        Frames in which the prosthesis foot is in flat contact; used when ``F_f_world`` is given without
        ``grf`` (the foot reaction F̄ is then solved). Default: no stance.

    Returns
    -------
    SubsystemID
        Cases (docs/THEORY.md §Subtree equivalence): grf only → ū and F_f; F_f in stance → ū and F̄; F_f in
        swing or F_f with grf → ū, and the base-row residual as a consistency check (never least-squared
        away).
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
    if F_f_world is not None:
        F_f_world = _as_frames(F_f_world, 3, "F_f")
    st = np.zeros(n, bool) if stance is None else np.broadcast_to(np.asarray(stance, bool), (n,)).copy()
    tree = sub.tree
    kin = forward_kinematics(tree, np.hstack([qb, q_s]), np.hstack([vb, v_s]), np.hstack([ab, a_s]))
    side = sub.spec.side
    jfoot = sub.index[f"ankle_{side}"]
    sole_frame = tree.frames[f"foot_{side}_sole"]
    res = np.full((n, 3), np.nan)
    if grf is not None:
        _check_load(grf, n, "prosthesis GRF")
        bw = _body_wrench(jfoot, grf, kin)
        tau, _, _ = rnea(tree, kin, [bw])
        foot = PlanarWrench(bw.force, bw.point, bw.moment)
        if F_f_world is None:
            F_out, mode = tau[:, :3], np.full(n, "grf", dtype=object)
        else:
            F_out, res, mode = F_f_world, tau[:, :3] - F_f_world, np.full(n, "F_f+grf", dtype=object)
    else:
        tau, _, _ = rnea(tree, kin)
        b = tau[:, :3] - F_f_world
        W = _solve_contacts(tree, kin, b, [sole_frame], st[:, None], np.ones((n, 1)))[:, 0]
        Wk = np.where(st[:, None], W, 0.0)
        sole = kin.point(*sole_frame)
        tau = tau - point_wrench_generalized(tree, kin, jfoot, Wk[:, :2], sole, Wk[:, 2])
        res[~st] = b[~st]
        F_out = F_f_world
        foot = _cop(W, sole, st)
        foot = PlanarWrench(np.where(st[:, None], foot.force, 0.0), foot.point,
                            np.where(st, foot.moment, 0.0))
        mode = np.where(st, "F_f stance", "F_f swing").astype(object)
    F_sock = np.column_stack([_rotate(qb[:, 2], F_out[:, :2], inverse=True), F_out[:, 2]])
    return SubsystemID(names=sub.names[3:], u_bar=tau[:, 3:], F_f_world=F_out, F_f_socket=F_sock,
                       foot=foot, residual=res, mode=np.asarray(mode).astype(str))


def equivalence(models: SystemModels, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                loads: Mapping[str, PlanarWrench] | None = None,
                contact: Mapping[str, np.ndarray] | None = None,
                share: Mapping[str, np.ndarray] | None = None,
                off_plates: str = "contact_constraints") -> tuple[FullSystemID, SubsystemID]:
    """Full-system ID, then the subsystem fed the full system's socket kinematics and ``F_f`` (the equivalence,
    paper Fig. 1, Theorem 2). The prosthesis foot counts as in stance where it carries a measured load or a
    contact constraint; there F̄ is solved from F_f, elsewhere the base rows give the consistency residual.
    Returns both results; ``max|full.torque(j) − sub.u_bar[:, j]|`` is ~1e-13 N·m
    (docs/FORMATS.md §Tolerances: ≤ 1e-9)."""
    full = full_system_id(models.full, q, v, a, loads=loads, contact=contact, share=share, off_plates=off_plates)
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
