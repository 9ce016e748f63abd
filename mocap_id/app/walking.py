"""Gait design and walking simulation as users run them: files in, a results folder out.

The library functions behind ``mocap-id gait optimize`` (:func:`optimize_gait_file`) and ``mocap-id simulate``
(:func:`simulate_study`). The numerics live in the math core (:mod:`mocap_id.gaitopt`, :mod:`mocap_id.simulate`);
this layer loads the subject, prosthesis and gait files, writes TOML/CSV/JSON atomically and says what it did.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mocap_id._plain import plain
from mocap_id.errors import InputFileError, ValidationError

#: The optimized gait shipped for the default subject (docs/FORMATS.md §Defaults) and prosthesis: the
#: simulation default.
DEFAULT_GAIT = "gait_optimized.toml"


def _models(subject, prosthesis):
    from mocap_id.io.definitions import load_models

    return load_models(subject, prosthesis)


def default_gait_path() -> Path:
    """Path of the shipped optimized gait (package data of :mod:`mocap_id.sample`)."""
    from mocap_id import sample

    return sample.path(DEFAULT_GAIT)


def load_gait(path=None):
    """A :class:`~mocap_id.control.gait.Gait` from a gait file (default: the shipped optimized gait)."""
    from mocap_id.io.gait_file import read_gait

    return read_gait(default_gait_path() if path is None else path)


@dataclass(frozen=True)
class _Outcome:
    """What a command did: the file or folder written (``out``) and its report as plain data."""

    out: str
    data: dict

    def to_dict(self) -> dict[str, Any]:
        return plain({"out": self.out, **self.data})


class GaitOptimizeOutcome(_Outcome):
    """What ``mocap-id gait optimize`` did: the gait file and the optimizer's report."""

    @property
    def report(self) -> dict:
        """The optimizer's report (``data``)."""
        return self.data

    def to_text(self) -> str:
        """What ``mocap-id gait optimize`` prints: status, speed, steps, durations, margin and time."""
        r = self.report
        lines = [f"{r['status']}: {r['message']}"]
        if r["feasible"]:
            lines.append(f"speed {r['speed_m_s']:.3f} m/s, steps {r['step_length_m']['pt']:.3f} m (prosthesis stance) "
                         f"/ {r['step_length_m']['pw']:.3f} m, durations {r['duration_s']['pt']:.3f} / "
                         f"{r['duration_s']['pw']:.3f} s; smallest normalized margin "
                         f"{min(g['worst'] for g in r['constraints'] if g['kind'] == 'ineq'):.3g}")
        lines.append(f"{r['iterations']} iterations, {r['seconds']:.1f} s -> {self.out}")
        return "\n".join(lines)

    @property
    def feasible(self) -> bool:
        """True when the optimized gait meets every constraint."""
        return bool(self.report["feasible"])


def optimize_gait_file(subject=None, prosthesis=None, *, speed=None, step_length=None, start=None, out=None,
                       cost: str = "torque", reference_weight: float = 0.1, grid: int = 31, max_iter: int = 300,
                       limits: dict | None = None, progress=None) -> GaitOptimizeOutcome:
    """Optimize a gait and write it, with its constraint report, to ``out`` (default ``./reports/gait.toml``).

    ``start``: a gait file to start from; default the gait fitted to the embedded Gait.c3d stride (issue 4 item
    4). ``limits``: overrides of :class:`~mocap_id.gaitopt.GaitLimits` fields. An infeasible request is
    written too (status "infeasible", the binding constraints named) so that it can be inspected; the caller
    decides the exit code from :attr:`GaitOptimizeOutcome.feasible`.
    """
    from mocap_id._version import __version__
    from mocap_id.app.sample_gait import fit_sample_gait
    from mocap_id.gaitopt import GaitLimits, GaitRequest, optimize_gait
    from mocap_id.io.gait_file import write_gait

    try:
        lim = GaitLimits(**(limits or {}))
    except TypeError as exc:
        raise ValidationError(f"unknown gait limit: {exc}") from None
    req = GaitRequest(speed_m_s=speed, step_length_m=step_length, cost=cost, reference_weight=reference_weight,
                      grid=grid, max_iter=max_iter)
    models = _models(subject, prosthesis)
    if start is None:
        fit = fit_sample_gait(models.full)
        g0, start_text = fit.gait, "gait fitted to the embedded Gait.c3d stride"
    else:
        g0, start_text = load_gait(start), f"gait file {start}"
    out_path = Path(out) if out is not None else Path.cwd() / "reports" / "gait.toml"
    if out_path.suffix.lower() != ".toml":
        raise InputFileError(f"gait output '{out_path}' must end in .toml")
    design = optimize_gait(models, g0, limits=lim, request=req, progress=progress)
    prov = {"software": f"mocap-id {__version__}", "model": models.full.spec.name, "start": start_text,
            "subject": str(subject) if subject is not None else "default (docs/FORMATS.md §Defaults)",
            "prosthesis": str(prosthesis) if prosthesis is not None else "ampro3",
            "method": "zero-dynamics manifold, SLSQP (docs/GAIT_OPTIMIZATION.md)"}
    report = design.report()
    write_gait(out_path, design.gait, provenance=prov, design=plain(report))
    return GaitOptimizeOutcome(out=str(out_path), data=report)


class SimulateOutcome(_Outcome):
    """What ``mocap-id simulate`` did: where the results went and the summary."""

    @property
    def summary(self) -> dict:
        """The run summary (``data``)."""
        return self.data

    def to_text(self) -> str:
        """What ``mocap-id simulate`` prints: steps, theorem check, contact violations and stability."""
        s = self.summary
        cv = s["contact_violations"]
        ev = s.get("max_eigenvalue_abs")
        lines = [f"{s['steps_completed']}/{s['steps_requested']} steps ({s['run1_status']}), gait: {s['gait']}",
                 f"theorem mode: max |u_s(x) - u_bar_s(X)| {s['theorem_max_abs_Nm']:.2e} N·m over "
                 f"{s['theorem_evaluations']} evaluations; run 1 vs run 2 states "
                 + ", ".join(f"{d} {v:.1e}" for d, v in s["run1_run2_state_max_abs"].items())
                 + f" (rtol {s['integrator_rtol']:g})",
                 "contact violations (samples): " + ", ".join(f"{k[2:]} {v}" for k, v in cv.items())
                 + f"; re-simulation check max violation {s['limits_check']['max_violation']:.3g}"]
        if ev is not None:
            conv = "" if s.get("fixed_point_converged", True) else " (Newton did not converge: no periodic orbit found)"
            lines.append(f"two-step Poincaré map: fixed-point residual {s['fixed_point_residual']:.1e}{conv}, "
                         f"max |non-trivial eigenvalue| {ev:.3g}")
        if s.get("model2_tracking_rms_rad") is not None:
            lines.append(f"Model 2 (+24.9 kg human): prosthesis output tracking RMS {s['model2_tracking_rms_rad']:.2e} rad,"
                         f" law deviation {s['model2_law_deviation_max']:.1e}; nominal-model prosthesis controller: "
                         f"{s['contrast_tracking_rms_rad']:.2e} rad")
        if s.get("speed_m_s") is not None:
            lines.append(f"gait (run 1): {s['speed_m_s']:.3g} m/s, {s['cadence_steps_min']:.4g} steps/min, double "
                         f"support {s['double_support_pct']:.3g} % of the gait cycle")
        rm = s.get("realistic_mode")
        if rm:
            lines.append("sampled sensors on the compliant socket: " + rm["verdict"])
        lines.append(f"-> {self.out}")
        return "\n".join(lines)


def _timeseries(models, gait, sim):
    """One row per output sample: time, step, domain, phase, q, v, u, ground and socket wrench, contact checks."""
    import numpy as np
    import pandas as pd

    from mocap_id.control.outputs import output_map, phase_from_state

    full = models.full
    act = [full.names[i] for i in full.actuated]
    frames = []
    for s in sim.steps:
        d = s.domain.name
        cols = {"t_s": s.t, "step": np.full(s.t.size, s.index), "domain": [d] * s.t.size}
        if s.domain.has_contact:
            cols["tau"] = phase_from_state(output_map(full, d), gait.domain(d), full, s.q)[0]
        for k, n in enumerate(full.names):
            cols[f"q_{n}"] = s.q[:, k]
        for k, n in enumerate(full.names):
            cols[f"v_{n}"] = s.v[:, k]
        for k, n in enumerate(act):
            cols[f"u_{n}_Nm"] = s.u[:, k]
        if s.domain.has_contact:
            cols.update({"ground_Fx_N": s.F[:, 0], "ground_Fy_N": s.F[:, 1], "ground_Mz_sole_Nm": s.F[:, 2],
                         "socket_F_x_N": s.F[:, 3], "socket_F_y_N": s.F[:, 4], "socket_M_z_Nm": s.F[:, 5]})
            c = s.contact
            cols.update({"cop_x_m": c.cop_x, "cop_margin_m": c.cop_margin, "friction_ratio": c.friction_ratio,
                         "swing_clearance_m": c.clearance})
        frames.append(pd.DataFrame(cols))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _steps_table(summaries):
    import pandas as pd

    rows = []
    for s in summaries:
        r = {"step": s.index, "domain": s.domain, "duration_s": s.duration, "length_m": s.length, "end": s.end,
             "samples": s.n_samples, "n_tension": s.n_tension, "n_slip": s.n_slip, "n_cop_outside": s.n_cop_outside,
             "n_penetration": s.n_penetration}
        for k, name in enumerate(("stance_calf", "stance_hip", "nonstance_hip", "nonstance_knee", "nonstance_ankle")):
            r[f"y2_jump_{name}_rad"] = s.y2_jump[k]
            r[f"y2_dot_jump_{name}_rad_s"] = s.y2_dot_jump[k]
        r.update({f"max_abs_u_{n}_Nm": v for n, v in s.max_abs_u.items()})
        rows.append(r)
    return pd.DataFrame(rows)


#: Sensor rates of the full realistic-mode sweep (Hz, ``--sensor-sweep``): 250 Hz (a slow embedded loop) to 2 kHz.
DEFAULT_SENSOR_RATES_HZ = (250.0, 500.0, 1000.0, 2000.0)
#: Sensor rate of a plain run (Hz): the 1 kHz the separable controller is judged at.
PLAIN_SENSOR_RATES_HZ = (1000.0,)


def _realistic_curve(models, gait, rates, progress) -> dict:
    """The sampled prosthesis law on the compliant socket at both ends of the stiffness range, per rate: max |held
    − exact| prosthesis torque (N·m), the rate needed for 10 N·m and the verdict in words
    (:func:`mocap_id.simulate.sensors.compliant_sweep`; two steps from the gait's start, pt then pw)."""
    from mocap_id.simulate.sensors import compliant_sweep

    return compliant_sweep(models, gait, rates=tuple(rates), steps=2, progress=progress)


def simulate_study(gait=None, subject=None, prosthesis=None, *, steps: int = 100, out=None,
                   formats=("csv", "html", "pdf"), poincare: bool = True, model2: bool = True,
                   contrast: bool = True, replay_steps: int = 4, sensor_rates=PLAIN_SENSOR_RATES_HZ,
                   progress=None) -> SimulateOutcome:
    """Run the paper's simulation study (:func:`mocap_id.simulate.study.run_study`) and write a results folder
    (default ``./reports/simulate/``): ``summary.json``, per-run time series and per-step tables (CSV), the
    theorem log, the gait used (``gait.toml``) and the report (HTML/PDF, Figs. 4–6). ``sensor_rates`` (Hz; empty
    to skip; default 1 kHz, :data:`DEFAULT_SENSOR_RATES_HZ` for the sweep): the sampled prosthesis law on the
    compliant socket at both ends of the stiffness range, in ``summary.json["realistic_mode"]``,
    ``summary.json["sampled_max_abs_dev_Nm"]`` and ``realistic_mode.csv``. The gait's speed, double support and
    cadence (run 1, from its contact sequence) are ``speed_m_s``, ``double_support_pct``,
    ``cadence_steps_min``."""
    import pandas as pd

    from mocap_id._version import __version__
    from mocap_id.gaitopt import check_simulation
    from mocap_id.io.atomic import atomic_folder, atomic_write_text
    from mocap_id.io.gait_file import write_gait
    from mocap_id.simulate.study import StudySettings, run_study

    gait_path = default_gait_path() if gait is None else Path(gait)
    g = load_gait(gait_path)
    models = _models(subject, prosthesis)
    settings = StudySettings(steps=int(steps), replay_steps=int(replay_steps), poincare=poincare, model2=model2,
                             contrast=contrast)
    study = run_study(models, g, settings, progress=progress)
    summary = study.summary()
    summary["gait"] = str(gait_path) if gait is not None else f"{DEFAULT_GAIT} (shipped optimized gait)"
    summary["software"] = f"mocap-id {__version__}"
    summary["model"] = models.full.spec.name
    summary["limits_check"] = check_simulation(models, study.run1.sim)
    summary["limits_check_model2"] = (check_simulation(models, study.run4.sim) if study.run4 is not None else None)
    summary["schema_version"] = 1
    rates = [float(r) for r in (sensor_rates or ())]
    if any(not (math.isfinite(r) and r > 0) for r in rates):
        raise ValidationError(f"sensor rates must be positive numbers in Hz, got {list(sensor_rates)}")
    summary["realistic_mode"] = _realistic_curve(models, g, rates, progress) if rates else None
    summary["sampled_max_abs_dev_Nm"] = (dict(summary["realistic_mode"]["max_abs_dev_Nm"])
                                         if summary["realistic_mode"] else {})
    from mocap_id.simulate.runs import gait_metrics

    summary.update(gait_metrics(models, study.run1.sim).to_dict())
    out_dir = Path(out) if out is not None else Path.cwd() / "reports" / "simulate"
    with atomic_folder(out_dir) as tmp:  # a crash never leaves a half-written result
        runs = {"run1": study.run1, "run2": study.run2, "run4": study.run4, "run5": study.run5}
        if "csv" in formats:
            m2 = None
            for name, r in runs.items():
                if r is None:
                    continue
                if name in ("run4", "run5") and m2 is None:  # they ran on Model 2: its kinematics are the same,
                    from mocap_id.simulate.runs import model2 as _model2  # its inertias not

                    m2 = _model2(models)[0]
                m = models if name in ("run1", "run2") else m2
                _timeseries(m, g, r.sim).to_csv(tmp / f"{name}_timeseries.csv", index=False)
                _steps_table(r.summaries).to_csv(tmp / f"{name}_steps.csv", index=False)
            log = study.run2.theorem_log
            pd.DataFrame({"t_s": log[:, 0], "domain": list(study.run2.theorem_log_domains),
                          "theorem_abs_diff_Nm": log[:, 1]}).to_csv(tmp / "theorem_log.csv", index=False)
            if summary["realistic_mode"]:
                rows = []
                for label, e in summary["realistic_mode"]["ends"].items():
                    for r, v in e["rates"].items():
                        rows.append({"socket": label, "k_translational_N_m": e["socket"]["k_x_N_m"],
                                     "k_rotational_Nm_rad": e["socket"]["k_rz_Nm_rad"], "rate_hz": float(r),
                                     "max_abs_dev_Nm": v["max_abs_dev_Nm"],
                                     **{f"max_abs_dev_{d}_Nm": x for d, x in v["max_abs_dev_by_domain"].items()},
                                     "impact_hold_max_Nm": v["impact_hold_max_Nm"],
                                     **{f"max_deflection_{a}": x for a, x in zip(("x_m", "y_m", "rz_rad"),
                                                                                 v["max_deflection"])},
                                     "status": v["status"], "steps_completed": v["steps_completed"]})
                pd.DataFrame(rows).to_csv(tmp / "realistic_mode.csv", index=False)
        write_gait(tmp / "gait.toml", g, provenance={"source": summary["gait"]})
        atomic_write_text(tmp / "summary.json", json.dumps(plain(summary), indent=2) + "\n", "summary")
        wanted = [f for f in formats if f in ("html", "pdf")]
        if wanted:
            from mocap_id.report.simulation import render_simulation_report
            from mocap_id.simulate.study import report_data

            render_simulation_report(study, models, g, tmp, formats=wanted, data=report_data(study, models, g),
                                     realistic=summary["realistic_mode"])
    return SimulateOutcome(out=str(out_dir), data=summary)


class GaitFitOutcome(_Outcome):
    """What ``mocap-id gait fit`` did: the gait fitted to a trial, and how far it is from physically valid."""

    @property
    def report(self) -> dict:
        """The fit report (``data``)."""
        return self.data

    def to_text(self) -> str:
        """What ``mocap-id gait fit`` prints: fit error, speed, steps and how far from valid."""
        r = self.report
        worst = ", ".join(f"{g['name']} ({g['violation']:.2g})" for g in r["worst_constraints"])
        return (f"fitted to {r['source']}: RMS fit error up to {r['max_rms_rad']:.3f} rad; the stride's speed "
                f"{r['speed_m_s']:.2f} m/s, steps {r['step_length_m']['pt']:.2f} / {r['step_length_m']['pw']:.2f} m\n"
                f"{'physically valid' if r['max_violation'] <= 1e-6 else 'NOT physically valid'} on this flat-foot "
                f"model: largest normalized violation {r['max_violation']:.3g} (worst: {worst}); use it as the start "
                f"of 'mocap-id gait optimize --start', or simulate it to see the violations\n-> {self.out}")


def fit_gait_file(trial=None, trial_subject=None, subject=None, prosthesis=None, *, out=None) -> GaitFitOutcome:
    """Fit the walking outputs to one stride of a trial (default: the embedded ``Gait.c3d`` with its subject
    file; issue 4 item 4) for the model of ``subject``/``prosthesis``, evaluate it on its manifold against the
    gait limits, and write both (default ``./reports/gait_fitted.toml``)."""
    import warnings

    from mocap_id import sample
    from mocap_id._version import __version__
    from mocap_id.app.sample_gait import fit_sample_gait, sample_stride
    from mocap_id.gaitopt import evaluate_design
    from mocap_id.io.gait_file import write_gait

    out_path = Path(out) if out is not None else Path.cwd() / "reports" / "gait_fitted.toml"
    if out_path.suffix.lower() != ".toml":
        raise InputFileError(f"gait output '{out_path}' must end in .toml")
    src = sample.path("Gait.c3d") if trial is None else Path(trial)
    tsub = (sample.path("gait_subject.toml") if trial is None and trial_subject is None else trial_subject)
    models = _models(subject, prosthesis)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the trial's reader notes concern its plates, not the kinematics used here
        stride = sample_stride(src, tsub)
    fit = fit_sample_gait(models.full, stride)
    ev = evaluate_design(models, fit.gait)
    worst = sorted(ev.groups(), key=lambda g: -g.violation)[:5]
    report = {"source": f"{Path(stride.source).name} ({stride.events['strike_pros']:.3f}-"
                        f"{stride.events['next_strike_pros']:.3f} s)",
              "max_rms_rad": fit.max_rms, "rms_rad": {"pt": fit.pt.rms, "pw": fit.pw.rms},
              "speed_m_s": (fit.pt.step_length + fit.pw.step_length) / (fit.pt.duration + fit.pw.duration),
              "step_length_m": {"pt": fit.pt.step_length, "pw": fit.pw.step_length},
              "duration_s": {"pt": fit.pt.duration, "pw": fit.pw.duration},
              "max_violation": ev.max_violation, "worst_constraints": [g.to_dict() for g in worst],
              "constraints": [g.to_dict() for g in ev.groups()],
              "note": "a gait fitted to data is not impact invariant and, on a flat foot with a constant hip-velocity "
                      "target, drives the centre of pressure out of the sole (docs/THEORY.md §Pitfalls 9): the "
                      "optimizer's starting point, not a gait to walk"}
    write_gait(out_path, fit.gait, provenance={"software": f"mocap-id {__version__}", "fitted_to": str(src),
                                               "model": models.full.spec.name},
               design=plain(report))
    return GaitFitOutcome(out=str(out_path), data=report)
