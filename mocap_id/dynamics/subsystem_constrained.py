"""Forward dynamics of the equivalent prosthesis subsystem driven by the socket wrench (paper eqs. 18, 19).

``D̄ θ̄̈ + H̄ = B̄ ū + J̄ᵀ F̄ + J̄_fᵀ F_f`` with θ̄ = (θ̄_B, θ_s): a world-axis PX → PY → RZ base at the socket and
the prosthesis joints. The base is **free**: it moves as F_f, ū, gravity and (in prosthesis stance) the foot
reaction F̄ make it move; its acceleration is not an input. For that base, with ``F_f`` given in world axes
(Fx, Fy, and Mz about the socket origin), J̄_f = [I₃ 0] (eq. 18's R_Wf is already applied).

In prosthesis stance the flat prosthesis foot adds J̄ θ̄̈ + J̄̇ θ̄̇ = 0 (eq. 19; sole point x, y and foot angle,
world-aligned) and F̄ is eliminated exactly as in eq. 17, with F_f a known external wrench
(docs/THEORY.md §Subsystem law)::

    F̄  = (J̄ D̄⁻¹ J̄ᵀ)⁻¹ (J̄ D̄⁻¹ (H̄ − B̄ ū − J̄_fᵀ F_f) − J̄̇ θ̄̇)
    θ̄̈ = D̄⁻¹ (−H̄ + B̄ ū + J̄_fᵀ F_f + J̄ᵀ F̄)

so both are affine in (ū, F_f): θ̄̈ = a₀ + G_u ū + G_F F_f and F̄ = f₀ + F_u ū + F_F F_f.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mocap_id.dynamics.constrained import mass_matrix
from mocap_id.errors import ValidationError
from mocap_id.model.build import RigidModel

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class SubsystemTerms:
    """Subsystem dynamics at one state (5 coordinates for a knee–ankle prosthesis; SI units).

    Attributes
    ----------
    D : ndarray, shape (nv, nv)
        D̄, symmetrized.
    H : ndarray, shape (nv,)
        H̄ (Coriolis + gravity), N and N·m.
    B : ndarray, shape (nv, m_s)
    J : ndarray, shape (c, nv)
        J̄, prosthesis-foot constraint (c = 3 in stance, 0 in swing).
    Jdot_v : ndarray, shape (c,)
        J̄̇ θ̄̇, m/s² and rad/s².
    J_f : ndarray, shape (3, nv)
        J̄_f = [I₃ 0] for a world-axis F_f.
    a0, G_u, G_F : ndarray, shapes (nv,), (nv, m_s), (nv, 3)
        θ̄̈ = a0 + G_u ū + G_F F_f.
    f0, F_u, F_F : ndarray, shapes (c,), (c, m_s), (c, 3)
        F̄ = f0 + F_u ū + F_F F_f (foot reaction at the sole point, world axes: Fx, Fy N, Mz N·m).
    """

    D: np.ndarray
    H: np.ndarray
    B: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    J_f: np.ndarray
    a0: np.ndarray
    G_u: np.ndarray
    G_F: np.ndarray
    f0: np.ndarray
    F_u: np.ndarray
    F_F: np.ndarray

    def qdd(self, u_bar: np.ndarray, F_f: np.ndarray) -> np.ndarray:
        """θ̄̈ for torques ū (N·m) and world-axis socket wrench F_f."""
        return self.a0 + self.G_u @ u_bar + self.G_F @ F_f

    def foot_reaction(self, u_bar: np.ndarray, F_f: np.ndarray) -> np.ndarray:
        """F̄ (empty in swing)."""
        return self.f0 + self.F_u @ u_bar + self.F_F @ F_f


def subsystem_terms(sub: RigidModel, q_bar: np.ndarray, v_bar: np.ndarray, stance: bool) -> SubsystemTerms:
    """Eq. 18–19 terms of the subsystem ``sub`` at (θ̄, θ̄̇); ``stance`` adds the flat prosthesis foot.

    Parameters
    ----------
    sub : RigidModel
        The subsystem model (``SystemModels.sub``): nothing of the human.
    q_bar, v_bar : ndarray, shape (nv,)
        (θ̄_B, θ_s) and (θ̄̇_B, θ̇_s): socket world pose (m, m, rad) and velocity (m/s, m/s, rad/s, world-aligned),
        then the prosthesis joints (rad, rad/s).
    stance : bool
    """
    n = sub.nv
    q_bar, v_bar = np.asarray(q_bar, float), np.asarray(v_bar, float)
    if q_bar.shape != (n,) or v_bar.shape != (n,):
        raise ValidationError(f"subsystem state must have shape ({n},); got {q_bar.shape}, {v_bar.shape}")
    m = sub.model
    data = sub.data()
    D = mass_matrix(sub, data, q_bar)
    H = pin.nonLinearEffects(m, data, q_bar, v_bar).copy()
    J_f = np.zeros((3, n))
    J_f[np.arange(3), np.arange(3)] = 1.0
    B = sub.B
    if stance:
        pin.forwardKinematics(m, data, q_bar, v_bar, np.zeros(n))
        pin.computeJointJacobians(m, data, q_bar)
        fid = sub.frame_id[f"foot_{sub.spec.side}_sole"]
        J = pin.getFrameJacobian(m, data, fid, LWA)[[0, 1, 5], :]
        acc = pin.getFrameClassicalAcceleration(m, data, fid, LWA)  # with θ̄̈ = 0: J̄̇ θ̄̇
        Jdv = np.array([acc.linear[0], acc.linear[1], acc.angular[2]])
    else:
        J, Jdv = np.zeros((0, n)), np.zeros(0)
    # One KKT solve with the drift, ū and F_f columns: [D̄ −J̄ᵀ; J̄ 0] [θ̄̈; F̄] = [B̄ū + J̄_fᵀF_f − H̄; −J̄̇θ̄̇].
    # Algebraically the Schur-complement formulas of the module docstring; solved as one KKT system because, on
    # the full system, that route kept ~100× less rounding than the Schur one (mocap_id.control.affine.
    # affine_dynamics: D and J D⁻¹ Jᵀ are each conditioned ~1e4 there).
    c, ms = J.shape[0], B.shape[1]
    K = np.block([[D, -J.T], [J, np.zeros((c, c))]])
    rhs = np.zeros((n + c, 1 + ms + 3))
    rhs[:n, 0], rhs[n:, 0] = -H, -Jdv
    rhs[:n, 1:1 + ms] = B
    rhs[:n, 1 + ms:] = J_f.T
    sol = np.linalg.solve(K, rhs)
    a0, G_u, G_F = sol[:n, 0], sol[:n, 1:1 + ms], sol[:n, 1 + ms:]
    f0, F_u, F_F = sol[n:, 0], sol[n:, 1:1 + ms], sol[n:, 1 + ms:]
    return SubsystemTerms(D=D, H=H, B=B, J=J, Jdot_v=Jdv, J_f=J_f, a0=a0, G_u=G_u, G_F=G_F, f0=f0, F_u=F_u,
                          F_F=F_F)


def subsystem_kkt_forward_dynamics(terms: SubsystemTerms, u_bar: np.ndarray,
                                   F_f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Independent solve of eqs. 18–19: ``[D̄ −J̄ᵀ; J̄ 0] [θ̄̈; F̄] = [B̄ ū + J̄_fᵀ F_f − H̄; −J̄̇ θ̄̇]``.
    Returns (θ̄̈, F̄)."""
    D, J = terms.D, terms.J
    n, c = D.shape[0], J.shape[0]
    K = np.block([[D, -J.T], [J, np.zeros((c, c))]])
    rhs = np.concatenate([terms.B @ u_bar + terms.J_f.T @ F_f - terms.H, -terms.Jdot_v])
    sol = np.linalg.solve(K, rhs)
    return sol[:n], sol[n:]
