"""Closed-loop walking runs (issue 4 item 5: runs 1–4) and their per-step summaries.

* **Run 1**: the full-system law u(x) (paper eqs. 2, 23; phase from the state in both domains) on every joint.
* **Run 2**: its human part u_r plus the separable subsystem law ū_s(𝒳) (eqs. 10, 24) on the prosthesis, with
  the load-cell wrench F_f and (pw) τ̈ closed exactly by one affine solve per evaluation (theorem mode,
  :func:`mocap_id.control.theorem_mode.theorem_mode_inputs`; docs/THEORY.md §Algebraic loop). Every evaluation
  logs the pointwise theorem difference max |u_s(x) − ū_s(𝒳)| (docs/FORMATS.md §Tolerances row 3: ≤ 1e-9 N·m).

Both controllers use the constrained dynamics *without* the Baumgarte term (eq. 17 with the plain J̇q̇): they
are pure functions of (q, v, domain), as the recorder requires, and the two runs differ only in the algebra of
the loop closure, so their states agree to the integrator's tolerance. The plant is
:func:`~mocap_id.simulate.hybrid.simulate` (Baumgarte-stabilised KKT flow). For speed they evaluate through a
:class:`~mocap_id.control.workspace.ControlWorkspace` per domain (constants built once for *these* models) and,
when the flow hands them its :class:`~mocap_id.simulate.domains.FlowContext`, reuse its mass matrix, bias,
constraint Jacobian and KKT factorization through the context's Baumgarte-free columns (``kkt_free``) instead of recomputing them; called without a context they compute the same quantities
themselves. Either way u equals :func:`~mocap_id.control.full_system.full_system_law` /
:func:`~mocap_id.control.theorem_mode.theorem_mode_inputs` at (q, v, domain) to rounding (≤ 1e-12 relative to
max |u|, tests/test_control_fast.py); t and the Baumgarte state never enter u.

Per step: duration, step length (anchor to anchor), the output jumps at the impact (outputs of the new domain
just after it minus those of the old domain just before), contact-validity counts (tension, slip, CoP outside
the sole, swing-foot penetration) and samples above the torque limit (AMPRO3: 120 N·m). A fitted flat-foot gait
*does* violate contact validity (docs/THEORY.md §Pitfalls 9); the counts say by how much — nothing is clipped.

* **Run 3** (:func:`replay_subsystem`, paper Fig. 5): the prosthesis subsystem alone, integrated under ū_s and
  driven by run 1's recorded socket pose/velocity, F_f and 𝒯 (dense output), compared with run 1.
* **Run 4** (:func:`model2`, paper Fig. 6): the human 24.9 kg heavier; run 2 on it keeps ū_s on the unchanged
  subsystem model; :func:`separable_tracking` measures the prosthesis outputs against the closed-loop ε law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.control.full_system import full_system_law
from mocap_id.control.gait import Gait
from mocap_id.control.outputs import SEPARABLE, evaluate_outputs, output_map
from mocap_id.control.states import gait_state
from mocap_id.control.theorem_mode import theorem_mode_inputs
from mocap_id.control.workspace import ControlWorkspace
from mocap_id.dynamics.sensitivity import with_scaled_human
from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import Controller, Domain, FlowContext, domain
from mocap_id.simulate.hybrid import SimulationResult, StepRecord, simulate

#: Mass added to the human in the paper's Model 2 (Sec. V), kg.
MODEL2_ADDED_MASS_KG = 24.9
#: AMPRO3 joint torque limit, N·m (docs/THEORY.md §Prosthesis parameters; issue 4 item 3).
TORQUE_LIMIT_NM = 120.0
#: Human joint torque bound for reports and gait design, N·m: ≈ 2.3 N·m/kg for the default subject, above the
#: ~1.6 N·m/kg peak ankle moment of normal walking (Winter 2009) — a bound on nonsense, not a muscle model.
HUMAN_TORQUE_LIMIT_NM = 150.0


def torque_limits(models: SystemModels, prosthesis_Nm: float = TORQUE_LIMIT_NM,
                  human_Nm: float = HUMAN_TORQUE_LIMIT_NM) -> dict[str, float]:
    """Per actuated joint, its torque limit (N·m): ``prosthesis_Nm`` for the subsystem joints, else ``human_Nm``."""
    full = models.full
    pros = set(full.spec.group_names("s"))
    return {full.names[i]: (prosthesis_Nm if full.names[i] in pros else human_Nm) for i in full.actuated}


class _WorkspaceController:
    """What the run controllers share: their models and gait, and one fast-path workspace per domain."""

    def __init__(self, models: SystemModels, gait: Gait):
        self.models, self.gait = models, gait
        self._ws: dict[str, ControlWorkspace] = {}

    def _fused(self, d: Domain, anchor, baumgarte: float, theorem: bool, log=None):
        if d.name not in ("pt", "pw") or anchor is None or type(self) not in (FullSystemController,
                                                                              TheoremModeController):
            return None  # a subclass may change the law: it keeps the reference path
        from mocap_id.simulate import fused

        if not fused.available():
            return None
        return fused.FusedRHS(self.workspace(d.name), d, anchor, baumgarte, theorem=theorem, log=log)

    def workspace(self, name: str) -> ControlWorkspace:
        """The fast-path workspace of domain ``name`` for this controller's models and gait (built on first use)."""
        ws = self._ws.get(name)
        if ws is None:
            ws = self._ws[name] = ControlWorkspace(self.models, name, self.gait)
        return ws


class FullSystemController(_WorkspaceController):
    """Run 1: ``u(x)`` of :func:`~mocap_id.control.full_system.full_system_law`, phase from the state.

    Parameters
    ----------
    models : SystemModels
    gait : Gait
    """

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain,
                 context: FlowContext | None = None) -> np.ndarray:
        """u(x) (6,), N·m: the full-system law at (q, v) in domain ``d``."""
        return self.workspace(d.name).full_law(q, v, _usable(context, d))

    def fused_rhs(self, d: Domain, anchor, baumgarte: float):
        """The closed loop's ẋ(t, x) in one compiled call (:class:`~mocap_id.simulate.fused.FusedRHS`), or None
        when the kernels are not installed or the domain is not pt / pw."""
        return self._fused(d, anchor, baumgarte, theorem=False)

    def validated(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain) -> np.ndarray:
        """The same u through the public, validated :func:`~mocap_id.control.full_system.full_system_law`."""
        return full_system_law(self.models.full, q, v, d.name, self.gait).u


def _usable(context: FlowContext | None, d: Domain) -> FlowContext | None:
    """The flow context if it carries the Baumgarte-free drift columns of this walking domain, else None."""
    if context is None or getattr(context, "kkt_free", None) is None or context.domain.name != d.name:
        return None
    return context


class TheoremModeController(_WorkspaceController):
    """Run 2: (u_r, ū_s) from :func:`~mocap_id.control.theorem_mode.theorem_mode_inputs` (F_f and, in pw, τ̈ closed
    exactly). The returned torque is a pure function of (q, v, domain); as a side record, every call appends
    (t, domain, max|u − u(x)|) to ``log`` (the loop's u against the full law's at the same state).

    Parameters
    ----------
    models : SystemModels
        ``models.sub`` is the only model ū_s sees.
    gait : Gait
    """

    def __init__(self, models: SystemModels, gait: Gait):
        super().__init__(models, gait)
        self.log: list[tuple[float, str, float]] = []

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain,
                 context: FlowContext | None = None) -> np.ndarray:
        """u = (u_r, ū_s) (6,), N·m, at (q, v) in domain ``d``; logs its difference to u(x)."""
        u, diff = self.workspace(d.name).theorem_mode(q, v, _usable(context, d))
        self.log.append((float(t), d.name, diff))
        return u

    def fused_rhs(self, d: Domain, anchor, baumgarte: float):
        """The closed loop's ẋ(t, x) in one compiled call (:class:`~mocap_id.simulate.fused.FusedRHS`), logging
        to ``log`` as a call does; None when the kernels are not installed or the domain is not pt / pw."""
        return self._fused(d, anchor, baumgarte, theorem=True, log=self.log)

    def validated(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain) -> np.ndarray:
        """The same u through the public, validated :func:`~mocap_id.control.theorem_mode.theorem_mode_inputs` (not
        logged)."""
        return theorem_mode_inputs(self.models, q, v, d.name, self.gait).u

    @property
    def max_abs_diff_Nm(self) -> float:
        """Largest pointwise theorem difference over every evaluation so far, N·m."""
        return max((e[2] for e in self.log), default=float("nan"))


@dataclass(frozen=True)
class StepSummary:
    """One domain of a run (SI units).

    Attributes
    ----------
    index : int
    domain : str
    duration : float
        s.
    length : float
        Forward distance from this step's stance anchor to the next one, m (NaN without a touchdown).
    y2_jump, y2_dot_jump : ndarray, shape (5,)
        At the impact ending the step: new-domain y2 (rad) / ẏ2 (rad/s) just after minus old-domain values just
        before (NaN without a touchdown). Zero for a hybrid-invariant gait.
    y2_plus, y2_dot_plus : ndarray, shape (5,)
        New-domain output errors just after the impact.
    n_samples : int
    n_tension, n_slip, n_cop_outside, n_penetration : int
        Contact-validity violations over the step's samples (normal force ≤ 0; |F_x| > μF_y; CoP outside the
        sole; swing sole below the ground).
    max_abs_u : dict of str to float
        Per joint, max |u| over the samples, N·m.
    n_over_limit : dict of str to int
        Per joint, samples with |u| above its limit (:func:`torque_limits`: prosthesis
        :data:`TORQUE_LIMIT_NM`, human :data:`HUMAN_TORQUE_LIMIT_NM`).
    end : str
    """

    index: int
    domain: str
    duration: float
    length: float
    y2_jump: np.ndarray
    y2_dot_jump: np.ndarray
    y2_plus: np.ndarray
    y2_dot_plus: np.ndarray
    n_samples: int
    n_tension: int
    n_slip: int
    n_cop_outside: int
    n_penetration: int
    max_abs_u: dict
    n_over_limit: dict
    end: str


def _outputs(models: SystemModels, gait: Gait, name: str, q: np.ndarray, v: np.ndarray):
    full = models.full
    ov = evaluate_outputs(output_map(full, name), gait.domain(name), full, q, v)
    return ov.y[1:], ov.y_dot[1:]


def step_summaries(models: SystemModels, gait: Gait, sim: SimulationResult,
                   limits_Nm: dict[str, float] | None = None) -> tuple[StepSummary, ...]:
    """Per-step summaries of a run (see :class:`StepSummary`); ``limits_Nm`` per joint, default
    :func:`torque_limits`."""
    full = models.full
    limits_Nm = torque_limits(models) if limits_Nm is None else limits_Nm
    names = tuple(full.names[i] for i in full.actuated)
    out = []
    for s in sim.steps:
        nan5 = np.full(5, np.nan)
        jump, jump_d, yp, ydp, length = nan5, nan5, nan5, nan5, float("nan")
        if s.impact is not None:
            ym, ydm = _outputs(models, gait, s.domain.name, s.q[-1], s.v[-1])
            yp, ydp = _outputs(models, gait, s.impact.domain.name, s.impact.q, s.impact.v_plus)
            jump, jump_d = yp - ym, ydp - ydm
            length = float(s.impact.anchor.x - s.anchor.x) if s.anchor is not None else float("nan")
        c = s.contact
        U = np.abs(s.u)
        out.append(StepSummary(
            index=s.index, domain=s.domain.name, duration=s.t_end - s.t_start, length=length, y2_jump=jump,
            y2_dot_jump=jump_d, y2_plus=yp, y2_dot_plus=ydp, n_samples=int(s.t.size),
            n_tension=c.n_tension if c else 0, n_slip=c.n_slip if c else 0,
            n_cop_outside=c.n_cop_outside if c else 0, n_penetration=c.n_penetration if c else 0,
            max_abs_u={n: float(np.nanmax(U[:, k])) for k, n in enumerate(names)},
            n_over_limit={n: int(np.count_nonzero(U[:, k] > limits_Nm[n])) for k, n in enumerate(names)},
            end=s.end))
    return tuple(out)


@dataclass(frozen=True)
class RunResult:
    """A closed-loop run.

    Attributes
    ----------
    label : str
        ``"full"`` (run 1) or ``"theorem"`` (run 2).
    sim : SimulationResult
    summaries : tuple of StepSummary
    theorem_log : ndarray, shape (n_eval, 2)
        Run 2: (t in s, max |u − u(x)| in N·m) of every controller evaluation; empty for run 1.
    theorem_log_domains : tuple of str
        Domain of each logged evaluation.
    x0 : ndarray, shape (24,)
    """

    label: str
    sim: SimulationResult
    summaries: tuple[StepSummary, ...]
    theorem_log: np.ndarray
    theorem_log_domains: tuple[str, ...]
    x0: np.ndarray

    @property
    def steps_completed(self) -> int:
        """Steps that ended in a touchdown."""
        return self.sim.n_steps

    @property
    def theorem_max_abs_Nm(self) -> float:
        """Run 2: the largest pointwise theorem difference (N·m); NaN for run 1."""
        return float(np.max(self.theorem_log[:, 1])) if self.theorem_log.size else float("nan")

    def contact_violations(self) -> dict[str, int]:
        """Counts per kind over all steps."""
        return {k: int(sum(getattr(s, k) for s in self.summaries))
                for k in ("n_tension", "n_slip", "n_cop_outside", "n_penetration")}

    def torque_exceedances(self) -> dict[str, int]:
        """Samples over the torque limit per joint, all steps."""
        keys = self.summaries[0].n_over_limit if self.summaries else {}
        return {k: int(sum(s.n_over_limit[k] for s in self.summaries)) for k in keys}

    def max_abs_torque(self) -> dict[str, float]:
        """Largest |u| per joint over all steps, N·m."""
        keys = self.summaries[0].max_abs_u if self.summaries else {}
        return {k: float(max(s.max_abs_u[k] for s in self.summaries)) for k in keys}


def run(models: SystemModels, gait: Gait, controller: str | Controller = "full", *, steps: int = 4,
        domain0: str = "pt", tau0: float = 0.0, y_offset=None, y2_dot_offset=None, label: str | None = None,
        **sim_kw) -> RunResult:
    """Simulate ``steps`` domains from the gait's state at ``tau0`` (optionally off it) under run 1
    (``controller="full"``), run 2 (``"theorem"``) or any :class:`~mocap_id.simulate.domains.Controller`.

    Parameters
    ----------
    models : SystemModels
    gait : Gait
    controller : {"full", "theorem"} or Controller
    label : str, optional
        The result's label (default: the controller's name, or ``"custom"`` for a controller object).
    steps : int
    domain0 : {"pt", "pw"}
    tau0 : float
        Initial phase.
    y_offset, y2_dot_offset : ndarray, optional
        Initial output errors (see :func:`~mocap_id.control.states.gait_state`).
    **sim_kw
        Passed to :func:`~mocap_id.simulate.hybrid.simulate` (``rtol``, ``atol``, ``output_dt`` …).
    """
    if controller == "full":
        ctrl = FullSystemController(models, gait)
    elif controller == "theorem":
        ctrl = TheoremModeController(models, gait)
    elif callable(controller):
        ctrl = controller
    else:
        raise ValueError(f"controller must be 'full', 'theorem' or a controller object, got {controller!r}")
    q0, v0 = gait_state(models, domain0, gait, tau0, y_offset, y2_dot_offset)
    x0 = np.concatenate([q0, v0])
    sim = simulate(models, ctrl, x0, domain(models, domain0), steps=steps, **sim_kw)
    log = np.array([(e[0], e[2]) for e in ctrl.log]) if isinstance(ctrl, TheoremModeController) else np.zeros((0, 2))
    doms = tuple(e[1] for e in ctrl.log) if isinstance(ctrl, TheoremModeController) else ()
    if label is None:
        label = controller if isinstance(controller, str) else "custom"
    return RunResult(label=label, sim=sim, summaries=step_summaries(models, gait, sim), theorem_log=log,
                     theorem_log_domains=doms, x0=x0)


def state_difference(a: SimulationResult, b: SimulationResult) -> dict[str, float]:
    """max |x_a(t) − x_b(t)| per domain name over the steps both runs completed, compared on run a's sample
    times inside the overlap of each step's time span (dense output of run b). Units mixed (m, rad, m/s,
    rad/s): the state's own."""
    out: dict[str, float] = {}
    for sa, sb in zip(a.steps, b.steps):
        t_hi = min(sa.t_end, sb.t_end)
        t_lo = max(sa.t_start, sb.t_start)
        ts = sa.t[(sa.t >= t_lo) & (sa.t <= t_hi)]
        if ts.size == 0:
            continue
        xa = np.column_stack([sa.q, sa.v])[(sa.t >= t_lo) & (sa.t <= t_hi)]
        xb = np.array([_dense(sb, t) for t in ts])
        out[sa.domain.name] = max(out.get(sa.domain.name, 0.0), float(np.max(np.abs(xa - xb))))
    return out


def _dense(s: StepRecord, t: float) -> np.ndarray:
    return s.state(float(t))


def human_mass(models: SystemModels) -> float:
    """m_h: the summed mass of the human bodies (group "l": HAT, intact leg, residual thigh), kg."""
    return float(sum(j.body.mass for j in models.full.spec.joints if j.group == "l"))


def model2(models: SystemModels, added_mass: float = MODEL2_ADDED_MASS_KG) -> tuple[SystemModels, float]:
    """The paper's Model 2 (docs/THEORY.md §Simulation): every human segment mass and inertia × (m_h +
    added)/m_h, the prosthesis and the subsystem model unchanged. Returns (models, factor).

    Running :func:`run` with ``controller="theorem"`` on it is the paper's experiment: the human part of the
    law uses Model 2's true dynamics, ū_s still uses ``models.sub`` (unchanged) fed by Model 2's F_f.
    """
    m_h = human_mass(models)
    factor = (m_h + float(added_mass)) / m_h
    return with_scaled_human(models, factor), factor


@dataclass(frozen=True)
class Tracking:
    """Separable (prosthesis) output tracking of a run, per step (rows of :data:`~mocap_id.control.outputs.
    SEPARABLE`: pt hip velocity (m/s) and stance calf (rad); pw swing knee and ankle (rad)).

    Attributes
    ----------
    rms : tuple of ndarray, shape (2,)
        Per step, RMS of each separable output error over the step's samples.
    law_deviation : tuple of float
        Per step, max |y(t) − y_ε(t)| over the samples, with y_ε the closed-loop law from the step's
        post-impact values: y1(0)e^{−εt} (relative degree 1), (y(0) + (ẏ(0) + εy(0))t)e^{−εt} (degree 2).
        Zero up to integration error when ū_s linearizes the prosthesis outputs exactly.
    domains : tuple of str
    """

    rms: tuple
    law_deviation: tuple
    domains: tuple

    def rms_by_domain(self) -> dict[str, np.ndarray]:
        """RMS over all samples of each domain's two separable outputs (from the per-step RMS, equal weights)."""
        out = {}
        for d in ("pt", "pw"):
            r = [x for x, n in zip(self.rms, self.domains) if n == d]
            if r:
                out[d] = np.sqrt(np.mean(np.square(r), axis=0))
        return out

    @property
    def max_law_deviation(self) -> float:
        """Largest per-step law deviation (NaN without steps)."""
        return max(self.law_deviation, default=float("nan"))


def separable_errors(models: SystemModels, gait: Gait, sim: SimulationResult
                     ) -> list[tuple[np.ndarray, str, np.ndarray]]:
    """The separable outputs y = yᵃ − yᵈ (rows :data:`mocap_id.control.outputs.SEPARABLE`, phase from the
    state) at every recorded sample of ``sim``, per step: ``(t, domain, Y)``, Y shape (n, 2).

    The output map reads coordinate names and the stance-leg lengths only, so the nominal ``models`` serve a
    Model 2 run too (Model 2 scales the human's masses and inertias, not its lengths)."""
    full = models.full
    out = []
    for s in sim.steps:
        name = s.domain.name
        if name not in SEPARABLE:
            continue
        om, g, idx = output_map(full, name), gait.domain(name), list(SEPARABLE[name])
        Y = np.array([evaluate_outputs(om, g, full, q, v).y[idx] for q, v in zip(s.q, s.v)]).reshape(-1, 2)
        out.append((np.asarray(s.t, float), name, Y))
    return out


def separable_tracking(models: SystemModels, gait: Gait, sim: SimulationResult) -> Tracking:
    """Tracking of the prosthesis outputs along a run (see :class:`Tracking`); phase from the state."""
    full = models.full
    eps = gait.eps
    rms, dev, doms = [], [], []
    for s in sim.steps:
        name = s.domain.name
        om = output_map(full, name)
        g = gait.domain(name)
        vals = [evaluate_outputs(om, g, full, q, v) for q, v in zip(s.q, s.v)]
        idx = list(SEPARABLE[name])
        Y = np.array([ov.y[idx] for ov in vals])
        Yd = np.array([ov.y_dot[idx] for ov in vals])
        t = s.t - s.t[0]
        pred = np.empty_like(Y)
        for k, i in enumerate(idx):
            if i == 0:
                pred[:, k] = Y[0, k] * np.exp(-eps * t)
            else:
                pred[:, k] = (Y[0, k] + (Yd[0, k] + eps * Y[0, k]) * t) * np.exp(-eps * t)
        rms.append(np.sqrt(np.mean(Y ** 2, axis=0)))
        dev.append(float(np.max(np.abs(Y - pred))))
        doms.append(name)
    return Tracking(rms=tuple(rms), law_deviation=tuple(dev), domains=tuple(doms))


@dataclass(frozen=True)
class ReplayResult:
    """Run 3: the prosthesis subsystem alone, replayed on a run's recorded signals.

    Attributes
    ----------
    t : tuple of ndarray
        Per step, the comparison times (the recorded run's samples), s.
    x_sub : tuple of ndarray, shape (n, 10)
        Subsystem states (θ̄ = socket x, y, angle, knee, ankle; then θ̄̇) at those times.
    x_ref : tuple of ndarray, shape (n, 10)
        The same quantities from the recorded run (socket kinematics and prosthesis joints).
    max_abs_diff : dict of str to float
        Per domain, max |x_sub − x_ref| (m, rad, m/s, rad/s).
    domains : tuple of str
    """

    t: tuple
    x_sub: tuple
    x_ref: tuple
    max_abs_diff: dict
    domains: tuple


def _recorded_signals(models: SystemModels, controller, step: StepRecord, anchor_flow, t: float):
    """What the prosthesis sensors read at time t of a recorded step (dense output): 𝒳 with the applied F_f,
    the phase 𝒯 with τ̈ of the applied motion, and the reference subsystem state."""
    from mocap_id.control.outputs import PhaseSignal, phase_from_state
    from mocap_id.control.subsystem import subsystem_inputs_from_full

    full = models.full
    n = full.nv
    x = step.state(t)
    q, v = x[:n], x[n:]
    ctx = anchor_flow.context(t, q, v)
    u = controller(t, q, v, step.domain, context=None)  # no flow context: the controller computes its dynamics
    F = ctx.F(u)
    X0 = subsystem_inputs_from_full(full, q, v, np.zeros(3))
    c, s = np.cos(X0.socket_pose[2]), np.sin(X0.socket_pose[2])
    F_f = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ F[3:6]
    name = step.domain.name
    phase = None
    if name == "pw":
        om = output_map(full, name)
        tau, td, tdd = phase_from_state(om, controller.gait.domain(name), full, q, v, ctx.qdd(u))
        phase = PhaseSignal(float(tau), float(td), float(tdd))
    return X0, F_f, phase


def replay_subsystem(models: SystemModels, gait: Gait, recorded: RunResult, *, steps: int | None = None,
                     rtol: float = 1e-8, atol: float = 1e-10) -> ReplayResult:
    """Run 3 (paper Fig. 5): integrate the prosthesis subsystem alone (``models.sub``: free socket base,
    knee, ankle; in pt its flat foot, eq. 19) under ū_s(𝒳) (eqs. 10, 24), driven by what run 1 recorded —
    the socket pose and velocity (the thigh IMU, into 𝒳), the socket wrench F_f (the load cell: into 𝒳 and into
    the subsystem dynamics) and, in pw, 𝒯 from the human stance leg — all from the run's dense output. The
    subsystem's own base and joints are integrated from the run's state at each step start and compared with
    the run at its samples.

    Parameters
    ----------
    models : SystemModels
    gait : Gait
    recorded : RunResult
        A run 1 (``label="full"``) result.
    steps : int, optional
        Replay the first ``steps`` steps (default all).
    rtol, atol : float
        ``solve_ivp`` (DOP853) tolerances.
    """
    from scipy.integrate import solve_ivp

    from mocap_id.control.subsystem import SubsystemInputs, subsystem_inputs_from_full, subsystem_law
    from mocap_id.dynamics.subsystem_constrained import subsystem_terms
    from mocap_id.simulate.domains import DomainFlow

    if recorded.label != "full":
        raise ValueError("replay_subsystem needs a run 1 (full-system law) result")
    full, sub = models.full, models.sub
    n = full.nv
    ctrl = FullSystemController(models, gait)
    ts_all, xs_all, xr_all, doms = [], [], [], []
    diff: dict[str, float] = {}
    for step in recorded.sim.steps[: steps if steps is not None else len(recorded.sim.steps)]:
        name = step.domain.name
        om = output_map(full, name)
        flow = DomainFlow(models, step.domain, step.anchor, baumgarte=recorded.sim.settings.baumgarte,
                          t_start=step.t_start)
        stance = name == "pt"

        def rhs(t, xb, step=step, flow=flow, om=om, stance=stance):
            X0, F_f, phase = _recorded_signals(models, ctrl, step, flow, t)
            k = sub.nv
            qb, vb = xb[:k], xb[k:]
            # pt: the socket pose follows from the prosthesis joints and the flat foot (the paper's remark,
            # docs/THEORY.md §Subsystem law), i.e. the subsystem's own base state; pw: the thigh IMU (recorded
            # socket signals)
            pose, vel = (qb[:3], vb[:3]) if stance else (X0.socket_pose, X0.socket_velocity)
            X = SubsystemInputs(socket_pose=pose, socket_velocity=vel, q_s=qb[3:], v_s=vb[3:], F_f=F_f)
            u_bar = subsystem_law(sub, om, gait, X, phase=phase).u_bar
            terms = subsystem_terms(sub, qb, vb, stance)
            return np.concatenate([vb, terms.qdd(u_bar, F_f)])

        def ref(x):
            X = subsystem_inputs_from_full(full, x[:n], x[n:], np.zeros(3))
            return np.concatenate([X.q_bar, X.v_bar])

        x0 = ref(step.state(step.t_start))
        sol = solve_ivp(rhs, (step.t_start, step.t_end), x0, method="DOP853", rtol=rtol, atol=atol,
                        t_eval=step.t, max_step=recorded.sim.settings.max_dt)
        xs = sol.y.T
        xr = np.array([ref(np.concatenate([q, v])) for q, v in zip(step.q, step.v)])[: xs.shape[0]]
        ts_all.append(sol.t)
        xs_all.append(xs)
        xr_all.append(xr)
        doms.append(name)
        diff[name] = max(diff.get(name, 0.0), float(np.max(np.abs(xs - xr))))
    return ReplayResult(t=tuple(ts_all), x_sub=tuple(xs_all), x_ref=tuple(xr_all), max_abs_diff=diff,
                        domains=tuple(doms))


def feet_in_contact(d: Domain) -> frozenset:
    """Sides ("l", "r") with a foot on the ground in domain ``d``: the domain's ``feet_in_contact`` if it says
    (multi-contact domains with double support), else its stance side (single support), else none (flight)."""
    sides = getattr(d, "feet_in_contact", None)
    if sides is not None:
        return frozenset(sides)
    return frozenset((d.stance_side,)) if d.has_contact else frozenset()


@dataclass(frozen=True)
class GaitMetrics:
    """Spatiotemporal parameters of a simulated walk, from its contact sequence (SI units).

    Attributes
    ----------
    speed_m_s : float
        Forward displacement of the pelvis (``base_x``) from the start to the last foot strike, over that time.
    double_support_pct : float
        Time with both feet on the ground over the same time, percent: the share of the gait cycle when the time
        holds whole strides (the runs start at a foot strike, phase 0 of a step).
    cadence_steps_min : float
        Foot strikes (a foot that was not on the ground lands) per minute over the same time.
    n_footsteps : int
    duration_s : float
        Start to last foot strike, s.
    """

    speed_m_s: float
    double_support_pct: float
    cadence_steps_min: float
    n_footsteps: int
    duration_s: float

    def to_dict(self) -> dict:
        """Plain values."""
        return {k: getattr(self, k) for k in ("speed_m_s", "double_support_pct", "cadence_steps_min",
                                              "n_footsteps", "duration_s")}


def gait_metrics(models: SystemModels, sim: SimulationResult) -> GaitMetrics:
    """:class:`GaitMetrics` of a run, computed from its domains and impacts only (any domain sequence: a foot
    strike is an impact after which a foot is on the ground that was not before it; double support is the time
    spent in domains with both feet on the ground). NaN when the run has no foot strike."""
    bx = models.full.index["base_x"]
    t0, x0 = sim.steps[0].t_start, float(sim.steps[0].q[0, bx])
    n, t_last, x_last, ds = 0, t0, x0, 0.0
    ds_upto_last = 0.0
    for s in sim.steps:
        before = feet_in_contact(s.domain)
        if len(before) >= 2:
            ds += s.t_end - s.t_start
        if s.impact is not None and feet_in_contact(s.impact.domain) - before:
            n += 1
            t_last, x_last, ds_upto_last = s.t_end, float(s.q[-1, bx]), ds
    dur = t_last - t0
    if n == 0 or dur <= 0.0:
        nan = float("nan")
        return GaitMetrics(nan, nan, nan, 0, float(dur))
    return GaitMetrics(speed_m_s=(x_last - x0) / dur, double_support_pct=100.0 * ds_upto_last / dur,
                       cadence_steps_min=60.0 * n / dur, n_footsteps=n, duration_s=float(dur))
