"""Bézier virtual constraints: evaluation, derivatives in τ and coefficient fitting.

Desired relative-degree-2 outputs are Bézier polynomials of degree M in the phase τ (paper Sec. IV-B; FROST
``DesiredFunction["Bezier"]``; docs/THEORY.md §Controller conventions)::

    y_d(τ, α) = Σ_{k=0..M} α_k · C(M, k) · τ^k (1 − τ)^(M − k),      α ∈ R^(M+1) per output.

The r-th derivative is again a Bézier polynomial, of degree M − r, on the r-th forward differences of α::

    dʳy_d/dτʳ = M!/(M − r)! · Σ_{k=0..M−r} (Δʳα)_k · C(M − r, k) τ^k (1 − τ)^(M − r − k).

Nothing here clamps τ to [0, 1]: the polynomial is evaluated (and differentiated) wherever τ is, because after
an early touchdown τ starts slightly below 0 (docs/THEORY.md §Pitfalls 10). Everything is linear in α, so
every value and derivative is a basis matrix times α (:func:`bernstein_basis`), which is also what the fit uses.

Units: τ is dimensionless; α carries the unit of its output (rad here), derivatives are per unit τ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from math import comb, factorial

import numpy as np

from mocap_id.errors import ValidationError


def _degree(degree: int) -> int:
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
        raise ValidationError(f"Bézier degree must be an integer >= 1, got {degree!r}")
    return int(degree)


def _as_tau(tau) -> tuple[np.ndarray, bool]:
    t = np.asarray(tau, dtype=float)
    if t.ndim > 1:
        raise ValidationError(f"τ must be a scalar or a 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValidationError("τ must be finite")
    return np.atleast_1d(t), t.ndim == 0


def difference_matrix(degree: int, order: int) -> np.ndarray:
    """Matrix mapping α (M+1,) to the coefficients of the ``order``-th derivative (M−order+1,).

    It is M!/(M−r)! times the r-th forward-difference operator; for ``order > degree`` it is an empty
    (0, M+1) matrix (the derivative is identically zero).
    """
    M = _degree(degree)
    if order < 0:
        raise ValidationError(f"derivative order must be >= 0, got {order}")
    return _difference_matrix(M, int(order)).copy()


@lru_cache(maxsize=64)
def _difference_matrix(M: int, order: int) -> np.ndarray:
    """:func:`difference_matrix` for validated arguments, built once per (degree, order); read-only."""
    if order > M:
        Dm = np.zeros((0, M + 1))
    else:
        Dm = np.eye(M + 1)
        for _ in range(order):
            Dm = Dm[1:] - Dm[:-1]
        Dm = Dm * (factorial(M) / factorial(M - order))
    Dm.setflags(write=False)
    return Dm


@lru_cache(maxsize=64)
def _binomials(m: int) -> np.ndarray:
    """C(m, k) for k = 0..m (read-only)."""
    b = np.array([comb(m, k) for k in range(m + 1)], dtype=float)
    b.setflags(write=False)
    return b


def bernstein_basis(tau, degree: int, order: int = 0) -> np.ndarray:
    """Basis matrix Φ_r with ``dʳy_d/dτʳ (τ_i) = Φ_r[i] @ α``.

    Parameters
    ----------
    tau : float or ndarray, shape (n,)
        Phase values (not clamped).
    degree : int
        Bézier degree M (M + 1 coefficients).
    order : int
        Derivative order r ≥ 0.

    Returns
    -------
    ndarray, shape (n, M + 1)
        (shape (M + 1,) for a scalar τ).
    """
    M = _degree(degree)
    t, scalar = _as_tau(tau)
    if order > M:
        Phi = np.zeros((t.size, M + 1))
    else:
        m = M - order
        k = np.arange(m + 1)
        low = _binomials(m) * t[:, None] ** k * (1.0 - t[:, None]) ** (m - k)  # Bernstein basis of degree M − r
        Phi = low @ _difference_matrix(M, order)
    return Phi[0] if scalar else Phi


def _as_alpha(alpha) -> tuple[np.ndarray, bool]:
    a = np.asarray(alpha, dtype=float)
    if a.ndim not in (1, 2) or a.shape[-1] < 2:
        raise ValidationError(f"Bézier coefficients must have shape (M+1,) or (k, M+1) with M >= 1, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValidationError("Bézier coefficients must be finite")
    return np.atleast_2d(a), a.ndim == 1


def bezier(alpha, tau, order: int = 0) -> np.ndarray:
    """Value (``order=0``) or τ-derivative of Bézier polynomials.

    Parameters
    ----------
    alpha : ndarray, shape (k, M + 1) or (M + 1,)
        Coefficients, one row per output (unit of the output).
    tau : float or ndarray, shape (n,)
        Phase.
    order : int
        Derivative order.

    Returns
    -------
    ndarray
        Shape (n, k) for array τ and 2-D α; (k,) for scalar τ; (n,) or a 0-d value for 1-D α.

    Examples
    --------
    Degree-1 Bézier is the straight line from α_0 to α_1, also outside [0, 1]:

    >>> float(bezier([1.0, 3.0], -0.5))
    0.0
    """
    a, one_output = _as_alpha(alpha)
    t, scalar = _as_tau(tau)
    out = bernstein_basis(t, a.shape[1] - 1, order) @ a.T  # (n, k)
    if one_output:
        out = out[:, 0]
    return out[0] if scalar else out


def bezier_derivatives(alpha, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(y_d, ∂y_d/∂τ, ∂²y_d/∂τ²)`` at ``tau``; shapes as :func:`bezier`."""
    a, one_output = _as_alpha(alpha)
    t, scalar = _as_tau(tau)
    if scalar and a.shape[1] >= 3:  # the controllers' case: one τ, every output (validated once above)
        y, d1, d2 = BezierDerivatives(a).at(float(t[0]))
        return (y[0], d1[0], d2[0]) if one_output else (y, d1, d2)
    M = a.shape[1] - 1
    outs = []
    for r in range(3):
        out = bernstein_basis(t, M, r) @ a.T
        out = out[:, 0] if one_output else out
        outs.append(out[0] if scalar else out)
    return outs[0], outs[1], outs[2]


class BezierDerivatives:
    """Value, first and second τ-derivative of k Bézier outputs at a scalar τ, with the difference matrices
    and binomial weights built once (the controllers evaluate the same α at every right-hand side).

    ``at(tau)`` is :func:`bezier_derivatives` for a scalar τ without argument checks: the three Bernstein bases
    of degrees M, M − 1, M − 2 (the same products ``C(m, k) τ^k (1 − τ)^(m − k)``) stacked into one vector, times
    one block matrix holding ``(D_r α)ᵀ`` per order. Equal to the basis-matrix route of :func:`bezier` up to the
    association of one matrix product (rounding).

    Parameters
    ----------
    alpha : ndarray, shape (k, M + 1)
        Coefficients, M ≥ 2 (validated here, once).
    """

    def __init__(self, alpha):
        a, _ = _as_alpha(alpha)
        k, M = a.shape[0], a.shape[1] - 1
        if M < 2:
            raise ValidationError(f"BezierDerivatives needs degree >= 2, got {M}")
        self.k, self.degree = k, M
        kk, jj, bb = [], [], []
        W = np.zeros((3 * M, 3 * k))  # rows: basis of degree M, M-1, M-2; columns: y, d1, d2
        row = 0
        for r in range(3):
            m = M - r
            ks = np.arange(m + 1)
            kk.append(ks)
            jj.append(m - ks)
            bb.append(_binomials(m))
            W[row:row + m + 1, r * k:(r + 1) * k] = _difference_matrix(M, r) @ a.T
            row += m + 1
        self._k_pow = np.concatenate(kk)
        self._j_pow = np.concatenate(jj)
        self._binom = np.concatenate(bb)
        self._exp = np.arange(M + 1)
        self._W = W

    def at(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_d, ∂y_d/∂τ, ∂²y_d/∂τ²), each (k,), at the scalar ``tau`` (not clamped, not checked)."""
        e = self._exp
        tp = tau ** e
        sp = (1.0 - tau) ** e
        low = self._binom * tp[self._k_pow] * sp[self._j_pow]
        out = low @ self._W
        k = self.k
        return out[:k], out[k:2 * k], out[2 * k:]


@dataclass(frozen=True)
class BezierEquality:
    """An exact condition for :func:`fit_bezier`: ``dʳy_d/dτʳ(tau) = value`` (per output).

    Attributes
    ----------
    tau : float
        Where the condition holds (typically 0 or 1).
    order : int
        Derivative order r (0: value, 1: slope per unit τ, ...).
    value : float or ndarray, shape (k,)
        Required value for every output (a scalar applies to all); NaN leaves that output unconstrained.
    """

    tau: float
    order: int
    value: float | np.ndarray


def fit_bezier(tau, samples, degree: int, equalities: Sequence[BezierEquality] = ()) -> np.ndarray:
    """Least-squares Bézier coefficients, optionally with exact equality conditions.

    Minimizes ``Σ_i ‖Φ_0(τ_i) α_j − y_ij‖²`` per output j subject to ``Φ_r(τ_c) α_j = value_cj`` for every
    condition, by the KKT system ``[2ΦᵀΦ Cᵀ; C 0] [α; λ] = [2Φᵀy; d]`` (one solve per output, since NaN entries
    of a condition's value drop that row for that output).

    Parameters
    ----------
    tau : ndarray, shape (n,)
        Phase of each sample (not clamped).
    samples : ndarray, shape (n, k) or (n,)
        Output values at ``tau``.
    degree : int
        Bézier degree M.
    equalities : sequence of BezierEquality
        Exact conditions (e.g. end values and slopes for impact invariance / a level foot at touchdown).

    Returns
    -------
    ndarray, shape (k, M + 1) (or (M + 1,) for 1-D ``samples``)

    Raises
    ------
    ValidationError
        Mismatched shapes, non-finite data, or a problem without a unique solution (too few samples for the
        free coefficients, contradictory or redundant conditions).
    """
    M = _degree(degree)
    t, _ = _as_tau(tau)
    y = np.asarray(samples, dtype=float)
    one_output = y.ndim == 1
    y = y[:, None] if one_output else y
    if y.ndim != 2 or y.shape[0] != t.size:
        raise ValidationError(f"samples must have shape (n,) or (n, k) with n = len(tau) = {t.size}, got "
                              f"{np.shape(samples)}")
    if not np.all(np.isfinite(y)):
        raise ValidationError("samples must be finite")
    k = y.shape[1]
    Phi = bernstein_basis(t, M)
    if Phi.ndim == 1:
        Phi = Phi[None, :]
    rows, vals = [], []
    for e in equalities:
        if not np.isfinite(e.tau):
            raise ValidationError(f"equality condition at non-finite τ {e.tau!r}")
        rows.append(bernstein_basis(float(e.tau), M, int(e.order)))
        v = np.broadcast_to(np.asarray(e.value, dtype=float), (k,))
        vals.append(v)
    C = np.array(rows).reshape(len(rows), M + 1)
    d = np.array(vals).reshape(len(vals), k)
    alpha = np.empty((k, M + 1))
    for j in range(k):
        keep = np.isfinite(d[:, j])
        Cj, dj = C[keep], d[keep, j]
        c = Cj.shape[0]
        K = np.block([[2.0 * Phi.T @ Phi, Cj.T], [Cj, np.zeros((c, c))]])
        if c > M + 1 or np.linalg.matrix_rank(K) < K.shape[0]:
            raise ValidationError(
                f"Bézier fit of degree {M} (output {j}) has no unique solution: {t.size} samples and {c} exact "
                "conditions (need the conditions independent and the samples to fix the remaining "
                f"{M + 1 - c} coefficients)")
        sol = np.linalg.solve(K, np.concatenate([2.0 * Phi.T @ y[:, j], dj]))
        alpha[j] = sol[:M + 1]
    return alpha[0] if one_output else alpha
