"""The separable-form law u_ssc(x) (paper eq. 6) from the separable form of the full dynamics (eqs. 13, 16).

The prosthesis states' dynamics read off the full model: θ̈_s = f̂ˢ + ĝˢ u_s with f̂ˢ the θ_s rows of
D⁻¹(−H + JᵀF) at the constraint wrench the closed loop produces (eq. 17 at u(x)) and ĝˢ the θ_s × u_s block of
the *unconstrained* D⁻¹B, relying on ĝ₃ʳ = 0 (paper Sec. III-A). Feedback-linearizing the separable outputs
on these dynamics gives u_ssc(x); Theorem 1 says it equals u_s(x), the prosthesis rows of the full-system law
(:mod:`mocap_id.control.full_system`); the check is :func:`mocap_id.control.theorems.theorem_report`.

Its own law, not a variant of the full-system one: it solves for u_s alone, on a different plant (the θ_s rows
at a given F, the unconstrained input block) and with the separable outputs only.
"""

from __future__ import annotations

import numpy as np

from mocap_id.control.affine import _input_split, _state, scaled_solve
from mocap_id.control.gait import Gait
from mocap_id.control.outputs import PhaseSignal, output_dynamics, output_map
from mocap_id.control.states import stance_side
from mocap_id.dynamics.constrained import constrained_terms
from mocap_id.errors import ValidationError
from mocap_id.model.build import RigidModel


def separable_form_law(full: RigidModel, q: np.ndarray, v: np.ndarray, domain: str, gait: Gait, F: np.ndarray,
                       phase: PhaseSignal | None = None) -> np.ndarray:
    """u_ssc(x) (eq. 6) from the separable form of the full dynamics (eqs. 13, 16), for Theorem 1.

    x_s dynamics: θ̈_s = f̂ˢ + ĝˢ u_s with f̂ˢ the θ_s rows of D⁻¹(−H + JᵀF) at the constraint wrench ``F`` (the
    one the closed loop produces, eq. 17 at u(x)) and ĝˢ the θ_s × u_s block of the unconstrained D⁻¹B. Equal
    to u_s(x) because ĝ₃ʳ = 0 (paper Sec. III-A) and the separable outputs read θ_s only.

    Returns
    -------
    ndarray, shape (m_s,)
        N·m. Raises ValidationError if the separable outputs depend on θ_r (pw with the phase from the state:
        τ_pw reads the human stance leg — measure 𝒯 instead, as the paper does).
    """
    q, v = _state(full, q, v)
    om = output_map(full, domain)
    g = gait.domain(domain)
    od = output_dynamics(om, g, full, q, v, gait.eps, phase, rows=om.separable_names)
    s_idx = full.group("s")
    others = np.setdiff1d(np.arange(full.nv), s_idx)
    if np.any(od.K[:, others] != 0.0):
        raise ValidationError(f"{domain}: with the phase from the state the outputs {om.separable_names} depend on "
                              "coordinates outside θ_s; pass the measured phase 𝒯")
    t = constrained_terms(full, q, v, stance_side(full, domain))
    F = np.asarray(F, float)
    if F.shape != (t.J.shape[0],):
        raise ValidationError(f"F must have shape ({t.J.shape[0]},), got {F.shape}")
    f_hat = np.linalg.solve(t.D, -t.H + t.J.T @ F)[s_idx]
    _, pos_s = _input_split(full)
    g_hat = np.linalg.solve(t.D, t.B)[np.ix_(s_idx, pos_s)]
    Ks = od.K[:, s_idx]
    u, _, _ = scaled_solve(Ks @ g_hat, -(Ks @ f_hat + od.b - od.mu))
    return u
