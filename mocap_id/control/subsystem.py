"""The separable subsystem law ū_s(𝒳) (paper eqs. 10 and 24), from the subsystem model alone.

ū_s uses ``SystemModels.sub`` only: 𝒳 = (θ̄_B, θ̄̇_B, x_s, F_f) — socket world pose and velocity, prosthesis
joint states, the socket wrench in world axes (eq. 9; paper Sec. III-B) — plus 𝒯 in pw. The subsystem base is
free, driven by F_f (:mod:`mocap_id.dynamics.subsystem_constrained`): θ̄̈ = ā₀ + Ḡ_u ū + Ḡ_F F_f, with the
prosthesis-foot reaction F̄ eliminated in pt. So ū is affine in F_f (and in τ̈ in pw): ū = c + K_F F_f + k_τ τ̈
(:class:`SubsystemLaw`), which is what a simulator needs to close the F_f–u loop exactly
(:func:`~mocap_id.control.theorem_mode.theorem_mode_inputs`, docs/THEORY.md §Algebraic loop).
:func:`subsystem_inputs_from_full` is the map 𝒳 = T(x) from a full-system state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.control.affine import _state, scaled_solve
from mocap_id.control.gait import Gait
from mocap_id.control.outputs import OutputDynamics, OutputMap, PhaseSignal, output_dynamics
from mocap_id.dynamics.inverse import socket_kinematics
from mocap_id.dynamics.subsystem_constrained import SubsystemTerms, subsystem_terms
from mocap_id.errors import ValidationError
from mocap_id.model.build import RigidModel


@dataclass(frozen=True)
class SubsystemInputs:
    """𝒳 = (θ̄_B, θ̄̇_B, x_s, F_f): what the prosthesis measures (eq. 9; paper Sec. III-B).

    Attributes
    ----------
    socket_pose : ndarray, shape (3,)
        θ̄_B: socket-frame world position (m) and orientation about +z (rad). Only the orientation enters the
        dynamics; in pt it can also come from the prosthesis joints by kinematics from the flat foot.
    socket_velocity : ndarray, shape (3,)
        θ̄̇_B: socket origin velocity in world axes (m/s) and angular velocity (rad/s) (thigh IMU).
    q_s, v_s : ndarray, shape (m_s,)
        Prosthesis joint angles (rad) and velocities (rad/s).
    F_f : ndarray, shape (3,)
        Socket wrench by the residual limb on the prosthesis, world axes: Fx, Fy (N), Mz about the socket
        origin (N·m) (load cell, rotated by the socket orientation).
    """

    socket_pose: np.ndarray
    socket_velocity: np.ndarray
    q_s: np.ndarray
    v_s: np.ndarray
    F_f: np.ndarray

    def __post_init__(self) -> None:
        for k, n in (("socket_pose", 3), ("socket_velocity", 3), ("q_s", None), ("v_s", None), ("F_f", 3)):
            a = np.array(getattr(self, k), dtype=float).reshape(-1)
            if (n is not None and a.shape != (n,)) or not np.all(np.isfinite(a)):
                raise ValidationError(f"subsystem input {k} must be a finite vector"
                                      + (f" of length {n}" if n else "") + f"; got {getattr(self, k)!r}")
            a.setflags(write=False)
            object.__setattr__(self, k, a)
        if self.q_s.shape != self.v_s.shape:
            raise ValidationError(f"q_s and v_s must have the same length; got {self.q_s.shape}, {self.v_s.shape}")

    @property
    def q_bar(self) -> np.ndarray:
        """θ̄ = (θ̄_B, θ_s), shape (3 + m_s,), m and rad."""
        return np.concatenate([self.socket_pose, self.q_s])

    @property
    def v_bar(self) -> np.ndarray:
        """θ̄̇ = (θ̄̇_B, θ̇_s), shape (3 + m_s,), m/s and rad/s."""
        return np.concatenate([self.socket_velocity, self.v_s])


@dataclass(frozen=True)
class SubsystemLaw:
    """ū_s(𝒳) (eq. 10 / 24) and its affine form ū = c + K_F F_f + k_τ τ̈.

    Attributes
    ----------
    u_bar : ndarray, shape (m_s,)
        Prosthesis torques at the given F_f (and τ̈), N·m; order ``names``.
    names : tuple of str
    c : ndarray, shape (m_s,)
        ū at F_f = 0 and τ̈ = 0, N·m.
    K_F : ndarray, shape (m_s, 3)
        ∂ū/∂F_f (N·m per N, per N·m).
    k_tau : ndarray, shape (m_s,)
        ∂ū/∂τ̈ (N·m·s²); zero in pt (τ from the prosthesis states).
    A : ndarray, shape (m_s, m_s)
        Ā_s = K_s Ḡ_u.
    cond_A, cond_A_scaled : float
    qdd_bar : ndarray, shape (nv_sub,)
        θ̄̈ the subsystem dynamics give under u_bar and F_f (base included).
    F_bar : ndarray, shape (3,) or (0,)
        Eliminated prosthesis-foot reaction (pt), world axes at the sole point.
    outputs : OutputDynamics
        Separable outputs only.
    terms : SubsystemTerms
    """

    u_bar: np.ndarray
    names: tuple[str, ...]
    c: np.ndarray
    K_F: np.ndarray
    k_tau: np.ndarray
    A: np.ndarray
    cond_A: float
    cond_A_scaled: float
    qdd_bar: np.ndarray
    F_bar: np.ndarray
    outputs: OutputDynamics
    terms: SubsystemTerms

    def at(self, F_f: np.ndarray, tau_ddot: float = 0.0) -> np.ndarray:
        """ū for another F_f (world axes) and τ̈ at the same state."""
        return self.c + self.K_F @ np.asarray(F_f, float) + self.k_tau * tau_ddot


def subsystem_law(sub: RigidModel, om: OutputMap, gait: Gait, X: SubsystemInputs,
                  phase: PhaseSignal | None = None) -> SubsystemLaw:
    """The separable subsystem law ū_s(𝒳) (pt, eq. 10) or ū_s(𝒳, 𝒯) (pw, eq. 24), from the subsystem alone.

    Parameters
    ----------
    sub : RigidModel
        Subsystem model: world-axis planar base at the socket + prosthesis joints (``SystemModels.sub``).
    om : OutputMap
        Output definitions of the domain (``om.domain``); only the separable rows are used. For pt these read
        the prosthesis knee and ankle and the lengths of δp_hip; nothing of the human dynamics.
    gait : Gait
    X : SubsystemInputs
    phase : PhaseSignal, optional
        pw: the measured 𝒯 (required). pt: None (τ_pt from the prosthesis joints), or a measured 𝒯.

    Notes
    -----
    pt: the flat prosthesis foot is the constraint J̄ and F̄ is eliminated with F_f a known wrench. pw: no
    constraint. In both, the subsystem base is free and driven by F_f (θ̄̈_B is not an input).
    """
    domain = om.domain
    if domain == "pw" and phase is None:
        raise ValidationError("pw: the subsystem law needs the measured phase 𝒯 = (τ, τ̇, τ̈) from the human "
                              "stance leg (eq. 24)")
    if X.q_s.shape != (sub.nv - 3,):
        raise ValidationError(f"q_s must have {sub.nv - 3} entries for subsystem '{sub.spec.name}', got "
                              f"{X.q_s.shape}")
    q_bar, v_bar = X.q_bar, X.v_bar
    g = gait.domain(domain)
    od = output_dynamics(om, g, sub, q_bar, v_bar, gait.eps, phase, rows=om.separable_names)
    t = subsystem_terms(sub, q_bar, v_bar, stance=(domain == "pt"))
    K = od.K
    A = K @ t.G_u
    tdd0 = 0.0 if phase is None else phase.tau_ddot
    b0 = od.b - od.b_tau * tdd0  # drift at τ̈ = 0
    rhs = np.column_stack([-(K @ t.a0 + b0 - od.mu), -(K @ t.G_F), -od.b_tau])
    sol, cA, cAs = scaled_solve(A, rhs)
    c, K_F, k_tau = sol[:, 0], sol[:, 1:4], sol[:, 4]
    u_bar = c + K_F @ X.F_f + k_tau * tdd0
    return SubsystemLaw(u_bar=u_bar, names=tuple(sub.names[i] for i in sub.actuated), c=c, K_F=K_F, k_tau=k_tau,
                        A=A, cond_A=cA, cond_A_scaled=cAs, qdd_bar=t.qdd(u_bar, X.F_f),
                        F_bar=t.foot_reaction(u_bar, X.F_f), outputs=od, terms=t)


def subsystem_inputs_from_full(full: RigidModel, q: np.ndarray, v: np.ndarray,
                               F_f_world: np.ndarray) -> SubsystemInputs:
    """𝒳 = T(x) (paper Sec. III-B): socket pose and velocity by the full model's forward kinematics, the
    prosthesis joint states, and the given world-axis socket wrench."""
    q, v = _state(full, q, v)
    sk = socket_kinematics(full, q, v, np.zeros_like(v))
    s_idx = full.group("s")
    return SubsystemInputs(socket_pose=sk.pose[0], socket_velocity=sk.velocity[0], q_s=q[s_idx], v_s=v[s_idx],
                           F_f=F_f_world)
