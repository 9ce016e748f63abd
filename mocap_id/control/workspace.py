"""Fast internal path of the two walking controllers (runs 1 and 2): :class:`ControlWorkspace`.

Run 1 applies the full-system law u(x) (paper eq. 2, phase from the state); run 2 the theorem mode, the human
rows of u(x, 𝒯) (eq. 23) with the subsystem law ū_s(𝒳) (eqs. 10, 24) and the F_f–u / τ̈–u loop closed exactly
(docs/THEORY.md §Algebraic loop). The workspace does the same algebra as :func:`~mocap_id.control.full_system.
full_system_law` and :func:`~mocap_id.control.theorem_mode.theorem_mode_inputs` with the constants built once
per (models, domain, gait), the dynamics of eq. 17 from one KKT solve (or from the flow's context), LAPACK
``dgesv`` without numpy's wrapper and no argument validation or condition numbers. It serves both controllers,
hence a module of its own rather than a part of theorem mode.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv as _dgesv

from mocap_id.control.affine import _domain, _input_split
from mocap_id.control.bezier import BezierDerivatives
from mocap_id.control.gait import Y2_NAMES, Gait
from mocap_id.control.outputs import output_map
from mocap_id.control.states import stance_side
from mocap_id.dynamics.inverse import socket_angle_row
from mocap_id.model.build import SystemModels

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _gesv(A: np.ndarray, r: np.ndarray) -> np.ndarray:
    """LAPACK dgesv (LU with partial pivoting, as np.linalg.solve) without numpy's wrapper overhead."""
    _, _, x, info = _dgesv(A, r)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix in a controller solve (info={info})")
    return x


def _row_scaled_solve(A: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The solution of :func:`~mocap_id.control.affine.scaled_solve` (same row equilibration, same LU) without
    the two condition numbers."""
    s = 1.0 / np.sqrt(np.add.reduce(A * A, axis=1))
    return _gesv(A * s[:, None], r * (s[:, None] if r.ndim == 2 else s))


def _augmented_solve(W: np.ndarray, k: int, extra: int | None = None) -> np.ndarray:
    """:func:`_row_scaled_solve` of A X = R given as one array W = [R | A] (R: the first ``k`` columns); with
    ``extra`` the columns from there on are more right-hand sides: W = [R₁ | A | R₂], X for [R₁ | R₂]. The rows are
    scaled by the 2-norms of A's rows, as :func:`~mocap_id.control.affine.scaled_solve` does; returns X (squeezed
    for k = 1, no extra)."""
    A = W[:, k:extra]
    s = 1.0 / np.sqrt(np.add.reduce(A * A, axis=1))
    Ws = W * s[:, None]
    if extra is None:
        return _gesv(Ws[:, k:], Ws[:, 0] if k == 1 else Ws[:, :k])
    return _gesv(Ws[:, k:extra], np.concatenate((Ws[:, :k], Ws[:, extra:]), axis=1))


class ControlWorkspace:
    """Constants and scratch of the walking controllers for one (models, domain, gait): the fast internal path
    behind :class:`~mocap_id.simulate.runs.FullSystemController` and :class:`~mocap_id.simulate.runs.
    TheoremModeController`.

    Built once from *these* models (coefficient rows of the outputs over the full model and the subsystem,
    ∂τ/∂θ, index arrays, the Bézier difference matrices, one ``pin.Data`` per model) and owned by the caller
    (a controller holds one per domain), so nothing is shared between model sets (Model 2 has its own). The
    methods do no argument validation: the state must be finite of shape (nv,) (the integrator's). Results equal
    :func:`~mocap_id.control.full_system.full_system_law` and
    :func:`~mocap_id.control.theorem_mode.theorem_mode_inputs` to rounding (tests/test_control_fast.py); the
    condition numbers are not computed here (they are reported by the validated functions).

    Dynamics come either from this workspace (one ``computeAllTerms`` and one KKT solve with the drift and the
    input columns, as :class:`~mocap_id.simulate.domains.DomainFlow` does) or from a flow context that carries the
    Baumgarte-free columns ``kkt_free`` (its drift column solved with the plain J̇q̇) — the same D, H, J, J̇q̇ and
    KKT factorization, so the controllers stay functions of (q, v, domain) to rounding and never see the
    Baumgarte term.

    Parameters
    ----------
    models : SystemModels
    domain : {"pt", "pw"}
    gait : Gait
    """

    def __init__(self, models: SystemModels, domain: str, gait: Gait):
        full, sub = models.full, models.sub
        self.models, self.domain, self.gait = models, _domain(domain), gait
        om = output_map(full, domain)
        g = gait.domain(domain)
        self.om, self.g = om, g
        self.eps = float(gait.eps)
        self._full, self._sub = full, sub
        n = full.nv
        self._n = n
        self._K0 = om.rows(full)  # (6, nv): hip row then the y2 Jacobians
        self._hip = self._K0[0].copy()
        self._J2 = self._K0[1:].copy()
        self._dtau = om.hip_row(full) / g.phase_span  # ∂τ/∂θ
        self._p_plus, self._span, self._v_hip = g.p_plus, g.phase_span, g.v_hip
        self._bz = BezierDerivatives(g.alpha)
        self._m = m = full.B.shape[1]
        self._pos_r, self._pos_s = _input_split(full)
        self._order = np.concatenate([self._pos_r, self._pos_s])  # [u_r; ū_s] -> columns of B
        self._mr, self._ms = self._pos_r.size, self._pos_s.size
        self._names = tuple(full.names[i] for i in full.actuated)
        self._s_idx = full.group("s")
        # full-model dynamics (used without a flow context)
        self._model, self._data = full.model, full.data()
        self._fid = full.frame_id[f"foot_{stance_side(full, domain)}_sole"]
        self._Jsock = np.zeros((3, n))
        self._Jsock[np.arange(3), full.group("f")] = 1.0
        self._il = np.tril_indices(n, -1)
        self._Kkkt = np.zeros((n + 6, n + 6))
        self._Rkkt = np.zeros((n + 6, 1 + m))
        self._Rkkt[:n, 1:] = full.B
        self._Kkkt[n + 3:, :n] = self._Jsock
        # socket frame (T(x)): position/velocity by pinocchio, orientation = the planar chain's angle (a linear
        # function of θ, like the planar tree's frame_state, so it is not wrapped)
        self._sock_fid = full.frame_id["socket"]
        self._sock_th0, self._sock_row = socket_angle_row(full)
        # subsystem
        self._smodel, self._sdata = sub.model, sub.data()
        ns = sub.nv
        self._ns = ns
        self._stance = domain == "pt"
        self._sfid = sub.frame_id[f"foot_{sub.spec.side}_sole"]
        self._sil = np.tril_indices(ns, -1)
        sep = om.separable_names
        self._Ks0 = om.rows(sub, sep)
        self._sub_off = 1 if "hip_velocity" in sep else 0
        self._sub_k2 = np.array([Y2_NAMES.index(r) for r in sep if r != "hip_velocity"], dtype=int)
        self._shiprow = om.hip_row(sub) if self._stance else None
        self._sdtau = (om.hip_row(sub) / g.phase_span) if self._stance else None
        c = 3 if self._stance else 0
        self._sc = c
        ms = sub.B.shape[1]
        self._sK = np.zeros((ns + c, ns + c))
        self._sR = np.zeros((ns + c, 1 + ms + 3))
        self._sR[:ns, 1:1 + ms] = sub.B
        self._sR[:3, 1 + ms:] = np.eye(3)  # J̄_fᵀ for a world-axis F_f (subsystem_terms)
        self._sms = ms
        self._rot = np.eye(3)
        self._rows_foot = np.array([0, 1, 5])  # vx, vy, ωz rows of a LOCAL_WORLD_ALIGNED frame Jacobian
        self._eye_loop = {k: np.eye(k) for k in (m + 3, m + 4)}
        self._sdata_q = np.empty(ns)
        self._sdata_v = np.empty(ns)

    def kernel_constants(self) -> dict:
        """The constants of this workspace in the form :mod:`~mocap_id.control.kernels` takes them (contiguous
        arrays; read only): output rows, phase, Bézier tables, index arrays, subsystem rows."""
        bz = self._bz
        f = np.ascontiguousarray
        return {
            "K0": f(self._K0), "hip": f(self._hip), "J2": f(self._J2), "dtau": f(self._dtau),
            "p_plus": float(self._p_plus), "span": float(self._span), "v_hip": float(self._v_hip), "eps": self.eps,
            "bz": (bz._exp.astype(float), f(bz._binom, dtype=float), f(bz._k_pow, dtype=np.int64),
                   f(bz._j_pow, dtype=np.int64), f(bz._W), int(bz.k)),
            "B": f(self._full.B, dtype=float), "Bb": f(self._sub.B, dtype=float),
            "Ks": f(self._Ks0), "stance": bool(self._stance),
            "shiprow": f(self._shiprow if self._stance else np.zeros(self._ns)),
            "sdtau": f(self._sdtau if self._stance else np.zeros(self._ns)),
            "k2": f(self._sub_k2, dtype=np.int64), "pos_r": f(self._pos_r, dtype=np.int64),
            "order": f(self._order, dtype=np.int64), "s_idx": f(self._s_idx, dtype=np.int64),
            "sock_th0": float(self._sock_th0), "sock_row": f(self._sock_row, dtype=float),
            "sock_fid": int(self._sock_fid), "sub_fid": int(self._sfid),
        }

    # -- pieces -------------------------------------------------------------------------------------------
    def dynamics(self, q: np.ndarray, v: np.ndarray, context=None) -> np.ndarray:
        """Eq. 17 without a Baumgarte term as one array ``S`` (nv + 6, 1 + m): column 0 is (θ̈; F) at u = 0, column
        1 + j their derivative in u_j, so θ̈ = S[:nv, 0] + S[:nv, 1:] @ u and F = S[nv:, 0] + S[nv:, 1:] @ u
        (stance foot then socket rows). From ``context`` (a :class:`~mocap_id.simulate.domains.FlowContext` of
        this domain: its ``kkt_free``) when given, else computed here (``computeAllTerms`` and one KKT solve, as
        the flow does); in both cases the socket pose and velocity of the state are left in this workspace's
        ``pin.Data`` for :meth:`socket_state`."""
        model, data = self._model, self._data
        if context is not None:
            pin.forwardKinematics(model, data, q, v)
            return context.kkt_free
        n = self._n
        pin.computeAllTerms(model, data, q, v)
        K, R = self._Kkkt, self._Rkkt
        K[:n, :n] = data.M
        D = K[:n, :n]
        D[self._il] = D.T[self._il]
        fid = self._fid
        Jf = pin.getFrameJacobian(model, data, fid, _LWA)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, _LWA)
        K[n:n + 3, :n] = Jf[self._rows_foot]
        K[:n, n:] = -K[n:, :n].T
        lin, ang = acc.linear, acc.angular
        R[:n, 0] = -data.nle
        R[n, 0], R[n + 1, 0], R[n + 2, 0] = -lin[0], -lin[1], -ang[2]
        return _gesv(K, R)

    def socket_state(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Socket pose (x, y, angle) and world-aligned velocity (vx, vy, ω) after :meth:`dynamics` (T(x))."""
        model, data = self._model, self._data
        t = pin.updateFramePlacement(model, data, self._sock_fid).translation
        vel = pin.getFrameVelocity(model, data, self._sock_fid, _LWA)
        lin, ang = vel.linear, vel.angular
        return (np.array([t[0], t[1], self._sock_th0 + q @ self._sock_row]), np.array([lin[0], lin[1], ang[2]]))

    def _laws(self, q, v, S, measured: bool):
        """The full law with the phase from the state and, with ``measured``, the measured-𝒯 law at
        𝒯 = (τ, τ̇, 0) (eq. 23): returns (u_ref, u_h, u_tau_h, tS, phase) with u_h = u⁰ + u_τ τ̈,
        tS = ∂τ/∂θ @ S[:nv] (τ̈ at u = 0, then ∂τ̈/∂u) and phase = (τ, τ̇, y2ᵈ, ∂y2ᵈ/∂τ, ∂²y2ᵈ/∂τ²)."""
        eps, n = self.eps, self._n
        tau = (q @ self._hip - self._p_plus) / self._span
        td = v @ self._dtau
        y2d, d1, d2 = self._bz.at(tau)
        # c = μ − b: μ = −[ε y1; 2ε ẏ2 + ε² y2], b = [0; −∂²y2ᵈ/∂τ² τ̇²] (b is the same for both laws at τ̈ = 0)
        c = np.empty(6)
        c[0] = -eps * (v @ self._hip - self._v_hip)
        c[1:] = d2 * td ** 2 - (2.0 * eps * (self._J2 @ v - d1 * td) + eps ** 2 * (self._J2 @ q - y2d))
        AG = S[:n]
        KS = self._K0 @ AG  # [K₀ a₀ | K₀ G]
        tS = self._dtau @ AG  # [∂τ/∂θ a₀ | ∂τ/∂θ G]
        # phase from the state: K = K₀ − [0; ∂y2ᵈ/∂τ ⊗ ∂τ/∂θ] (τ̈ folded into A)
        W = KS.copy()
        W[1:] -= d1[:, None] * tS
        W[:, 0] = c - W[:, 0]  # [r | A] with r = −(L_f + b − μ)
        u_ref = _augmented_solve(W, 1)
        if not measured:
            return u_ref, u_ref, None, tS, (tau, td, y2d, d1, d2)
        W = np.empty((6, 2 + self._m))
        W[:, 0] = c - KS[:, 0]
        W[0, 1] = 0.0
        W[1:, 1] = d1  # −b_τ
        W[:, 2:] = KS[:, 1:]
        sol = _augmented_solve(W, 2)
        return u_ref, sol[:, 0], sol[:, 1], tS, (tau, td, y2d, d1, d2)

    def _subsystem(self, pose, vel, q, v, phase):
        """Columns [c | K_F | k_τ] of ū = c + K_F F_f + k_τ τ̈ (:func:`~mocap_id.control.subsystem.
        subsystem_law`) from models.sub only."""
        s_idx, ns, eps = self._s_idx, self._ns, self.eps
        qb, vb = self._sdata_q, self._sdata_v
        qb[:3], qb[3:] = pose, q[s_idx]
        vb[:3], vb[3:] = vel, v[s_idx]
        model, data = self._smodel, self._sdata
        pin.computeAllTerms(model, data, qb, vb)
        K, R = self._sK, self._sR
        K[:ns, :ns] = data.M
        D = K[:ns, :ns]
        D[self._sil] = D.T[self._sil]
        R[:ns, 0] = -data.nle
        if self._stance:
            fid = self._sfid
            Jf = pin.getFrameJacobian(model, data, fid, _LWA)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, _LWA)
            K[ns:, :ns] = Jf[self._rows_foot]
            K[:ns, ns:] = -K[ns:, :ns].T
            lin, ang = acc.linear, acc.angular
            R[ns, 0], R[ns + 1, 0], R[ns + 2, 0] = -lin[0], -lin[1], -ang[2]
        S = _gesv(K, R)[:ns]  # [ā₀ | Ḡ_u | Ḡ_F]
        Ks = self._Ks0
        ms = self._sms
        W = np.empty((Ks.shape[0], 1 + ms + 3 + 1))  # [r | −b_τ | A | −K G_F] -> solve for [c, k_τ, K_F]
        if self._stance:  # rows (hip_velocity, stance_calf); τ from the prosthesis states
            tau_s = (qb @ self._shiprow - self._p_plus) / self._span
            td_s = vb @ self._sdtau
            y2d, d1s, d2s = self._bz.at(tau_s)
            j = self._sub_k2[0]
            dj = d1s[j]
            Kf = Ks.copy()
            Kf[1] -= dj * self._sdtau  # τ̈ folded into A (fold before the product: measured 10× less rounding)
            KS = Kf @ S
            mu0 = -eps * (vb @ self._shiprow - self._v_hip)
            mu1 = -(2.0 * eps * (vb @ Ks[1] - dj * td_s) + eps ** 2 * (qb @ Ks[1] - y2d[j]))
            W[0, 0] = mu0 - KS[0, 0]
            W[1, 0] = mu1 + d2s[j] * td_s ** 2 - KS[1, 0]
            W[:, 1] = 0.0
        else:  # rows (nonstance_knee, nonstance_ankle); measured 𝒯 = (τ, τ̇, 0) of the full state
            k2 = self._sub_k2
            _, td, y2d, d1, d2 = phase
            KS = Ks @ S
            W[:, 0] = (d2[k2] * td ** 2 - (2.0 * eps * (Ks @ vb - d1[k2] * td) + eps ** 2 * (Ks @ qb - y2d[k2]))
                       - KS[:, 0])
            W[:, 1] = d1[k2]
        W[:, 2:2 + ms] = KS[:, 1:1 + ms]
        W[:, 2 + ms:] = -KS[:, 1 + ms:]
        return _augmented_solve(W, 2, extra=2 + ms)

    def law_and_subsystem(self, q: np.ndarray, v: np.ndarray, S: np.ndarray):
        """For a plant whose θ̈ = S[:, 0] + S[:, 1:] u is given (``S`` (nv, 1 + m), e.g. the compliant socket's):
        the full-system law u(x) on it (phase from the state), the subsystem law's columns [c | k_τ | K_F]
        (m_s, 5) at this state's socket pose and velocity (ū_s = c + K_F F_f + k_τ τ̈, F_f world axes), the
        row (τ̈ at u = 0, ∂τ̈/∂u) and the socket pose (x, y, angle)."""
        u, _, _, tS, phase = self._laws(q, v, S, False)
        pin.forwardKinematics(self._model, self._data, q, v)
        pose, vel = self.socket_state(q)
        return u, self._subsystem(pose, vel, q, v, phase), tS, pose

    # -- the two controllers -------------------------------------------------------------------------------
    def full_law(self, q: np.ndarray, v: np.ndarray, context=None) -> np.ndarray:
        """Run 1: u(x) of :func:`~mocap_id.control.full_system.full_system_law` (phase from the state), N·m,
        columns of B."""
        return self._laws(q, v, self.dynamics(q, v, context), False)[0]

    def theorem_mode(self, q: np.ndarray, v: np.ndarray, context=None) -> tuple[np.ndarray, float]:
        """Run 2: (u, max|u − u(x)|) of :func:`~mocap_id.control.theorem_mode.theorem_mode_inputs` with T = None
        (N·m)."""
        S = self.dynamics(q, v, context)
        loop_tau = self.domain == "pw"
        u_ref, u_h, u_tau_h, tS, phase = self._laws(q, v, S, loop_tau)
        pose, vel = self.socket_state(q)
        sub = self._subsystem(pose, vel, q, v, phase)  # columns c, k_τ, K_F
        pos_r, order = self._pos_r, self._order
        mr, m = self._mr, self._m
        R = self._rot  # socket axes -> world axes (_socket_rotation)
        ang = float(pose[2])
        R[0, 0] = R[1, 1] = math.cos(ang)
        R[1, 0] = math.sin(ang)
        R[0, 1] = -R[1, 0]
        lam = R @ S[self._n + 3:]  # [R λ_f^f | R λ_g^f]
        n = m + 3 + (1 if loop_tau else 0)
        M = self._eye_loop[n].copy()
        r = np.empty(n)
        M[mr:m, m:m + 3] = -sub[:, 2:]
        M[m:m + 3, :m] = -lam[:, 1:][:, order]
        r[:mr] = u_h[pos_r]
        r[mr:m] = sub[:, 0]
        r[m:m + 3] = lam[:, 0]
        if loop_tau:
            M[:mr, m + 3] = -u_tau_h[pos_r]
            M[mr:m, m + 3] = -sub[:, 1]
            M[m + 3, :m] = -tS[1:][order]
            r[m + 3] = tS[0]
        z = _row_scaled_solve(M, r)
        u = np.empty(m)
        u[order] = z[:m]
        return u, float(np.abs(u - u_ref).max())
