"""Constrained dynamics with inputs (paper eqs. 11, 12, 17; docs/THEORY.md §Constrained dynamics).

``D θ̈ + H = B u + Jᵀ F`` with ``J θ̈ + J̇ θ̇ = 0`` gives ``F = (J D⁻¹ Jᵀ)⁻¹ (J D⁻¹ (H − B u) − J̇ θ̇) = λ_f + λ_g u``
(eq. 17). ``J`` stacks the flat stance-foot constraint (sole point x, y and foot angle: 3 rows) and the socket
fixed joint (θ_f = 0: 3 identity rows); the socket rows of ``F`` are ``F_f``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mocap_id.model.build import RigidModel

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class ConstrainedTerms:
    """Dynamics terms at one state (SI units; shapes for the 12-coordinate model with 6 constraints).

    D (12, 12) mass matrix (symmetrized), H (12,) Coriolis + gravity, B (12, 6), J (6, 12) constraint Jacobian
    (stance foot then socket), Jdot_v (6,) the drift J̇ θ̇, lambda_f (6,) and lambda_g (6, 6) of eq. 17.
    """

    D: np.ndarray
    H: np.ndarray
    B: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    lambda_f: np.ndarray
    lambda_g: np.ndarray

    def qdd(self, u: np.ndarray) -> np.ndarray:
        """θ̈ = D⁻¹(−H + Jᵀ λ_f) + D⁻¹(B + Jᵀ λ_g) u (eq. 17 substituted in eq. 11)."""
        return np.linalg.solve(self.D, -self.H + self.J.T @ self.lambda_f + (self.B + self.J.T @ self.lambda_g) @ u)


def mass_matrix(rm: RigidModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Symmetrized joint-space inertia matrix D(θ) (crba may fill only the upper triangle:
    docs/THEORY.md §Pitfalls 1)."""
    M = pin.crba(rm.model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def constraint_jacobian(rm: RigidModel, data: pin.Data, q: np.ndarray, v: np.ndarray,
                        stance_side: str) -> tuple[np.ndarray, np.ndarray]:
    """J (6, nv) and J̇θ̇ (6,): flat stance foot (sole point vx, vy, ω) and socket (θ̇_f rows)."""
    m = rm.model
    pin.forwardKinematics(m, data, q, v, np.zeros(rm.nv))
    pin.computeJointJacobians(m, data, q)
    fid = rm.frame_id[f"foot_{stance_side}_sole"]
    Jfoot = pin.getFrameJacobian(m, data, fid, LWA)[[0, 1, 5], :]
    acc = pin.getFrameClassicalAcceleration(m, data, fid, LWA)  # with θ̈ = 0 this is J̇θ̇
    drift_foot = np.array([acc.linear[0], acc.linear[1], acc.angular[2]])
    Jsock = np.zeros((3, rm.nv))
    Jsock[np.arange(3), rm.group("f")] = 1.0
    return np.vstack([Jfoot, Jsock]), np.concatenate([drift_foot, np.zeros(3)])


def constrained_terms(rm: RigidModel, q: np.ndarray, v: np.ndarray, stance_side: str) -> ConstrainedTerms:
    """Eq. 17 terms for the domain whose stance foot is ``stance_side`` ("l" or "r")."""
    data = rm.data()
    D = mass_matrix(rm, data, q)
    H = pin.nonLinearEffects(rm.model, data, q, v).copy()
    J, Jdv = constraint_jacobian(rm, data, q, v, stance_side)
    DiJt = np.linalg.solve(D, J.T)
    S = J @ DiJt  # J D⁻¹ Jᵀ
    lam_f = np.linalg.solve(S, DiJt.T @ H - Jdv)
    lam_g = -np.linalg.solve(S, DiJt.T @ rm.B)
    return ConstrainedTerms(D=D, H=H, B=rm.B, J=J, Jdot_v=Jdv, lambda_f=lam_f, lambda_g=lam_g)


def kkt_forward_dynamics(terms: ConstrainedTerms, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Independent solve of the constrained forward dynamics: the KKT system
    ``[D −Jᵀ; J 0] [θ̈; F] = [B u − H; −J̇θ̇]``. Returns (θ̈, F)."""
    D, J = terms.D, terms.J
    n, c = D.shape[0], J.shape[0]
    K = np.block([[D, -J.T], [J, np.zeros((c, c))]])
    rhs = np.concatenate([terms.B @ u - terms.H, -terms.Jdot_v])
    sol = np.linalg.solve(K, rhs)
    return sol[:n], sol[n:]
