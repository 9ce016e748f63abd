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
from mocap_id.simulate.runs import RunResult, run, separable_tracking, step_summaries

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


class SampledSensorController:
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
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0 Hz, got {rate_hz}")
        if initial not in ("theorem", "zero"):
            raise ValueError(f"initial must be 'theorem' or 'zero', got {initial!r}")
        self.models, self.gait = models, gait
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self.initial = initial
        full = models.full
        self._pos_r, self._pos_s = _input_split(full)
        self._om = {d: output_map(full, d) for d in ("pt", "pw")}
        self._t: list[float] = []
        self._u: list[np.ndarray] = []
        self.samples: list[SensorSample] = []

    def _u_r(self, q, v, name: str, context: FlowContext | None) -> np.ndarray:
        # the flow's own constrained terms (its constraint bias carries the Baumgarte term ω-terms·h, ~1e-8 m/s²
        # at the drift of a run; the law then differs from the one on un-stabilised terms by ~1e-7 N·m)
        terms = context.terms if context is not None else None
        return full_system_law(self.models.full, q, v, name, self.gait, terms=terms).u_r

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
