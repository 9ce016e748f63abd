"""The full-system feedback-linearizing law u(x) / u(x, 𝒯) (paper eqs. 2 and 23; docs/NOTATION.md sign).

With the constraint wrenches substituted (eq. 17), θ̈ = a₀ + G u (:func:`~mocap_id.control.affine.affine_dynamics`).
Stacking [ẏ1; ÿ2] = K θ̈ + b (:func:`mocap_id.control.outputs.output_dynamics`) gives [ẏ1; ÿ2] = L_f*y + A u
with A = K G, and ::

    u = −A⁻¹ (L_f*y − [ẏ1ᵈ; ÿ2ᵈ] − μ),   μ = −[ε y1; 2ε ẏ2 + ε² y2]

which makes ẏ1 = −ε y1 and ÿ2 = −2ε ẏ2 − ε² y2. The phase enters in one of two ways:

* **from the state** (the paper's pt, and "phase=None" anywhere): τ̈ = ∂τ/∂θ θ̈ depends on u through θ̈, so
  ÿ2ᵈ = ∂²y2ᵈ/∂τ² τ̇² + ∂y2ᵈ/∂τ ∂τ/∂θ θ̈ is folded into the rows of K (K_i = ∂y2ᵃ_i/∂θ − ∂y2ᵈ_i/∂τ ∂τ/∂θ) and
  hence into A; only the τ̇² term stays in the drift.
* **measured** 𝒯 = (τ, τ̇, τ̈) (the paper's pw, eq. 23): ÿ2ᵈ is a known term and A holds the actual outputs'
  Jacobians only.

Both give the same u when the measured τ̈ is the one the resulting motion produces. A is badly scaled (a velocity
output next to angle outputs); the solve equilibrates its rows (:mod:`mocap_id.control.affine`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.control.affine import _input_split, _socket_rotation, _state, affine_dynamics, scaled_solve
from mocap_id.control.gait import Gait
from mocap_id.control.outputs import OutputDynamics, PhaseSignal, output_dynamics, output_map
from mocap_id.control.states import stance_side
from mocap_id.dynamics.constrained import ConstrainedTerms, constrained_terms
from mocap_id.dynamics.inverse import socket_angle_row
from mocap_id.model.build import RigidModel


@dataclass(frozen=True)
class FullSystemLaw:
    """The full-system law at one state (eqs. 2, 23).

    Attributes
    ----------
    u : ndarray, shape (m,)
        Joint torques, N·m, columns of B (``names``).
    names : tuple of str
        Actuated coordinate names.
    u_r, u_s : ndarray
        Human and prosthesis parts of u (order of ``names``).
    A : ndarray, shape (6, m)
        Decoupling matrix L_g L_f y (rows :data:`OUTPUT_NAMES`; m/s² and rad/s² per N·m).
    L_f : ndarray, shape (6,)
        K a₀: the drift part of [ẏ1; ÿ2] through θ̈.
    desired : ndarray, shape (6,)
        [ẏ1ᵈ; ÿ2ᵈ] not through u (−b): 0 for y1; ∂²y2ᵈ/∂τ² τ̇² (+ ∂y2ᵈ/∂τ τ̈ when 𝒯 is measured).
    mu : ndarray, shape (6,)
    u_tau : ndarray, shape (m,)
        ∂u/∂τ̈ for a measured 𝒯 (zero when the phase comes from the state).
    cond_A, cond_A_scaled : float
        2-norm condition of A before / after row equilibration.
    qdd : ndarray, shape (nv,)
        θ̈ produced by u (eq. 17 substituted in eq. 11).
    F : ndarray, shape (6,)
        λ_f + λ_g u: stance foot (Fx, Fy world, Mz, at the sole point) then socket (socket-joint axes).
    F_f_world : ndarray, shape (3,)
        Socket wrench by the residual limb on the prosthesis in world axes (N, N, N·m about the socket origin).
    outputs : OutputDynamics
    terms : ConstrainedTerms
    """

    u: np.ndarray
    names: tuple[str, ...]
    u_r: np.ndarray
    u_s: np.ndarray
    A: np.ndarray
    L_f: np.ndarray
    desired: np.ndarray
    mu: np.ndarray
    u_tau: np.ndarray
    cond_A: float
    cond_A_scaled: float
    qdd: np.ndarray
    F: np.ndarray
    F_f_world: np.ndarray
    outputs: OutputDynamics
    terms: ConstrainedTerms


def full_system_law(full: RigidModel, q: np.ndarray, v: np.ndarray, domain: str, gait: Gait,
                    phase: PhaseSignal | None = None, terms: ConstrainedTerms | None = None) -> FullSystemLaw:
    """u(x) (phase from the state) or u(x, 𝒯) (``phase`` measured), eqs. 2 / 23.

    Parameters
    ----------
    full : RigidModel
        Full-system model (12 coordinates).
    q, v : ndarray, shape (12,)
        θ (rad, m) and θ̇; socket coordinates should be 0 (the constraints are imposed on θ̈ only).
    domain : {"pt", "pw"}
    gait : Gait
    phase : PhaseSignal, optional
        Measured 𝒯; None computes τ from the stance leg of ``q`` and folds τ̈ into A.
    terms : ConstrainedTerms, optional
        Precomputed :func:`constrained_terms` at (q, v) for this domain's stance side.
    """
    q, v = _state(full, q, v)
    om = output_map(full, domain)
    g = gait.domain(domain)
    t = terms if terms is not None else constrained_terms(full, q, v, stance_side(full, domain))
    od = output_dynamics(om, g, full, q, v, gait.eps, phase)
    a0, G, F0, F_G = affine_dynamics(t)
    A = od.K @ G
    L_f = od.K @ a0
    sol, c, cs = scaled_solve(A, np.column_stack([-(L_f + od.b - od.mu), -od.b_tau]))
    u, u_tau = sol[:, 0], sol[:, 1]
    F = F0 + F_G @ u
    th0, row = socket_angle_row(full)  # the socket orientation of socket_kinematics, without the tree pass
    pos_r, pos_s = _input_split(full)
    return FullSystemLaw(u=u, names=tuple(full.names[i] for i in full.actuated), u_r=u[pos_r], u_s=u[pos_s], A=A,
                         L_f=L_f, desired=-od.b, mu=od.mu, u_tau=u_tau, cond_A=c, cond_A_scaled=cs,
                         qdd=a0 + G @ u, F=F, F_f_world=_socket_rotation(th0 + q @ row) @ F[3:], outputs=od,
                         terms=t)
