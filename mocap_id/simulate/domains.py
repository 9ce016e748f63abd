"""Domains of the hybrid walking model and their constrained continuous dynamics (paper Sec. IV-A).

Each walking domain is single support with a flat stance foot (docs/THEORY.md §Simulation): the stance sole
point's position and the stance foot's angle are held at their *anchored* values, and the socket coordinates
θ_f at zero (paper eq. 12, ``h_{g,v}`` and ``h_s``: 6 holonomic constraints). ``"pt"`` (prosthesis stance)
stands on the prosthesis foot (``models.side``), ``"pw"`` (prosthesis swing) on the other foot. ``"flight"``
keeps only the socket rows: the free-floating body, used to check energy conservation (docs/ARCHITECTURE.md §Habits).

Continuous dynamics (eqs. 11, 12, 17; docs/THEORY.md §Constrained dynamics): ``D q̈ + H = B u + Jᵀ F`` with
``J q̈ + J̇ q̇ = −2ω J q̇ − ω² h`` — the exact constraint acceleration plus an optional **Baumgarte** term with
one state gain ω (rad/s, critically damped: ``ḧ + 2ω ḣ + ω² h = 0``). With ω = 0 the constraint is enforced at
the acceleration level only and ``h`` drifts with the integration error; the drift is always monitored
(:attr:`FlowContext.h`), never hidden. The KKT system ``[D −Jᵀ; J 0][q̈; F] = [B u − H; −b]`` is solved once per
state for the input-free part and for every input column, so ``q̈ = q̈₀ + G u`` and ``F = λ_f + λ_g u`` are
affine in ``u`` (eq. 17) and a controller may use them without recomputing anything.

The flow is evaluated on the full-system model ``models.full``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin
import scipy.linalg.lapack as _lapack

from mocap_id.dynamics.constrained import ConstrainedTerms, constraint_jacobian
from mocap_id.model.build import RigidModel, SystemModels

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
DOMAIN_NAMES = ("pt", "pw", "flight")
#: Default Baumgarte gain ω (rad/s): a 0.1 s time constant, slow next to the controllers' ε = 10 error dynamics
#: (docs/FORMATS.md §Defaults) and to a ~0.5 s step, so it corrects drift without stiffening the ODE.
BAUMGARTE_DEFAULT = 10.0
_TWO_PI = 2.0 * math.pi


def _other(side: str) -> str:
    return "l" if side == "r" else "r"


def _wrap(angle):
    """Angle wrapped to [−π, π) (rad)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Domain:
    """One continuous domain of the hybrid system.

    Attributes
    ----------
    name : str
        ``"pt"`` (prosthesis stance), ``"pw"`` (prosthesis swing) or ``"flight"`` (socket constraint only).
    stance_side, swing_side : str or None
        ``"l"`` / ``"r"``; ``None`` for flight.
    """

    name: str
    stance_side: str | None
    swing_side: str | None

    @property
    def has_contact(self) -> bool:
        """True for the walking domains (a flat stance foot)."""
        return self.stance_side is not None

    @property
    def n_constraints(self) -> int:
        """6 (stance foot x, y, angle + socket x, y, rz) or 3 (socket only)."""
        return 6 if self.has_contact else 3


def domain(models: SystemModels, name: str) -> Domain:
    """The domain called ``name`` for these models (``"pt"`` stands on the ``models.side`` foot)."""
    if name not in DOMAIN_NAMES:
        raise ValueError(f"unknown domain {name!r}; expected one of {DOMAIN_NAMES}")
    if name == "flight":
        return Domain("flight", None, None)
    pros = models.side
    stance = pros if name == "pt" else _other(pros)
    return Domain(name, stance, _other(stance))


def next_domain(models: SystemModels, d: Domain) -> Domain:
    """The successor in the directed cycle pt → pw → pt (the paper's second edge is pw → pt,
    docs/THEORY.md §Equation numbers)."""
    if not d.has_contact:
        raise ValueError("the flight domain has no successor in the walking cycle")
    return domain(models, "pw" if d.name == "pt" else "pt")


@dataclass(frozen=True)
class Anchor:
    """Pose at which a stance foot is held: sole point ``x``, ``y`` (m, world) and foot ``angle`` (rad, about +z,
    0 = sole level). Anchored at the landed pose (docs/THEORY.md §Pitfalls 7: the sole may be a few mrad off
    level)."""

    x: float
    y: float
    angle: float

    def as_array(self) -> np.ndarray:
        """(3,) array ``(x, y, angle)``."""
        return np.array([self.x, self.y, self.angle])


def sole_pose(rm: RigidModel, q: np.ndarray, side: str, data: pin.Data | None = None) -> np.ndarray:
    """Sole point position and foot angle of foot ``side`` at ``q``.

    Returns
    -------
    ndarray, shape (3,)
        ``(x, y, angle)`` in m, m, rad (world; angle wrapped to [−π, π)).
    """
    data = rm.data() if data is None else data
    pin.forwardKinematics(rm.model, data, q)
    M = pin.updateFramePlacement(rm.model, data, rm.frame_id[f"foot_{side}_sole"])
    return np.array([M.translation[0], M.translation[1], np.arctan2(M.rotation[1, 0], M.rotation[0, 0])])


def anchor_at(models: SystemModels, d: Domain, q: np.ndarray, data: pin.Data | None = None) -> Anchor | None:
    """The anchor of domain ``d`` at configuration ``q`` (the current stance-sole pose; ``None`` in flight)."""
    if not d.has_contact:
        return None
    x, y, a = sole_pose(models.full, np.asarray(q, float), d.stance_side, data)
    return Anchor(float(x), float(y), float(a))


def constraint_residual(models: SystemModels, d: Domain, anchor: Anchor | None, q: np.ndarray,
                        data: pin.Data | None = None) -> np.ndarray:
    """Holonomic constraint h(q) (paper eq. 12): stance sole ``(x, y, angle)`` minus the anchor, then θ_f.

    Returns
    -------
    ndarray, shape (6,) or (3,) in flight
        m, m, rad, then the socket coordinates (m, m, rad).
    """
    rm = models.full
    q = np.asarray(q, float)
    hs = q[rm.group("f")]
    if not d.has_contact:
        return hs.copy()
    p = sole_pose(rm, q, d.stance_side, data)
    hg = p - anchor.as_array()
    hg[2] = _wrap(hg[2])
    return np.concatenate([hg, hs])


def domain_jacobian(models: SystemModels, d: Domain, q: np.ndarray, v: np.ndarray,
                    data: pin.Data | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J = ∂h/∂q (n_c, 12) and the drift J̇ q̇ (n_c,) of domain ``d`` (reuses
    :func:`mocap_id.dynamics.constrained.constraint_jacobian`; flight keeps its socket rows). ``data``: a
    scratch ``pin.Data`` of ``models.full`` to reuse (default: a fresh one)."""
    rm = models.full
    side = d.stance_side if d.has_contact else models.side
    data = rm.data() if data is None else data
    J, Jdv = constraint_jacobian(rm, data, np.asarray(q, float), np.asarray(v, float), side)
    if not d.has_contact:
        return J[3:].copy(), Jdv[3:].copy()
    return J, Jdv


@dataclass(frozen=True, slots=True)
class FlowContext:
    """Everything the flow computed at one state before the input is known; handed to every controller
    (:class:`Controller`, its ``context`` argument), so a feedback-linearizing law need not recompute the
    dynamics.

    Attributes
    ----------
    t : float
        Time (s).
    t_start : float
        Time at which the current domain (step) began (s).
    q, v : ndarray, shape (12,)
        The state, with ``base_x`` measured from the stance anchor in a walking domain (the dynamics and the
        laws are invariant to it; see :class:`DomainFlow`): world x = ``q[base_x]`` + the domain's anchor x.
    domain : Domain
    anchor : Anchor or None
        The stance anchor in the same frame (its x is 0 in a walking domain).
    terms : ConstrainedTerms
        D, H, B, J, and ``Jdot_v`` = the constraint-acceleration bias ``b = J̇q̇ + 2ωJq̇ + ω²h`` actually enforced
        (equal to J̇q̇ when ω = 0), with ``lambda_f``, ``lambda_g`` of eq. 17 consistent with it:
        ``F = lambda_f + lambda_g @ u`` is exactly the wrench the flow applies.
    qdd_0 : ndarray, shape (12,)
        θ̈ at u = 0 (m/s², rad/s²).
    qdd_u : ndarray, shape (12, 6)
        ∂θ̈/∂u: ``θ̈ = qdd_0 + qdd_u @ u`` (eq. 17 substituted in eq. 11).
    h : ndarray, shape (n_c,)
        Constraint residual (m, rad).
    Jv : ndarray, shape (n_c,)
        Constraint velocity J q̇ (m/s, rad/s).
    qdd_free, F_free : ndarray, shapes (12,) and (n_c,)
        θ̈ and the constraint wrench at u = 0 with the plain constraint acceleration J̇q̇ (no Baumgarte term):
        the drift column of eq. 17 as the controllers define it (:class:`~mocap_id.control.workspace.
        ControlWorkspace`), from the same KKT factorization; ``θ̈ = qdd_free + qdd_u @ u`` is the motion the
        controllers linearize. Equal to ``qdd_0``, ``terms.lambda_f`` when ω = 0.
    kkt_free : ndarray, shape (12 + n_c, 7)
        The same as one array: column 0 = (qdd_free; F_free), columns 1–6 = (qdd_u; lambda_g).
    """

    t: float
    t_start: float
    q: np.ndarray
    v: np.ndarray
    domain: Domain
    anchor: Anchor | None
    terms: ConstrainedTerms
    qdd_0: np.ndarray
    qdd_u: np.ndarray
    h: np.ndarray
    Jv: np.ndarray
    qdd_free: np.ndarray | None = None
    F_free: np.ndarray | None = None
    kkt_free: np.ndarray | None = None

    def qdd(self, u: np.ndarray) -> np.ndarray:
        """θ̈ for input ``u`` (6,)."""
        return self.qdd_0 + self.qdd_u @ u

    def F(self, u: np.ndarray) -> np.ndarray:
        """Constraint wrench for input ``u``: stance foot (Fx, Fy, Mz at the sole point, world axes, on the foot
        by the ground) then the socket rows F_f (generalized forces of the socket joint); flight: F_f only."""
        return self.terms.lambda_f + self.terms.lambda_g @ u


class Controller(Protocol):
    """A walking controller: the joint torques at one state of one domain.

    One call form: the simulator calls ``controller(t, q, v, domain, context=ctx)`` at every right-hand-side
    evaluation and again at the recorded output samples, so u must be a function of these arguments (no hidden
    state that changes u). A controller that does not need ``context`` takes it and ignores it. Called outside a
    flow (replaying a recorded run, writing a trial from it) it gets ``context=None`` and computes what it needs
    itself. A sampled (digital) controller also has ``sample(t, q, v, domain, context=ctx)``
    (:func:`~mocap_id.simulate.hybrid.simulate`).

    Parameters
    ----------
    t : float
        Time, s.
    q, v : ndarray, shape (nv,) = (12,)
        Coordinates θ (m, rad) and velocities θ̇ (m/s, rad/s) of the full-system model ``models.full``, in its
        coordinate order. From the flow, ``base_x`` is measured from the stance anchor (see :class:`FlowContext`;
        the dynamics and the laws do not depend on it).
    domain : Domain
        The current domain (``"pt"``, ``"pw"`` or ``"flight"``).
    context : FlowContext or None
        What the flow computed at this state before u is known: D, H, B, J and the λ_f, λ_g of eq. 17 actually
        applied (``terms``), θ̈ = ``qdd_0`` + ``qdd_u`` u, the Baumgarte-free columns ``kkt_free`` the
        feedback-linearizing laws use, the constraint residual and velocity, the time the step began
        (``t_start``); ``None`` outside a flow.

    Returns
    -------
    ndarray, shape (m,) = (6,)
        u, N·m, the columns of ``models.full.B`` (``models.full.actuated`` order).
    """

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, domain: Domain,
                 context: FlowContext | None = None) -> np.ndarray:
        """u (6,), N·m, at (q, v) in ``domain`` (see the class docstring)."""
        ...


class DomainFlow:
    """Continuous dynamics of one domain with a fixed anchor: a scratch workspace (its own ``pin.Data`` and
    buffers, reused between calls) — build one per domain and step, never share between threads.

    Parameters
    ----------
    models : SystemModels
    d : Domain
    anchor : Anchor or None
        The stance-foot anchor (``None`` in flight).
    baumgarte : float
        Baumgarte gain ω ≥ 0 (rad/s); 0 disables the stabilisation.
    t_start : float
        Start time of the domain (s), passed on to controllers in :class:`FlowContext`.
    """

    def __init__(self, models: SystemModels, d: Domain, anchor: Anchor | None, *,
                 baumgarte: float = BAUMGARTE_DEFAULT, t_start: float = 0.0):
        if d.has_contact and anchor is None:
            raise ValueError(f"domain {d.name!r} needs an anchor for its stance foot")
        if not baumgarte >= 0.0:
            raise ValueError(f"baumgarte gain must be >= 0 rad/s, got {baumgarte}")
        rm = models.full
        self.models, self.domain, self.anchor = models, d, anchor
        self.omega = float(baumgarte)
        self.t_start = float(t_start)
        self._rm, self._model, self._data = rm, rm.model, rm.data()
        self._n = n = rm.nv
        self._m = m = rm.B.shape[1]
        self._nc = nc = d.n_constraints
        self._sock = rm.group("f")
        self._fid = rm.frame_id[f"foot_{d.stance_side}_sole"] if d.has_contact else -1
        self._anchor = anchor.as_array() if anchor is not None else None
        self._Jsock = np.zeros((3, n))
        self._Jsock[np.arange(3), self._sock] = 1.0
        self._K = np.zeros((n + nc, n + nc))
        # columns: (ω > 0) the drift with the Baumgarte bias, then the drift with J̇q̇ alone and the m inputs
        self._c0 = c0 = 1 if self.omega > 0.0 else 0
        self._R = np.zeros((n + nc, c0 + 1 + m))
        self._R[:n, c0 + 1:] = rm.B
        self._il = np.tril_indices(n, -1)
        self._rows_foot = np.array([0, 1, 5])  # vx, vy, ωz of the sole frame's LOCAL_WORLD_ALIGNED Jacobian
        self._sock_i = tuple(int(i) for i in self._sock)
        self._anchor_f = tuple(float(x) for x in self._anchor) if self._anchor is not None else None
        # Translation invariance: the dynamics, the constraints and every controller are independent of base_x,
        # so each evaluation works with base_x measured from the stance anchor. In world x the rounding of every
        # moment arm grows with the distance walked (54 m after 100 steps: the theorem difference of run 2 rose
        # from ~1e-10 to 2.6e-9 N·m); from the anchor it stays that of a single step.
        self._bx = rm.index["base_x"]
        self._anchor_local = (Anchor(0.0, anchor.y, anchor.angle) if anchor is not None else None)
        self.n_evaluations = 0

    # -- pieces ---------------------------------------------------------------------------------------------
    def context(self, t: float, q: np.ndarray, v: np.ndarray) -> FlowContext:
        """Dynamics at ``(q, v)`` before the input is chosen: one KKT factorization with the right-hand sides
        (ω > 0 only) the drift with the Baumgarte bias, then the drift with the plain J̇q̇ (``qdd_free``,
        ``F_free``; the only drift when ω = 0) and the 6 inputs. The context's arrays are views of that one
        fresh solution: read them, do not write into them."""
        model, data, n, nc = self._model, self._data, self._n, self._nc
        if self._anchor_f is not None:  # base_x from the stance anchor (see __init__)
            q = np.array(q, dtype=float)
            q[self._bx] -= self._anchor_f[0]
        pin.computeAllTerms(model, data, q, v)  # M, nle, joint Jacobians, and data.a = bias acceleration (θ̈ = 0)
        D = data.M.copy()
        D[self._il] = D.T[self._il]  # crba fills the upper triangle only (docs/THEORY.md §Pitfalls 1)
        H = data.nle.copy()
        if nc == 6:
            fid = self._fid
            Jf = pin.getFrameJacobian(model, data, fid, LWA)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
            Mf = data.oMf[fid]  # updated by getFrameJacobian
            J = np.concatenate((Jf[self._rows_foot], self._Jsock))
            lin, ang = acc.linear, acc.angular
            Jdv = np.array([lin[0], lin[1], ang[2], 0.0, 0.0, 0.0])
            a = self._anchor_f
            p, Rf = Mf.translation, Mf.rotation
            s0, s1, s2 = self._sock_i
            h = np.array([p[0], p[1] - a[1],
                          (math.atan2(Rf[1, 0], Rf[0, 0]) - a[2] + math.pi) % _TWO_PI - math.pi,
                          q[s0], q[s1], q[s2]])
        else:
            J = self._Jsock.copy()
            Jdv = np.zeros(3)
            h = q[self._sock].copy()
        Jv = J @ v
        w = self.omega
        bias = Jdv + (2.0 * w) * Jv + (w * w) * h if w > 0.0 else Jdv
        K, R, c0 = self._K, self._R, self._c0
        K[:n, :n] = D
        K[:n, n:] = -J.T
        K[n:, :n] = J
        R[:n, 0] = -H
        R[n:, 0] = -bias
        if c0:
            R[:n, 1] = -H
            R[n:, 1] = -Jdv
        _, _, sol, info = _lapack.dgesv(K, R)
        if info != 0:
            raise np.linalg.LinAlgError(f"singular KKT matrix in domain {self.domain.name!r} (info={info})")
        # ``sol`` is a fresh array per call (dgesv does not write into R): its slices are kept as views
        terms = ConstrainedTerms(D=D, H=H, B=self._rm.B, J=J, Jdot_v=bias, lambda_f=sol[n:, 0],
                                 lambda_g=sol[n:, c0 + 1:])
        self.n_evaluations += 1
        return FlowContext(t=float(t), t_start=self.t_start, q=q, v=v, domain=self.domain, anchor=self._anchor_local,
                           terms=terms, qdd_0=sol[:n, 0], qdd_u=sol[:n, c0 + 1:], h=h, Jv=Jv,
                           qdd_free=sol[:n, c0], F_free=sol[n:, c0], kkt_free=sol[:, c0:])

    def xdot(self, ctx: FlowContext, u: np.ndarray) -> np.ndarray:
        """ẋ = (q̇, θ̈) for input ``u`` (6,) at the state of ``ctx``."""
        return np.concatenate([ctx.v, ctx.qdd_0 + ctx.qdd_u @ u])

    # -- closed loop ----------------------------------------------------------------------------------------
    def input(self, ctx: FlowContext, controller: Controller) -> np.ndarray:
        """u (6,) from ``controller`` at the state of ``ctx`` (the context handed over)."""
        return np.asarray(controller(ctx.t, ctx.q, ctx.v, self.domain, context=ctx), dtype=float)

    def rhs(self, t: float, x: np.ndarray, controller: Controller) -> np.ndarray:
        """Closed-loop right-hand side ẋ = f(x) + g(x) u(t, x) (x = (q, v), shape (24,))."""
        n = self._n
        ctx = self.context(t, x[:n], x[n:])
        return self.xdot(ctx, self.input(ctx, controller))


def flow(models: SystemModels, d: Domain, anchor: Anchor | None, x: np.ndarray, u: np.ndarray, *,
         baumgarte: float = BAUMGARTE_DEFAULT) -> np.ndarray:
    """Continuous dynamics ẋ of domain ``d`` for state ``x = (q, v)`` (24,) and input ``u`` (6,) (N·m).

    Convenience form that builds a workspace per call; integrators should keep a :class:`DomainFlow`.

    Returns
    -------
    ndarray, shape (24,)
        ``(q̇, θ̈)`` in m/s, rad/s, m/s², rad/s².
    """
    x = np.asarray(x, float)
    f = DomainFlow(models, d, anchor, baumgarte=baumgarte)
    n = models.full.nv
    return f.xdot(f.context(0.0, x[:n], x[n:]), np.asarray(u, float))


def consistent_state(models: SystemModels, d: Domain, anchor: Anchor | None, q: np.ndarray, v: np.ndarray, *,
                     tol: float = 1e-13, max_iter: int = 20, theta_f: np.ndarray | float = 0.0) -> np.ndarray:
    """A constraint-consistent state near ``(q, v)``: the base coordinates (and θ_f = ``theta_f``, 0 for the
    rigid socket) solved so that the stance foot's h_g(q) = 0 by Newton's method, then the base velocities (and
    θ̇_f = 0) so that J_g q̇ = 0; the actuated joint coordinates and velocities are kept as given.

    Returns
    -------
    ndarray, shape (24,)
    """
    rm = models.full
    q = np.array(q, dtype=float)
    v = np.array(v, dtype=float)
    sock = rm.group("f")
    q[sock] = theta_f
    v[sock] = 0.0
    if d.has_contact:
        base = rm.indices(("base_x", "base_y", "base_rz"))
        for _ in range(max_iter):
            h = constraint_residual(models, d, anchor, q)[:3]
            if np.max(np.abs(h)) < tol:
                break
            J, _ = domain_jacobian(models, d, q, v)
            q[base] -= np.linalg.solve(J[:3][:, base], h)
        else:
            raise ValueError(f"could not place the stance foot at the anchor (residual {np.max(np.abs(h)):.2e})")
        J, _ = domain_jacobian(models, d, q, v)
        rest = np.setdiff1d(np.arange(rm.nv), base)
        v[base] = np.linalg.solve(J[:3][:, base], -J[:3][:, rest] @ v[rest])
    return np.concatenate([q, v])
