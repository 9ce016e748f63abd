"""The paper's simulation study (Sec. V; issue 4 item 5) in one call: runs 1–5, the periodic orbit and a summary.

* run 1: the full-system law on every joint;
* run 2: its human part plus the separable subsystem law ū_s (theorem mode), with the pointwise theorem log;
* run 3: the prosthesis subsystem alone, replayed on run 1's recorded socket signals, F_f and 𝒯 (Fig. 5);
* run 4: Model 2 (the human 24.9 kg heavier; the human law on Model 2's true dynamics, ū_s unchanged, Fig. 6);
* run 5: the contrast — on Model 2, a prosthesis controller built on the *nominal* full model (the full-system
  law's prosthesis rows computed with the nominal human) next to Model 2's own human law: what a
  model-dependent prosthesis controller that needs the human model suffers when the human changes;
* the two-step Poincaré map of run 1 at its fixed point: residual and non-trivial eigenvalues.

Arrays in, a :class:`StudyResult` out; no files (``mocap_id.app.walking`` writes them).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from mocap_id.control.full_system import full_system_law
from mocap_id.control.gait import Gait
from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import Domain, FlowContext, domain
from mocap_id.simulate.poincare import FixedPoint, GaitSection, PoincareError, fixed_point, step_map
from mocap_id.simulate.runs import (
    FullSystemController,
    ReplayResult,
    RunResult,
    Tracking,
    model2,
    replay_subsystem,
    run,
    separable_errors,
    separable_tracking,
    state_difference,
    torque_limits,
)

#: Integrator tolerance of the study's runs (solve_ivp rtol; atol 1e-10). Runs 1 and 2 differ only in the
#: algebra of the loop closure, so their states agree to about this.
STUDY_RTOL = 1e-8


class NominalProsthesisController:
    """Run 5: on the true (Model 2) plant, the human joints get Model 2's own full-system law and the prosthesis
    joints get the full-system law computed with the *nominal* model — a prosthesis controller that depends on
    a human model that is no longer right.

    Parameters
    ----------
    true_models, nominal_models : SystemModels
    gait : Gait
    """

    def __init__(self, true_models: SystemModels, nominal_models: SystemModels, gait: Gait):
        self.true, self.nominal, self.gait = true_models, nominal_models, gait
        full = true_models.full
        pros = set(full.spec.group_names("s"))
        self._pros = np.array([k for k, i in enumerate(full.actuated) if full.names[i] in pros])
        # the laws' fast path (equal to full_system_law to rounding, tests/test_control_fast.py), one per model
        self._true = FullSystemController(true_models, gait)
        self._nominal = FullSystemController(nominal_models, gait)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain,
                 context: FlowContext | None = None) -> np.ndarray:
        """u (N·m) of the two full-system laws at (q, v): Model 2's from the flow's context (its plant), the
        nominal one from its own dynamics on the nominal model."""
        u = np.array(self._true(t, q, v, d, context=context), dtype=float)
        u[self._pros] = self._nominal(t, q, v, d)[self._pros]
        return u

    def validated(self, t: float, q: np.ndarray, v: np.ndarray, d: Domain) -> np.ndarray:
        """The same u through the public, validated :func:`~mocap_id.control.full_system.full_system_law`."""
        u = full_system_law(self.true.full, q, v, d.name, self.gait).u.copy()
        u[self._pros] = full_system_law(self.nominal.full, q, v, d.name, self.gait).u[self._pros]
        return u


@dataclass(frozen=True)
class StudySettings:
    """What :func:`run_study` runs.

    Attributes
    ----------
    steps : int
        Steps (domains) of runs 1, 2, 4 and 5 (the paper: 100).
    replay_steps : int
        Steps of run 3 (the subsystem replay integrates its own ODE per step; a few show Fig. 5).
    rtol : float
        Integrator relative tolerance.
    poincare : bool
        Find the fixed point of the two-step map and its eigenvalues (≈ 2·13 + 1 two-step simulations).
    model2, contrast, replay : bool
        Run 4, run 5, run 3.
    """

    steps: int = 100
    replay_steps: int = 4
    rtol: float = STUDY_RTOL
    poincare: bool = True
    model2: bool = True
    contrast: bool = True
    replay: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.steps, int) and self.steps >= 2):
            raise ValueError(f"steps must be an integer >= 2, got {self.steps!r}")
        if not (isinstance(self.replay_steps, int) and self.replay_steps >= 1):
            raise ValueError(f"replay_steps must be a positive integer, got {self.replay_steps!r}")


@dataclass(frozen=True)
class StudyResult:
    """Everything :func:`run_study` computed (``None`` for what the settings skipped)."""

    settings: StudySettings
    run1: RunResult
    run2: RunResult
    run1_run2_state_max_abs: dict
    replay: ReplayResult | None
    model2_factor: float | None
    run4: RunResult | None
    run5: RunResult | None
    tracking: dict
    fixed_point: FixedPoint | None
    poincare_error: str | None
    seconds: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The headline numbers (docs/FORMATS.md §Tolerances row 3, issue 4 "What it must show"), plain
        types."""
        def rms(tr: Tracking | None, which: str):
            if tr is None:
                return None
            by = tr.rms_by_domain()
            if which == "hip":
                return float(by["pt"][0]) if "pt" in by else None
            vals = [by["pt"][1]] if "pt" in by else []
            vals += list(by.get("pw", []))
            return float(np.sqrt(np.mean(np.square(vals)))) if vals else None

        fp = self.fixed_point
        ev = [] if fp is None else [complex(e) for e in fp.eigenvalues]
        t1, t4, t5 = (self.tracking.get(k) for k in ("run2", "run4", "run5"))
        out = {
            "steps_requested": self.settings.steps,
            "steps_completed": self.run1.steps_completed,
            "steps_completed_run2": self.run2.steps_completed,
            "run1_status": self.run1.sim.status,
            "run2_status": self.run2.sim.status,
            "theorem_max_abs_Nm": self.run2.theorem_max_abs_Nm,
            "theorem_evaluations": int(self.run2.theorem_log.shape[0]),
            "run1_run2_state_max_abs": dict(self.run1_run2_state_max_abs),
            "integrator_rtol": self.settings.rtol,
            "max_eigenvalue_abs": (fp.spectral_radius if fp is not None else None),
            "eigenvalues_abs": [abs(e) for e in ev],
            "fixed_point_residual": (fp.residual if fp is not None else None),
            "fixed_point_converged": (bool(fp.converged) if fp is not None else None),
            "poincare_error": self.poincare_error,
            "model2_factor": self.model2_factor,
            "model1_tracking_rms_rad": rms(t1, "y2"),
            "model1_hip_velocity_rms_mps": rms(t1, "hip"),
            "model2_tracking_rms_rad": rms(t4, "y2"),
            "model2_hip_velocity_rms_mps": rms(t4, "hip"),
            "model2_law_deviation_max": (t4.max_law_deviation if t4 is not None else None),
            "contrast_tracking_rms_rad": rms(t5, "y2"),
            "contrast_hip_velocity_rms_mps": rms(t5, "hip"),
            "contact_violations": self.run1.contact_violations(),
            "contact_violations_run2": self.run2.contact_violations(),
            "contact_violations_model2": (self.run4.contact_violations() if self.run4 is not None else None),
            "torque_exceedances": self.run1.torque_exceedances(),
            "torque_exceedances_model2": (self.run4.torque_exceedances() if self.run4 is not None else None),
            "max_abs_torque_Nm": self.run1.max_abs_torque(),
            "replay_max_abs_diff": (dict(self.replay.max_abs_diff) if self.replay is not None else None),
            "impact_y2_jump_max_abs_rad": _max_jump(self.run1, "y2_jump"),
            "impact_y2_dot_jump_max_abs_rad_s": _max_jump(self.run1, "y2_dot_jump"),
            "seconds": dict(self.seconds),
        }
        return out


def _max_jump(r: RunResult, key: str) -> float | None:
    vals = [np.nanmax(np.abs(getattr(s, key))) for s in r.summaries if np.isfinite(getattr(s, key)).any()]
    return float(max(vals)) if vals else None


def run_study(models: SystemModels, gait: Gait, settings: StudySettings | None = None, *,
              progress=None) -> StudyResult:
    """Run the study (see the module text). ``progress(stage: str)`` is called before each stage."""
    st = settings or StudySettings()
    say = progress or (lambda stage: None)
    secs: dict[str, float] = {}
    kw = {"rtol": st.rtol}

    def timed(name, f):
        say(name)
        t0 = time.perf_counter()
        r = f()
        secs[name] = time.perf_counter() - t0
        return r

    r1 = timed("run1", lambda: run(models, gait, "full", steps=st.steps, **kw))
    r2 = timed("run2", lambda: run(models, gait, "theorem", steps=st.steps, **kw))
    diff = state_difference(r1.sim, r2.sim)
    tracking = {"run2": separable_tracking(models, gait, r2.sim)}
    rep = None
    if st.replay:
        rep = timed("run3", lambda: replay_subsystem(models, gait, r1, steps=min(st.replay_steps, r1.steps_completed)))
    r4 = r5 = factor = None
    if st.model2 or st.contrast:
        m2, factor = model2(models)
        if st.model2:
            r4 = timed("run4", lambda: run(m2, gait, "theorem", steps=st.steps, **kw))
            tracking["run4"] = separable_tracking(m2, gait, r4.sim)
        if st.contrast:
            r5 = timed("run5", lambda: run(m2, gait, NominalProsthesisController(m2, models, gait), steps=st.steps,
                                           label="contrast", **kw))
            tracking["run5"] = separable_tracking(m2, gait, r5.sim)
    fp, perr = None, None
    if st.poincare:
        def poincare():
            section = GaitSection(models, domain(models, "pt"))
            P = step_map(models, FullSystemController(models, gait), section, steps=2, **kw)
            return fixed_point(P, section.to_coords(r1.x0), tol=1e-8, max_iter=6, step=1e-6, central=False,
                               image_normals=section.image_normals)

        try:
            fp = timed("poincare", poincare)
        except PoincareError as exc:
            perr = str(exc)
    return StudyResult(settings=st, run1=r1, run2=r2, run1_run2_state_max_abs=diff, replay=rep,
                       model2_factor=factor, run4=r4, run5=r5, tracking=tracking, fixed_point=fp,
                       poincare_error=perr, seconds=secs)


@dataclass(frozen=True)
class StudyReportData:
    """What the study's report draws besides :class:`StudyResult` itself, computed here so that the report only
    reads.

    Attributes
    ----------
    output_errors : Mapping[str, list or None]
        Per run ("run2", "run4", "run5"): :func:`~mocap_id.simulate.runs.separable_errors` along it, a list of
        ``(t (n,) s, domain, Y (n, 2))`` per step; ``None`` for a run the study skipped.
    torque_limits_Nm : Mapping[str, float]
        Per actuated joint, its torque limit (:func:`~mocap_id.simulate.runs.torque_limits`).
    """

    output_errors: Mapping[str, list | None]
    torque_limits_Nm: Mapping[str, float]


def report_data(study: StudyResult, models: SystemModels, gait: Gait) -> StudyReportData:
    """The separable output errors of runs 2, 4 and 5 and the torque limits, for the study's report. The output
    map reads coordinate names and leg lengths only, so the nominal ``models`` serve the Model 2 runs too."""
    errors = {}
    for key in ("run2", "run4", "run5"):
        r = getattr(study, key, None)
        errors[key] = None if r is None else separable_errors(models, gait, r.sim)
    return StudyReportData(output_errors=errors, torque_limits_Nm=torque_limits(models))
