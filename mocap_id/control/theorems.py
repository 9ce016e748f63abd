"""Theorems 1 and 2 of the paper checked on random consistent states near a gait
(docs/FORMATS.md §Tolerances row 3, ≤ 1e-9 N·m).

Theorem 1: u_s(x) of the full-system law (:mod:`mocap_id.control.full_system`) vs u_ssc(x) built from the
separable form of the full dynamics (eq. 16: rows θ_s of D⁻¹(−H + JᵀF) and the θ_s × u_s block of the
*unconstrained* D⁻¹B, relying on ĝ₃ʳ = 0; :mod:`mocap_id.control.separable_form`). Theorem 2: u_s(x) vs
ū_s(𝒳) with 𝒳 = T(x) (eqs. 10, 24; :mod:`mocap_id.control.subsystem`). And the theorem-mode loop
(:mod:`mocap_id.control.theorem_mode`) against the full law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.control.full_system import full_system_law
from mocap_id.control.gait import DOMAINS, Gait
from mocap_id.control.outputs import PhaseSignal, output_map, phase_from_state
from mocap_id.control.separable_form import separable_form_law
from mocap_id.control.states import gait_state
from mocap_id.control.subsystem import subsystem_inputs_from_full, subsystem_law
from mocap_id.control.theorem_mode import theorem_mode_inputs
from mocap_id.model.build import SystemModels

# docs/FORMATS.md §Tolerances row 3: Theorem 1/2 along a simulation, u_s(x) vs ū_s(X): exact algebra at
# cond(A) ~ 1e4.
BOUND_THEOREM_NM = 1e-9


@dataclass(frozen=True)
class TheoremReport:
    """Theorem 1/2 residuals (N·m) and conditioning per domain over random consistent states."""

    theorem1_max_abs_Nm: dict[str, float]
    theorem2_max_abs_Nm: dict[str, float]
    theorem_mode_max_abs_Nm: dict[str, float]
    cond_A_max: dict[str, float]
    cond_A_scaled_max: dict[str, float]
    n_states: int
    seed: int


# Spread of the random states about the gait (one standard deviation): output errors of a walking controller
# recovering from an impact transient (docs/THEORY.md §Pitfalls 10 saw |ẏ2⁺| ≈ 2 rad/s at worst).
STATE_SPREAD = {"y1_m_s": 0.2, "y2_rad": 0.05, "y2_dot_rad_s": 0.5, "tau_margin": 0.1}


def random_gait_state(models: SystemModels, domain: str, gait: Gait,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A consistent state near the gait: τ ~ U(−0.1, 1.1), output errors y1 ~ N(0, 0.2 m/s),
    y2 ~ N(0, 0.05 rad), ẏ2 ~ N(0, 0.5 rad/s) (:data:`STATE_SPREAD`, :func:`gait_state`)."""
    sp = STATE_SPREAD
    tau = rng.uniform(-sp["tau_margin"], 1.0 + sp["tau_margin"])
    dy = np.concatenate([[rng.normal(0.0, sp["y1_m_s"])], rng.normal(0.0, sp["y2_rad"], 5)])
    return gait_state(models, domain, gait, tau, dy, rng.normal(0.0, sp["y2_dot_rad_s"], 5))


def theorem_report(models: SystemModels, gait: Gait, n_states: int = 20, seed: int = 0) -> TheoremReport:
    """Theorems 1 and 2 (and the theorem-mode loop) on ``n_states`` random consistent states per domain, drawn
    near the gait (:func:`random_gait_state`).

    pt: u_s(x) with τ from the state. pw: 𝒯 = (τ, τ̇) of the state and the τ̈ that u(x) produces (the full law
    with τ folded into A), then the measured-𝒯 laws (eqs. 23, 24), as the paper prescribes for separability.
    """
    rng = np.random.default_rng(seed)
    full, sub = models.full, models.sub
    t1, t2, tm, ca, cs = ({d: 0.0 for d in DOMAINS} for _ in range(5))
    for domain in DOMAINS:
        om = output_map(full, domain)
        g = gait.domain(domain)
        for _ in range(n_states):
            q, v = random_gait_state(models, domain, gait, rng)
            law = full_system_law(full, q, v, domain, gait)
            T = None
            if domain == "pw":
                tau, td, tdd = phase_from_state(om, g, full, q, v, law.qdd)
                T = PhaseSignal(float(tau), float(td), float(tdd))
                law = full_system_law(full, q, v, domain, gait, phase=T, terms=law.terms)
            u_ssc = separable_form_law(full, q, v, domain, gait, law.F, phase=T)
            X = subsystem_inputs_from_full(full, q, v, law.F_f_world)
            u_bar = subsystem_law(sub, om, gait, X, phase=T).u_bar
            t1[domain] = max(t1[domain], float(np.abs(u_ssc - law.u_s).max()))
            t2[domain] = max(t2[domain], float(np.abs(u_bar - law.u_s).max()))
            tm[domain] = max(tm[domain], theorem_mode_inputs(models, q, v, domain, gait).max_abs_diff_Nm)
            ca[domain] = max(ca[domain], law.cond_A)
            cs[domain] = max(cs[domain], law.cond_A_scaled)
    return TheoremReport(theorem1_max_abs_Nm=t1, theorem2_max_abs_Nm=t2, theorem_mode_max_abs_Nm=tm,
                         cond_A_max=ca, cond_A_scaled_max=cs, n_states=n_states, seed=seed)


def theorem1_max_abs_Nm(models: SystemModels, gait: Gait, n_states: int = 20, seed: int = 0) -> float:
    """max |u_s(x) − u_ssc(x)| over both domains and ``n_states`` random consistent states each, N·m
    (Theorem 1; docs/FORMATS.md §Tolerances row 3 bound 1e-9)."""
    return max(theorem_report(models, gait, n_states, seed).theorem1_max_abs_Nm.values())


def theorem2_max_abs_Nm(models: SystemModels, gait: Gait, n_states: int = 20, seed: int = 0) -> float:
    """max |u_s(x) − ū_s(𝒳)| with 𝒳 = T(x) over both domains, N·m (Theorem 2;
    docs/FORMATS.md §Tolerances row 3 bound 1e-9)."""
    return max(theorem_report(models, gait, n_states, seed).theorem2_max_abs_Nm.values())
