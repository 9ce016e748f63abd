"""Realistic (sampled-sensor) mode of the separable prosthesis controller (issue 4 item 3;
docs/THEORY.md §Simulation; docs/THEORY.md §Algebraic loop).

Theorem mode (:class:`~mocap_id.simulate.runs.TheoremModeController`) closes the F_f–u and τ̈–u algebraic loop
exactly at every state. A real prosthesis cannot: its controller is digital. Here ū_s runs at a sensor rate
f_s: at each sample instant t_k = t0 + k/f_s it reads

* the socket pose and velocity (thigh IMU) and the prosthesis joint encoders (𝒳 without F_f),
* the load cell F_f and, in pw, the phase 𝒯 = (τ, τ̇, τ̈) from the human stance leg, as the plant produced them
  just before t_k, i.e. under the torque still held from t_{k−1}: F_f = R(λ_f + λ_g u⁻), τ̈ = ∂τ/∂θ θ̈(u⁻) with
  u⁻ = (u_r(x_k), ū_{k−1}) — the loop is broken by one sample, as a load cell breaks it,

computes ū_s(𝒳_k, 𝒯_k) from the subsystem model alone (:func:`~mocap_id.control.subsystem.subsystem_law`) and
holds it (zero-order hold) until t_{k+1}. The human part u_r is the continuous full-system law u_r(x) (as in
run 2). The plant is :func:`~mocap_id.simulate.hybrid.simulate` with ``sample_period = 1/f_s``: one
``solve_ivp`` run per sample interval, impacts located inside the interval in which they happen.

**The loop gain.** At a fixed state, ū_k = ū* + L (ū_{k−1} − ū*), with ū* the theorem-mode torque and
L = K_F R λ_g^s + k_τ ∂τ/∂θ G_s (2×2: the subsystem law's gain on F_f and τ̈ times how F_f and τ̈ respond to
the prosthesis torque through the full dynamics). The delayed loop is the fixed-point iteration of the exact
solve, one iteration per sample: it converges only if ρ(L) < 1 and then like ρ(L)^k — a time constant of
T/(1 − ρ) that shrinks with the period T but, for ρ near 1, is many samples long. :class:`SampledSensorController`
logs ρ(L) at every sample (``loop_gain``) with the exact ū* at the same state, so the error of the held torque
splits into this loop lag and the hold itself.

Measured (data-fitted gait; docs/VALIDATION.md): in pw ρ ≈ 0.81–0.91 and max|Δu_s| against theorem mode
halves with each doubling of f_s (14.4 → 2.4 N·m from 250 Hz to 2 kHz over a step); in pt ρ ≈ 0.995 at every
state (the prosthesis is a closed chain between the ground and the heavy human), the lag T/(1 − ρ)·|u̇*| is
hundreds of N·m at any rate up to several kHz and a pt step blows up: the one-sample-late rigid load cell
does not close the pt loop at realistic rates.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from mocap_id.control.affine import _input_split, _socket_rotation
from mocap_id.control.full_system import full_system_law
from mocap_id.control.gait import Gait
from mocap_id.control.outputs import PhaseSignal, output_map, phase_from_state
from mocap_id.control.states import gait_state
from mocap_id.control.subsystem import subsystem_inputs_from_full, subsystem_law
from mocap_id.control.theorem_mode import theorem_mode_inputs
from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import Domain, FlowContext, domain
from mocap_id.simulate.hybrid import simulate
from mocap_id.simulate.runs import TORQUE_LIMIT_NM, RunResult, run, separable_tracking, step_summaries

#: Sensor rates of :func:`realistic_mode_curve` (Hz): 250 Hz (a slow embedded loop) to 2 kHz.
DEFAULT_RATES_HZ = (250.0, 500.0, 1000.0, 2000.0)


@dataclass(frozen=True)
class SensorSample:
    """What the prosthesis controller read and did at one sample instant.

    Attributes
    ----------
    t : float
        Sample instant (s).
    domain : str
    F_f : ndarray, shape (3,)
        Load-cell wrench (world axes; N, N, N·m) under the torque held before t.
    tau_ddot : float
        Measured τ̈ (1/s²) under that torque; NaN in pt (τ_pt from the prosthesis joints).
    u_s_bar : ndarray, shape (m_s,)
        ū_s computed and held from t, N·m.
    u_s_exact : ndarray, shape (m_s,)
        The theorem-mode (exactly closed) ū_s at the same state, N·m.
    loop_gain : float
        ρ(L), the spectral radius of the one-sample loop map at this state.
    """

    t: float
    domain: str
    F_f: np.ndarray
    tau_ddot: float
    u_s_bar: np.ndarray
    u_s_exact: np.ndarray
    loop_gain: float


class _ZeroOrderHold:
    """What both sampled controllers share: the rate, the human/prosthesis input split and the held ū_s."""

    def _setup(self, models: SystemModels, gait: Gait, rate_hz: float) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0 Hz, got {rate_hz}")
        self.models, self.gait = models, gait
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        full = models.full
        self._pos_r, self._pos_s = _input_split(full)
        self._om = {d: output_map(full, d) for d in ("pt", "pw")}
        self._t: list[float] = []
        self._u: list[np.ndarray] = []

    def _compose(self, u_r: np.ndarray, u_s: np.ndarray) -> np.ndarray:
        u = np.empty(self._pos_r.size + self._pos_s.size)
        u[self._pos_r], u[self._pos_s] = u_r, u_s
        return u

    def held(self, t: float) -> np.ndarray:
        """ū_s held at time t (N·m): the value of the last sample instant ≤ t."""
        i = bisect.bisect_right(self._t, float(t) + 1e-9 * self.period) - 1
        if i < 0:
            raise ValueError(f"no sample taken at or before t = {t:.6g} s")
        return self._u[i]


class SampledSensorController(_ZeroOrderHold):
    """u = (u_r(x), ū_s held): the continuous human law and the digital prosthesis law at ``rate_hz``.

    Use with ``simulate(..., sample_period=controller.period)``. Between samples ``__call__`` returns the held
    ū_s of the sample interval containing t (right-continuous: at t_k the value computed at t_k), so it is a
    function of its arguments once the samples are taken, as the recorder needs.

    Parameters
    ----------
    models : SystemModels
        ``models.sub`` is the only model ū_s sees.
    gait : Gait
    rate_hz : float
        Sensor / controller rate f_s (Hz).
    initial : {"theorem", "zero"}
        Torque taken as held before the first sample: the exact loop solution at the initial state (as if the
        controller had been running on the gait) or zero (a cold start).
    """

    def __init__(self, models: SystemModels, gait: Gait, rate_hz: float, *, initial: str = "theorem"):
        if initial not in ("theorem", "zero"):
            raise ValueError(f"initial must be 'theorem' or 'zero', got {initial!r}")
        self._setup(models, gait, rate_hz)
        self.initial = initial
        self.samples: list[SensorSample] = []

    def _u_r(self, q, v, name: str, context: FlowContext | None) -> np.ndarray:
        # the flow's own constrained terms (its constraint bias carries the Baumgarte term ω-terms·h, ~1e-8 m/s²
        # at the drift of a run; the law then differs from the one on un-stabilised terms by ~1e-7 N·m)
        terms = context.terms if context is not None else None
        return full_system_law(self.models.full, q, v, name, self.gait, terms=terms).u_r

    def sample(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain, context: FlowContext) -> None:
        """Read the sensors at t under the held torque, compute ū_s(𝒳, 𝒯) and hold it."""
        full, sub = self.models.full, self.models.sub
        name = d.name
        om, g = self._om[name], self.gait.domain(name)
        u_r = self._u_r(q, v, name, context)
        X0 = subsystem_inputs_from_full(full, q, v, np.zeros(3))
        R = _socket_rotation(X0.socket_pose[2])
        dtau = om.hip_row(full) / g.phase_span
        # the subsystem law's affine form at this state (F_f and τ̈ enter only through c, K_F, k_τ)
        tau, td, _ = phase_from_state(om, g, full, q, v)
        sl = subsystem_law(sub, om, self.gait, X0, phase=PhaseSignal(float(tau), float(td), 0.0)
                           if name == "pw" else None)
        ps = self._pos_s
        lam_s = R @ context.terms.lambda_g[3:6][:, ps]
        L = sl.K_F @ lam_s + (np.outer(sl.k_tau, dtau @ context.qdd_u[:, ps]) if name == "pw" else 0.0)
        # exact loop solution ū* (theorem mode with u_r = u_r(x)): ū = c + K_F F_f(ū) + k_τ τ̈(ū)
        u0 = self._compose(u_r, np.zeros(ps.size))
        F_r, tdd_r = R @ context.F(u0)[3:6], float(dtau @ context.qdd(u0))
        rhs = sl.c + sl.K_F @ F_r + (sl.k_tau * tdd_r if name == "pw" else 0.0)
        u_star = np.linalg.solve(np.eye(ps.size) - L, rhs)
        if self._u:
            prev = self._u[-1]
        else:
            prev = u_star if self.initial == "theorem" else np.zeros(ps.size)
        u_minus = self._compose(u_r, prev)
        F_f = R @ context.F(u_minus)[3:6]
        tdd = float(dtau @ context.qdd(u_minus)) if name == "pw" else float("nan")
        u_bar = sl.at(F_f, tdd if name == "pw" else 0.0)
        self._t.append(float(t))
        self._u.append(u_bar)
        self.samples.append(SensorSample(t=float(t), domain=name, F_f=F_f, tau_ddot=tdd, u_s_bar=u_bar,
                                         u_s_exact=u_star, loop_gain=float(np.max(np.abs(np.linalg.eigvals(L))))))

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain,
                 context: FlowContext | None = None) -> np.ndarray:
        """u = (u_r(x), held ū_s) (6,), N·m, at time ``t``."""
        return self._compose(self._u_r(q, v, d.name, context), self.held(t))


@dataclass(frozen=True)
class SampledRun:
    """A realistic-mode run.

    Attributes
    ----------
    run : RunResult
        ``label="realistic"``; ``theorem_log`` holds (t_k, max|ū_k − ū*_k|) per sample (the loop lag, N·m).
    rate_hz : float
    samples : tuple of SensorSample
    """

    run: RunResult
    rate_hz: float
    samples: tuple[SensorSample, ...]

    @property
    def t_samples(self) -> np.ndarray:
        """(n_samples,) sample times t_k, s."""
        return np.array([s.t for s in self.samples])

    @property
    def u_s_bar(self) -> np.ndarray:
        """(n_samples, m_s) held torques, N·m."""
        return np.array([s.u_s_bar for s in self.samples])

    @property
    def loop_gain(self) -> np.ndarray:
        """(n_samples,) ρ(L), the spectral radius of the one-sample loop map, per sample."""
        return np.array([s.loop_gain for s in self.samples])


def run_sampled(models: SystemModels, gait: Gait, rate_hz: float, steps: int = 2, *, domain0: str = "pt",
                tau0: float = 0.0, initial: str = "theorem", y_offset=None, y2_dot_offset=None,
                **sim_kw) -> SampledRun:
    """Realistic mode: simulate ``steps`` domains from the gait's state at ``tau0`` with the human law u_r(x)
    and the prosthesis law ū_s sampled at ``rate_hz`` with a one-sample-delayed load cell and 𝒯 (see the module
    docstring and :class:`SampledSensorController`). ``**sim_kw`` go to
    :func:`~mocap_id.simulate.hybrid.simulate`."""
    ctrl = SampledSensorController(models, gait, rate_hz, initial=initial)
    q0, v0 = gait_state(models, domain0, gait, tau0, y_offset, y2_dot_offset)
    x0 = np.concatenate([q0, v0])
    sim = simulate(models, ctrl, x0, domain(models, domain0), steps=steps, sample_period=ctrl.period, **sim_kw)
    log = np.array([(s.t, float(np.max(np.abs(s.u_s_bar - s.u_s_exact)))) for s in ctrl.samples])
    rr = RunResult(label="realistic", sim=sim, summaries=step_summaries(models, gait, sim), theorem_log=log,
                   theorem_log_domains=tuple(s.domain for s in ctrl.samples), x0=x0)
    return SampledRun(run=rr, rate_hz=float(rate_hz), samples=tuple(ctrl.samples))


def _theorem_u_s(models: SystemModels, gait: Gait, ref: RunResult, i_step: int, t: float) -> np.ndarray:
    full = models.full
    s = ref.sim.steps[i_step]
    x = s.state(t)
    r = theorem_mode_inputs(models, x[:full.nv], x[full.nv:], s.domain.name, gait)
    return r.u_s_bar


def compare_to_theorem(models: SystemModels, gait: Gait, real: SampledRun, ref: RunResult,
                       skip_after_impact: int = 0) -> dict[str, float]:
    """max |ū_s(t) − u_s^thm(t)| (N·m) per domain, the theorem-mode run ``ref`` evaluated at the same times by
    dense output, at every sample instant of ``real`` both just after it (the fresh value) and just before it
    (the value held from the previous sample: the worst of the hold). Compared inside the time overlap of the
    two runs' corresponding steps; ``skip_after_impact`` leaves out that many samples after each step start."""
    out: dict[str, float] = {}
    steps_real = real.run.sim.steps
    samples = list(real.samples)
    ts = np.array([s.t for s in samples])
    for i, (sa, sb) in enumerate(zip(steps_real, ref.sim.steps)):
        if sa.domain.name != sb.domain.name:
            break
        lo, hi = max(sa.t_start, sb.t_start), min(sa.t_end, sb.t_end)
        idx = np.nonzero((ts >= lo) & (ts <= hi) & (ts >= sa.t_start))[0][skip_after_impact:]
        for j in idx:
            ut = _theorem_u_s(models, gait, ref, i, ts[j])
            d = np.abs(samples[j].u_s_bar - ut)
            if j > 0 and ts[j] > sa.t_start + 1e-12:
                d = np.maximum(d, np.abs(samples[j - 1].u_s_bar - ut))
            name = sa.domain.name
            out[name] = max(out.get(name, 0.0), float(np.max(d)))
    return out


def realistic_mode_curve(models: SystemModels, gait: Gait, rates=DEFAULT_RATES_HZ, steps: int = 2, *,
                         reference: RunResult | None = None, **sim_kw) -> dict:
    """The realistic-mode curve: per sensor rate, how far the sampled prosthesis torque is from theorem mode
    and how well the prosthesis outputs track.

    Returns
    -------
    dict
        ``{"theorem": {"tracking_rms": {domain: (2,)}}, rate: {...}}`` with per rate (Hz):
        ``max_abs_du_s_Nm`` (over both domains, :func:`compare_to_theorem`), ``max_abs_du_s_by_domain``,
        ``max_loop_lag_Nm`` (max |ū_k − ū*_k| at the run's own states), ``tracking_rms`` (per domain, RMS of the
        two separable output errors: m/s and rad in pt, rad in pw), ``max_loop_gain``, ``status``,
        ``steps_completed``.
    """
    ref = reference if reference is not None else run(models, gait, "theorem", steps=steps, **sim_kw)
    out: dict = {"theorem": {"tracking_rms": separable_tracking(models, gait, ref.sim).rms_by_domain(),
                             "status": ref.sim.status}}
    for r in rates:
        sr = run_sampled(models, gait, r, steps, **sim_kw)
        by_dom = compare_to_theorem(models, gait, sr, ref)
        out[float(r)] = {
            "max_abs_du_s_Nm": max(by_dom.values(), default=float("nan")),
            "max_abs_du_s_by_domain": by_dom,
            "max_loop_lag_Nm": sr.run.theorem_max_abs_Nm,
            "tracking_rms": separable_tracking(models, gait, sr.run.sim).rms_by_domain(),
            "max_loop_gain": float(np.max(sr.loop_gain)),
            "status": sr.run.sim.status,
            "steps_completed": sr.run.steps_completed,
        }
    return out


# -- the sampled controller on the compliant socket ------------------------------------------------------------


@dataclass(frozen=True)
class CompliantSample:
    """One sample instant of :class:`CompliantSampledController`.

    Attributes
    ----------
    t : float
        s.
    domain : str
    F_f : ndarray, shape (3,)
        Load cell: the socket spring–damper wrench, world axes (N, N, N·m) — a function of the state.
    u_s_bar : ndarray, shape (m_s,)
        ū_s(𝒳_k, 𝒯_k) computed at t_k and held (N·m): the exact (theorem-mode) torque at this state.
    held_deviation : float
        max |ū_{k−1} − ū_k| (N·m): how far the torque held over the interval that ends here is from the exact
        torque at the state reached; NaN at the first sample of a domain (the held value belongs to the other
        domain's law, see :func:`run_compliant`).
    theorem_diff : float
        max |u_s(x) − ū_k| (N·m): the prosthesis rows of the full-system law on the compliant plant against the
        subsystem law at the same state.
    """

    t: float
    domain: str
    F_f: np.ndarray
    u_s_bar: np.ndarray
    held_deviation: float
    theorem_diff: float


class CompliantSampledController(_ZeroOrderHold):
    """The separable controller on the compliant-socket plant (:mod:`~mocap_id.simulate.socket`): the human's
    continuous full-system law u_r(x) and ū_s(𝒳, 𝒯) sampled at ``rate_hz`` with a zero-order hold.

    With the socket compliant, F_f is the spring–damper force (a state) and, in pw, τ̈ of the human stance leg does
    not depend on the prosthesis torque (the prosthesis touches the human only through the spring), so the
    sampled law has no algebraic loop: at t_k it reads exactly the F_f and 𝒯 of the state and ū_k is the exact
    (theorem-mode) torque there. Its only error is the hold, measured at every sample as
    :attr:`CompliantSample.held_deviation`. The human law is the human rows of the full-system law u(x) (eq. 2,
    phase from the state) on the compliant plant's own dynamics (the flow's context: foot constraint only, the
    spring–damper force in the drift). The rigid model's law is not a usable human law here: it commands the
    torso and swing leg as if the thigh were welded to the socket, and the closed loop blows up within 0.15 s at
    either end of the stiffness range. At every sample the prosthesis rows of that same law are compared with
    ū_k (:attr:`CompliantSample.theorem_diff`): Theorem 2 on the compliant plant, where F_f is a state.

    Parameters
    ----------
    models : SystemModels
    gait : Gait
    socket : SocketCompliance
        The plant's socket (``simulate(..., socket=socket)``); the fused right-hand side is used only with it.
    rate_hz : float
    """

    def __init__(self, models: SystemModels, gait: Gait, socket, rate_hz: float):
        self._setup(models, gait, rate_hz)
        self.socket = socket
        self._rz = models.full.index["socket_rz"]
        self._ws: dict = {}
        self.samples: list[CompliantSample] = []

    def _workspace(self, name: str):
        from mocap_id.control.workspace import ControlWorkspace

        ws = self._ws.get(name)
        if ws is None:
            ws = self._ws[name] = ControlWorkspace(self.models, name, self.gait)
        return ws

    def sample(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain, context: FlowContext) -> None:
        """Read 𝒳 (socket pose and velocity, prosthesis joints, load cell) and, in pw, 𝒯 at t; compute ū_s and
        hold it."""
        name = d.name
        context = self._context(q, v, d, context)
        S = np.column_stack([context.qdd_free, context.qdd_u])
        u_law, cols, tS, pose = self._workspace(name).law_and_subsystem(context.q, context.v, S)
        u_r = u_law[self._pos_r]
        prev = self._u[-1] if self._u else None
        u = self._compose(u_r, prev if prev is not None else np.zeros(self._pos_s.size))
        # Q_f acts along the axes of socket_x / socket_y, i.e. the thigh's (the parent of the socket joint): rotate
        # by the socket's angle less its own rotation θ_f,rz (the two coincide only for the rigid socket)
        F_f = _socket_rotation(pose[2] - context.q[self._rz]) @ context.F(u)[3:6]
        # pw: τ̈ of the motion the laws linearize (the Baumgarte-free columns, as runs 1 and 2 use); it does not
        # depend on the prosthesis torque (see the class text). pt: k_τ = 0 (τ from the prosthesis joints)
        tdd = float(tS[0] + tS[1:] @ u) if name == "pw" else 0.0
        u_bar = cols[:, 0] + cols[:, 2:] @ F_f + cols[:, 1] * tdd
        same = bool(self.samples) and self.samples[-1].domain == name and t > context.t_start + 1e-12
        dev = float(np.max(np.abs(prev - u_bar))) if (prev is not None and same) else float("nan")
        self._t.append(float(t))
        self._u.append(u_bar)
        self.samples.append(CompliantSample(t=float(t), domain=name, F_f=F_f, u_s_bar=u_bar, held_deviation=dev,
                                            theorem_diff=float(np.max(np.abs(u_law[self._pos_s] - u_bar)))))

    def _context(self, q, v, d: Domain, context: FlowContext | None) -> FlowContext:
        if context is None or context.domain.name != d.name:
            from mocap_id.simulate.domains import anchor_at
            from mocap_id.simulate.socket import CompliantFlow

            context = CompliantFlow(self.models, d, anchor_at(self.models, d, q), self.socket).context(0.0, q, v)
        return context

    def _law(self, q, v, d: Domain, context: FlowContext | None) -> np.ndarray:
        """u(x) (6,) of the full-system law on the compliant plant's dynamics at (q, v) (N·m)."""
        context = self._context(q, v, d, context)
        S = np.column_stack([context.qdd_free, context.qdd_u])
        return self._workspace(d.name)._laws(context.q, context.v, S, False)[0]

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain,
                 context: FlowContext | None = None) -> np.ndarray:
        """u = (u_r(x), held ū_s) (6,), N·m."""
        return self._compose(self._law(q, v, d, context)[self._pos_r], self.held(t))

    def fused_rhs(self, d: Domain, anchor, baumgarte: float):
        """The compliant plant and this controller in one compiled call
        (:class:`~mocap_id.simulate.fused.CompliantFusedRHS`), or None without numba."""
        from mocap_id.simulate import fused

        if d.name not in ("pt", "pw") or anchor is None or not fused.available():
            return None
        return fused.CompliantFusedRHS(self._workspace(d.name), d, anchor, baumgarte, self.socket, self.held)


@dataclass(frozen=True)
class CompliantRun:
    """A sampled run on the compliant socket.

    Attributes
    ----------
    socket : SocketCompliance
    rate_hz : float
    sim : SimulationResult
    samples : tuple of CompliantSample
    max_dev_by_domain : dict of str to float
        max :attr:`CompliantSample.held_deviation` per domain (N·m), inside the domains.
    impact_hold_max_Nm : float
        Over the first hold interval after each impact: the held (old-law) torque against the new domain's
        exact torque — the law switches at the impact and a fixed-rate controller sees it up to T late.
    max_deflection : ndarray, shape (3,)
        max |θ_f| per socket axis over the recorded samples (m, m, rad).
    max_spring_force : ndarray, shape (3,)
        max |F_f| per socket axis (N, N, N·m).
    """

    socket: object
    rate_hz: float
    sim: object
    samples: tuple
    max_dev_by_domain: dict
    impact_hold_max_Nm: float
    max_deflection: np.ndarray
    max_spring_force: np.ndarray

    @property
    def max_dev_Nm(self) -> float:
        """Largest hold deviation over both domains (N·m)."""
        return max(self.max_dev_by_domain.values(), default=float("nan"))


def preload_from_rigid(models: SystemModels, gait: Gait, socket, domain0: str = "pt", tau0: float = 0.0):
    """The gait's state at ``tau0`` with the socket spring pre-deflected to carry the rigid theorem-mode F_f of
    that state (θ_f = −K⁻¹ F_f, θ̇_f = 0; the stance foot kept at its anchor), so a run does not start with the
    limb dropping into an unloaded spring. Returns (x0 (24,), anchor)."""
    from mocap_id.simulate.domains import anchor_at
    from mocap_id.simulate.socket import preloaded_state

    q0, v0 = gait_state(models, domain0, gait, tau0)
    d = domain(models, domain0)
    anchor = anchor_at(models, d, q0)
    F_world = theorem_mode_inputs(models, q0, v0, domain0, gait).F_f
    X0 = subsystem_inputs_from_full(models.full, q0, v0, np.zeros(3))
    F_sock = _socket_rotation(X0.socket_pose[2]).T @ F_world
    return preloaded_state(models, d, anchor, q0, v0, socket.static_deflection(F_sock)), anchor


def run_compliant(models: SystemModels, gait: Gait, socket, rate_hz: float, steps: int = 2, *,
                  domain0: str = "pt", **sim_kw) -> CompliantRun:
    """Simulate ``steps`` domains of the compliant-socket plant under :class:`CompliantSampledController` at
    ``rate_hz``, from the gait's start with the spring preloaded (:func:`preload_from_rigid`).

    Integration defaults (``**sim_kw`` overrides them): rtol 1e-6, atol 1e-8 — the deviations measured are
    N·m-sized, and the stiff socket's ~75 Hz mode at the study's 1e-8 costs ~4 integrator steps per millisecond
    for nothing —, and one output sample per sample period."""
    x0, anchor = preload_from_rigid(models, gait, socket, domain0)
    ctrl = CompliantSampledController(models, gait, socket, rate_hz)
    sim_kw = {"rtol": 1e-6, "atol": 1e-8, "method": "RK45", "output_dt": ctrl.period, **sim_kw}
    sim = simulate(models, ctrl, x0, domain(models, domain0), steps=steps, anchor0=anchor, sample_period=ctrl.period,
                   socket=socket, **sim_kw)
    by_dom: dict[str, float] = {}
    for s in ctrl.samples:
        if np.isfinite(s.held_deviation):
            by_dom[s.domain] = max(by_dom.get(s.domain, 0.0), s.held_deviation)
    impact = 0.0
    for a, b in zip(ctrl.samples[:-1], ctrl.samples[1:]):
        if a.domain != b.domain:
            impact = max(impact, float(np.max(np.abs(a.u_s_bar - b.u_s_bar))))
    sock = models.full.group("f")
    qs = np.concatenate([st.q[:, sock] for st in sim.steps])
    Fs = np.concatenate([st.F[:, 3:6] for st in sim.steps])
    return CompliantRun(socket=socket, rate_hz=float(rate_hz), sim=sim, samples=tuple(ctrl.samples),
                        max_dev_by_domain=by_dom, impact_hold_max_Nm=impact,
                        max_deflection=np.nanmax(np.abs(qs), axis=0), max_spring_force=np.nanmax(np.abs(Fs), axis=0))


#: Device torque limit the sampled deviation is read against, and the deviation the controller rate must keep
#: (N·m): the issue's 10 N·m, under a tenth of the AMPRO3's 120 N·m.
DEVIATION_TARGET_NM = 10.0


def compliant_sweep(models: SystemModels, gait: Gait, rates=(1000.0,), steps: int = 2, sockets=None,
                    progress=None, **sim_kw) -> dict:
    """The sampled controller on the compliant socket at both ends of the stiffness range (or ``sockets``, a
    mapping label -> SocketCompliance), per rate.

    Returns
    -------
    dict
        ``{"target_Nm": 10, "ends": {label: {"socket": {...}, "rates": {"1000": {max_abs_dev_Nm,
        max_abs_dev_by_domain, impact_hold_max_Nm, max_deflection, max_spring_force, status, steps_completed}}}},
        "max_abs_dev_Nm": {"1000": worst over the ends}, "rate_needed_hz": {label: lowest rate meeting the
        target or None}}``.
    """
    from mocap_id.simulate.socket import range_ends

    ends = dict(sockets) if sockets is not None else range_ends(models)
    out: dict = {"target_Nm": DEVIATION_TARGET_NM, "ends": {}, "max_abs_dev_Nm": {}, "rate_needed_hz": {}}
    for label, sk in ends.items():
        per: dict = {}
        for r in rates:
            if progress is not None:
                progress(f"sampled sensors on the compliant socket ({label}, {float(r):g} Hz)")
            cr = run_compliant(models, gait, sk, float(r), steps, **sim_kw)
            per[f"{float(r):g}"] = {
                "max_abs_dev_Nm": cr.max_dev_Nm, "max_abs_dev_by_domain": dict(cr.max_dev_by_domain),
                "impact_hold_max_Nm": cr.impact_hold_max_Nm,
                "max_deflection": [float(x) for x in cr.max_deflection],
                "max_spring_force": [float(x) for x in cr.max_spring_force],
                "status": cr.sim.status, "steps_completed": cr.sim.n_steps}
        out["ends"][label] = {"socket": sk.to_dict(), "rates": per}
        ok = [float(k) for k, e in per.items() if e["status"] == "completed" and e["max_abs_dev_Nm"]
              <= DEVIATION_TARGET_NM]
        out["rate_needed_hz"][label] = min(ok) if ok else None
    for r in rates:
        key = f"{float(r):g}"
        vals = [e["rates"][key]["max_abs_dev_Nm"] for e in out["ends"].values()]
        out["max_abs_dev_Nm"][key] = max(vals) if vals else None
    out["verdict"] = sweep_verdict(out)
    return out


def sweep_verdict(sweep: dict, device_limit_Nm: float = TORQUE_LIMIT_NM) -> str:
    """The result of :func:`compliant_sweep` in words: per end of the stiffness range, the deviation at each rate,
    the lowest rate that keeps it within the target, and runs that did not complete."""
    target = sweep["target_Nm"]
    parts = []
    for label, e in sweep["ends"].items():
        sk = e["socket"]
        per = e["rates"]
        devs = ", ".join(f"{float(r):g} Hz {v['max_abs_dev_Nm']:.3g} N·m" for r, v in per.items())
        need = sweep["rate_needed_hz"].get(label)
        head = (f"{label} socket ({sk['k_x_N_m'] / 1e3:g} kN/m, {sk['k_rz_Nm_rad']:g} N·m/rad): max |held − exact| "
                f"prosthesis torque {devs}")
        within = [float(r) for r, v in per.items() if v["max_abs_dev_Nm"] <= target]
        if need is not None:
            head += f"; {need:g} Hz is the lowest rate run that keeps it within {target:g} N·m"
        elif within:
            head += (f"; within {target:g} N·m from {min(within):g} Hz over the part simulated, but no such run "
                     "completed its steps")
        else:
            head += f"; no rate run keeps it within {target:g} N·m"
        bad = [f"{float(r):g} Hz: {v['status']} after {v['steps_completed']} step(s)" for r, v in per.items()
               if v["status"] != "completed"]
        if bad:
            head += " (runs not completed — the deviation is over the part simulated — " + "; ".join(bad) + ")"
        parts.append(head + ".")
    parts.append(f"Device limit {device_limit_Nm:g} N·m; the rigid socket's one-sample-late load cell missed theorem "
                 "mode by hundreds of N·m at these rates (docs/VALIDATION.md): with a compliant socket F_f is a state "
                 "and the sampled law only lags by the hold.")
    return " ".join(parts)
