"""Closed-loop walking runs (issue 4 item 5, runs 1 and 2) and their per-step summaries.

* **Run 1**: the full-system law u(x) (paper eqs. 2, 23; phase from the state in both domains) on every joint.
* **Run 2**: its human part u_r plus the separable subsystem law ū_s(𝒳) (eqs. 10, 24) on the prosthesis, with
  the load-cell wrench F_f and (pw) τ̈ closed exactly by one affine solve per evaluation (theorem mode,
  :func:`mocap_id.control.feedback.theorem_mode_inputs`; separable-control-math §5). Every evaluation logs the
  pointwise theorem difference max |u_s(x) − ū_s(𝒳)| (SPEC §9 row 3: ≤ 1e-9 N·m).

Both controllers compute the constrained dynamics themselves (:func:`~mocap_id.dynamics.constrained.
constrained_terms`, no Baumgarte term): they are pure functions of (q, v, domain), as the recorder requires,
and the two runs differ only in the algebra of the loop closure, so their states agree to the integrator's
tolerance. The plant is :func:`~mocap_id.simulate.hybrid.simulate` (Baumgarte-stabilised KKT flow).

Per step: duration, step length (anchor to anchor), the output jumps at the impact (outputs of the new domain
just after it minus those of the old domain just before), contact-validity counts (tension, slip, CoP outside
the sole, swing-foot penetration) and samples above the torque limit (AMPRO3: 120 N·m). A fitted flat-foot gait
*does* violate contact validity (math notes §8.9); the counts say by how much — nothing is clipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.control.feedback import full_system_law, theorem_mode_inputs
from mocap_id.control.gait import Gait
from mocap_id.control.outputs import evaluate_outputs, output_map
from mocap_id.control.states import gait_state
from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import Domain, domain
from mocap_id.simulate.hybrid import SimulationResult, StepRecord, simulate

#: AMPRO3 joint torque limit, N·m (reference/prosthesis-and-controllers.md §1; issue 4 item 3).
TORQUE_LIMIT_NM = 120.0


class FullSystemController:
    """Run 1: ``u(x)`` of :func:`~mocap_id.control.feedback.full_system_law`, phase from the state.

    Parameters
    ----------
    models : SystemModels
    gait : Gait
    """

    def __init__(self, models: SystemModels, gait: Gait):
        self.models, self.gait = models, gait

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain) -> np.ndarray:
        return full_system_law(self.models.full, q, v, d.name, self.gait).u


class TheoremModeController:
    """Run 2: (u_r, ū_s) from :func:`~mocap_id.control.feedback.theorem_mode_inputs` (F_f and, in pw, τ̈ closed
    exactly). The returned torque is a pure function of (q, v, domain); as a side record, every call appends
    (t, domain, max|u − u(x)|) to ``log`` (the loop's u against the full law's at the same state).

    Parameters
    ----------
    models : SystemModels
        ``models.sub`` is the only model ū_s sees.
    gait : Gait
    """

    def __init__(self, models: SystemModels, gait: Gait):
        self.models, self.gait = models, gait
        self.log: list[tuple[float, str, float]] = []

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain) -> np.ndarray:
        r = theorem_mode_inputs(self.models, q, v, d.name, self.gait)
        self.log.append((float(t), d.name, r.max_abs_diff_Nm))
        return r.u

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
        Per joint, samples with |u| > :data:`TORQUE_LIMIT_NM`.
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
                   limit_Nm: float = TORQUE_LIMIT_NM) -> tuple[StepSummary, ...]:
    """Per-step summaries of a run (see :class:`StepSummary`)."""
    full = models.full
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
            n_over_limit={n: int(np.count_nonzero(U[:, k] > limit_Nm)) for k, n in enumerate(names)},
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
        keys = self.summaries[0].max_abs_u if self.summaries else {}
        return {k: float(max(s.max_abs_u[k] for s in self.summaries)) for k in keys}


def run(models: SystemModels, gait: Gait, controller: str = "full", *, steps: int = 4, domain0: str = "pt",
        tau0: float = 0.0, y_offset=None, y2_dot_offset=None, **sim_kw) -> RunResult:
    """Simulate ``steps`` domains from the gait's state at ``tau0`` (optionally off it) under run 1
    (``controller="full"``) or run 2 (``"theorem"``).

    Parameters
    ----------
    models : SystemModels
    gait : Gait
    controller : {"full", "theorem"}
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
    else:
        raise ValueError(f"controller must be 'full' or 'theorem', got {controller!r}")
    q0, v0 = gait_state(models, domain0, gait, tau0, y_offset, y2_dot_offset)
    x0 = np.concatenate([q0, v0])
    sim = simulate(models, ctrl, x0, domain(models, domain0), steps=steps, **sim_kw)
    log = np.array([(e[0], e[2]) for e in ctrl.log]) if isinstance(ctrl, TheoremModeController) else np.zeros((0, 2))
    doms = tuple(e[1] for e in ctrl.log) if isinstance(ctrl, TheoremModeController) else ()
    return RunResult(label=controller, sim=sim, summaries=step_summaries(models, gait, sim), theorem_log=log,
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
