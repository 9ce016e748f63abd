"""Compiled kernels of the walking controllers' algebra (optional: needs the ``fast`` extra, numba).

One right-hand-side evaluation of the closed loop is a few dozen small dense operations (a 18×18 KKT solve, a
few 6×7 and 2×7 solves, the affine loop solve of theorem mode, a Bézier evaluation). Done one numpy call at a
time, each costs ~1 µs of interpreter and wrapper overhead for ~0.01 µs of arithmetic: 30–40× one
``pinocchio.aba``. These kernels do the same algebra in one compiled call per evaluation, after the two
``pinocchio.computeAllTerms`` calls that give the mass matrices, biases, frame Jacobians and accelerations.

They are the algebra of :class:`~mocap_id.control.workspace.ControlWorkspace` (paper eqs. 2, 10, 17, 23, 24 and
the loop of docs/THEORY.md §Algebraic loop), rewritten with explicit loops: the same row equilibration, LU with
partial pivoting (the unblocked algorithm LAPACK's ``dgetf2`` runs on matrices this small), the same order of
the steps. They agree with the numpy path to rounding (tests/test_simulate_fast.py); Theorem 2's pointwise
difference is computed inside, from the two laws, exactly as there.

Without numba (``HAVE_NUMBA`` false) nothing here is used: the controllers keep the numpy path.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is optional (the ``fast`` extra): ~200 MB with llvmlite, not needed for correct results
    from numba import config as _numba_config
    from numba import njit as _njit

    # NUMBA_DISABLE_JIT=1 would run these loops as plain Python (slower than the numpy path): treat as absent
    HAVE_NUMBA = not _numba_config.DISABLE_JIT
except ImportError:  # pragma: no cover - exercised when the extra is absent
    HAVE_NUMBA = False

    def _njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda f: f


# cache=True: the compiled code is kept beside the module (or in NUMBA_CACHE_DIR), so only the first run of an
# installation pays the ~10 s compile. fastmath "contract" only: a·b + c may become one fused multiply-add (one
# rounding instead of two, as the BLAS behind numpy's products does); no reassociation, no finite-math
# assumptions.
njit = _njit(cache=True, nogil=True, fastmath={"contract"})


@njit
def lu_solve(A, R):
    """X with A X = R by LU with partial pivoting (A (n, n), R (n, k); neither is modified); ok False if a pivot
    is exactly zero."""
    n = A.shape[0]
    k = R.shape[1]
    a = A.copy()
    x = R.copy()
    for j in range(n):
        p = j
        big = abs(a[j, j])
        for i in range(j + 1, n):
            if abs(a[i, j]) > big:
                big = abs(a[i, j])
                p = i
        if big == 0.0:
            return x, False
        if p != j:
            for c in range(n):
                t = a[j, c]
                a[j, c] = a[p, c]
                a[p, c] = t
            for c in range(k):
                t = x[j, c]
                x[j, c] = x[p, c]
                x[p, c] = t
        piv = a[j, j]
        for i in range(j + 1, n):
            f = a[i, j] / piv
            if f != 0.0:
                a[i, j] = f
                for c in range(j + 1, n):
                    a[i, c] -= f * a[j, c]
                for c in range(k):
                    x[i, c] -= f * x[j, c]
    for j in range(n - 1, -1, -1):
        piv = a[j, j]
        for c in range(k):
            s = x[j, c]
            for i in range(j + 1, n):
                s -= a[j, i] * x[i, c]
            x[j, c] = s / piv
    return x, True


@njit
def lu_factor(A):
    """LU with partial pivoting of A (n, n), as LAPACK's ``dgetf2``: (packed LU, row order, ok)."""
    n = A.shape[0]
    a = A.copy()
    perm = np.arange(n)
    for j in range(n):
        p = j
        big = abs(a[j, j])
        for i in range(j + 1, n):
            if abs(a[i, j]) > big:
                big = abs(a[i, j])
                p = i
        if big == 0.0:
            return a, perm, False
        if p != j:
            for c in range(n):
                t = a[j, c]
                a[j, c] = a[p, c]
                a[p, c] = t
            t2 = perm[j]
            perm[j] = perm[p]
            perm[p] = t2
        piv = a[j, j]
        for i in range(j + 1, n):
            f = a[i, j] / piv
            a[i, j] = f
            if f != 0.0:
                for c in range(j + 1, n):
                    a[i, c] -= f * a[j, c]
    return a, perm, True


@njit
def lu_apply(a, perm, R):
    """X with A X = R from :func:`lu_factor`'s (a, perm)."""
    n = a.shape[0]
    k = R.shape[1]
    x = np.empty_like(R)
    for i in range(n):
        for c in range(k):
            x[i, c] = R[perm[i], c]
    for i in range(n):
        for j in range(i):
            f = a[i, j]
            if f != 0.0:
                for c in range(k):
                    x[i, c] -= f * x[j, c]
    for i in range(n - 1, -1, -1):
        piv = a[i, i]
        for c in range(k):
            s = x[i, c]
            for j in range(i + 1, n):
                s -= a[i, j] * x[j, c]
            x[i, c] = s / piv
    return x


@njit
def scaled_solve(A, R):
    """:func:`lu_solve` after dividing each row of A and R by the row's 2-norm of A (as
    :func:`~mocap_id.control.affine.scaled_solve`), with one step of iterative refinement (the residual of the
    scaled system solved with the same factors): the small decoupling and loop systems carry cond ~1e2–1e3
    after scaling, and on torques of thousands of N·m one refinement step keeps their rounding below that of
    LAPACK's solve (tests/test_simulate_fast.py)."""
    n = A.shape[0]
    As = np.empty_like(A)
    Rs = np.empty_like(R)
    for i in range(n):
        s = 0.0
        for j in range(A.shape[1]):
            s += A[i, j] * A[i, j]
        s = 1.0 / math.sqrt(s)
        for j in range(A.shape[1]):
            As[i, j] = A[i, j] * s
        for j in range(R.shape[1]):
            Rs[i, j] = R[i, j] * s
    a, perm, ok = lu_factor(As)
    if not ok:
        return Rs, False
    x = lu_apply(a, perm, Rs)
    res = Rs - matmul(As, x)
    x += lu_apply(a, perm, res)
    return x, True


@njit
def matmul(A, B):
    """A @ B for small contiguous arrays (no BLAS call overhead)."""
    n, p = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for k in range(p):
            a = A[i, k]
            if a != 0.0:
                for j in range(m):
                    C[i, j] += a * B[k, j]
    return C


@njit
def dot(a, b):
    """a · b of two 1-D arrays."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit
def bezier_at(tau, e, binom, kpow, jpow, W, k):
    """(y_d, ∂y_d/∂τ, ∂²y_d/∂τ²), each (k,), as :meth:`~mocap_id.control.bezier.BezierDerivatives.at`."""
    ne = e.shape[0]
    tp = np.empty(ne)
    sp = np.empty(ne)
    for i in range(ne):
        tp[i] = tau ** e[i]
        sp[i] = (1.0 - tau) ** e[i]
    out = np.zeros(W.shape[1])
    for r in range(binom.shape[0]):
        low = binom[r] * tp[kpow[r]] * sp[jpow[r]]
        for c in range(W.shape[1]):
            out[c] += low * W[r, c]
    return out[:k].copy(), out[k:2 * k].copy(), out[2 * k:].copy()


_FOOT_ROWS = (0, 1, 5)  # vx, vy, ωz of a LOCAL_WORLD_ALIGNED frame Jacobian / spatial acceleration


@njit
def kkt_columns(M, nle, Jf, acc, p, Rf, anchor, q, v, B, sock, omega):
    """Eq. 17 of a walking domain as KKT columns, the flow's :meth:`~mocap_id.simulate.domains.DomainFlow.context`.

    ``[D −Jᵀ; J 0] [θ̈; F] = [B u − H; −b]`` with J = (stance-sole rows (vx, vy, ωz) ``Jf`` (3, n); socket rows),
    solved for the columns (Baumgarte drift b = J̇q̇ + 2ωJq̇ + ω²h; plain drift b = J̇q̇; the m inputs).

    Parameters
    ----------
    M : (n, n) upper triangle of the mass matrix (crba); nle : (n,) H; Jf : (6, n) the stance sole's
    LOCAL_WORLD_ALIGNED Jacobian; acc : (6,) its classical acceleration at θ̈ = 0 (linear, angular); p (3,),
    Rf (3, 3): the sole's placement; anchor : (3,) its anchored (x, y, angle); q, v : (n,); B : (n, m);
    sock : (3,) socket indices; omega : Baumgarte gain (rad/s).

    Returns
    -------
    S : ndarray, shape (n + 6, 2 + m)
        Columns (Baumgarte drift, plain drift, inputs); rows θ̈ then F (sole, socket). ok : bool.
    """
    n = M.shape[0]
    m = B.shape[1]
    K = np.zeros((n + 6, n + 6))
    R = np.zeros((n + 6, 2 + m))
    for i in range(n):
        for j in range(i, n):
            K[i, j] = M[i, j]
            K[j, i] = M[i, j]
    J = np.zeros((6, n))
    jdv = np.zeros(6)
    for r in range(3):
        fr = _FOOT_ROWS[r]
        for j in range(n):
            J[r, j] = Jf[fr, j]
        J[3 + r, sock[r]] = 1.0
        jdv[r] = acc[fr]
    h = np.empty(6)  # as DomainFlow.context: the sole's pose minus the anchor (angle wrapped), then θ_f
    h[0] = p[0] - anchor[0]
    h[1] = p[1] - anchor[1]
    h[2] = (math.atan2(Rf[1, 0], Rf[0, 0]) - anchor[2] + math.pi) % (2.0 * math.pi) - math.pi
    for r in range(3):
        h[3 + r] = q[sock[r]]
    for r in range(6):
        for j in range(n):
            K[n + r, j] = J[r, j]
            K[j, n + r] = -J[r, j]
    for i in range(n):
        R[i, 0] = -nle[i]
        R[i, 1] = -nle[i]
        for j in range(m):
            R[i, 2 + j] = B[i, j]
    for r in range(6):
        jv = dot(J[r], v)
        R[n + r, 1] = -jdv[r]
        R[n + r, 0] = -(jdv[r] + 2.0 * omega * jv + omega * omega * h[r]) if omega > 0.0 else -jdv[r]
    return lu_solve(K, R)


@njit
def full_laws(q, v, S, K0, hip, J2, dtau, p_plus, span, v_hip, eps, bz, measured):
    """The full-system law from KKT columns ``S`` (n + 6, 1 + m: drift, inputs; Baumgarte-free), as
    ``ControlWorkspace._laws``: u(x) with the phase from the state and, with ``measured``, u⁰ and u_τ of the
    measured-𝒯 law at 𝒯 = (τ, τ̇, 0) (eq. 23).

    ``bz`` = (exponents, binomials, k powers, j powers, W, k) of the domain's Bézier polynomial.

    Returns (u_ref, u_h, u_tau, tS, td, y2d, d1, d2, ok).
    """
    n = q.shape[0]
    m = S.shape[1] - 1
    e, binom, kpow, jpow, W, k = bz
    tau = (dot(q, hip) - p_plus) / span
    td = dot(v, dtau)
    y2d, d1, d2 = bezier_at(tau, e, binom, kpow, jpow, W, k)
    c = np.empty(6)
    c[0] = -eps * (dot(v, hip) - v_hip)
    for i in range(5):
        c[1 + i] = d2[i] * td * td - (2.0 * eps * (dot(J2[i], v) - d1[i] * td) + eps * eps * (dot(J2[i], q) - y2d[i]))
    KS = matmul(K0, S[:n])
    tS = np.zeros(1 + m)
    for j in range(1 + m):
        s = 0.0
        for i in range(n):
            s += dtau[i] * S[i, j]
        tS[j] = s
    A = KS[:, 1:].copy()
    for i in range(5):
        for j in range(m):
            A[1 + i, j] -= d1[i] * tS[1 + j]
    r = np.empty((6, 1))
    r[0, 0] = c[0] - KS[0, 0]
    for i in range(5):
        r[1 + i, 0] = c[1 + i] - (KS[1 + i, 0] - d1[i] * tS[0])
    x, ok = scaled_solve(A, r)
    u_ref = x[:, 0].copy()
    if not measured:
        return u_ref, u_ref, np.zeros(m), tS, td, y2d, d1, d2, ok
    r2 = np.empty((6, 2))
    for i in range(6):
        r2[i, 0] = c[i] - KS[i, 0]
    r2[0, 1] = 0.0
    for i in range(5):
        r2[1 + i, 1] = d1[i]
    x2, ok2 = scaled_solve(KS[:, 1:].copy(), r2)
    return u_ref, x2[:, 0].copy(), x2[:, 1].copy(), tS, td, y2d, d1, d2, ok and ok2


@njit
def subsystem_columns(Mb, nleb, Jfb, accb, Bb, qb, vb, stance, Ks, shiprow, sdtau, k2, p_plus, span, v_hip, eps,
                      bz, td, y2d, d1, d2):
    """Columns [c | k_τ | K_F] (m_s, 5) of ū_s = c + K_F F_f + k_τ τ̈ (eqs. 10, 24) from the subsystem's own
    dynamics, as ``ControlWorkspace._subsystem``. pt (``stance``): the prosthesis foot is the constraint and τ
    comes from the prosthesis states; pw: the measured 𝒯 = (τ, τ̇, 0) of the full law (``td``, ``y2d``, ``d1``,
    ``d2``)."""
    ns = Mb.shape[0]
    ms = Bb.shape[1]
    nc = 3 if stance else 0
    K = np.zeros((ns + nc, ns + nc))
    R = np.zeros((ns + nc, 1 + ms + 3))
    for i in range(ns):
        for j in range(i, ns):
            K[i, j] = Mb[i, j]
            K[j, i] = Mb[i, j]
        R[i, 0] = -nleb[i]
        for j in range(ms):
            R[i, 1 + j] = Bb[i, j]
    for i in range(3):
        R[i, 1 + ms + i] = 1.0  # J̄_fᵀ for a world-axis F_f
    if stance:
        for r in range(3):
            fr = _FOOT_ROWS[r]
            for j in range(ns):
                K[ns + r, j] = Jfb[fr, j]
                K[j, ns + r] = -Jfb[fr, j]
            R[ns + r, 0] = -accb[fr]
    Sf, ok = lu_solve(K, R)
    S = Sf[:ns].copy()
    nr = Ks.shape[0]
    W0 = np.empty(nr)
    W1 = np.empty(nr)
    if stance:
        e, binom, kpow, jpow, Wb, k = bz
        tau_s = (dot(qb, shiprow) - p_plus) / span
        td_s = dot(vb, sdtau)
        y2s, d1s, d2s = bezier_at(tau_s, e, binom, kpow, jpow, Wb, k)
        j = k2[0]
        dj = d1s[j]
        Kf = Ks.copy()
        for c in range(ns):
            Kf[1, c] -= dj * sdtau[c]
        KS = matmul(Kf, S)
        mu0 = -eps * (dot(vb, shiprow) - v_hip)
        mu1 = -(2.0 * eps * (dot(vb, Ks[1]) - dj * td_s) + eps * eps * (dot(qb, Ks[1]) - y2s[j]))
        W0[0] = mu0 - KS[0, 0]
        W0[1] = mu1 + d2s[j] * td_s * td_s - KS[1, 0]
        W1[:] = 0.0
    else:
        KS = matmul(Ks, S)
        for i in range(nr):
            kk = k2[i]
            W0[i] = (d2[kk] * td * td - (2.0 * eps * (dot(Ks[i], vb) - d1[kk] * td)
                                          + eps * eps * (dot(Ks[i], qb) - y2d[kk])) - KS[i, 0])
            W1[i] = d1[kk]
    A = KS[:, 1:1 + ms].copy()
    rhs = np.empty((nr, 5))
    for i in range(nr):
        rhs[i, 0] = W0[i]
        rhs[i, 1] = W1[i]
        for c in range(3):
            rhs[i, 2 + c] = -KS[i, 1 + ms + c]
    x, ok2 = scaled_solve(A, rhs)
    return x, ok and ok2


@njit
def theorem_loop(u_ref, u_h, u_tau, sub, Sf_sock, tS, angle, pos_r, order, loop_tau):
    """Run 2's u = (u_r, ū_s) from the stacked affine loop (:func:`~mocap_id.control.theorem_mode.
    theorem_mode_inputs`); ``Sf_sock`` (3, 1 + m): the socket rows of the Baumgarte-free KKT columns. Returns
    (u, max|u − u_ref|, ok)."""
    m = u_ref.shape[0]
    mr = pos_r.shape[0]
    ca, sa = math.cos(angle), math.sin(angle)
    lam = np.empty((3, Sf_sock.shape[1]))
    for j in range(Sf_sock.shape[1]):
        lam[0, j] = ca * Sf_sock[0, j] - sa * Sf_sock[1, j]
        lam[1, j] = sa * Sf_sock[0, j] + ca * Sf_sock[1, j]
        lam[2, j] = Sf_sock[2, j]
    nn = m + 3 + (1 if loop_tau else 0)
    M = np.zeros((nn, nn))
    r = np.empty((nn, 1))
    for i in range(nn):
        M[i, i] = 1.0
    for i in range(m - mr):
        for c in range(3):
            M[mr + i, m + c] = -sub[i, 2 + c]
    for i in range(3):
        for j in range(m):
            M[m + i, j] = -lam[i, 1 + order[j]]
    for i in range(mr):
        r[i, 0] = u_h[pos_r[i]]
    for i in range(m - mr):
        r[mr + i, 0] = sub[i, 0]
    for i in range(3):
        r[m + i, 0] = lam[i, 0]
    if loop_tau:
        for i in range(mr):
            M[i, m + 3] = -u_tau[pos_r[i]]
        for i in range(m - mr):
            M[mr + i, m + 3] = -sub[i, 1]
        for j in range(m):
            M[m + 3, j] = -tS[1 + order[j]]
        r[m + 3, 0] = tS[0]
    z, ok = scaled_solve(M, r)
    u = np.empty(m)
    diff = 0.0
    for j in range(m):
        u[order[j]] = z[j, 0]
    for j in range(m):
        d = abs(u[j] - u_ref[j])
        if d > diff:
            diff = d
    return u, diff, ok


@njit
def closed_loop(S, v, u):
    """ẋ = (q̇, θ̈) with θ̈ = S[:n, 0] + S[:n, 2:] u (the Baumgarte columns of :func:`kkt_columns`)."""
    n = v.shape[0]
    m = u.shape[0]
    out = np.empty(2 * n)
    for i in range(n):
        out[i] = v[i]
        s = S[i, 0]
        for j in range(m):
            s += S[i, 2 + j] * u[j]
        out[n + i] = s
    return out


@njit
def rhs_full(M, nle, Jf, acc, p, Rf, anchor, q, v, B, sock, omega, K0, hip, J2, dtau, p_plus, span, v_hip, eps, bz):
    """Run 1's closed-loop ẋ: the flow's eq. 17 and the full-system law u(x) (eq. 2) in one call. Returns
    (ẋ (2n,), u (m,), ok)."""
    S, ok = kkt_columns(M, nle, Jf, acc, p, Rf, anchor, q, v, B, sock, omega)
    u, _, _, _, _, _, _, _, ok2 = full_laws(q, v, S[:, 1:], K0, hip, J2, dtau, p_plus, span, v_hip, eps, bz, False)
    return closed_loop(S, v, u), u, ok and ok2


@njit
def rhs_theorem(M, nle, Jf, acc, p, Rf, anchor, q, v, B, sock, omega, K0, hip, J2, dtau, p_plus, span, v_hip, eps, bz,
                Mb, nleb, Jfb, accb, Bb, qb, vb, stance, Ks, shiprow, sdtau, k2, angle, pos_r, order):
    """Run 2's closed-loop ẋ: the flow's eq. 17, the human rows of the full law, the subsystem law ū_s from
    the subsystem's dynamics (``Mb`` … ``accb``) and the affine F_f / τ̈ loop (theorem mode). Returns
    (ẋ (2n,), u (m,), max|u − u(x)| (N·m), ok)."""
    n = q.shape[0]
    S, ok = kkt_columns(M, nle, Jf, acc, p, Rf, anchor, q, v, B, sock, omega)
    Sfree = S[:, 1:].copy()
    loop_tau = not stance
    u_ref, u_h, u_tau, tS, td, y2d, d1, d2, ok2 = full_laws(q, v, Sfree, K0, hip, J2, dtau, p_plus, span, v_hip,
                                                            eps, bz, loop_tau)
    sub, ok3 = subsystem_columns(Mb, nleb, Jfb, accb, Bb, qb, vb, stance, Ks, shiprow, sdtau, k2, p_plus, span,
                                 v_hip, eps, bz, td, y2d, d1, d2)
    u, diff, ok4 = theorem_loop(u_ref, u_h, u_tau, sub, Sfree[n + 3:].copy(), tS, angle, pos_r, order, loop_tau)
    return closed_loop(S, v, u), u, diff, ok and ok2 and ok3 and ok4


@njit
def compliant_columns(M, nle, Jf, acc, p, Rf, anchor, q, v, B, sock, omega, ks, cs):
    """Eq. 17 of the compliant-socket plant (:class:`~mocap_id.simulate.socket.CompliantFlow`) as KKT columns:
    the stance-foot constraint only, the socket spring–damper Q_f = −K θ_f − C θ̇_f as a generalized force.
    Returns (S (n + 3, 2 + m): columns Baumgarte drift, plain drift, inputs; rows θ̈ then the foot wrench, ok)."""
    n = M.shape[0]
    m = B.shape[1]
    K = np.zeros((n + 3, n + 3))
    R = np.zeros((n + 3, 2 + m))
    for i in range(n):
        for j in range(i, n):
            K[i, j] = M[i, j]
            K[j, i] = M[i, j]
    h = np.empty(3)
    h[0] = p[0] - anchor[0]
    h[1] = p[1] - anchor[1]
    h[2] = (math.atan2(Rf[1, 0], Rf[0, 0]) - anchor[2] + math.pi) % (2.0 * math.pi) - math.pi
    for r in range(3):
        fr = _FOOT_ROWS[r]
        jv = 0.0
        for j in range(n):
            K[n + r, j] = Jf[fr, j]
            K[j, n + r] = -Jf[fr, j]
            jv += Jf[fr, j] * v[j]
        jdv = acc[fr]
        R[n + r, 0] = -(jdv + 2.0 * omega * jv + omega * omega * h[r]) if omega > 0.0 else -jdv
        R[n + r, 1] = -jdv
    for i in range(n):
        R[i, 0] = -nle[i]
        for j in range(m):
            R[i, 2 + j] = B[i, j]
    for r in range(3):
        R[sock[r], 0] += -ks[r] * q[sock[r]] - cs[r] * v[sock[r]]
    for i in range(n):
        R[i, 1] = R[i, 0]
    return lu_solve(K, R)


@njit
def rhs_compliant(M, nle, Jf, acc, p, Rf, anchor, q, v, B, sock, omega, K0, hip, J2, dtau, p_plus, span, v_hip,
                  eps, bz, ks, cs, u_s, pos_s):
    """The compliant plant under the human rows of the full-system law on the compliant model (phase from the
    state) and a held prosthesis torque ``u_s`` at the positions ``pos_s`` of u. Returns (ẋ (2n,), u (m,), ok)."""
    S, ok = compliant_columns(M, nle, Jf, acc, p, Rf, anchor, q, v, B, sock, omega, ks, cs)
    u, _, _, _, _, _, _, _, ok2 = full_laws(q, v, S[:, 1:], K0, hip, J2, dtau, p_plus, span, v_hip, eps, bz, False)
    for i in range(pos_s.shape[0]):
        u[pos_s[i]] = u_s[i]
    return closed_loop(S, v, u), u, ok and ok2
