"""A compliant socket in the simulation plant: a 3-DOF spring–damper between the residual limb and the socket
(docs/THEORY.md §Compliant socket).

The rigid plant holds the socket coordinates θ_f = (socket_x, socket_y, socket_rz) at zero by three holonomic
constraints (paper eq. 12, h_s); F_f is then a constraint wrench, an algebraic function of the input u, and a
load cell sampled by a digital controller breaks an algebraic loop (:mod:`~mocap_id.simulate.sensors`). Here the
three constraints are replaced by a linear spring–damper on the same coordinates,

    Q_f = −K θ_f − C θ̇_f        (generalized forces on socket_x, socket_y in N, socket_rz in N·m),

so ``D θ̈ + H = B u + J_gᵀ λ + S_fᵀ Q_f`` with only the stance-foot constraint J_g left. F_f = Q_f is the wrench
by the residual limb on the prosthesis in the socket axes — the same quantity the rigid model's socket rows
carry — and it is now a **function of the state**, what a load cell between limb and socket measures.
socket_x is along the thigh frame's x axis (anterior–posterior when the thigh is upright), socket_y along its
long axis (axial, "pistoning"), socket_rz the sagittal rotation.

**Parameters.** A single measured stiffness of the transfemoral limb–socket coupling in the sagittal plane is
not available; published estimates vary widely between people, sockets, liners and activities (a pneumatic
suspension displaced 6 mm under 90 N, ≈ 15 kN/m axially, an air pneumatic suspension for total-contact sockets, Sensors 14(9), 2014, PMC4208197; rotational limb–socket stiffness estimated
from motion capture differed significantly between individuals, activities and speeds, J. Appl. Biomech.
37(1):21, 2021; reduced dynamic interface models, Curr. Dir. Biomed. Eng. 3(1), 2017,
doi:10.1515/cdbme-2017-0004). We therefore take a range and report both ends: translational 20–200 kN/m,
rotational 100–2,000 N·m/rad (:data:`SOFT`, :data:`STIFF`). Damping follows from a damping ratio ζ of the
prosthesis' own mode on the spring (c = 2ζ√(k m) with m the prosthesis mass or its moment of inertia about the
socket origin); ζ = 0.3 is an assumption (no measured interface damping was found), a parameter of
:func:`compliance`.

**Impacts.** A spring carries no impulse: the plastic impact of a landing foot acts through the foot constraint
alone (:func:`compliant_impact`), and θ_f, θ̇_f's springs then return the two sides to each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg.lapack as _lapack

from mocap_id.dynamics.constrained import ConstrainedTerms, mass_matrix
from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import (
    BAUMGARTE_DEFAULT,
    LWA,
    Anchor,
    Domain,
    DomainFlow,
    FlowContext,
    anchor_at,
    consistent_state,
    domain_jacobian,
)
from mocap_id.simulate.impact import ImpactResult, level_anchor

#: Damping ratio of the prosthesis' mode on the socket spring (an assumption, see the module text).
DAMPING_RATIO_DEFAULT = 0.3


@dataclass(frozen=True)
class SocketCompliance:
    """Linear spring–damper on the socket coordinates (x, y, rotation).

    Attributes
    ----------
    stiffness : ndarray, shape (3,)
        k_x, k_y (N/m), k_rz (N·m/rad).
    damping : ndarray, shape (3,)
        c_x, c_y (N·s/m), c_rz (N·m·s/rad).
    label : str
    """

    stiffness: np.ndarray
    damping: np.ndarray
    label: str = "custom"

    def __post_init__(self) -> None:
        for k in ("stiffness", "damping"):
            a = np.array(getattr(self, k), dtype=float).reshape(-1)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a < 0.0) or (k == "stiffness" and
                                                                                   np.any(a <= 0.0)):
                raise ValueError(f"socket {k} must be 3 finite values (x, y, rotation), stiffness > 0 and "
                                 f"damping >= 0; got {getattr(self, k)!r}")
            a.setflags(write=False)
            object.__setattr__(self, k, a)

    def force(self, theta_f: np.ndarray, theta_f_dot: np.ndarray) -> np.ndarray:
        """Q_f = −K θ_f − C θ̇_f (3,): the wrench by the limb on the prosthesis, socket axes (N, N, N·m)."""
        return -self.stiffness * np.asarray(theta_f, float) - self.damping * np.asarray(theta_f_dot, float)

    def static_deflection(self, F_f: np.ndarray) -> np.ndarray:
        """θ_f at which the spring alone carries F_f (θ̇_f = 0): −K⁻¹ F_f (m, m, rad)."""
        return -np.asarray(F_f, float) / self.stiffness

    def to_dict(self) -> dict:
        """Plain values for a summary (N/m, N·m/rad, N·s/m, N·m·s/rad)."""
        return {"label": self.label, "k_x_N_m": float(self.stiffness[0]), "k_y_N_m": float(self.stiffness[1]),
                "k_rz_Nm_rad": float(self.stiffness[2]), "c_x_Ns_m": float(self.damping[0]),
                "c_y_Ns_m": float(self.damping[1]), "c_rz_Nms_rad": float(self.damping[2])}


def prosthesis_inertia(models: SystemModels) -> tuple[float, float]:
    """(mass in kg, moment of inertia about the socket origin in kg·m² at straight joints) of the prosthesis, from
    the subsystem model."""
    sub = models.sub
    D = mass_matrix(sub, sub.data(), pin.neutral(sub.model))
    return float(D[0, 0]), float(D[2, 2])


def compliance(models: SystemModels, translational_N_m: float, rotational_Nm_rad: float, *,
               damping_ratio: float = DAMPING_RATIO_DEFAULT, label: str = "custom") -> SocketCompliance:
    """A socket with stiffness k (both translations alike) and k_rz, damping c = 2ζ√(k m) from the prosthesis
    mass m and moment of inertia about the socket (:func:`prosthesis_inertia`)."""
    if not (damping_ratio >= 0.0 and math.isfinite(damping_ratio)):
        raise ValueError(f"damping_ratio must be >= 0, got {damping_ratio}")
    m, inertia = prosthesis_inertia(models)
    k = np.array([translational_N_m, translational_N_m, rotational_Nm_rad], float)
    c = 2.0 * damping_ratio * np.sqrt(k * np.array([m, m, inertia]))
    return SocketCompliance(stiffness=k, damping=c, label=label)


#: The two ends of the stiffness range (translational N/m, rotational N·m/rad; module text).
STIFFNESS_RANGE = {"soft": (20e3, 100.0), "stiff": (200e3, 2000.0)}


def range_ends(models: SystemModels, damping_ratio: float = DAMPING_RATIO_DEFAULT) -> dict[str, SocketCompliance]:
    """The soft and stiff ends of :data:`STIFFNESS_RANGE` for these models."""
    return {k: compliance(models, *v, damping_ratio=damping_ratio, label=k) for k, v in STIFFNESS_RANGE.items()}


class CompliantFlow:
    """Continuous dynamics of one walking domain with the compliant socket: the interface of
    :class:`~mocap_id.simulate.domains.DomainFlow` (``context``, ``xdot``, ``input``, ``rhs``,
    ``n_evaluations``), with the stance-foot constraint (and its Baumgarte term) only and the socket spring–damper
    as a generalized force.

    The :class:`~mocap_id.simulate.domains.FlowContext` keeps the rigid layout so recorders and contact checks
    read it unchanged: ``F(u)`` is (stance foot λ (3), socket F_f = Q_f (3)) with F_f independent of u;
    ``h`` and ``Jv`` carry zeros in the socket rows (the deflection is not a constraint drift: it is in q);
    ``kkt_free`` is None (the rigid controllers' shortcut does not apply).
    """

    def __init__(self, models: SystemModels, d: Domain, anchor: Anchor | None, socket: SocketCompliance, *,
                 baumgarte: float = BAUMGARTE_DEFAULT, t_start: float = 0.0):
        if not d.has_contact or anchor is None:
            raise ValueError("the compliant socket flow covers the walking domains pt and pw (with an anchor)")
        rm = models.full
        self.models, self.domain, self.anchor, self.socket = models, d, anchor, socket
        self.omega = float(baumgarte)
        self.t_start = float(t_start)
        self._rm, self._model, self._data = rm, rm.model, rm.data()
        self._n = n = rm.nv
        m = rm.B.shape[1]
        self._sock = rm.group("f")
        self._fid = rm.frame_id[f"foot_{d.stance_side}_sole"]
        self._a = (float(anchor.x), float(anchor.y), float(anchor.angle))
        self._bx = rm.index["base_x"]
        self._anchor_local = Anchor(0.0, anchor.y, anchor.angle)
        self._K = np.zeros((n + 3, n + 3))
        self._R = np.zeros((n + 3, 2 + m))
        self._R[:n, 2:] = rm.B
        self._il = np.tril_indices(n, -1)
        self._rows_foot = np.array([0, 1, 5])
        self.n_evaluations = 0

    def context(self, t: float, q: np.ndarray, v: np.ndarray) -> FlowContext:
        """Dynamics at (q, v) before u: one KKT factorization (foot rows only) with the columns (Baumgarte drift,
        plain drift, inputs); the spring–damper force enters the drift columns."""
        model, data, n = self._model, self._data, self._n
        q = np.array(q, dtype=float)
        q[self._bx] -= self._a[0]
        v = np.asarray(v, float)
        pin.computeAllTerms(model, data, q, v)
        D = data.M.copy()
        D[self._il] = D.T[self._il]
        H = data.nle.copy()
        fid = self._fid
        Jf = pin.getFrameJacobian(model, data, fid, LWA)[self._rows_foot]
        acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
        Mf = data.oMf[fid]
        p, Rf = Mf.translation, Mf.rotation
        hg = np.array([p[0], p[1] - self._a[1],
                       (math.atan2(Rf[1, 0], Rf[0, 0]) - self._a[2] + math.pi) % (2 * math.pi) - math.pi])
        Jdv = np.array([acc.linear[0], acc.linear[1], acc.angular[2]])
        Jv = Jf @ v
        w = self.omega
        bias = Jdv + (2.0 * w) * Jv + (w * w) * hg if w > 0.0 else Jdv
        Qf = self.socket.force(q[self._sock], v[self._sock])
        rhs0 = -H
        rhs0[self._sock] += Qf
        K, R = self._K, self._R
        K[:n, :n] = D
        K[:n, n:] = -Jf.T
        K[n:, :n] = Jf
        R[:n, 0] = rhs0
        R[:n, 1] = rhs0
        R[n:, 0] = -bias
        R[n:, 1] = -Jdv
        _, _, sol, info = _lapack.dgesv(K, R)
        if info != 0:
            raise np.linalg.LinAlgError(f"singular KKT matrix in domain {self.domain.name!r} (info={info})")
        m = R.shape[1] - 2
        lam_f = np.concatenate([sol[n:, 0], Qf])
        lam_g = np.vstack([sol[n:, 2:], np.zeros((3, m))])
        J6 = np.zeros((6, n))
        J6[:3] = Jf
        terms = ConstrainedTerms(D=D, H=H, B=self._rm.B, J=J6, Jdot_v=np.concatenate([bias, np.zeros(3)]),
                                 lambda_f=lam_f, lambda_g=lam_g)
        self.n_evaluations += 1
        zeros3 = np.zeros(3)
        return FlowContext(t=float(t), t_start=self.t_start, q=q, v=v, domain=self.domain, anchor=self._anchor_local,
                           terms=terms, qdd_0=sol[:n, 0], qdd_u=sol[:n, 2:], h=np.concatenate([hg, zeros3]),
                           Jv=np.concatenate([Jv, zeros3]), qdd_free=sol[:n, 1],
                           F_free=np.concatenate([sol[n:, 1], Qf]), kkt_free=None)

    # the closed loop on top of the context is the rigid flow's (same FlowContext fields, same affine input)
    xdot = DomainFlow.xdot
    input = DomainFlow.input
    rhs = DomainFlow.rhs


def compliant_impact(models: SystemModels, post: Domain, q: np.ndarray, v_minus: np.ndarray) -> ImpactResult:
    """Plastic impact of the landing foot with the compliant socket: ``[D −Jᵀ; J 0][q̇⁺; Λ] = [D q̇⁻; 0]`` with J
    the new stance foot's rows only (a spring carries no impulse); the impulse's socket rows are 0."""
    if not post.has_contact:
        raise ValueError("an impact needs a post-impact walking domain (pt or pw)")
    rm = models.full
    q, vm = np.asarray(q, float), np.asarray(v_minus, float)
    D = mass_matrix(rm, rm.data(), q)
    J, _ = domain_jacobian(models, post, q, vm)
    J = J[:3]
    n = D.shape[0]
    K = np.block([[D, -J.T], [J, np.zeros((3, 3))]])
    sol = np.linalg.solve(K, np.concatenate([D @ vm, np.zeros(3)]))
    vp = sol[:n]
    return ImpactResult(q=q.copy(), v_minus=vm.copy(), v_plus=vp, impulse=np.concatenate([sol[n:], np.zeros(3)]),
                        kinetic_energy_minus=float(0.5 * vm @ D @ vm), kinetic_energy_plus=float(0.5 * vp @ D @ vp),
                        domain=post, anchor=level_anchor(anchor_at(models, post, q)))


def preloaded_state(models: SystemModels, d: Domain, anchor: Anchor, q: np.ndarray, v: np.ndarray,
                    theta_f: np.ndarray, *, tol: float = 1e-13, max_iter: int = 30) -> np.ndarray:
    """A state of the compliant plant near (q, v) with the socket deflected to ``theta_f`` (θ̇_f = 0) and the
    stance foot back at its anchor: the base coordinates by Newton's method on the foot residual, then the base
    velocities so that the foot does not move (J_g q̇ = 0); the joint coordinates and velocities are kept.

    Returns
    -------
    ndarray, shape (24,)
    """
    return consistent_state(models, d, anchor, q, v, tol=tol, max_iter=max_iter, theta_f=np.asarray(theta_f, float))
