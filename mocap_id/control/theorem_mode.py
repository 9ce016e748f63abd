"""Theorem mode: the prosthesis driven by the subsystem law ū_s(𝒳), the human by the full-system law, with the
F_f–u (and τ̈–u) algebraic loop closed exactly (docs/THEORY.md §Algebraic loop).

The physics is driven by u = (u_r, ū_s); the load cell's F_f (eq. 17, socket rows) and, in pw with the phase
from the state, τ̈ depend on that same u. The human rows of u(x, 𝒯) (eq. 23), the subsystem law (eq. 10 / 24,
affine in F_f and τ̈: :class:`~mocap_id.control.subsystem.SubsystemLaw`) and eq. 17 are all affine, so
(u_r, ū_s, F_f, τ̈) solve one small linear system (:func:`theorem_mode_inputs`). Its u equals the full-system
law to rounding (Theorems 1–2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.control.affine import (
    _domain,
    _input_split,
    _socket_rotation,
    _state,
    affine_dynamics,
    scaled_solve,
)
from mocap_id.control.full_system import full_system_law
from mocap_id.control.gait import Gait
from mocap_id.control.outputs import PhaseSignal, output_map, phase_from_state
from mocap_id.control.states import stance_side
from mocap_id.control.subsystem import subsystem_inputs_from_full, subsystem_law
from mocap_id.dynamics.constrained import constrained_terms
from mocap_id.model.build import SystemModels


@dataclass(frozen=True)
class TheoremModeInputs:
    """Solution of the stacked loop (u_r, ū_s, F_f, τ̈) at one state (docs/THEORY.md §Algebraic loop).

    Attributes
    ----------
    u_r : ndarray, shape (m_r,)
        Human torques from the full-system law with the (measured) phase, N·m.
    u_s_bar : ndarray, shape (m_s,)
        Prosthesis torques from the subsystem law ū_s(𝒳), N·m.
    F_f : ndarray, shape (3,)
        Socket wrench (world axes) the full dynamics produce under u = (u_r, ū_s) — what an ideal load cell
        reads.
    tau_ddot : float
        τ̈ of the loop (pw with the phase from the state), the given one (measured 𝒯), or NaN (pt).
    u : ndarray, shape (m,)
        (u_r, ū_s) in B column order (``names``).
    u_full : ndarray, shape (m,)
        The full-system law u(x) (or u(x, 𝒯)) at the same state, for comparison.
    max_abs_diff_Nm : float
        max |u − u_full|.
    cond : float
        2-norm condition of the (row-equilibrated) stacked system.
    names : tuple of str
    """

    u_r: np.ndarray
    u_s_bar: np.ndarray
    F_f: np.ndarray
    tau_ddot: float
    u: np.ndarray
    u_full: np.ndarray
    max_abs_diff_Nm: float
    cond: float
    names: tuple[str, ...]


def theorem_mode_inputs(models: SystemModels, q: np.ndarray, v: np.ndarray, domain: str, gait: Gait,
                        T: PhaseSignal | None = None) -> TheoremModeInputs:
    """Solve the algebraic loop between the full dynamics, the human law and the subsystem law.

    The physics is driven by u = (u_r, ū_s); the load cell's F_f = R(λ_f^f + λ_g^f u) and, in pw with the phase
    from the state, τ̈ = ∂τ/∂θ (a₀ + G u) depend on that same u. All relations are affine, so the unknowns
    (u_r, ū_s, F_f, τ̈) solve one small linear system (10×10 in pw, 9×9 otherwise)::

        u_r − u_τ,r τ̈            = u_r⁰           human rows of u(x, 𝒯) = u⁰ + u_τ τ̈ (eq. 23)
        ū_s − K_F F_f − k_τ τ̈    = c              subsystem law (eq. 10 / 24), from models.sub only
        F_f − R λ_g^f u          = R λ_f^f        eq. 17, socket rows, rotated to world axes
        τ̈ − ∂τ/∂θ G u           = ∂τ/∂θ a₀       pw, phase from the state only

    Parameters
    ----------
    models : SystemModels
    q, v : ndarray, shape (12,)
    domain : {"pt", "pw"}
    gait : Gait
    T : PhaseSignal, optional
        None: τ from the state (pt: the subsystem computes τ_pt from its own joints; pw: τ, τ̇ from the human
        stance leg and τ̈ solved in the loop). Given: a measured 𝒯 used by both laws.

    Returns
    -------
    TheoremModeInputs
        ``u`` equals the full-system law to rounding (Theorems 1–2; docs/FORMATS.md §Tolerances row 3).
    """
    full, sub = models.full, models.sub
    q, v = _state(full, q, v)
    _domain(domain)
    om = output_map(full, domain)
    g = gait.domain(domain)
    terms = constrained_terms(full, q, v, stance_side(full, domain))
    law_ref = full_system_law(full, q, v, domain, gait, phase=T, terms=terms)
    loop_tau = domain == "pw" and T is None
    if loop_tau:
        tau, td, _ = phase_from_state(om, g, full, q, v)
        T_law = PhaseSignal(float(tau), float(td), 0.0)
        law_h = full_system_law(full, q, v, domain, gait, phase=T_law, terms=terms)
    else:
        T_law, law_h = T, law_ref
    T_sub = T_law if (domain == "pw" or T is not None) else None
    X0 = subsystem_inputs_from_full(full, q, v, np.zeros(3))
    sl = subsystem_law(sub, om, gait, X0, phase=T_sub)
    pos_r, pos_s = _input_split(full)
    mr, ms = pos_r.size, pos_s.size
    m = mr + ms
    R = _socket_rotation(X0.socket_pose[2])
    a0, G, F0, F_G = affine_dynamics(terms)
    lam_f, lam_g = R @ F0[3:], R @ F_G[3:]
    n = m + 3 + (1 if loop_tau else 0)
    M = np.zeros((n, n))
    r = np.zeros(n)
    ir, is_, iF, it = np.arange(mr), mr + np.arange(ms), m + np.arange(3), m + 3
    P = np.zeros((m, m))  # u (B order) = P @ [u_r; ū_s]
    P[pos_r, np.arange(mr)] = 1.0
    P[pos_s, mr + np.arange(ms)] = 1.0
    tdd_known = 0.0 if T_law is None else T_law.tau_ddot
    # human law
    M[np.ix_(ir, ir)] = np.eye(mr)
    r[ir] = law_h.u_r  # at τ̈ = 0 when τ̈ is a loop unknown, else at the measured τ̈
    # subsystem law
    M[np.ix_(is_, is_)] = np.eye(ms)
    M[np.ix_(is_, iF)] = -sl.K_F
    r[is_] = sl.c
    # load cell
    M[np.ix_(iF, iF)] = np.eye(3)
    M[np.ix_(iF, np.arange(m))] = -lam_g @ P
    r[iF] = lam_f
    if loop_tau:
        M[ir, it] = -law_h.u_tau[pos_r]
        M[is_, it] = -sl.k_tau
        dtau = om.hip_row(full) / g.phase_span
        M[it, it] = 1.0
        M[it, :m] = -(dtau @ G) @ P
        r[it] = dtau @ a0
    else:
        r[is_] += sl.k_tau * tdd_known
    z, _, cond = scaled_solve(M, r)
    u = P @ z[:m]
    tdd = float(z[it]) if loop_tau else (float("nan") if T_law is None else T_law.tau_ddot)
    return TheoremModeInputs(u_r=z[ir], u_s_bar=z[is_], F_f=z[iF], tau_ddot=tdd, u=u, u_full=law_ref.u,
                             max_abs_diff_Nm=float(np.abs(u - law_ref.u).max()), cond=cond, names=law_ref.names)
