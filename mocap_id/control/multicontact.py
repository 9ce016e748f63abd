"""The separable prosthesis controller on every multi-contact domain, and the paper's Theorems there
(paper eqs. 2, 10, 23, 24; Zhao et al. 2016 IEEE T-ASE §IV for outputs on multi-contact domains;
docs/MULTICONTACT.md).

The outputs are those of the footstep's gait domain (:mod:`mocap_id.control.outputs`): ``pt`` while the
prosthesis foot is the one that struck last, ``pw`` while the intact foot is. How many of them a domain can
enforce depends on its degrees of freedom, 12 − n_c with n_c = ground rows + 3 socket rows:

* ≥ 6 (single support on a heel, a toe or a flat foot): all six outputs; on a heel or a toe the foot's roll
  about the contact point is the (one-dimensional) zero dynamics — a partial HZD domain.
* < 6 (double support: the chain closes through both feet; over-actuated): the separable prosthesis outputs
  first, then the human outputs in :data:`~mocap_id.control.outputs.OUTPUT_NAMES` order as long as the
  decoupling matrix keeps full row rank; u is the minimum-norm input that enforces them exactly.

**Why the Theorems stay exact on every domain.** The subsystem law (:func:`subsystem_contact_law`) sees only
𝒳 = socket pose, velocity, prosthesis joints and the socket wrench F_f, plus the prosthesis foot's *own*
contact points (which a foot switch or the load cell tells the device) and, in pw, the measured phase 𝒯. The
intact foot's contacts — the human side's holonomic constraints — never enter: their effect on the prosthesis
reaches it only through F_f. Any input u of the full system that enforces the separable output rows therefore
gives u_s = ū_s(𝒳(F_f(u)), 𝒯), whatever the human rows or the choice among the over-actuated solutions.
:func:`theorem_difference` checks this pointwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mocap_id.control.affine import _input_split, _socket_rotation, scaled_solve
from mocap_id.control.gait import Gait
from mocap_id.control.outputs import OUTPUT_NAMES, PhaseSignal, output_dynamics, output_map, phase_from_state
from mocap_id.control.subsystem import SubsystemInputs, subsystem_inputs_from_full
from mocap_id.dynamics.constrained import mass_matrix
from mocap_id.dynamics.inverse import socket_angle_row
from mocap_id.model.build import RigidModel, SystemModels

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Relative singular value below which an output row is dependent on the rows already chosen (the rows are
#: row-equilibrated, so this is a condition-number bound of 1e8, far above the ~1e3 of a healthy domain).
RANK_TOL = 1e-8
_ROWS = {"heel": (("heel", 0), ("heel", 1)), "flat": (("heel", 0), ("heel", 1), ("toe", 1)),
         "toe": (("toe", 0), ("toe", 1)), "swing": ()}


def gait_domain(models: SystemModels, d) -> str:
    """``"pt"`` when the prosthesis foot struck last (its footstep), else ``"pw"``."""
    return "pt" if d.step_side == models.side else "pw"


@dataclass(frozen=True)
class MultiContactLaw:
    """The full-system law on one multi-contact domain.

    Attributes
    ----------
    u : ndarray (6,)
        N·m, columns of B.
    rows : tuple of str
        The outputs enforced (a subset of OUTPUT_NAMES).
    qdd : ndarray (12,)
    F : ndarray (n_c,)
        Constraint wrench (ground rows, socket rows).
    F_f_world : ndarray (3,)
        Socket wrench, world axes.
    phase : PhaseSignal
        𝒯 of the gait domain, τ̈ the one u produces.
    A_scaled : ndarray (k, 6)
        The row-equilibrated decoupling matrix of the enforced rows (its condition: :attr:`cond`).
    """

    u: np.ndarray
    rows: tuple
    qdd: np.ndarray
    F: np.ndarray
    F_f_world: np.ndarray
    phase: PhaseSignal
    A_scaled: np.ndarray

    @property
    def cond(self) -> float:
        """2-norm condition of the row-equilibrated decoupling matrix (computed on request: an SVD)."""
        return float(np.linalg.cond(self.A_scaled))


def _choose_rows(A: np.ndarray, order) -> list[int]:
    keep: list[int] = []
    for i in order:
        trial = keep + [i]
        As = A[trial] / np.linalg.norm(A[trial], axis=1)[:, None]
        s = np.linalg.svd(As, compute_uv=False)
        if s[-1] > RANK_TOL * s[0]:
            keep = trial
        if len(keep) == A.shape[1]:
            break
    return sorted(keep)


def multicontact_law(models: SystemModels, gait: Gait, q: np.ndarray, v: np.ndarray, d, context,
                     force_targets=()) -> MultiContactLaw:
    """u(x) on multi-contact domain ``d`` from the flow's ``context`` (its Baumgarte-free KKT columns).

    ``force_targets``: optional (row index into the constraint wrench F, target N) pairs, enforced after the
    separable outputs and before the human ones (force outputs of relative degree 0: F = F₀ + F_G u is affine
    in u, eq. 17). Used in double support to unload the trailing foot; the separable rows stay exact, so the
    Theorems are unaffected."""
    full = models.full
    gd = gait_domain(models, d)
    om = output_map(full, gd)
    g = gait.domain(gd)
    kf = context.kkt_free
    n = full.nv
    a0, G = kf[:n, 0], kf[:n, 1:]
    F0, FG = kf[n:, 0], kf[n:, 1:]
    od = output_dynamics(om, g, full, q, v, gait.eps, None)
    k = len(OUTPUT_NAMES)
    A_all = od.K @ G
    rhs_all = -(od.K @ a0 + od.b - od.mu)
    if force_targets:
        idx = [i for i, _ in force_targets]
        A_all = np.vstack([A_all, FG[idx]])
        rhs_all = np.concatenate([rhs_all, [f - F0[i] for i, f in force_targets]])
    sep = list(om.separable)
    rows = list(range(k))
    if n - d.n_constraints < k or force_targets:
        order = sep + list(range(k, A_all.shape[0])) + [i for i in range(k) if i not in sep]
        rows = _choose_rows(A_all, order)
        if not set(sep) <= set(rows):
            raise np.linalg.LinAlgError(f"domain {d.name}: the separable outputs are not independent")
    A, r = A_all[rows], rhs_all[rows]
    s = 1.0 / np.linalg.norm(A, axis=1)  # row equilibration (m/s² next to rad/s² and N rows)
    As = A * s[:, None]
    if len(rows) == A.shape[1]:
        u = np.linalg.solve(As, r * s)
    else:
        u = np.linalg.lstsq(As, r * s, rcond=None)[0]  # minimum-norm exact solution (full row rank)
    qdd = a0 + G @ u
    F = F0 + FG @ u
    th0, row = socket_angle_row(full)
    tau, td, tdd = phase_from_state(om, g, full, q, v, qdd)
    names = tuple(OUTPUT_NAMES[i] if i < k else f"force_{force_targets[i - k][0]}" for i in rows)
    return MultiContactLaw(u=u, rows=names, qdd=qdd, F=F,
                           F_f_world=_socket_rotation(th0 + q @ row) @ F[-3:],
                           phase=PhaseSignal(float(tau), float(td), float(tdd)), A_scaled=As)


class MultiContactController:
    """Run-1 controller of the multi-contact simulation: the full-system law on every domain
    (:func:`multicontact_law`). Called as ``controller(t, q, v, domain, context=ctx)``.

    Parameters
    ----------
    models : SystemModels
    gait : Gait
    unload_time : float or None
        Double support (s): with a value, the trailing foot's ground forces (normal and tangential) ramp
        linearly from their value at the start of double support to zero over this time (force outputs), so
        the trailing foot lifts then (its lift guard) at a constant friction ratio. None: no force output (the outputs alone, minimum-norm in double support).
    """

    def __init__(self, models: SystemModels, gait: Gait, unload_time: float | None = None):
        if unload_time is not None and not unload_time > 0.0:
            raise ValueError(f"unload_time must be > 0 s or None, got {unload_time!r}")
        self.models, self.gait, self.unload_time = models, gait, unload_time
        # the trailing forces at the start of each double-support domain, keyed by (start time, domain): a
        # function of the run, so u stays a function of the controller's arguments when the recorder replays it
        self._start_forces: dict = {}

    def _targets(self, t, q, v, domain, context):
        trail = "l" if domain.step_side == "r" else "r"
        idx = [i for i, r in enumerate(domain.rows) if r[0] == trail]  # x rows too: the friction ratio stays
        key = (round(context.t_start, 12), domain)
        if key not in self._start_forces:
            law = multicontact_law(self.models, self.gait, q, v, domain, context)
            fy = sum(float(law.F[i]) for i in idx if domain.rows[i][2] == 1)
            self._start_forces[key] = [float(law.F[i]) if fy > 0.0 else 0.0 for i in idx]
        s = 1.0 - (t - context.t_start) / self.unload_time
        return tuple((i, f0 * s) for i, f0 in zip(idx, self._start_forces[key]))

    def __call__(self, t, q, v, domain, context=None):
        """u (6,) N·m at (q, v) on ``domain`` (a :class:`~mocap_id.simulate.multicontact.ContactDomain`)."""
        if context is None:
            raise ValueError("the multi-contact controller needs the flow context")
        ft = ()
        if self.unload_time is not None and domain.double_support:
            ft = self._targets(t, q, v, domain, context)
        return multicontact_law(self.models, self.gait, q, v, domain, context, ft).u


def _sub_terms(sub: RigidModel, q_bar, v_bar, points):
    """Subsystem KKT columns with the prosthesis foot's contact points ``points`` held: θ̄̈ = a₀ + G_u ū +
    G_F F_f (F_f world axes on the base), as :func:`mocap_id.dynamics.subsystem_constrained.subsystem_terms`
    but for a heel, toe or flat prosthesis foot."""
    n = sub.nv
    m, data = sub.model, sub.data()
    D = mass_matrix(sub, data, q_bar)
    H = pin.nonLinearEffects(m, data, q_bar, v_bar).copy()
    pin.forwardKinematics(m, data, q_bar, v_bar, np.zeros(n))
    pin.computeJointJacobians(m, data, q_bar)
    phase = {frozenset(): "swing", frozenset({"heel"}): "heel", frozenset({"toe"}): "toe",
             frozenset({"heel", "toe"}): "flat"}[frozenset(points)]
    rows, drift = [], []
    for p, a in _ROWS[phase]:
        fid = sub.frame_id[f"foot_{sub.spec.side}_{p}"]
        rows.append(pin.getFrameJacobian(m, data, fid, LWA)[a])
        drift.append(pin.getFrameClassicalAcceleration(m, data, fid, LWA).linear[a])
    J = np.array(rows).reshape(-1, n)
    c, ms = J.shape[0], sub.B.shape[1]
    K = np.block([[D, -J.T], [J, np.zeros((c, c))]])
    rhs = np.zeros((n + c, 1 + ms + 3))
    rhs[:n, 0], rhs[n:, 0] = -H, -np.array(drift)
    rhs[:n, 1:1 + ms] = sub.B
    rhs[np.arange(3), 1 + ms + np.arange(3)] = 1.0  # J̄_fᵀ = [I₃; 0]
    sol = np.linalg.solve(K, rhs)
    return sol[:n, 0], sol[:n, 1:1 + ms], sol[:n, 1 + ms:]


def subsystem_contact_law(models: SystemModels, gait: Gait, gd: str, X: SubsystemInputs, points,
                          phase: PhaseSignal | None) -> np.ndarray:
    """ū_s(𝒳) (eq. 10 / 24) from the subsystem model alone, with the prosthesis foot holding ``points``
    (a subset of {"heel", "toe"}). ``phase``: None in pt (τ from the prosthesis joints), the measured 𝒯 in pw.

    Returns ū (m_s,) N·m."""
    sub = models.sub
    om = output_map(models.full, gd)
    g = gait.domain(gd)
    q_bar, v_bar = X.q_bar, X.v_bar
    od = output_dynamics(om, g, sub, q_bar, v_bar, gait.eps, phase, rows=om.separable_names)
    a0, G_u, G_F = _sub_terms(sub, q_bar, v_bar, points)
    u, _, _ = scaled_solve(od.K @ G_u, -(od.K @ (a0 + G_F @ X.F_f) + od.b - od.mu))
    return u


def theorem_difference(models: SystemModels, gait: Gait, q: np.ndarray, v: np.ndarray, d, context) -> float:
    """max |u_s(full law) − ū_s(𝒳, 𝒯)| (N·m) at one state of multi-contact domain ``d`` (Theorems 1–2):
    𝒳 built from the full state with the F_f the full law produces; 𝒯 measured in pw (τ̈ from that motion)."""
    law = multicontact_law(models, gait, q, v, d, context)
    gd = gait_domain(models, d)
    X = subsystem_inputs_from_full(models.full, q, v, law.F_f_world)
    ub = subsystem_contact_law(models, gait, gd, X, d.points(models.side), None if gd == "pt" else law.phase)
    _, pos_s = _input_split(models.full)
    return float(np.max(np.abs(law.u[pos_s] - ub)))
