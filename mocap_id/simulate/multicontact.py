"""Multi-contact feet: heel and toe contact points, the domains they make, their guards and impact maps
(Zhao, Horn, Reher, Paredes, Ames 2016, IEEE T-ASE, "Multicontact locomotion on transfemoral prostheses via
hybrid system models and optimization-based control"; Westervelt, Grizzle et al. 2007, *Feedback Control of
Dynamic Bipedal Robot Locomotion*, ch. 3; docs/MULTICONTACT.md).

Each foot (intact and prosthetic) has two contact points, its heel and its toe (the frames ``foot_<side>_heel``
and ``foot_<side>_toe`` of the model). A foot is in one of four **phases**:

=========  ===========================================  ================================
``swing``  no contact                                    0 constraint rows
``heel``   heel on the ground (x, y held), foot rolls    2 rows: heel x, y
``flat``   heel and toe on the ground                    3 rows: heel x, y and toe y
``toe``    toe on the ground (heel lifted), foot rolls   2 rows: toe x, y
=========  ===========================================  ================================

(a flat foot's toe x is implied by the rigid foot, so holding it too would make the constraint Jacobian rank
deficient). A :class:`ContactDomain` is the pair of phases plus the socket rows θ_f = 0 (paper eq. 12), and
the side whose footstep it belongs to (the foot that struck last). Single support heel / flat / toe and every
double support (heel-strike of the leading foot while the trailing one is flat or on its toe) are domains of
the same hybrid system; the controller decides the sequence only through the motion it commands.

**Guards** (all located by ``solve_ivp``'s event detection on the dense output, terminal):

* heel strike / toe strike: the height of a point not in contact crossing 0 downward (a swing foot's points
  are *armed* only once that foot has risen above the gate clearance, exactly as the flat-foot guard);
* heel lift / toe lift: the normal force of a point in contact crossing 0 downward (unilateral contact:
  F_y ≥ 0). Lift-off is not an impact: the velocity is continuous, the point simply leaves the constraint set.

**Impact map** (plastic impact at the striking point, the other contacts kept; Westervelt et al. 2007 §3.4.2):
``[D −Jᵀ; J 0][q̇⁺; Λ] = [D q̇⁻; 0]`` with J the constraint rows of *every* post-impact contact. A kept
contact whose normal impulse comes out negative (the ground would have to pull) is released and the impact
solved again without it — the usual active-set resolution of the impact complementarity problem (Zhao et al.
2016 §III). Every point within :data:`STRIKE_TOL` of the ground and not moving up at the strike counts as
striking together (a designed flat landing).

A *step* is one footstep: from a swing foot's strike to the next swing foot's strike, whatever domains it
passes through.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from mocap_id.dynamics.constrained import ConstrainedTerms, mass_matrix
from mocap_id.model.build import SystemModels
from mocap_id.simulate.contact import FRICTION_DEFAULT, PENETRATION_TOL
from mocap_id.simulate.domains import BAUMGARTE_DEFAULT, FlowContext

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
FOOT_PHASES = ("swing", "heel", "flat", "toe")
POINTS = ("heel", "toe")
#: Height (m) within which a non-contact point counts as striking together with the point whose guard fired:
#: far above the event location error (~1e-10 m), far below a visible tilt of the foot (1 mrad × 0.2 m).
STRIKE_TOL = 1e-6
_ROWS = {"swing": (), "heel": (("heel", 0), ("heel", 1)), "flat": (("heel", 0), ("heel", 1), ("toe", 1)),
         "toe": (("toe", 0), ("toe", 1))}


def _other(side: str) -> str:
    return "l" if side == "r" else "r"


def phase_of(points: frozenset) -> str:
    """Foot phase from the set of its points in contact."""
    return {frozenset(): "swing", frozenset({"heel"}): "heel", frozenset({"toe"}): "toe",
            frozenset(POINTS): "flat"}[frozenset(points)]


@dataclass(frozen=True)
class ContactDomain:
    """One domain of the multi-contact hybrid system.

    Attributes
    ----------
    l, r : str
        Phase of the left and right foot (:data:`FOOT_PHASES`).
    step_side : str
        ``"l"`` / ``"r"``: the foot that struck last, i.e. the stance leg of the current footstep.
    """

    l: str
    r: str
    step_side: str

    def __post_init__(self):
        for s in (self.l, self.r):
            if s not in FOOT_PHASES:
                raise ValueError(f"foot phase must be one of {FOOT_PHASES}, got {s!r}")
        if self.step_side not in ("l", "r"):
            raise ValueError(f"step_side must be 'l' or 'r', got {self.step_side!r}")
        if self.l == "swing" and self.r == "swing":
            raise ValueError("a walking domain needs at least one foot on the ground (flight is not modelled here)")

    def phase(self, side: str) -> str:
        """Phase of foot ``side``."""
        return self.l if side == "l" else self.r

    def points(self, side: str) -> frozenset:
        """Points of foot ``side`` in contact."""
        p = self.phase(side)
        return frozenset(POINTS if p == "flat" else (() if p == "swing" else (p,)))

    @property
    def rows(self) -> tuple[tuple[str, str, int], ...]:
        """Ground constraint rows as (side, point, axis 0 = x / 1 = y), left foot first."""
        return tuple((s, p, a) for s in ("l", "r") for p, a in _ROWS[self.phase(s)])

    @property
    def n_constraints(self) -> int:
        """Ground rows + 3 socket rows."""
        return len(self.rows) + 3

    @property
    def has_contact(self) -> bool:
        """Always True (flight is not a multi-contact domain)."""
        return True

    @property
    def name(self) -> str:
        """E.g. ``"l:flat r:heel"``."""
        return f"l:{self.l} r:{self.r}"

    @property
    def double_support(self) -> bool:
        """Both feet on the ground."""
        return self.l != "swing" and self.r != "swing"

    def with_points(self, side: str, points) -> ContactDomain:
        """The domain with foot ``side`` holding ``points``."""
        ph = phase_of(frozenset(points))
        return replace(self, **{side: ph})


def _frame(side: str, point: str) -> str:
    return f"foot_{side}_{point}"


@dataclass(frozen=True)
class Anchors:
    """Ground positions (m, world) at which each contact point is held: ``{(side, point): (x, y)}``."""

    at: dict = field(default_factory=dict)

    def vector(self, d: ContactDomain) -> np.ndarray:
        """Anchor value of every ground row of ``d``."""
        return np.array([self.at[(s, p)][a] for s, p, a in d.rows])


def point_positions(models: SystemModels, q: np.ndarray, data=None) -> dict:
    """World (x, y) of the four contact points at ``q``: ``{(side, point): ndarray (2,)}``."""
    rm = models.full
    data = rm.data() if data is None else data
    pin.forwardKinematics(rm.model, data, np.asarray(q, float))
    return {(s, p): pin.updateFramePlacement(rm.model, data, rm.frame_id[_frame(s, p)]).translation[:2].copy()
            for s in ("l", "r") for p in POINTS}


def anchors_at(models: SystemModels, d: ContactDomain, q: np.ndarray, keep: Anchors | None = None,
               ground_y: float | None = None) -> Anchors:
    """Anchors of ``d``: kept ones from ``keep``, new ones at the points' current x (and ``ground_y`` if given,
    so a landing point is held on the ground plane, not at its µm event error)."""
    pos = point_positions(models, q)
    at = {}
    for s in ("l", "r"):
        for p in d.points(s):
            if keep is not None and (s, p) in keep.at:
                at[(s, p)] = keep.at[(s, p)]
            else:
                x, y = pos[(s, p)]
                at[(s, p)] = (float(x), float(y if ground_y is None else ground_y))
    return Anchors(at)


def contact_jacobian(models: SystemModels, d: ContactDomain, q: np.ndarray, v: np.ndarray, data=None):
    """J (n_c, 12), J̇q̇ (n_c,) and the ground-row positions (n_c − 3,) of domain ``d`` (ground rows, then
    socket rows).

    Ground rows are LOCAL_WORLD_ALIGNED linear velocity rows of the heel / toe frames; J̇q̇ their classical
    acceleration at θ̈ = 0."""
    rm = models.full
    data = rm.data() if data is None else data
    model = rm.model
    n = rm.nv
    pin.forwardKinematics(model, data, q, v, np.zeros(n))
    pin.computeJointJacobians(model, data, q)
    rows, drift, pos = [], [], []
    cache = {}
    for s, p, a in d.rows:
        if (s, p) not in cache:
            fid = rm.frame_id[_frame(s, p)]
            Jf = pin.getFrameJacobian(model, data, fid, LWA)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear
            cache[(s, p)] = (Jf, acc, data.oMf[fid].translation.copy())
        Jf, acc, x = cache[(s, p)]
        rows.append(Jf[a])
        drift.append(acc[a])
        pos.append(x[a])
    Js = np.zeros((3, n))
    Js[np.arange(3), rm.group("f")] = 1.0
    J = np.vstack([np.array(rows).reshape(-1, n), Js])
    return J, np.concatenate([drift, np.zeros(3)]), np.array(pos)


class MultiContactFlow:
    """Continuous dynamics of one multi-contact domain (KKT as :class:`~mocap_id.simulate.domains.DomainFlow`):
    ``D q̈ + H = B u + Jᵀ F``, ``J q̈ + J̇ q̇ = −2ω J q̇ − ω² h``.

    The :class:`~mocap_id.simulate.domains.FlowContext` it hands to controllers carries ``domain`` = the
    :class:`ContactDomain`, ``anchor`` = None, F rows = the ground rows of ``domain.rows`` (N, on the foot by
    the ground, world axes) then the socket rows F_f; ``kkt_free`` the Baumgarte-free columns (drift, inputs).
    """

    def __init__(self, models: SystemModels, d: ContactDomain, anchors: Anchors, *,
                 baumgarte: float = BAUMGARTE_DEFAULT, t_start: float = 0.0):
        self.models, self.domain, self.anchors = models, d, anchors
        self.omega = float(baumgarte)
        self.t_start = float(t_start)
        rm = models.full
        self._rm, self._data = rm, rm.data()
        self._a = anchors.vector(d)
        self._sock = rm.group("f")
        self._last = None
        self.n_evaluations = 0

    def context(self, t: float, q: np.ndarray, v: np.ndarray) -> FlowContext:
        """Dynamics at ``(q, v)`` before the input is chosen (one KKT solve: drift with the Baumgarte bias, the
        plain drift, the six inputs)."""
        rm, n = self._rm, self._rm.nv
        q, v = np.asarray(q, float), np.asarray(v, float)
        pin.computeAllTerms(rm.model, self._data, q, v)
        D = mass_matrix(rm, self._data, q)
        H = self._data.nle.copy()
        J, Jdv, pos = contact_jacobian(self.models, self.domain, q, v, self._data)
        h = np.concatenate([pos - self._a, q[self._sock]])
        Jv = J @ v
        w = self.omega
        bias = Jdv + 2.0 * w * Jv + w * w * h
        nc = J.shape[0]
        K = np.block([[D, -J.T], [J, np.zeros((nc, nc))]])
        R = np.zeros((n + nc, 2 + rm.B.shape[1]))
        R[:n, 0] = R[:n, 1] = -H
        R[n:, 0], R[n:, 1] = -bias, -Jdv
        R[:n, 2:] = rm.B
        sol = np.linalg.solve(K, R)
        terms = ConstrainedTerms(D=D, H=H, B=rm.B, J=J, Jdot_v=bias, lambda_f=sol[n:, 0], lambda_g=sol[n:, 2:])
        self.n_evaluations += 1
        return FlowContext(t=float(t), t_start=self.t_start, q=q, v=v, domain=self.domain, anchor=None,
                           terms=terms, qdd_0=sol[:n, 0], qdd_u=sol[:n, 2:], h=h, Jv=Jv, qdd_free=sol[:n, 1],
                           F_free=sol[n:, 1], kkt_free=sol[:, 1:])

    def _closed_loop(self, t, x, controller):
        """(context, u) at (t, x), kept for the next call at the same point: the event functions (lift guards,
        drift) are evaluated at each accepted step's end, where the next step's first stage evaluates the
        right-hand side again."""
        key = (float(t), x.tobytes())
        if self._last is not None and self._last[0] == key:
            return self._last[1], self._last[2]
        n = self._rm.nv
        ctx = self.context(t, x[:n], x[n:])
        u = np.asarray(controller(t, ctx.q, ctx.v, self.domain, context=ctx), float)
        self._last = (key, ctx, u)
        return ctx, u

    def rhs(self, t, x, controller):
        """Closed-loop ẋ (24,) at state ``x``."""
        ctx, u = self._closed_loop(t, np.asarray(x, float), controller)
        return np.concatenate([ctx.v, ctx.qdd_0 + ctx.qdd_u @ u])

    def wrench(self, t, x, controller) -> np.ndarray:
        """F = λ_f + λ_g u (ground rows then socket rows) at state x under ``controller``."""
        ctx, u = self._closed_loop(t, np.asarray(x, float), controller)
        return ctx.F(u)

    def residual(self, t, x, controller) -> np.ndarray:
        """Constraint residual h (n_c,) at state x (m, rad)."""
        return self._closed_loop(t, np.asarray(x, float), controller)[0].h


@dataclass(frozen=True)
class MultiImpact:
    """Outcome of one plastic multi-contact impact.

    Attributes
    ----------
    q, v_minus, v_plus : ndarray, shape (12,)
    impulse : ndarray, shape (n_c,)
        Λ on the rows of ``domain`` (ground rows, N·s, then socket rows).
    domain : ContactDomain
        Post-impact domain (released contacts removed).
    anchors : Anchors
    struck : tuple of (side, point)
    released : tuple of (side, point)
        Kept contacts whose impulse would have pulled, released by the active-set resolution.
    kinetic_energy_minus, kinetic_energy_plus : float (J)
    """

    q: np.ndarray
    v_minus: np.ndarray
    v_plus: np.ndarray
    impulse: np.ndarray
    domain: ContactDomain
    anchors: Anchors
    struck: tuple
    released: tuple
    kinetic_energy_minus: float
    kinetic_energy_plus: float


def plastic_impact(models: SystemModels, d: ContactDomain, q: np.ndarray, v_minus: np.ndarray):
    """Solve ``[D −Jᵀ; J 0][q̇⁺; Λ] = [D q̇⁻; 0]`` with J the rows of ``d``: (q̇⁺, Λ)."""
    rm = models.full
    D = mass_matrix(rm, rm.data(), q)
    J, _, _ = contact_jacobian(models, d, q, v_minus)
    n, c = D.shape[0], J.shape[0]
    K = np.block([[D, -J.T], [J, np.zeros((c, c))]])
    sol = np.linalg.solve(K, np.concatenate([D @ v_minus, np.zeros(c)]))
    return sol[:n], sol[n:]


def _point_velocity(models, q, v, side, point) -> np.ndarray:
    rm = models.full
    data = rm.data()
    pin.forwardKinematics(rm.model, data, q, v)
    return pin.getFrameVelocity(rm.model, data, rm.frame_id[_frame(side, point)], LWA).linear[:2].copy()


def impact(models: SystemModels, pre: ContactDomain, anchors: Anchors, q: np.ndarray, v_minus: np.ndarray,
           struck, ground_y: float) -> MultiImpact:
    """Plastic impact at the striking points ``struck`` ((side, point) pairs), the other contacts of ``pre``
    kept (released only if their normal impulse would pull; see the module text).

    The footstep changes (``step_side``) when a foot in swing strikes.
    """
    q = np.asarray(q, float)
    vm = np.asarray(v_minus, float)
    pos = point_positions(models, q)
    struck = set(struck)
    # the striking foot's other point strikes with it when it is within STRIKE_TOL of the ground and not moving
    # up (a designed flat landing)
    for s in {s for s, _ in struck}:
        for p in POINTS:
            if (s, p) not in struck and p not in pre.points(s) and pos[(s, p)][1] - ground_y <= STRIKE_TOL:
                if _point_velocity(models, q, vm, s, p)[1] <= 0.0:
                    struck.add((s, p))
    new_sides = {s for s, _ in struck}
    step_side = pre.step_side
    for s in new_sides:
        if pre.phase(s) == "swing":
            step_side = s
    d = pre
    for s in ("l", "r"):
        d = d.with_points(s, pre.points(s) | {p for ss, p in struck if ss == s})
    d = replace(d, step_side=step_side)
    released = []
    while True:
        vp, lam = plastic_impact(models, d, q, vm)
        bad = [(i, r) for i, r in enumerate(d.rows) if r[2] == 1 and (r[0], r[1]) not in struck and lam[i] < 0.0]
        if not bad:
            break
        i, (s, p, _) = min(bad, key=lambda b: lam[b[0]])
        released.append((s, p))
        d = d.with_points(s, d.points(s) - {p})
    D = mass_matrix(models.full, models.full.data(), q)
    anch = anchors_at(models, d, q, keep=anchors, ground_y=ground_y)
    return MultiImpact(q=q.copy(), v_minus=vm.copy(), v_plus=vp, impulse=lam, domain=d, anchors=anch,
                       struck=tuple(sorted(struck)), released=tuple(released),
                       kinetic_energy_minus=float(0.5 * vm @ D @ vm), kinetic_energy_plus=float(0.5 * vp @ D @ vp))


# -- simulation ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MultiContactSettings:
    """Integrator and guard settings (as :class:`~mocap_id.simulate.hybrid.IntegrationSettings`)."""

    rtol: float = 1e-8
    atol: float = 1e-10
    method: str = "DOP853"
    max_dt: float = 0.01
    baumgarte: float = BAUMGARTE_DEFAULT
    max_domain_time: float = 2.0
    drift_bound: float = 1e-6
    clearance: float = 0.005
    mu: float = FRICTION_DEFAULT
    ground_y: float | None = None
    max_domains: int = 1000


@dataclass(frozen=True)
class DomainRecord:
    """One domain of a multi-contact run.

    Attributes
    ----------
    domain : ContactDomain
    t : ndarray (n,)
    q, v : ndarray (n, 12)
    u : ndarray (n, 6)
    F : ndarray (n, n_c)
        Ground rows (``domain.rows``), then socket rows.
    h : ndarray (n, n_c)
    clearance : ndarray (n,)
        Lowest point not in contact above the ground (m; +inf when both points of both feet are down).
    end : str
        ``"strike"``, ``"lift"``, ``"timeout"``, ``"drift_exceeded"``, ``"footsteps_done"``.
    event : tuple
        The (side, point) of the guard that ended it (or ()).
    impact : MultiImpact or None
    step : int
        Footstep index of this domain.
    """

    domain: ContactDomain
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    F: np.ndarray
    h: np.ndarray
    clearance: np.ndarray
    end: str
    event: tuple
    impact: MultiImpact | None
    step: int


@dataclass(frozen=True)
class MultiContactResult:
    """A multi-contact run: its domains in order, why it stopped, the ground height."""

    status: str
    message: str
    domains: tuple
    ground_y: float
    footsteps: int

    def contact_violations(self, mu: float = FRICTION_DEFAULT, tol: float = PENETRATION_TOL) -> dict:
        """Counts over all recorded samples: ``tension`` (a point's normal force < 0), ``slip`` (a foot's
        |ΣF_x| > μ ΣF_y), ``penetration`` (a point not in contact below the ground by more than ``tol``)."""
        n_t = n_s = n_p = 0
        for rec in self.domains:
            d = rec.domain
            rows = d.rows
            for s in ("l", "r"):
                iy = [i for i, r in enumerate(rows) if r[0] == s and r[2] == 1]
                ix = [i for i, r in enumerate(rows) if r[0] == s and r[2] == 0]
                if not iy:
                    continue
                fy = rec.F[:, iy]
                # a lift guard fires where the force crosses 0: allow its event error (1e-6 N)
                n_t += int(np.count_nonzero(np.any(fy < -1e-6, axis=1)))
                tot = fy.sum(axis=1)
                n_s += int(np.count_nonzero(np.abs(rec.F[:, ix].sum(axis=1)) > mu * np.maximum(tot, 0.0) + 1e-6))
            n_p += int(np.count_nonzero(rec.clearance < -tol))
        return {"tension": n_t, "slip": n_s, "penetration": n_p}


def _events(flow: MultiContactFlow, models, d: ContactDomain, controller, ground_y, armed: dict, clearance):
    rm = models.full
    data = rm.data()
    n = rm.nv
    evs, tags = [], []
    for s in ("l", "r"):
        for p in POINTS:
            if p in d.points(s):
                continue
            fid = rm.frame_id[_frame(s, p)]
            if d.phase(s) == "swing" and not armed[s]:
                def ev(t, x, fid=fid):
                    pin.forwardKinematics(rm.model, data, x[:n])
                    return pin.updateFramePlacement(rm.model, data, fid).translation[1] - ground_y - clearance
                ev.direction = 1.0
                tags.append(("arm", s, p))
            else:
                def ev(t, x, fid=fid):
                    pin.forwardKinematics(rm.model, data, x[:n])
                    return pin.updateFramePlacement(rm.model, data, fid).translation[1] - ground_y
                ev.direction = -1.0
                tags.append(("strike", s, p))
            ev.terminal = True
            evs.append(ev)
    for i, (s, p, a) in enumerate(d.rows):
        if a != 1:
            continue

        def ev(t, x, i=i):
            return flow.wrench(t, x, controller)[i]
        ev.direction, ev.terminal = -1.0, True
        evs.append(ev)
        tags.append(("lift", s, p))
    return evs, tags


def simulate_multicontact(models: SystemModels, controller, x0: np.ndarray, domain0: ContactDomain, *,
                          footsteps: int, t0: float = 0.0, settings: MultiContactSettings | None = None,
                          anchors0: Anchors | None = None, stop=None) -> MultiContactResult:
    """Simulate the multi-contact hybrid system for ``footsteps`` footsteps (swing-foot strikes).

    Parameters
    ----------
    models : SystemModels
    controller : callable
        ``controller(t, q, v, domain, context=ctx) -> u`` (6,) N·m, ``domain`` a :class:`ContactDomain`.
    x0 : ndarray (24,)
        Initial state consistent with ``domain0``.
    domain0 : ContactDomain
    footsteps : int
        Number of swing-foot strikes after which the run ends.
    stop : callable, optional
        ``stop(record) -> bool`` called after every domain: True ends the run (status ``"stopped"``).
    """
    st = settings or MultiContactSettings()
    rm = models.full
    n = rm.nv
    x = np.asarray(x0, float).copy()
    pdata = rm.data()
    d = domain0
    anchors = anchors0 if anchors0 is not None else anchors_at(models, d, x[:n])
    ground_y = st.ground_y if st.ground_y is not None else float(np.mean([a[1] for a in anchors.at.values()]))
    armed = {s: d.phase(s) != "swing" for s in ("l", "r")}
    if not all(armed.values()):
        pos = point_positions(models, x[:n])
        for s in ("l", "r"):
            armed[s] = armed[s] or min(pos[(s, p)][1] for p in POINTS) - ground_y >= st.clearance
    t = float(t0)
    recs, step, status, message = [], 0, "completed", f"{footsteps} footsteps"
    for _ in range(st.max_domains):
        flow = MultiContactFlow(models, d, anchors, baumgarte=st.baumgarte, t_start=t)
        # a kept contact whose normal force is already negative at the domain start (the impulse pushed, but the
        # ground would now have to pull) lifts at once: no crossing exists for its lift guard to find
        while True:
            F0 = flow.wrench(t, x, controller)
            neg = [(F0[i], r) for i, r in enumerate(d.rows) if r[2] == 1 and F0[i] < 0.0]
            if not neg or len(d.rows) <= 2:
                break
            _, (s0, p0, _) = min(neg)
            d = d.with_points(s0, d.points(s0) - {p0})
            anchors = Anchors({k: a for k, a in anchors.at.items() if k[1] in d.points(k[0])})
            if d.phase(s0) == "swing":
                armed[s0] = False
            flow = MultiContactFlow(models, d, anchors, baumgarte=st.baumgarte, t_start=t)
        ts_all, xs_all = [], []
        t_limit = t + st.max_domain_time
        end, event = "timeout", ()
        while True:
            evs, tags = _events(flow, models, d, controller, ground_y, armed, st.clearance)

            def drift(tt, xx):
                return st.drift_bound - float(np.max(np.abs(flow.residual(tt, xx, controller))))
            drift.terminal, drift.direction = True, -1.0
            sol = solve_ivp(lambda tt, xx: flow.rhs(tt, xx, controller), (t, t_limit), x, method=st.method,
                            rtol=st.rtol, atol=st.atol, max_step=st.max_dt, events=evs + [drift])
            ts_all.append(sol.t if not ts_all else sol.t[1:])
            xs_all.append(sol.y.T if not xs_all else sol.y.T[1:])
            t, x = float(sol.t[-1]), sol.y[:, -1].copy()
            if sol.status != 1:
                break
            hit = [i for i, te in enumerate(sol.t_events) if te.size and te[-1] == t]
            i = hit[0]
            if i == len(evs):
                end = "drift_exceeded"
                break
            kind, s, p = tags[i]
            if kind == "arm":
                armed[s] = True
                continue
            end, event = kind, (s, p)
            break
        T = np.concatenate(ts_all)
        X = np.concatenate(xs_all)
        U = np.empty((T.size, rm.B.shape[1]))
        F = np.empty((T.size, d.n_constraints))
        Hh = np.empty_like(F)
        clear = np.full(T.size, np.inf)
        free = [(s, p) for s in ("l", "r") for p in POINTS if p not in d.points(s)]
        for k, (tk, xk) in enumerate(zip(T, X)):
            ctx = flow.context(tk, xk[:n], xk[n:])
            U[k] = controller(tk, ctx.q, ctx.v, d, context=ctx)
            F[k], Hh[k] = ctx.F(U[k]), ctx.h
            if free:
                pos = point_positions(models, xk[:n], pdata)
                clear[k] = min(pos[f][1] for f in free) - ground_y
        imp = None
        nxt = None
        if end == "strike":
            imp = impact(models, d, anchors, x[:n], x[n:], [event], ground_y)
            nxt = imp.domain
        elif end == "lift":
            s, p = event
            o = _other(s)
            if not d.points(o) and d.points(s) == {p}:
                end = "flight"  # the last contact point lifts: both feet would leave the ground
            else:
                nxt = d.with_points(s, d.points(s) - {p})
        recs.append(DomainRecord(domain=d, t=T, q=X[:, :n].copy(), v=X[:, n:].copy(), u=U, F=F, h=Hh, clearance=clear,
                                 end=end,
                                 event=event, impact=imp, step=step))
        if end not in ("strike", "lift"):
            status, message = end, f"domain {d.name} ended by {end} {event} at t = {t:.6g} s"
            break
        if end == "strike":
            if nxt.step_side != d.step_side or any(d.phase(s) == "swing" for s, _ in imp.struck):
                step += 1
            x = np.concatenate([imp.q, imp.v_plus])
            anchors = imp.anchors
        else:
            anchors = Anchors({k: a for k, a in anchors.at.items() if k[1] in nxt.points(k[0])})
        for s in ("l", "r"):
            if nxt.phase(s) == "swing" and d.phase(s) != "swing":
                armed[s] = False
            elif nxt.phase(s) != "swing":
                armed[s] = True
        d = nxt
        if stop is not None and stop(recs[-1]):
            status, message = "stopped", f"stopped after domain {recs[-1].domain.name}"
            break
        if step >= footsteps:
            break
    return MultiContactResult(status=status, message=message, domains=tuple(recs), ground_y=float(ground_y),
                              footsteps=step)


def along_run(models: SystemModels, result: MultiContactResult, check, every: int = 1) -> np.ndarray:
    """``check(q, v, domain, context)`` at every ``every``-th recorded sample of every domain of ``result``
    (the context rebuilt by :class:`MultiContactFlow`; its Baumgarte-free columns do not depend on the anchors).

    Returns the values, shape (n_checked,)."""
    out = []
    n = models.full.nv
    for rec in result.domains:
        for k in range(0, rec.t.size, every):
            q, v = rec.q[k], rec.v[k]
            flow = MultiContactFlow(models, rec.domain, anchors_at(models, rec.domain, q))
            out.append(check(q, v, rec.domain, flow.context(rec.t[k], q[:n], v[:n])))
    return np.array(out, dtype=float)


def strikes(result: MultiContactResult) -> list[tuple[float, str]]:
    """Foot strikes of a run: (time s, side) of every strike by a foot that was in swing, in time order."""
    out = []
    for rec in result.domains:
        if rec.end == "strike" and rec.domain.phase(rec.event[0]) == "swing":
            out.append((float(rec.t[-1]), rec.event[0]))
    return out


def gait_metrics(models: SystemModels, result: MultiContactResult) -> dict:
    """Spatiotemporal means per side over the complete gait cycles (strike to the same foot's next strike)::

        {"l": {"speed_m_s", "double_support_pct", "cadence_steps_min", "n_cycles"}, "r": {...}}

    speed = base (pelvis) forward displacement over the cycle / its duration; double support = time in domains
    with both feet down, % of the cycle; cadence = 120 / cycle time (two steps per cycle). NaN where a side has
    no complete cycle."""
    st = strikes(result)
    bx = models.full.index["base_x"]
    t_all = np.concatenate([r.t for r in result.domains])
    x_all = np.concatenate([r.q[:, bx] for r in result.domains])
    ds_t = [(r.t[0], r.t[-1]) for r in result.domains if r.domain.double_support]
    out = {}
    for side in ("l", "r"):
        ts = [t for t, s in st if s == side]
        sp, ds, cad = [], [], []
        for a, b in zip(ts[:-1], ts[1:]):
            T = b - a
            i0, i1 = np.searchsorted(t_all, a, side="right") - 1, np.searchsorted(t_all, b, side="right") - 1
            sp.append((x_all[i1] - x_all[i0]) / T)
            ds.append(100.0 * sum(max(0.0, min(e, b) - max(s0, a)) for s0, e in ds_t) / T)
            cad.append(120.0 / T)
        out[side] = {"speed_m_s": float(np.mean(sp)) if sp else np.nan,
                     "double_support_pct": float(np.mean(ds)) if ds else np.nan,
                     "cadence_steps_min": float(np.mean(cad)) if cad else np.nan, "n_cycles": len(sp)}
    return out
