"""Shared algebra of the walking controllers (paper Sec. IV-B/C): the input-affine constrained dynamics and the
row-equilibrated solves every law uses.

**Affine dynamics** (eq. 17). With the constraint wrenches substituted, the accelerations are affine in u:
θ̈ = a₀ + G u with a₀ = D⁻¹(−H + Jᵀλ_f), G = D⁻¹(B + Jᵀλ_g), and the constraint wrench F = λ_f + λ_g u
(:func:`affine_dynamics`, formed by one KKT solve).

**Conditioning.** A control law's decoupling matrix A mixes a velocity output (m/s²) with angle outputs
(rad/s²): cond(A) ≈ 5e3 (pt) to 2e4–4e4 (pw) on states near a gait (docs/THEORY.md §Pitfalls 11), badly
scaled, not singular. Every solve equilibrates the rows (each row of [A | r] divided by the row's 2-norm of A),
which brings cond to ≈ 3e2–8e2; both are reported (:func:`scaled_solve`). Measured against an exact rational
solve, the scaled and unscaled LU solves of the same A are equally accurate here (~5e-12 N·m; partial pivoting
is backward stable), so the scaling buys a meaningful condition estimate rather than digits. The digits that
matter come from forming a₀ and G by one KKT solve instead of the Schur route of eq. 17
(:func:`affine_dynamics`).
"""

from __future__ import annotations

import numpy as np

from mocap_id.control.gait import DOMAINS
from mocap_id.dynamics.constrained import ConstrainedTerms
from mocap_id.errors import ValidationError
from mocap_id.model.build import RigidModel


def _domain(domain: str) -> str:
    if domain not in DOMAINS:
        raise ValidationError(f"domain must be one of {', '.join(DOMAINS)}; got {domain!r}")
    return domain


def _state(rm: RigidModel, q, v) -> tuple[np.ndarray, np.ndarray]:
    q, v = np.asarray(q, float), np.asarray(v, float)
    if q.shape != (rm.nv,) or v.shape != (rm.nv,):
        raise ValidationError(f"q and v must have shape ({rm.nv},) for model '{rm.spec.name}'; got {q.shape}, "
                              f"{v.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise ValidationError("q and v must be finite")
    return q, v


def scaled_solve(A: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Solve A x = r after row equilibration (rows of A and r divided by the rows' 2-norms of A).

    Returns (x, cond₂(A), cond₂(S A)). Row scaling does not change the solution; cond₂(S A) is the relevant
    error estimate when rows carry different units (m/s² next to rad/s²).
    """
    s = 1.0 / np.linalg.norm(A, axis=1)
    As = A * s[:, None]
    x = np.linalg.solve(As, r * (s[:, None] if r.ndim == 2 else s))
    return x, float(np.linalg.cond(A)), float(np.linalg.cond(As))


def _socket_rotation(angle: float) -> np.ndarray:
    """3×3 map from socket-axis (Fx, Fy, Mz) to world-axis (Fx, Fy, Mz)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def affine_dynamics(t: ConstrainedTerms) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """θ̈ = a₀ + G u and F = F₀ + F_G u (eq. 17: F₀ = λ_f, F_G = λ_g) from one KKT solve
    ``[D −Jᵀ; J 0] [θ̈; F] = [B u − H; −J̇θ̇]`` with the drift and the m input columns as right-hand sides.

    Algebraically the same as D⁻¹(−H + Jᵀλ_f), D⁻¹(B + Jᵀλ_g), but measured against an exact rational solve it
    is ~100× more accurate: the Schur route multiplies the conditioning of D (~1e4) and of J D⁻¹ Jᵀ (~1e4), and
    at |u| ~ 600 N·m it left 2.5e-9 N·m of rounding in u against 8.5e-12 N·m for the KKT route.

    Returns
    -------
    a0 (nv,), G (nv, m), F0 (c,), F_G (c, m)
    """
    D, J, B = t.D, t.J, t.B
    n, c, m = D.shape[0], J.shape[0], B.shape[1]
    K = np.block([[D, -J.T], [J, np.zeros((c, c))]])
    rhs = np.zeros((n + c, 1 + m))
    rhs[:n, 0], rhs[n:, 0] = -t.H, -t.Jdot_v
    rhs[:n, 1:] = B
    sol = np.linalg.solve(K, rhs)
    return sol[:n, 0], sol[:n, 1:], sol[n:, 0], sol[n:, 1:]


def _input_split(rm: RigidModel) -> tuple[np.ndarray, np.ndarray]:
    """Positions within u (columns of B, ``rm.actuated`` order) of u_r and u_s."""
    s = set(rm.group("s").tolist())
    pos_s = np.array([k for k, c in enumerate(rm.actuated) if c in s], dtype=int)
    pos_r = np.array([k for k, c in enumerate(rm.actuated) if c not in s], dtype=int)
    return pos_r, pos_s
