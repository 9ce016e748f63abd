"""Gait from data: Bézier outputs and v_hip fitted to one stride of joint-coordinate samples (issue 4 item 4).

Arrays in, :class:`~mocap_id.control.gait.Gait` out; no files (math core). The caller maps a trial onto the
amputee model first (intact-side angles on the intact leg, the other side's on the residual hip and prosthesis
knee/ankle; :mod:`mocap_id.app.sample_gait` does it for the bundled sample) and cuts the stride into the two domains:
pt from a prosthesis-side strike to the next intact strike, pw from there to the next prosthesis strike.

Per domain (docs/THEORY.md §Impacts and flat foot and §Pitfalls 4–7):

1. **Flat stance foot.** The model's stance foot is flat, a real one is not (heel strike, heel off). Each
   sample's stance ankle is changed by the stance foot's world pitch so that the foot is level and every other
   segment keeps its world orientation: the stance calf output is then the stance shank's lean.
2. **End configurations** q⁻ (τ = 1, both feet flat on the ground): the configuration nearest to the data's
   last sample (least joint-angle change of stance ankle, stance knee, swing hip and swing knee; damped
   minimum-norm Gauss–Newton, since the knees are near straight there, lesson 5) with the swing foot level and
   its sole point on the ground at the step length of the data's last sample; the stance hip is the data's.
   A real touchdown has the trailing heel up, so the data's own last sample does not close with flat feet
   (lesson 4); δp⁻ is δp_hip of this configuration. The start configuration q⁺ of a domain is the other
   domain's q⁻ with the legs' roles swapped (q⁺ = q⁻ at a plastic impact), and δp⁺ is its δp_hip, so τ⁺ = 0
   exactly (the data's own start value is reported as ``p_plus_data``).
3. **Swing foot angle, not ankle** (lesson 6). The swing-foot pitch φ is a fixed linear combination of the
   six joint angles (planar chain, stance foot level); with θ_sk = ((L_s + L_t)θ_sa − δp)/L_t and δp linear in
   τ, φ(τ) is a degree-M Bézier whenever the outputs are. So the fit fits (calf, stance hip, swing hip, swing
   knee, φ) by constrained least squares (exact values at τ = 0 and 1, :func:`~mocap_id.control.bezier.fit_bezier`)
   and derives the swing-ankle coefficients from φ's exactly.
4. **v_hip** = (δp⁻ − δp⁺)/T, the data's mean forward hip speed over the domain (m/s).

Nothing here makes the gait physically valid: it is not impact invariant and, as
docs/THEORY.md §Pitfalls 9 predicts, a flat-foot gait with a constant hip-velocity target drives the centre of
pressure out of the sole. That is the gait optimizer's job; this fit is its starting point.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mocap_id.control.bezier import BezierEquality, bernstein_basis, fit_bezier
from mocap_id.control.gait import DEFAULT_DEGREE, DEFAULT_EPS, DOMAINS, Y2_NAMES, DomainGait, Gait
from mocap_id.control.outputs import OutputMap, output_map
from mocap_id.control.states import stance_side
from mocap_id.errors import ValidationError
from mocap_id.model.build import RigidModel

#: Newton tolerance of the touchdown inverse kinematics (m): rounding level for ~1 m lever arms.
IK_TOL_M = 1e-12
#: Levenberg–Marquardt damping of the touchdown IK (m²): negligible against JᵀJ ~ 0.1 m² away from a straight
#: knee, it keeps the step bounded when the knee is straight (JᵀJ singular).
IK_DAMPING = 1e-8


def _other(side: str) -> str:
    return "l" if side == "r" else "r"


def _pitch(R: np.ndarray) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))


def _sole(full: RigidModel, data, q: np.ndarray, side: str) -> tuple[np.ndarray, float]:
    """World (x, y) (m) and pitch (rad) of a foot's sole frame."""
    pin.framesForwardKinematics(full.model, data, q)
    M = data.oMf[full.frame_id[f"foot_{side}_sole"]]
    return M.translation[:2].copy(), _pitch(M.rotation)


def foot_pitch_coefficients(full: RigidModel, side: str) -> np.ndarray:
    """c (nv,) with pitch of foot ``side`` = c · q exactly (planar chain of revolute z joints; sole level at
    q = 0). Found by unit perturbations of the neutral pose; every entry is 0 or ±1."""
    data = full.data()
    c = np.zeros(full.nv)
    for i in range(full.nv):
        e = np.zeros(full.nv)
        e[i] = 0.1
        c[i] = round(_sole(full, data, e, side)[1] / 0.1, 6)
    return c


def level_stance_foot(full: RigidModel, q: np.ndarray, domain: str) -> np.ndarray:
    """Samples q (n, nv) with the stance ankle changed so the stance foot is level, other segments' world
    orientations unchanged, socket coordinates zeroed (rad, m)."""
    q = np.array(q, dtype=float, copy=True)
    side = stance_side(full, domain)
    c = foot_pitch_coefficients(full, side)
    ia = full.index[f"ankle_{side}"]
    for i in ("socket_x", "socket_y", "socket_rz"):
        if i in full.index:
            q[..., full.index[i]] = 0.0
    q[..., ia] -= (q @ c) / c[ia]
    return q


def _placed(full: RigidModel, q: np.ndarray, side: str) -> np.ndarray:
    """q with the base pitch and position set so foot ``side`` is level with its sole point at the origin."""
    q = q.copy()
    data = full.data()
    q[full.index["base_rz"]] -= _sole(full, data, q, side)[1]
    p, _ = _sole(full, data, q, side)
    q[full.index["base_x"]] -= p[0]
    q[full.index["base_y"]] -= p[1]
    return q


def touchdown_configuration(full: RigidModel, q: np.ndarray, domain: str, step_length: float,
                            max_iter: int = 100) -> np.ndarray:
    """The τ = 1 configuration nearest to ``q``: stance foot level with its sole point at the origin, swing
    foot level with its sole point at (``step_length``, 0).

    The stance ankle, stance knee, swing hip and swing knee move by the least joint-angle change (damped
    minimum-norm Gauss–Newton, dx = −Jᵀ(JJᵀ + λI)⁻¹r, λ = :data:`IK_DAMPING`); the swing ankle follows from
    the level swing foot; the stance hip and the trunk-to-thigh relation are kept. A real touchdown has the
    trailing heel up and the stance leg shorter than a flat foot allows (lesson 4), so the data's own last
    sample generally does not close: this is the smallest change that does.

    Parameters
    ----------
    full : RigidModel
    q : ndarray, shape (nv,)
        Starting point (the data's last sample, stance foot levelled).
    domain : {"pt", "pw"}
    step_length : float
        Forward sole-to-sole distance at touchdown, m.

    Raises
    ------
    ValidationError
        If the constraints cannot be met (residual above :data:`IK_TOL_M` after ``max_iter`` steps).
    """
    s = stance_side(full, domain)
    w = _other(s)
    data = full.data()
    cw = foot_pitch_coefficients(full, w)
    free = [full.index[f"ankle_{s}"], full.index[f"knee_{s}"], full.index[f"hip_{w}"], full.index[f"knee_{w}"]]
    ia_w = full.index[f"ankle_{w}"]
    target = np.array([step_length, 0.0])

    def closed(x):
        """Level the stance foot by the base pitch, its sole point at the origin; level the swing foot by its
        ankle."""
        x = _placed(full, x, s)
        x[ia_w] -= _sole(full, data, x, w)[1] / cw[ia_w]
        return x

    x = closed(np.asarray(q, float))
    r = _sole(full, data, x, w)[0] - target
    for _ in range(max_iter):
        if np.max(np.abs(r)) < IK_TOL_M:
            break
        J = np.empty((2, len(free)))
        for k, i in enumerate(free):
            e = x.copy()
            e[i] += 1e-7
            J[:, k] = (_sole(full, data, closed(e), w)[0] - target - r) / 1e-7
        dx = -J.T @ np.linalg.solve(J @ J.T + IK_DAMPING * np.eye(2), r)
        x[free] += dx
        x = closed(x)
        r = _sole(full, data, x, w)[0] - target
    else:
        raise ValidationError(f"{domain}: no flat-foot touchdown at step length {step_length:.3f} m near the data "
                              f"(residual {np.max(np.abs(r)):.2e} m)")
    return x


def _y2(om: OutputMap, full: RigidModel, q: np.ndarray) -> np.ndarray:
    return np.asarray(q, float) @ om.y2_jacobian(full).T


@dataclass(frozen=True)
class DomainFit:
    """What one domain's fit did (units: rad, m, s).

    Attributes
    ----------
    tau : ndarray, shape (n,)
        Phase of each data sample.
    data : ndarray, shape (n, 5)
        The data's outputs (stance foot levelled), rows :data:`Y2_NAMES`.
    fitted : ndarray, shape (n, 5)
        The Bézier outputs at ``tau``.
    rms : dict of str to float
        RMS of fitted − data per output, rad.
    swing_foot_rms : float
        RMS of the fitted swing-foot pitch against the data's, rad.
    q_minus : ndarray, shape (nv,)
        The designed touchdown configuration (τ = 1).
    step_length : float
        m.
    duration : float
        s.
    p_plus_data : float
        δp_hip of the data's first sample (δp⁺ itself comes from the previous touchdown), m.
    """

    tau: np.ndarray
    data: np.ndarray
    fitted: np.ndarray
    rms: dict
    swing_foot_rms: float
    q_minus: np.ndarray
    step_length: float
    duration: float
    p_plus_data: float


@dataclass(frozen=True)
class GaitFit:
    """A fitted :class:`Gait` and the per-domain :class:`DomainFit` reports."""

    gait: Gait
    pt: DomainFit
    pw: DomainFit

    @property
    def max_rms(self) -> float:
        """Largest per-output RMS over both domains, rad."""
        return max(max(f.rms.values()) for f in (self.pt, self.pw))


def _linear_alpha(a: float, b: float, M: int) -> np.ndarray:
    """Bézier coefficients of a + b τ at degree M (degree elevation of a line: α_k = a + b k/M)."""
    return a + b * np.arange(M + 1) / M


def fit_gait(full: RigidModel, samples: Mapping[str, tuple[np.ndarray, np.ndarray]], *,
             degree: int = DEFAULT_DEGREE, eps: float = DEFAULT_EPS, notes: str = "") -> GaitFit:
    """Fit both domains' Bézier outputs and v_hip to one stride of joint-coordinate samples.

    Parameters
    ----------
    full : RigidModel
        The full-system model the gait is for (its leg lengths set δp_hip and the touchdown geometry).
    samples : mapping {"pt": (t, q), "pw": (t, q)}
        Per domain, sample times t (n,) in s and joint coordinates q (n, nv) of ``full`` (rad, m), from the
        domain's start impact to its end impact; socket columns are ignored.
    degree : int
        Bézier degree M (default 6, docs/FORMATS.md §Defaults).
    eps : float
        Controller gain stored in the gait, 1/s.
    notes : str
        Provenance, stored in the gait.

    Returns
    -------
    GaitFit
    """
    if set(samples) != set(DOMAINS):
        raise ValidationError(f"samples must have exactly the domains {DOMAINS}; got {sorted(samples)}")
    prep = {}
    data = full.data()
    for d in DOMAINS:
        t, q = (np.asarray(a, float) for a in samples[d])
        if q.ndim != 2 or q.shape[1] != full.nv or t.shape != (q.shape[0],) or q.shape[0] < degree + 2:
            raise ValidationError(f"{d}: need t (n,) and q (n, {full.nv}) with n >= {degree + 2}; got {t.shape}, "
                                  f"{q.shape}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
            raise ValidationError(f"{d}: samples must be finite with increasing times")
        ql = level_stance_foot(full, q, d)
        s = stance_side(full, d)
        last = _placed(full, ql[-1], s)
        L = float(_sole(full, data, last, _other(s))[0][0])
        prep[d] = (t, ql, L, touchdown_configuration(full, ql[-1], d, L))
    out = {}
    M = int(degree)
    for d in DOMAINS:
        t, ql, L, q_minus = prep[d]
        q_plus = prep["pw" if d == "pt" else "pt"][3]
        om = output_map(full, d)
        s = stance_side(full, d)
        w = _other(s)
        hip = om.hip_row(full)
        p_plus, p_minus = float(q_plus @ hip), float(q_minus @ hip)
        tau = (ql @ hip - p_plus) / (p_minus - p_plus)
        Y = _y2(om, full, ql)
        # swing-foot pitch φ = c·θ over joints (stance foot level): the swing-foot pitch minus the stance one
        c = foot_pitch_coefficients(full, w) - foot_pitch_coefficients(full, s)
        phi = ql @ c
        sh, sk, sa = (full.index[n] for n in om.stance)
        nsh, nsk, nsa = (full.index[n] for n in om.nonstance)
        Ls, Lt = om.shank_length, om.thigh_length
        fit_cols = np.column_stack([Y[:, :4], phi])
        y0 = np.append(_y2(om, full, q_plus)[:4], q_plus @ c)
        y1 = np.append(_y2(om, full, q_minus)[:4], q_minus @ c)
        A5 = fit_bezier(tau, fit_cols, M, [BezierEquality(0.0, 0, y0), BezierEquality(1.0, 0, y1)])
        # derive the swing ankle: φ = c_sa θ_sa + c_sk θ_sk + c_sh θ_sh + c_nsh θ_nsh + c_nsk θ_nsk + c_nsa θ_nsa
        a_dp = _linear_alpha(p_plus, p_minus - p_plus, M)
        a_sk = ((Ls + Lt) * A5[0] - a_dp) / Lt
        a_nsa = (A5[4] - c[sa] * A5[0] - c[sk] * a_sk - c[sh] * A5[1] - c[nsh] * A5[2] - c[nsk] * A5[3]) / c[nsa]
        alpha = np.vstack([A5[:4], a_nsa])
        Phi = bernstein_basis(tau, M)
        fitted = Phi @ alpha.T
        rms = {n: float(np.sqrt(np.mean((fitted[:, j] - Y[:, j]) ** 2))) for j, n in enumerate(Y2_NAMES)}
        out[d] = (DomainGait(alpha=alpha, v_hip=(p_minus - p_plus) / (t[-1] - t[0]), p_plus=p_plus,
                             p_minus=p_minus),
                  DomainFit(tau=tau, data=Y, fitted=fitted, rms=rms,
                            swing_foot_rms=float(np.sqrt(np.mean((Phi @ A5[4] - phi) ** 2))), q_minus=q_minus,
                            step_length=L, duration=float(t[-1] - t[0]), p_plus_data=float(ql[0] @ hip)))
    gait = Gait(pt=out["pt"][0], pw=out["pw"][0], degree=M, eps=eps, notes=notes)
    return GaitFit(gait=gait, pt=out["pt"][1], pw=out["pw"][1])
