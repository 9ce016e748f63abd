"""The gait on its zero-dynamics manifold: the whole motion of one domain from the outputs alone.

In a walking domain the stance foot is flat (3 holonomic constraints) and the socket rigid (3 more), leaving 6
degrees of freedom for 6 actuators: the model is fully actuated. On the surface where every output is zero
(y1 = 0, y2 = 0, ẏ2 = 0) the state is a function of the phase alone (docs/THEORY.md §Periodic orbits;
issue 6 item 4):

* the five relative-degree-2 outputs give θ_sa, θ_sh, θ_nsh, θ_nsk, θ_nsa = y2ᵈ(τ) (rad);
* the phase gives the stance knee through δp_hip(θ) = δp⁺ + τ(δp⁻ − δp⁺) (:mod:`mocap_id.control.outputs`);
* y1 = 0 holds δṗ_hip = v_hip, so τ̇ = v_hip/(δp⁻ − δp⁺) is constant and τ̈ = 0;
* the base follows from the flat stance foot at rest (its pitch is a fixed ±1 combination of the joint angles
  in a planar chain; its position, velocity and acceleration are the negatives of the sole point's with the
  base translation zeroed, because the base translates along world axes first, docs/NOTATION.md §Conventions).

Inverse dynamics with the stance-foot wrench solved from the base rows (single support is exactly determined,
:func:`mocap_id.dynamics.inverse.full_system_id`) then gives the torques, the ground reaction and its centre of
pressure, and the socket wrench at any phase — the quantities a gait must keep within limits. A closed-loop
simulation that starts on this surface stays on it (feedback linearization, exact tracking), so when the impact
map also lands on it (hybrid invariance) the simulated periodic orbit *is* this trajectory.

Time along the domain is t = τ (δp⁻ − δp⁺)/v_hip.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from mocap_id.control.bezier import bernstein_basis, bezier_derivatives
from mocap_id.control.fit import foot_pitch_coefficients
from mocap_id.control.gait import DomainGait, Gait
from mocap_id.control.outputs import output_map
from mocap_id.control.states import stance_side
from mocap_id.dynamics.inverse import PlanarWrench, full_system_id
from mocap_id.dynamics.planar import forward_kinematics
from mocap_id.errors import ValidationError
from mocap_id.model.build import SystemModels


def _other(side: str) -> str:
    return "l" if side == "r" else "r"


@dataclass(frozen=True)
class ManifoldTrajectory:
    """One domain of a gait evaluated on its zero-dynamics manifold at phases ``tau``.

    Attributes
    ----------
    domain : {"pt", "pw"}
    stance_side, swing_side : str
    tau : ndarray, shape (n,)
    time : ndarray, shape (n,)
        t = τ · span / v_hip, s.
    q, v, a : ndarray, shape (n, 12)
        Coordinates, velocities, accelerations of the full model (rad, m; /s; /s²).
    tau_gen : ndarray, shape (n, 12)
        Generalized forces from inverse dynamics: the joint torques at the actuated rows (N·m), the socket
        constraint wrench at the socket rows, ~0 at the base rows (the stance wrench is solved from them).
    actuated : tuple of str
        Names of the actuated coordinates.
    ground : PlanarWrench
        Stance-foot ground reaction (force on the foot, world axes) at its centre of pressure on the sole line.
    ground_sole : ndarray, shape (n, 3)
        The same wrench at the sole point: (F_x, F_y, M_z) — the simulator's constraint-force convention.
    socket_world : ndarray, shape (n, 3)
        F_f in world axes (F_x, F_y N, M_z N·m), by the residual limb on the prosthesis.
    heel_x, toe_x : ndarray, shape (n,)
        Stance heel and toe x (m, world); the stance sole point sits at ``x_sole``.
    swing_points : ndarray, shape (n, 2, 2)
        Swing heel and toe (x, y), m.
    swing_point_velocity : ndarray, shape (n, 2, 2)
        Their velocities, m/s.
    swing_pitch : ndarray, shape (n,)
        Swing-foot pitch, rad (0 = level).
    swing_sole : ndarray, shape (n, 2)
        Swing sole point (x, y), m.
    socket_frame : ndarray, shape (n, 3)
        F_f in the socket frame (along x anterior, y up the pylon; N, N, N·m).
    names : tuple of str
        The full model's coordinate names (columns of q, v, a, tau_gen).
    """

    domain: str
    stance_side: str
    swing_side: str
    tau: np.ndarray
    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau_gen: np.ndarray
    actuated: tuple[str, ...]
    ground: PlanarWrench
    ground_sole: np.ndarray
    socket_world: np.ndarray
    heel_x: np.ndarray
    toe_x: np.ndarray
    swing_points: np.ndarray
    swing_point_velocity: np.ndarray
    swing_pitch: np.ndarray
    swing_sole: np.ndarray
    socket_frame: np.ndarray
    names: tuple[str, ...]

    @property
    def u(self) -> np.ndarray:
        """Joint torques (n, 6) in the order of :attr:`actuated`, N·m."""
        return self.tau_gen[:, self._act]

    @property
    def _act(self) -> np.ndarray:
        return np.array([list(self.names).index(n) for n in self.actuated])

    @property
    def cop_x(self) -> np.ndarray:
        """Centre of pressure x (m, world); NaN where the normal force vanishes."""
        return self.ground.point[:, 0]


def manifold_trajectory(models: SystemModels, gait: Gait | DomainGait, domain: str, tau, *,
                        x_sole: float = 0.0, pitch_coefficients: np.ndarray | None = None) -> ManifoldTrajectory:
    """Evaluate ``domain`` of ``gait`` on its zero-dynamics manifold at phases ``tau`` (all at once).

    Parameters
    ----------
    models : SystemModels
    gait : Gait or DomainGait
        A whole gait (its ``domain`` part is used) or just that domain's outputs.
    domain : {"pt", "pw"}
    tau : array_like, shape (n,)
        Phases (not clamped).
    x_sole : float
        Forward position of the stance sole point (m); the ground is at y = 0.
    pitch_coefficients : ndarray, shape (12,), optional
        c with stance-foot pitch = c · q (entries 0/±1), if the caller has it (an optimizer evaluating the same
        model thousands of times); found by forward kinematics otherwise.
    """
    tau = np.atleast_1d(np.asarray(tau, float))
    if tau.ndim != 1 or not np.all(np.isfinite(tau)):
        raise ValidationError("tau must be a finite 1-D array of phases")
    g = gait if isinstance(gait, DomainGait) else gait.domain(domain)
    y, d1, d2 = bezier_derivatives(g.alpha, tau)  # (n, 5) each
    n = tau.size
    return _on_manifold(models, domain, tau, y, d1, d2, np.full(n, g.v_hip), np.full(n, g.p_plus),
                        np.full(n, g.phase_span), x_sole, pitch_coefficients)


def manifold_trajectories(models: SystemModels, gaits, domain: str, tau, *,
                          pitch_coefficients: np.ndarray | None = None) -> list[ManifoldTrajectory]:
    """:func:`manifold_trajectory` of several gaits of one domain at the same phases ``tau``, in one vectorized
    pass over all (gait, phase) points (an optimizer's finite-difference Jacobian evaluates ~65 gaits at once).

    Returns one :class:`ManifoldTrajectory` per gait, equal to :func:`manifold_trajectory`'s to rounding."""
    tau = np.atleast_1d(np.asarray(tau, float))
    if tau.ndim != 1 or not np.all(np.isfinite(tau)):
        raise ValidationError("tau must be a finite 1-D array of phases")
    gs = [g if isinstance(g, DomainGait) else g.domain(domain) for g in gaits]
    k, n = len(gs), tau.size
    alpha = np.stack([g.alpha for g in gs])  # (k, 5, M + 1)
    M = alpha.shape[2] - 1
    outs = [np.einsum("nm,kjm->knj", bernstein_basis(tau, M, r), alpha).reshape(k * n, -1) for r in range(3)]
    per_point = [np.repeat([getattr(g, a) for g in gs], n) for a in ("v_hip", "p_plus", "phase_span")]
    tr = _on_manifold(models, domain, np.tile(tau, k), *outs, *per_point, 0.0, pitch_coefficients)
    return [_slice(tr, slice(i * n, (i + 1) * n)) for i in range(k)]


def _slice(tr: ManifoldTrajectory, sl: slice) -> ManifoldTrajectory:
    kw = {}
    for f in fields(tr):
        v = getattr(tr, f.name)
        if isinstance(v, np.ndarray):
            v = v[sl]
        elif isinstance(v, PlanarWrench):
            v = PlanarWrench(v.force[sl], v.point[sl], v.moment[sl])
        kw[f.name] = v
    return ManifoldTrajectory(**kw)


def _on_manifold(models, domain, tau, y, d1, d2, v_hip, p_plus, span, x_sole, pitch_coefficients):
    """The manifold state and its inverse dynamics at points with their own outputs (y, d1, d2: (n, 5)) and
    phase normalization (v_hip, δp⁺, δp⁻ − δp⁺: (n,))."""
    full = models.full
    om = output_map(full, domain)
    n = tau.size
    td = v_hip / span
    q = np.zeros((n, full.nv))
    v = np.zeros_like(q)
    a = np.zeros_like(q)
    sh, sk, sa = (full.index[c] for c in om.stance)
    nsh, nsk, nsa = (full.index[c] for c in om.nonstance)
    for j, i in enumerate((sa, sh, nsh, nsk, nsa)):
        q[:, i], v[:, i], a[:, i] = y[:, j], d1[:, j] * td, d2[:, j] * td ** 2
    Ls, Lt = om.shank_length, om.thigh_length
    q[:, sk] = ((Ls + Lt) * q[:, sa] - (p_plus + tau * span)) / Lt
    v[:, sk] = ((Ls + Lt) * v[:, sa] - v_hip) / Lt
    a[:, sk] = (Ls + Lt) * a[:, sa] / Lt
    s = stance_side(full, domain)
    w = _other(s)
    c = foot_pitch_coefficients(full, s) if pitch_coefficients is None else pitch_coefficients
    rz, bx, by = (full.index[k] for k in ("base_rz", "base_x", "base_y"))
    for x in (q, v, a):
        x[:, rz] = -(x @ c) / c[rz]
    tree = full.tree
    sole = tree.frames[f"foot_{s}_sole"]
    kin0 = forward_kinematics(tree, q, v, a)  # base translation still zero
    pose, vel, acc = kin0.frame_state(*sole)
    q[:, bx], q[:, by] = x_sole - pose[:, 0], -pose[:, 1]
    v[:, bx], v[:, by] = -vel[:, 0], -vel[:, 1]
    a[:, bx], a[:, by] = -acc[:, 0], -acc[:, 1]
    # the base translates along world axes before anything rotates (docs/NOTATION.md §Conventions): every
    # frame moves with it, so the placed kinematics are kin0's shifted by the base position and velocity (no
    # second forward pass)
    dp = np.column_stack([q[:, bx], q[:, by], np.zeros(n)])
    dv = np.column_stack([v[:, bx], v[:, by], np.zeros(n)])

    def placed(frame: str) -> tuple[np.ndarray, np.ndarray]:
        p0, v0, _ = kin0.frame_state(*tree.frames[frame])
        return p0 + dp, v0 + dv

    res = full_system_id(full, q, v, a, contact={s: np.ones(n, bool)})
    gw = res.contact[s]
    M_sole = gw.moment_about(placed(f"foot_{s}_sole")[0][:, :2])
    (heel, hv), (toe, tv) = placed(f"foot_{w}_heel"), placed(f"foot_{w}_toe")
    swing_sole = placed(f"foot_{w}_sole")[0]
    return ManifoldTrajectory(
        domain=domain, stance_side=s, swing_side=w, tau=tau, time=tau * span / v_hip, q=q, v=v, a=a,
        tau_gen=res.tau, actuated=res.actuated, ground=gw,
        ground_sole=np.column_stack([gw.force, M_sole]), socket_world=res.F_f_world,
        heel_x=placed(f"foot_{s}_heel")[0][:, 0], toe_x=placed(f"foot_{s}_toe")[0][:, 0],
        swing_points=np.stack([heel[:, :2], toe[:, :2]], axis=1),
        swing_point_velocity=np.stack([hv[:, :2], tv[:, :2]], axis=1),
        swing_pitch=swing_sole[:, 2], swing_sole=swing_sole[:, :2], socket_frame=res.F_f_socket,
        names=tuple(full.names))
