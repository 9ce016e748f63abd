"""The hybrid walking simulation: flow in one domain until the guard, plastic impact, next domain
(paper Sec. IV-A; docs/THEORY.md §Simulation).

Each domain is integrated with ``scipy.integrate.solve_ivp`` (dense output) until the gated touchdown guard
(:mod:`~mocap_id.simulate.guard`) fires; the plastic impact map (:mod:`~mocap_id.simulate.impact`) resets the
velocities into the next domain, whose stance foot is anchored at its landed pose; domains alternate pt ↔ pw.
A run ends with a **status**, never an exception, when a step does not reach the guard within
``max_step_time``, the state blows up, the constraint drift exceeds its bound, the swing foot comes down behind
the stance foot, or the KKT system becomes singular. Every step records times, states, inputs, the constraint
wrench F (stance foot, then the socket rows F_f), the constraint drift, contact validity and the impact.

The controller is a :class:`~mocap_id.simulate.domains.Controller`, always called
``controller(t, q, v, domain, context=ctx) -> u`` (6,) in N·m (columns of ``B``) with the
:class:`~mocap_id.simulate.domains.FlowContext` of that state (D, H, J, λ_f, λ_g, θ̈ = q̈₀ + G u, drift, start
time of the step), so a feedback-linearizing law does not recompute the dynamics; a controller that does not
need the context ignores it. It must be a function of its arguments (no hidden state): the recorder calls it
again at the output samples.

**Sampled (digital) controllers.** With ``sample_period`` T set, the time line is cut at the sample instants
t_k = t0 + kT (one clock for the whole run, across impacts) and each piece is its own ``solve_ivp`` run, so
a zero-order hold never sits inside an adaptive step; the guard and the monitors are still located inside
the piece in which they fire. Before integrating from t_k the simulator calls
``controller.sample(t_k, q, v, domain, context=ctx)`` once with the state reached at t_k (the post-impact
state when t_k falls on an impact). The controller then stores what it holds as a function of time, so that
``controller(t, ...)`` stays a function of its arguments (the recorder replays it at the output samples).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from mocap_id.model.build import SystemModels
from mocap_id.simulate.contact import FRICTION_DEFAULT, PENETRATION_TOL, ContactReport, contact_validity
from mocap_id.simulate.domains import (
    BAUMGARTE_DEFAULT,
    Anchor,
    Controller,
    Domain,
    DomainFlow,
    anchor_at,
    next_domain,
)
from mocap_id.simulate.guard import Gate, SwingFoot, clearance_event, touchdown_event
from mocap_id.simulate.impact import ImpactResult, impact_map
from mocap_id.simulate.socket import CompliantFlow, SocketCompliance, compliant_impact

#: Run statuses.
STATUSES = ("completed", "step_timeout", "blow_up", "drift_exceeded", "touchdown_behind", "singular",
            "solver_failed")


#: Relative agreement the fused right-hand side must show with the reference path at a domain's first
#: evaluation (rounding is ~1e-14; a structural mismatch is O(1)).
_FUSED_CHECK_REL = 1e-8


class _Abort(Exception):
    def __init__(self, status: str, message: str):
        super().__init__(message)
        self.status, self.message = status, message


@dataclass(frozen=True)
class IntegrationSettings:
    """Integrator and monitoring settings of a run (recorded in the result).

    Attributes
    ----------
    rtol, atol : float
        ``solve_ivp`` tolerances (atol in the state's units: m, rad, m/s, rad/s).
    method : str
        ``solve_ivp`` method (default DOP853: 8th order, 7th-order dense output for event location).
    max_dt : float
        Largest integrator step (s); bounds how far apart the guard is sampled so a dip below the ground and back
        within one step cannot be missed.
    baumgarte : float
        Baumgarte gain ω (rad/s); 0 = none.
    max_step_time : float
        A domain that has not reached its guard after this long ends the run (s).
    drift_bound : float
        Largest tolerated constraint residual max|h| (m, rad).
    velocity_bound : float
        Largest tolerated |q̇| component (m/s, rad/s): beyond it the state has blown up.
    gate : Gate
    ground_y : float or None
        Ground height (m); ``None``: the initial stance sole height.
    output_dt : float or None
        Output sample spacing (s); ``None``: the integrator's accepted steps.
    mu : float
        Friction coefficient of the contact monitor.
    sample_period : float or None
        Sample period T (s) of a sampled controller (which must have a ``sample`` method, see the module
        docstring); ``None``: a continuous controller.
    socket : SocketCompliance or None
        ``None``: the rigid socket (θ_f held at 0 by constraints, paper eq. 12). A
        :class:`~mocap_id.simulate.socket.SocketCompliance`: the compliant plant of :mod:`~mocap_id.simulate.socket`
        (a spring–damper on θ_f, F_f a state; impacts through the foot alone); the drift bound then covers the
        stance foot only.
    fused : bool
        Use the controller's fused right-hand side when it offers one (``controller.fused_rhs(domain, anchor,
        baumgarte)`` returning a callable ẋ(t, x) with an ``n_evaluations`` count, or None;
        :mod:`~mocap_id.simulate.fused`): the same ẋ to rounding, ~5× faster. False: always the flow +
        controller path.
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    method: str = "DOP853"
    max_dt: float = 0.01
    baumgarte: float = BAUMGARTE_DEFAULT
    max_step_time: float = 2.0
    drift_bound: float = 1e-6
    velocity_bound: float = 1e3
    gate: Gate = field(default_factory=Gate)
    ground_y: float | None = None
    output_dt: float | None = None
    mu: float = FRICTION_DEFAULT
    sample_period: float | None = None
    socket: SocketCompliance | None = None
    fused: bool = True


@dataclass(frozen=True)
class Segment:
    """One ``solve_ivp`` run inside a domain (the dense solution and the accepted step times)."""

    t: np.ndarray
    sol: object  # scipy.integrate.OdeSolution


@dataclass(frozen=True)
class StepRecord:
    """One domain of the run.

    Attributes
    ----------
    index : int
    domain : Domain
    anchor : Anchor or None
    t : ndarray, shape (n,)
        Sample times (s).
    q, v : ndarray, shape (n, 12)
    u : ndarray, shape (n, 6)
        Inputs (N·m).
    F : ndarray, shape (n, n_c)
        Constraint wrench of the KKT solve: stance foot (F_x, F_y in N, M_z in N·m at the sole point, world
        axes, on the foot), then the socket rows F_f (generalized forces of socket_x, socket_y, socket_rz).
    h : ndarray, shape (n, n_c)
        Constraint drift h(q) (m, rad).
    Jv : ndarray, shape (n, n_c)
        Constraint velocity J q̇ (m/s, rad/s).
    contact : ContactReport or None
        Contact validity of the samples (``None`` in flight).
    end : str
        ``"touchdown"`` or the status that ended the run in this domain.
    impact : ImpactResult or None
        The reset at the end of the domain (touchdown only).
    n_evaluations : int
        Right-hand-side evaluations spent integrating this domain.
    segments : tuple of Segment
        Dense solutions, in time order (the gate splits a domain into up to three runs).
    """

    index: int
    domain: Domain
    anchor: Anchor | None
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    F: np.ndarray
    h: np.ndarray
    Jv: np.ndarray
    contact: ContactReport | None
    end: str
    impact: ImpactResult | None
    n_evaluations: int
    segments: tuple[Segment, ...]

    @property
    def t_start(self) -> float:
        """Time of the first sample, s."""
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        """Time of the last sample, s."""
        return float(self.t[-1])

    @property
    def max_drift(self) -> float:
        """max |h| over the samples (m, rad)."""
        return float(np.max(np.abs(self.h))) if self.h.size else 0.0

    def state(self, t: float) -> np.ndarray:
        """Dense state x = (q, v) (24,) at time ``t`` within the domain."""
        for seg in self.segments:
            if t <= seg.t[-1] or seg is self.segments[-1]:
                return seg.sol(t)
        raise AssertionError("unreachable")


@dataclass(frozen=True)
class SimulationResult:
    """A hybrid run.

    Attributes
    ----------
    status : str
        One of :data:`STATUSES`; ``"completed"`` when every requested step ended at its guard.
    message : str
        What ended the run, in words.
    steps : tuple of StepRecord
    ground_y : float
        Ground height used by the guard and the clearance check (m).
    settings : IntegrationSettings
    """

    status: str
    message: str
    steps: tuple[StepRecord, ...]
    ground_y: float
    settings: IntegrationSettings

    @property
    def ok(self) -> bool:
        """True when every requested step ended at its guard."""
        return self.status == "completed"

    @property
    def n_steps(self) -> int:
        """Steps that ended in a touchdown."""
        return sum(s.end == "touchdown" for s in self.steps)

    @property
    def final_domain(self) -> Domain:
        """Domain after the last touchdown, or the one the run ended in."""
        last = self.steps[-1]
        return last.impact.domain if last.impact is not None else last.domain

    @property
    def final_state(self) -> np.ndarray:
        """Post-impact state after the last touchdown, or the last state reached (24,)."""
        last = self.steps[-1]
        if last.impact is not None:
            return np.concatenate([last.impact.q, last.impact.v_plus])
        return np.concatenate([last.q[-1], last.v[-1]])

    @property
    def max_drift(self) -> float:
        """max |h| over all steps (m, rad)."""
        return max(s.max_drift for s in self.steps)

    @property
    def n_evaluations(self) -> int:
        """Right-hand-side evaluations over all steps."""
        return sum(s.n_evaluations for s in self.steps)


class _Runner:
    """Integrates one domain with the gate, guard and monitors."""

    def __init__(self, models, controller, d, anchor, ground_y, st: IntegrationSettings, t0, clock=None):
        self.models, self.d, self.st = models, d, st
        self.clock = clock
        self.flow = _flow(models, d, anchor, st, t0)
        self.controller = controller
        self.n = models.full.nv
        self.foot = SwingFoot(models, d, ground_y) if d.has_contact else None
        self._rm = models.full
        self._mdata = self._rm.data()
        self._sock = self._rm.group("f")
        self._fid = self._rm.frame_id[f"foot_{d.stance_side}_sole"] if d.has_contact else -1
        self._anchor = anchor.as_array() if anchor is not None else None
        self.segments: list[Segment] = []
        # a controller may offer its own fused flow + law evaluation (simulate.fused); same ẋ to rounding
        self.fused = None
        self._checked = False
        offer = getattr(controller, "fused_rhs", None)
        # the controller's fused plant must be this run's plant (rigid, or the same compliant socket)
        if st.fused and callable(offer) and getattr(controller, "socket", None) is st.socket:
            self.fused = offer(d, anchor, st.baumgarte)

    @property
    def n_evaluations(self) -> int:
        """Right-hand-side evaluations of this domain (either path)."""
        return self.flow.n_evaluations + (self.fused.n_evaluations if self.fused is not None else 0)

    def fun(self, t, x):
        if not np.isfinite(x).all():
            raise _Abort("blow_up", f"non-finite state at t = {t:.6g} s in domain {self.d.name}")
        try:
            if self.fused is not None:
                xd = self.fused(t, x)
                if self._checked:
                    return xd
                # once per domain: the fused evaluation must be this domain's flow and controller (a domain whose
                # constraints differ from the flat-foot pt/pw the kernels implement falls back, never runs wrong)
                ref = self.flow.rhs(t, x, self.controller)
                self._checked = True
                if np.abs(xd - ref).max() <= _FUSED_CHECK_REL * max(1.0, float(np.abs(ref).max())):
                    return xd
                self.fused = None
                return ref
            return self.flow.rhs(t, x, self.controller)
        except np.linalg.LinAlgError as e:
            raise _Abort("singular", f"{e} at t = {t:.6g} s") from None

    def drift(self, x) -> float:
        """max|h| at state x."""
        q = x[:self.n]
        hs = float(np.max(np.abs(q[self._sock]))) if self.st.socket is None else 0.0  # compliant: θ_f is free
        if self._fid < 0:
            return hs
        pin.forwardKinematics(self._rm.model, self._mdata, q)
        M = pin.updateFramePlacement(self._rm.model, self._mdata, self._fid)
        a = self._anchor
        dang = (np.arctan2(M.rotation[1, 0], M.rotation[0, 0]) - a[2] + np.pi) % (2 * np.pi) - np.pi
        return max(hs, abs(M.translation[0] - a[0]), abs(M.translation[1] - a[1]), abs(dang))

    def monitors(self):
        st = self.st

        def drift_event(t, x):
            return st.drift_bound - self.drift(x)

        def blow_event(t, x):
            return st.velocity_bound - float(np.max(np.abs(x[self.n:])))

        drift_event.terminal = blow_event.terminal = True
        drift_event.direction = blow_event.direction = -1.0
        return [drift_event, blow_event]

    def run(self, t_a, t_b, x, extra):
        """solve_ivp over [t_a, t_b] (piecewise between sample instants for a sampled controller); returns
        (Segment, t_end, x_end, fired, sol) with fired the index into ``extra`` of the terminal event that stopped
        it, or None, and ``sol.t_events`` the events of every piece."""
        if self.clock is None:
            return self._run_piece(t_a, t_b, x, extra)
        t, x = float(t_a), np.asarray(x, float)
        t_events = [[] for _ in range(2 + len(extra))]
        seg, fired = None, None
        while True:
            if self.clock.due(t):
                self.clock.fire(self, t, x)
            t_next = min(self.clock.next_time, t_b)
            if t_next - t <= self.clock.eps:  # after a sample the next instant is ahead, so this is t = t_b
                break
            # a sample interval is short: offer it whole as the first step (the error control still decides)
            seg, t, x, fired, sol = self._run_piece(t, t_next, x, extra, first_step=min(t_next - t, self.st.max_dt))
            for i, te in enumerate(sol.t_events):
                t_events[i].extend(te.tolist())
            if sol.status == 1 or t >= t_b - self.clock.eps:
                break
        if seg is None:  # a zero-length request: behave as the continuous path does
            return self._run_piece(t_a, t_b, x, extra)
        return seg, t, x, fired, _Events([np.array(te) for te in t_events])

    def _run_piece(self, t_a, t_b, x, extra, first_step=None):
        st = self.st
        events = self.monitors() + list(extra)
        sol = solve_ivp(self.fun, (t_a, t_b), x, method=st.method, rtol=st.rtol, atol=st.atol, max_step=st.max_dt,
                        dense_output=True, events=events, first_step=first_step)
        if sol.status == -1:
            raise _Abort("solver_failed", f"solve_ivp failed in domain {self.d.name}: {sol.message}")
        seg = Segment(t=sol.t.copy(), sol=sol.sol)
        self.segments.append(seg)
        t_end, x_end = float(sol.t[-1]), sol.y[:, -1].copy()
        self.t_end, self.x_end = t_end, x_end
        fired = None
        if sol.status == 1:
            hits = [i for i, ev in enumerate(events) if getattr(ev, "terminal", False) and sol.t_events[i].size
                    and sol.t_events[i][-1] == t_end]
            i = hits[0] if hits else None
            if i == 0:
                raise _Abort("drift_exceeded", f"constraint drift exceeded {st.drift_bound:g} at t = {t_end:.6g} s "
                                               f"in domain {self.d.name}")
            if i == 1:
                raise _Abort("blow_up", f"a velocity exceeded {st.velocity_bound:g} at t = {t_end:.6g} s in "
                                        f"domain {self.d.name}")
            fired = None if i is None else i - 2
        return seg, t_end, x_end, fired, sol


@dataclass(frozen=True)
class _Events:
    """The events of a piecewise run, shaped like ``solve_ivp``'s ``t_events``."""

    t_events: list


class _SampleClock:
    """Sample instants t_k = origin + k·period of a sampled controller, shared by every domain of a run."""

    def __init__(self, controller, period: float, origin: float):
        if not period > 0.0:
            raise ValueError(f"sample_period must be > 0 s, got {period}")
        if not callable(getattr(controller, "sample", None)):
            raise TypeError("a sample_period needs a controller with a sample(t, q, v, domain, context=...) method")
        self.controller, self.period, self.origin = controller, float(period), float(origin)
        self.k = 0  # index of the next sample instant
        # instants closer than this count as equal (rounding of origin + k·period; far below any physical time)
        self.eps = 1e-9 * self.period

    @property
    def next_time(self) -> float:
        return self.origin + self.k * self.period

    def due(self, t: float) -> bool:
        return t >= self.next_time - self.eps

    def fire(self, runner: _Runner, t: float, x: np.ndarray) -> None:
        n = runner.n
        ctx = runner.flow.context(t, x[:n], x[n:])
        self.controller.sample(t, ctx.q, ctx.v, runner.d, context=ctx)
        while self.due(t):
            self.k += 1


def _flow(models, d, anchor, st: IntegrationSettings, t0: float):
    """The plant's flow of domain d: rigid socket (DomainFlow) or compliant (CompliantFlow)."""
    if st.socket is not None and d.has_contact:
        return CompliantFlow(models, d, anchor, st.socket, baumgarte=st.baumgarte, t_start=t0)
    return DomainFlow(models, d, anchor, baumgarte=st.baumgarte, t_start=t0)


def _record(models, controller, d, anchor, st, t0, ts, X, ground_y, fused=None):
    flow = _flow(models, d, anchor, st, t0)
    n = models.full.nv
    nc = d.n_constraints
    m = models.full.B.shape[1]
    k = len(ts)
    U, F, H, JV = np.empty((k, m)), np.empty((k, nc)), np.empty((k, nc)), np.empty((k, nc))
    for i, (t, x) in enumerate(zip(ts, X)):
        ctx = flow.context(t, x[:n], x[n:])
        if fused is not None:  # the domain's fused evaluation (checked against this path when the domain began)
            fused(t, x)
            fused.n_evaluations -= 1  # a recorder call, not one spent integrating
            u = fused.last_u
        else:
            u = flow.input(ctx, controller)
        U[i], F[i], H[i], JV[i] = u, ctx.F(u), ctx.h, ctx.Jv
    contact = None
    if d.has_contact and k:
        contact = contact_validity(models, d, X[:, :n], F, ground_y, mu=st.mu, penetration_tol=PENETRATION_TOL)
    return U, F, H, JV, contact


def _samples(segments, t0, t_end, output_dt):
    if output_dt is None:
        ts = np.concatenate([segments[0].t] + [s.t[1:] for s in segments[1:]])
    else:
        ts = np.arange(t0, t_end, output_dt)
        if ts.size == 0 or ts[-1] < t_end:
            ts = np.append(ts, t_end)
    X = np.empty((ts.size, segments[0].sol(t0).size))
    j = 0
    for i, t in enumerate(ts):
        while j < len(segments) - 1 and t > segments[j].t[-1]:
            j += 1
        X[i] = segments[j].sol(t)  # the dense interpolant reproduces the accepted steps exactly
    return ts, X


def _integrate_domain(runner: _Runner, x0, t0):
    """Integrate one domain through its gate to its guard (segments accumulate in ``runner.segments``).

    Returns (t_end, x_end, end, message); raises _Abort for the monitored failures."""
    st, foot = runner.st, runner.foot
    t_limit = t0 + st.max_step_time
    t, x = t0, np.array(x0, float)
    timeout = f"domain {runner.d.name} did not reach its guard within {st.max_step_time:g} s"
    if runner.drift(x) > st.drift_bound:  # a start already beyond the bound has no crossing to detect
        raise _Abort("drift_exceeded", f"constraint drift {runner.drift(x):.3g} > {st.drift_bound:g} at the start "
                                       f"of domain {runner.d.name} (t = {t0:.6g} s)")
    if foot is None:  # flight: no guard, run for max_step_time
        _, t, x, _, _ = runner.run(t, t_limit, x, [])
        return t, x, "step_timeout", f"flight domain integrated for {st.max_step_time:g} s (no guard)"
    gate = st.gate
    risen = gate.clearance is None or foot.height(x) >= gate.clearance
    if gate.min_time > 0.0:
        extra = [] if risen else [clearance_event(foot, gate.clearance, terminal=False)]
        _, t, x, _, sol = runner.run(t, min(t0 + gate.min_time, t_limit), x, extra)
        if not risen:
            risen = sol.t_events[2].size > 0 or foot.height(x) >= gate.clearance
    if not risen and t < t_limit:
        _, t, x, fired, _ = runner.run(t, t_limit, x, [clearance_event(foot, gate.clearance)])
        risen = fired == 0
    if not risen:
        return t, x, "step_timeout", (f"the swing sole never rose above the gate clearance {gate.clearance:g} m "
                                      f"within {st.max_step_time:g} s of domain {runner.d.name}")
    if t >= t_limit:
        return t, x, "step_timeout", timeout
    _, t, x, fired, _ = runner.run(t, t_limit, x, [touchdown_event(foot)])
    if fired != 0:
        return t, x, "step_timeout", timeout
    ahead = foot.ahead(x)
    if ahead <= 0.0:
        return t, x, "touchdown_behind", (
            f"the swing sole reached the ground {-ahead:.4g} m behind the stance foot at t = {t:.6g} s "
            f"in domain {runner.d.name} (a scuff, not a touchdown of this hybrid model)")
    return t, x, "touchdown", ""


def simulate(models: SystemModels, controller: Controller, x0: np.ndarray, domain0: Domain, *, steps: int,
             anchor0: Anchor | None = None, t0: float = 0.0, rtol: float | None = None, atol: float | None = None,
             max_step_time: float | None = None, settings: IntegrationSettings | None = None,
             **overrides) -> SimulationResult:
    """Simulate the hybrid walking system for ``steps`` domains.

    Parameters
    ----------
    models : SystemModels
    controller : Controller
        The :class:`~mocap_id.simulate.domains.Controller` protocol: ``controller(t, q, v, domain, context=ctx)
        -> u`` (6,), N·m, with the :class:`~mocap_id.simulate.domains.FlowContext` of the state.
    x0 : ndarray, shape (24,)
        Initial state (q, v); it should satisfy the constraints of ``domain0`` (see
        :func:`~mocap_id.simulate.domains.consistent_state`).
    domain0 : Domain
    steps : int
        Number of domains to run (each ending at its guard with an impact).
    anchor0 : Anchor, optional
        Stance anchor of the first domain (default: the stance sole pose at ``x0``).
    t0 : float
        Start time (s).
    rtol, atol, max_step_time : float, optional
        Override the :class:`IntegrationSettings` fields of the same name (defaults 1e-8, 1e-10, 2 s).
    settings : IntegrationSettings, optional
    **overrides :
        Any other :class:`IntegrationSettings` field (``gate``, ``baumgarte``, ``drift_bound``, ``output_dt`` …).

    Returns
    -------
    SimulationResult
        With ``status`` saying why it stopped; a physical failure is a status, not an exception.
    """
    st = settings if settings is not None else IntegrationSettings()
    for name, val in (("rtol", rtol), ("atol", atol), ("max_step_time", max_step_time)):
        if val is not None:
            overrides[name] = val
    if overrides:
        st = replace(st, **overrides)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    n = models.full.nv
    m = models.full.B.shape[1]
    x = np.asarray(x0, dtype=float).copy()
    if x.shape != (2 * n,):
        raise ValueError(f"x0 must have shape ({2 * n},), got {x.shape}")
    d = domain0
    anchor = anchor0 if anchor0 is not None else anchor_at(models, d, x[:n])
    ground_y = st.ground_y if st.ground_y is not None else (anchor.y if anchor is not None else 0.0)
    clock = _SampleClock(controller, st.sample_period, t0) if st.sample_period is not None else None
    if clock is not None:  # the first sample is taken before the probe asks for u(t0)
        clock.fire(_Runner(models, controller, d, anchor, ground_y, st, t0), t0, x)
    probe = _flow(models, d, anchor, st, t0)
    u0 = probe.input(probe.context(t0, x[:n], x[n:]), controller)
    if u0.shape != (m,) or not np.all(np.isfinite(u0)):
        raise ValueError(f"the controller must return a finite array of shape ({m},); got {u0!r}")
    records: list[StepRecord] = []
    t = float(t0)
    status, message = "completed", f"{steps} steps ended at their guards"
    for k in range(steps):
        runner = _Runner(models, controller, d, anchor, ground_y, st, t, clock)
        try:
            t_end, x_end, end, msg = _integrate_domain(runner, x, t)
        except _Abort as a:
            end, msg = a.status, a.message
            t_end, x_end = (runner.t_end, runner.x_end) if runner.segments else (t, x)
        impact = None
        if runner.segments:
            ts, X = _samples(runner.segments, t, t_end, st.output_dt)
            X[-1] = x_end
            U, F, H, JV, contact = _record(models, controller, d, anchor, st, t, ts, X, ground_y,
                                           fused=runner.fused if getattr(runner.fused, "last_u", None) is not None
                                           else None)
            if end == "touchdown":
                reset = impact_map if st.socket is None else compliant_impact
                impact = reset(models, next_domain(models, d), x_end[:n], x_end[n:])
        else:  # failed inside the first solve_ivp call: only the initial state is known
            ts, X = np.array([t]), x[None, :]
            U, F, H, JV = (np.full((1, c), np.nan) for c in (m, d.n_constraints, d.n_constraints, d.n_constraints))
            contact = None
        records.append(StepRecord(index=k, domain=d, anchor=anchor, t=ts, q=X[:, :n].copy(), v=X[:, n:].copy(),
                                  u=U, F=F, h=H, Jv=JV, contact=contact, end=end, impact=impact,
                                  n_evaluations=runner.n_evaluations, segments=tuple(runner.segments)))
        if end != "touchdown":
            status, message = end, msg
            break
        d, anchor, t = impact.domain, impact.anchor, t_end
        x = np.concatenate([impact.q, impact.v_plus])
    return SimulationResult(status=status, message=message, steps=tuple(records), ground_y=float(ground_y),
                            settings=st)


def integrate_domain(models: SystemModels, controller: Controller, d: Domain, anchor: Anchor | None,
                     x0: np.ndarray, t_span: tuple[float, float], *, baumgarte: float = BAUMGARTE_DEFAULT,
                     rtol: float = 1e-8, atol: float = 1e-10, method: str = "DOP853", max_dt: float = 0.01,
                     t_eval: np.ndarray | None = None):
    """Integrate one domain over ``t_span`` with no guard (e.g. flight, or a fixed stance interval).

    Returns
    -------
    scipy.integrate OdeResult
        ``solve_ivp``'s result (``t``, ``y`` (24, n), dense ``sol``) with the attribute ``n_evaluations``.
    """
    f = DomainFlow(models, d, anchor, baumgarte=baumgarte, t_start=t_span[0])
    sol = solve_ivp(lambda t, x: f.rhs(t, x, controller), t_span, np.asarray(x0, float), method=method,
                    rtol=rtol, atol=atol, max_step=max_dt, dense_output=True, t_eval=t_eval)
    sol.n_evaluations = f.n_evaluations
    return sol
