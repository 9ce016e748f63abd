"""Constraint-consistent states of the two walking domains (for checks and initial conditions).

A state of domain pt/pw is *consistent* when the socket coordinates and their velocities are 0, the stance
foot is flat with its sole point on the ground, and the stance sole does not move (J θ̇ = 0 for the six
constraint rows of :func:`mocap_id.dynamics.constrained.constraint_jacobian`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mocap_id.control.bezier import bezier_derivatives
from mocap_id.control.gait import DOMAINS, Gait
from mocap_id.control.outputs import output_map
from mocap_id.dynamics.constrained import constraint_jacobian
from mocap_id.errors import ValidationError
from mocap_id.model.build import RigidModel, SystemModels


def stance_side(full: RigidModel, domain: str) -> str:
    """Side ("l"/"r") of the stance foot in ``domain``: the prosthesis side in pt, the other in pw."""
    if domain not in DOMAINS:
        raise ValidationError(f"domain must be one of {', '.join(DOMAINS)}; got {domain!r}")
    s = full.spec.side
    return s if domain == "pt" else ("l" if s == "r" else "r")


def _place_stance_foot(full: RigidModel, q: np.ndarray, side: str, x_sole: float = 0.0) -> np.ndarray:
    """Adjust base pitch so the stance foot is level, then the base position so its sole point is at
    (x_sole, 0). Every foot angle moves one-for-one with the base pitch (planar chain)."""
    q = q.copy()
    data = full.data()
    fid = full.frame_id[f"foot_{side}_sole"]
    pin.framesForwardKinematics(full.model, data, q)
    R = data.oMf[fid].rotation
    q[full.index["base_rz"]] -= np.arctan2(R[1, 0], R[0, 0])
    pin.framesForwardKinematics(full.model, data, q)
    p = data.oMf[fid].translation
    q[full.index["base_x"]] += x_sole - p[0]
    q[full.index["base_y"]] -= p[1]
    return q


def _base_velocity(full: RigidModel, q: np.ndarray, v: np.ndarray, side: str) -> np.ndarray:
    """Set the base velocities so the stance sole is at rest (socket velocities must already be 0)."""
    v = v.copy()
    J, _ = constraint_jacobian(full, full.data(), q, v, side)
    base = full.indices(("base_x", "base_y", "base_rz"))
    rest = np.setdiff1d(np.arange(full.nv), base)
    v[base] = np.linalg.solve(J[:3, base], -J[:3, rest] @ v[rest])
    return v


def gait_state(models: SystemModels, domain: str, gait: Gait, tau: float, y_offset=None,
               y2_dot_offset=None, x_sole: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The consistent state at phase ``tau`` of the gait, optionally off it by given output errors.

    The six joint angles follow from τ and the five y2 outputs: y2ᵃ = y2ᵈ(τ) + offset gives θ_sa, θ_sh, θ_nsh,
    θ_nsk, θ_nsa, and δp_hip(θ) = δp⁺ + τ(δp⁻ − δp⁺) gives θ_sk. Velocities: y1ᵃ = v_hip + offset, hence
    τ̇ = y1ᵃ/(δp⁻ − δp⁺), and ẏ2ᵃ = ∂y2ᵈ/∂τ τ̇ + offset. The base is placed so the stance foot is flat with its
    sole point at (x_sole, 0) and at rest.

    Parameters
    ----------
    models : SystemModels
    domain : {"pt", "pw"}
    gait : Gait
    tau : float
        Phase (not clamped).
    y_offset : ndarray, shape (6,), optional
        Output errors (y1 m/s, y2 rad) the state should have; default 0.
    y2_dot_offset : ndarray, shape (5,), optional
        ẏ2 errors, rad/s; default 0.
    x_sole : float
        Forward position of the stance sole point, m.

    Returns
    -------
    q, v : ndarray, shape (12,)
        With outputs y = ``y_offset`` and ẏ2 = ``y2_dot_offset`` (phase from the state).
    """
    full = models.full
    om = output_map(full, domain)
    g = gait.domain(domain)
    dy = np.zeros(6) if y_offset is None else np.asarray(y_offset, float)
    dyd = np.zeros(5) if y2_dot_offset is None else np.asarray(y2_dot_offset, float)
    if dy.shape != (6,) or dyd.shape != (5,):
        raise ValidationError(f"y_offset must have 6 entries and y2_dot_offset 5; got {dy.shape}, {dyd.shape}")
    y2d, d1, _ = bezier_derivatives(g.alpha, float(tau))
    y2 = y2d + dy[1:]
    y1a = g.v_hip + dy[0]
    tau_dot = y1a / g.phase_span
    y2_dot = d1 * tau_dot + dyd
    sh, sk, sa = om.stance
    nsh, nsk, nsa = om.nonstance
    Ls, Lt = om.shank_length, om.thigh_length
    q = np.zeros(full.nv)
    v = np.zeros(full.nv)
    for name, val, rate in zip((sa, sh, nsh, nsk, nsa), y2, y2_dot):
        q[full.index[name]], v[full.index[name]] = val, rate
    dp = g.p_plus + float(tau) * g.phase_span
    q[full.index[sk]] = ((Ls + Lt) * q[full.index[sa]] - dp) / Lt
    v[full.index[sk]] = ((Ls + Lt) * v[full.index[sa]] - y1a) / Lt
    side = stance_side(full, domain)
    q = _place_stance_foot(full, q, side, x_sole)
    return q, _base_velocity(full, q, v, side)


def random_consistent_state(models: SystemModels, domain: str,
                            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random consistent state, independent of any gait: hips U(±0.5) rad, knees U(0, 1) rad, ankles
    U(±0.35) rad, joint velocities N(0, 1.5) rad/s; then the stance foot placed flat at the origin and the base
    velocities solved so it is at rest."""
    full = models.full
    q = np.zeros(full.nv)
    v = np.zeros(full.nv)
    f = set(full.group("f").tolist())
    for n, i in full.index.items():
        if n.startswith("hip_"):
            q[i] = rng.uniform(-0.5, 0.5)
        elif n.startswith("knee_"):
            q[i] = rng.uniform(0.0, 1.0)
        elif n.startswith("ankle_"):
            q[i] = rng.uniform(-0.35, 0.35)
        if i not in f and not n.startswith("base_"):
            v[i] = rng.normal(0.0, 1.5)
    side = stance_side(full, domain)
    q = _place_stance_foot(full, q, side)
    return q, _base_velocity(full, q, v, side)
