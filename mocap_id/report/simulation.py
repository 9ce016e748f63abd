"""The simulation study's report (paper Sec. V): ``report.html`` (self-contained, offline) and ``report.pdf``
(matplotlib ``PdfPages``) of a :class:`mocap_id.simulate.study.StudyResult`.

Pages, in :func:`simulation_pdf_pages` order (the same sections in the HTML):

* the study: model, gait, steps requested/completed, integrator settings, date, version (sagittal plane only);
* key numbers from ``study.summary()`` with the bound or reference each is read against
  (docs/FORMATS.md §Tolerances row 3);
* **Fig. 4** (as the paper's): prosthesis knee and ankle torques of run 1 (full-system law u_s(x)) and run 2
  (subsystem law ū_s(𝒳)) overlaid over the first steps, and the pointwise theorem difference
  |u_s(x) − ū_s(𝒳)| of every run-2 controller evaluation on a log axis with the 1e-9 N·m bound;
* **Fig. 5**: phase portraits (angle vs velocity) of the prosthesis knee and ankle, run 1 and the subsystem
  replay (run 3);
* **Fig. 6**: the separable (prosthesis) output errors y = yᵃ − yᵈ over time for Model 1 (run 2), Model 2
  (run 4) and the nominal-model contrast (run 5);
* step-to-step stability: the non-trivial eigenvalues of the two-step Poincaré map and the unit circle;
* contact validity of run 1 over time (normal force, friction ratio vs μ, CoP margin, swing clearance) with the
  limits drawn;
* run 1's joint torques against their limits.

The page list is fixed: what the study skipped (``run4``, ``run5``, ``replay``, ``fixed_point`` ``None``) is
said in its panel instead of dropping the page. The report computes nothing: the outputs' errors at the
recorded states and the torque limits come from :func:`mocap_id.simulate.study.report_data`. Torque axes carry
their sign (docs/NOTATION.md §Conventions): + flexor (knee), + dorsiflexor (ankle).

>>> # doctest: +SKIP
>>> from mocap_id.report.simulation import render_simulation_report
>>> from mocap_id.simulate.study import report_data
>>> render_simulation_report(study, models, gait, "reports/simulate", data=report_data(study, models, gait))
{'html': PosixPath('reports/simulate/report.html'), 'pdf': PosixPath('reports/simulate/report.pdf')}
"""

from __future__ import annotations

import datetime as _dt
import os
import textwrap
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from mocap_id.report.figures import (
    ANGLE_SIGN,
    EQUIVALENCE_BOUND_NM,
    LOG_FLOOR_NM,
    TORQUE_SIGN,
    new_figure,
    png_bytes,
)
from mocap_id.report.html_report import escape, img_tag, kv_table, page, table

#: The files the report writes in its folder, per format.
SIMULATION_REPORT_FILES = {"html": "report.html", "pdf": "report.pdf"}
#: Steps shown in Fig. 4's torque panels (the paper shows a stance and a swing domain; a few make the overlay
#: readable where 100 steps would be a solid band).
FIG4_STEPS = 4
#: Domain shading of the time plots: prosthesis stance / swing.
DOMAIN_COLORS = {"pt": "#ff7f0e", "pw": "#1f77b4"}
DOMAIN_NAMES = {"pt": "prosthesis stance (pt)", "pw": "prosthesis swing (pw)"}
RUN_COLORS = {"run1": "#1f77b4", "run2": "k", "run3": "#d62728", "run4": "#2ca02c", "run5": "#9467bd"}
KEY_HEADER = ["quantity", "value", "bound / reference", "verdict"]


# --------------------------------------------------------------------------------------------- the data


@dataclass
class _Ctx:
    """What the figures read: the study, the models and gait, and what the study computed for them."""

    study: Any
    models: Any
    gait: Any
    data: Any  # mocap_id.simulate.study.StudyReportData: what the study computed for this report
    realistic: dict | None = None

    @property
    def full(self):
        return self.models.full

    def joint(self, kind: str) -> str:
        """The prosthesis joint of ``kind`` ("knee", "ankle"), e.g. ``knee_r``."""
        return f"{kind}_{self.models.side}"

    def output_errors(self, key: str):
        """Per step of run ``key`` ("run2", "run4", "run5"): (t, domain name, Y (n, 2)) with Y the separable
        output errors (pt: hip velocity m/s, stance calf rad; pw: prosthesis knee, ankle rad); ``None`` when
        the study has no such run."""
        return self.data.output_errors.get(key)


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None:
        return "–"
    if isinstance(x, (float, np.floating)):
        return format(float(x), spec) if np.isfinite(x) else "nan"
    return str(x)


def _plain(text: str) -> str:
    """``text`` for matplotlib's DejaVu Sans, which lacks the script capitals 𝒳 and 𝒯 (the PDF pages)."""
    return str(text).replace("𝒳", "X").replace("𝒯", "T")


def _plain_rows(rows):
    return [[_plain(c) for c in r] for r in rows]


def _total_mass(models) -> float:
    return float(sum(j.body.mass for j in models.full.spec.joints))


def title_rows(study, models, gait) -> list[tuple[str, str]]:
    """(label, value) rows of the title block."""
    from mocap_id._version import __version__

    st = study.settings
    r1 = study.run1
    ist = r1.sim.settings
    rows = [
        ("Model", (f"{models.full.spec.name}; total mass {_total_mass(models):.4g} kg; prosthesis joints "
                  f"{', '.join(models.full.spec.group_names('s'))}")),
        ("Gait", (f"{gait.notes or '(no notes)'}; Bézier degree {gait.degree}, ε = {gait.eps:g} 1/s, v_hip "
                 f"pt {gait.pt.v_hip:.4g} m/s, pw {gait.pw.v_hip:.4g} m/s")),
        ("Steps", f"requested {st.steps}; completed run 1 {r1.steps_completed} ({r1.sim.status}), run 2 "
                  f"{study.run2.steps_completed} ({study.run2.sim.status})"
                  + "".join(f", {lab} {r.steps_completed} ({r.sim.status})" for lab, r in
                            (("run 4", study.run4), ("run 5", study.run5)) if r is not None)),
        ("Runs", "1 full-system law u(x); 2 human law + subsystem law ū_s(𝒳) (theorem mode); "
                 + (f"3 subsystem replay on run 1's signals ({len(study.replay.t)} steps); "
                    if study.replay is not None else "3 not run; ")
                 + (f"4 Model 2 (human × {study.model2_factor:.4g}); " if study.run4 is not None else "4 not run; ")
                 + ("5 Model 2 with the nominal-model prosthesis law" if study.run5 is not None else "5 not run")),
        ("Integrator", (f"solve_ivp {ist.method}, rtol {st.rtol:g}, atol {ist.atol:g}, max step {ist.max_dt:g} s, "
                       f"Baumgarte ω {ist.baumgarte:g} rad/s, μ {ist.mu:g}")),
        ("Poincaré map", "skipped (--no-poincare; run mocap-id simulate without it to compute it)"
         if not st.poincare else
         ("failed: " + str(study.poincare_error)) if study.fixed_point is None else
         f"two-step map, fixed point residual {study.fixed_point.residual:.3g} "
         f"({'converged' if study.fixed_point.converged else 'NOT converged'})"),
        ("Run time", ", ".join(f"{k} {v:.3g} s" for k, v in study.seconds.items()) or "–"),
        ("Report date (UTC)", _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M")),
        ("Software", f"mocap_id {__version__}"),
        ("Scope", ("SAGITTAL PLANE ONLY (planar model, x forward, y up); flat-foot single-support domains, "
                  "plastic impacts")),
    ]
    return rows


def key_rows(study, torque_limits_Nm: dict[str, float]) -> list[list[str]]:
    """(quantity, value, bound or reference, verdict) rows of the key-number table, from ``study.summary()`` and
    the per-joint torque limits (N·m)."""
    s = study.summary()
    rtol = s["integrator_rtol"]
    rows: list[list[str]] = []
    th = s["theorem_max_abs_Nm"]
    rows.append(["Theorem 1/2: max |u_s(x) − ū_s(𝒳)|, run 2", f"{_fmt(th, '.3e')} N·m",
                 f"≤ {EQUIVALENCE_BOUND_NM:g} N·m (docs/FORMATS.md §Tolerances)",
                 "–" if not np.isfinite(th) else ("ok" if th <= EQUIVALENCE_BOUND_NM else "EXCEEDS")])
    rows.append(["  controller evaluations logged", str(s["theorem_evaluations"]), "", ""])
    for d, v in s["run1_run2_state_max_abs"].items():
        rows.append([f"run 1 vs run 2 state max |Δx|, {d}", _fmt(v, ".3e"), f"integrator rtol {rtol:g}",
                     "≤ rtol" if v <= rtol else f"{v / rtol:.3g} × rtol"])
    ev = s["max_eigenvalue_abs"]
    if ev is None:
        why = s["poincare_error"] or "not computed"
        rows.append(["Poincaré map: max |λ| (non-trivial)", "–", "< 1 (stable)", why[:60]])
    else:
        rows.append(["Poincaré map: max |λ| (non-trivial)", f"{ev:.4g}", "< 1 (stable)",
                     "stable" if ev < 1 else "UNSTABLE"])
        rows.append(["  fixed-point residual max |P(z) − z|", _fmt(s["fixed_point_residual"], ".3e"), "", ""])
    names = {"n_tension": "normal force ≤ 0", "n_slip": "|F_x| > μ F_y", "n_cop_outside": "CoP outside sole",
             "n_penetration": "swing sole below ground"}
    for k, v in s["contact_violations"].items():
        rows.append([f"contact, run 1: {names[k]}", f"{v} samples", "0", "ok" if v == 0 else "violated"])
    for lab, key in (("run 2", "contact_violations_run2"), ("Model 2 (run 4)", "contact_violations_model2")):
        cv = s.get(key)
        if cv is not None:
            tot = sum(cv.values())
            rows.append([f"contact, {lab}: all kinds", f"{tot} samples",
                         ", ".join(f"{names[k].split(' ')[0]} {v}" for k, v in cv.items()), "ok" if tot == 0 else
                         "violated"])
    lim = torque_limits_Nm
    mx = s["max_abs_torque_Nm"]
    for j, v in s["torque_exceedances"].items():
        rows.append([f"torque, run 1: {j} samples over limit", str(v),
                     f"|u| ≤ {lim.get(j, float('nan')):g} N·m (max {mx.get(j, float('nan')):.4g})",
                     "ok" if v == 0 else "exceeds"])
    t2 = s.get("torque_exceedances_model2")
    if t2 is not None:
        tot = sum(t2.values())
        rows.append(["torque, Model 2: samples over limit, all joints", str(tot), "0", "ok" if tot == 0 else "exceeds"])
    rows.append(["Model 1 (run 2): prosthesis y2 tracking RMS", f"{_fmt(s['model1_tracking_rms_rad'])} rad", "", ""])
    rows.append(["Model 1 (run 2): hip velocity y1 RMS", f"{_fmt(s['model1_hip_velocity_rms_mps'])} m/s", "", ""])
    if s["model2_factor"] is not None:
        rows.append(["Model 2: human mass and inertia factor", f"{s['model2_factor']:.4g}", "+24.9 kg (paper)", ""])
    if s["model2_tracking_rms_rad"] is not None:
        rows.append(["Model 2 (run 4): prosthesis y2 tracking RMS", f"{_fmt(s['model2_tracking_rms_rad'])} rad",
                     "≈ Model 1", ""])
        rows.append(["Model 2 (run 4): hip velocity y1 RMS", f"{_fmt(s['model2_hip_velocity_rms_mps'])} m/s", "", ""])
        dev = s["model2_law_deviation_max"]
        rows.append(["Model 2 (run 4): max |y − y_ε| (closed-loop ε law)", _fmt(dev, ".3e"), "≈ 0 (exact linearization)",
                     "ok" if dev is not None and dev < 1e-6 else "check"])
    if s["contrast_tracking_rms_rad"] is not None:
        rows.append(["contrast (run 5): prosthesis y2 tracking RMS", f"{_fmt(s['contrast_tracking_rms_rad'])} rad",
                     "nominal-model prosthesis law", ""])
        rows.append(["contrast (run 5): hip velocity y1 RMS", f"{_fmt(s['contrast_hip_velocity_rms_mps'])} m/s",
                     "", ""])
    for d, v in (s["replay_max_abs_diff"] or {}).items():
        rows.append([f"subsystem replay (run 3) vs run 1, max |Δx|, {d}", _fmt(v, ".3e"), f"integrator rtol {rtol:g}",
                     ""])
    rows.append(["impact: max |Δy2| / |Δẏ2| across the reset",
                 f"{_fmt(s['impact_y2_jump_max_abs_rad'])} rad / {_fmt(s['impact_y2_dot_jump_max_abs_rad_s'])} rad/s",
                 "0 for a hybrid-invariant gait", ""])
    return rows


# --------------------------------------------------------------------------------------------- figures


def _shade_domains(ax, sim, t_max: float | None = None) -> None:
    for s in sim.steps:
        if t_max is not None and s.t_start >= t_max:
            break
        ax.axvspan(s.t_start, s.t_end, color=DOMAIN_COLORS.get(s.domain.name, "white"), alpha=0.07, lw=0)


def _domain_handles() -> list:
    return [Patch(color=DOMAIN_COLORS[d], alpha=0.25, label=f"background: {DOMAIN_NAMES[d]}") for d in ("pt", "pw")]


def _stack(steps, col: Callable[[Any], np.ndarray], t_max: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Samples of all steps joined with a NaN between steps (no line across an impact)."""
    ts, ys = [], []
    for s in steps:
        if t_max is not None and s.t_start >= t_max:
            break
        ts += [np.asarray(s.t, float), [np.nan]]
        ys += [np.asarray(col(s), float), [np.nan]]
    return (np.concatenate(ts), np.concatenate(ys)) if ts else (np.zeros(0), np.zeros(0))


def _say(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=10, color="0.35",
            wrap=True)


def _legend_below(fig: Figure, handles, fontsize: float = 8.5, ncols: int = 3) -> None:
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), fontsize=fontsize,
               ncols=min(ncols, len(handles)))


def fig4_torques(c: _Ctx) -> Figure:
    """Paper Fig. 4: prosthesis knee/ankle torques, run 1 vs run 2, and the pointwise theorem difference."""
    st = c.study
    fig = new_figure(top=0.9, bottom=0.14, hspace=0.38, wspace=0.22)
    gs = fig.add_gridspec(2, 2, height_ratios=(1.3, 1.0))
    cols = {n: k for k, n in enumerate(c.full.names[i] for i in c.full.actuated)}
    s1, s2 = st.run1.sim.steps, st.run2.sim.steps
    n_show = min(FIG4_STEPS, len(s1))
    t_max = s1[n_show - 1].t_end if n_show else None
    for k, kind in enumerate(("knee", "ankle")):
        ax = fig.add_subplot(gs[0, k])
        j = c.joint(kind)
        _shade_domains(ax, st.run1.sim, t_max)
        t, y = _stack(s1, lambda s, j=j: s.u[:, cols[j]], t_max)
        ax.plot(t, y, color=RUN_COLORS["run1"], lw=3.2, alpha=0.55)
        t, y = _stack(s2, lambda s, j=j: s.u[:, cols[j]], t_max)
        ax.plot(t, y, color=RUN_COLORS["run2"], lw=1.0, ls="--")
        ax.axhline(0, color="0.6", lw=0.5)
        ax.grid(alpha=0.3)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"prosthesis {kind} ({j}) [N·m]\n{TORQUE_SIGN[kind]}", fontsize=9)
        ax.set_title(f"prosthesis {kind}", fontsize=10)
        if t_max is not None:
            ax.set_xlim(s1[0].t_start, t_max)
    ax = fig.add_subplot(gs[1, :])
    L = st.run2.theorem_log
    if L.size:
        e = np.abs(L[:, 1])
        n_zero = int(np.sum(e == 0))
        ax.semilogy(L[:, 0], np.maximum(e, LOG_FLOOR_NM), ".", ms=1.5, color="k", rasterized=True,
                    label=f"every controller evaluation of run 2 (max {np.max(e):.3g} N·m)")
        ax.axhline(EQUIVALENCE_BOUND_NM, color="#d62728", ls="--", lw=1.2,
                   label=f"bound {EQUIVALENCE_BOUND_NM:g} N·m (docs/FORMATS.md §Tolerances)")
        ax.set_ylim(max(LOG_FLOOR_NM / 3, min(np.min(np.maximum(e, LOG_FLOOR_NM)) / 10, 1e-12)),
                    max(1e-7, 10 * np.max(e)))
        ax.legend(fontsize=8.5, loc="upper right", markerscale=6)
        ax.set_title(f"pointwise theorem difference over the whole run ({L.shape[0]} evaluations; exact zeros "
                     f"({n_zero}) drawn at {LOG_FLOOR_NM:g} N·m)", fontsize=10)
    else:
        _say(ax, "run 2 logged no controller evaluation")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\max_s |u_s(x) - \bar u_s(\mathcal{X})|$ [N·m]", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    _legend_below(fig, [Line2D([], [], color=RUN_COLORS["run1"], lw=3.2, alpha=0.55,
                               label="run 1: full-system law $u_s(x)$"),
                        Line2D([], [], color=RUN_COLORS["run2"], lw=1.0, ls="--",
                               label=r"run 2: subsystem law $\bar u_s(\mathcal{X})$"), *_domain_handles()], ncols=4)
    fig.suptitle(f"Fig. 4: prosthesis torques, full-system vs subsystem control law (first {n_show} steps) and "
                 "the theorem difference")
    return fig


def fig5_phase(c: _Ctx) -> Figure:
    """Paper Fig. 5: prosthesis knee and ankle phase portraits, run 1 and the subsystem replay."""
    st = c.study
    fig = new_figure(top=0.88, bottom=0.17, wspace=0.25)
    axes = fig.subplots(1, 2)
    rep = st.replay
    for ax, (kind, col) in zip(axes, (("knee", 3), ("ankle", 4))):
        j = c.joint(kind)
        iq = c.full.index[j]
        for d in ("pt", "pw"):
            first = True
            for s in st.run1.sim.steps:
                if s.domain.name == d:
                    ax.plot(s.q[:, iq], s.v[:, iq], color=DOMAIN_COLORS[d], lw=2.6, alpha=0.45,
                            label=f"run 1, {DOMAIN_NAMES[d]}" if first else None)
                    first = False
        if rep is not None:
            first = True
            for xs in rep.x_sub:
                ax.plot(xs[:, col], xs[:, col + 5], color="k", lw=1.0, ls="--",
                        label="run 3: subsystem alone (replay)" if first else None)
                first = False
        ax.set_xlabel(f"{j} angle [rad]  ({ANGLE_SIGN[kind]})")
        ax.set_ylabel(f"{j} velocity [rad/s]")
        ax.set_title(f"prosthesis {kind}", fontsize=10)
        ax.grid(alpha=0.3)
    handles = [Line2D([], [], color=DOMAIN_COLORS[d], lw=2.6, alpha=0.45, label=f"run 1, {DOMAIN_NAMES[d]}")
               for d in ("pt", "pw")]
    if rep is not None:
        handles.append(Line2D([], [], color="k", lw=1.0, ls="--",
                              label=f"run 3: subsystem alone, replayed on run 1's signals (first {len(rep.t)} "
                                    f"step{'s' if len(rep.t) > 1 else ''})"))
    _legend_below(fig, handles)
    sub = ("" if rep is not None else "  (subsystem replay not run)")
    fig.suptitle(f"Fig. 5: phase portraits of the prosthesis joints, {st.run1.steps_completed} steps of run 1{sub}")
    return fig


_FIG6_RUNS = (("run2", "Model 1 (run 2)", "-"), ("run4", "Model 2 (run 4)", "--"),
              ("run5", "contrast: nominal-model prosthesis law on Model 2 (run 5)", ":"))
_FIG6_PANELS = ((("pt", 0), "pt: hip velocity y1 [m/s]"), (("pt", 1), "pt: stance calf (prosthesis ankle) y2 [rad]"),
                (("pw", 0), "pw: prosthesis knee y2 [rad]"), (("pw", 1), "pw: prosthesis ankle y2 [rad]"))


def fig6_tracking(c: _Ctx) -> Figure:
    """Paper Fig. 6: separable output errors over time, Model 1, Model 2 and the contrast."""
    fig = new_figure(top=0.87, bottom=0.14, hspace=0.42, wspace=0.2)
    axes = fig.subplots(2, 2, sharex=True).ravel()
    handles, missing = [], []
    peaks: list[list[str]] = [[] for _ in _FIG6_PANELS]
    data: list[list[np.ndarray]] = [[] for _ in _FIG6_PANELS]
    curves: list[list[tuple]] = [[] for _ in _FIG6_PANELS]
    for key, label, ls in _FIG6_RUNS:
        errs = c.output_errors(key)
        if errs is None:
            missing.append(label.split(" (")[0])
            continue
        r = getattr(c.study, key)
        if r.sim.status != "completed":
            label += f" — {r.sim.status} after {r.steps_completed} steps"
        handles.append(Line2D([], [], color=RUN_COLORS[key], ls=ls, lw=1.5, label=label))
        for p, (ax, ((d, k), _)) in enumerate(zip(axes, _FIG6_PANELS)):
            ts, ys = [], []
            for t, name, Y in errs:
                if name == d:
                    ts += [t, [np.nan]]
                    ys += [Y[:, k], [np.nan]]
            if ts:
                y = np.concatenate(ys)
                curves[p].append((np.concatenate(ts), y, key, ls))
                data[p].append((y[np.isfinite(y)], r.sim.status == "completed"))
                peaks[p].append(f"{label.split(' (')[0].split(':')[0]} {np.nanmax(np.abs(y)):.2g}")
    for ax, pk, dat, cv, (_, title) in zip(axes, peaks, data, curves, _FIG6_PANELS):
        ax.axhline(0, color="0.6", lw=0.5)  # 1e-13 lies on the zero line: the title says the peaks
        y = np.concatenate([d for d, _ in dat]) if dat else np.zeros(0)
        ok = [d for d, done in dat if done and d.size]
        lo = hi = pad = None
        if y.size:  # a run that blew up must not flatten the others: the completed runs' range, widened 3×
            ref = np.concatenate(ok) if ok else y
            lo, hi = min(float(ref.min()), 0.0), max(float(ref.max()), 0.0)
            if ok:
                w = max(hi - lo, 1e-12)
                lo, hi = max(lo - w, min(float(y.min()), 0.0)), min(hi + w, max(float(y.max()), 0.0))
            pad = 0.08 * (hi - lo) if hi > lo else 1e-12
            ax.set_ylim(lo - pad, hi + pad)
        off_runs = []
        for t_, y_, key, ls in cv:
            if lo is not None:  # samples beyond the axis are not drawn (they drew as vertical lines leaving it)
                off = (y_ < lo - pad) | (y_ > hi + pad)
                if off.any():
                    off_runs.append(f"{key.replace('run', 'run ')}: {int(off.sum())} samples off scale, not drawn")
                    y_ = np.where(off, np.nan, y_)
            ax.plot(t_, y_, color=RUN_COLORS[key], ls=ls, lw=1.5)
        if off_runs:
            ax.text(0.99, 0.03, "; ".join(off_runs), transform=ax.transAxes, ha="right", va="bottom", fontsize=7.5,
                    color="0.25", bbox={"facecolor": "white", "edgecolor": "0.8", "alpha": 0.85, "pad": 2})
        # wrapped to the panel's width (about 75 characters at 9 pt): a long line was cut at the page's edge
        head = textwrap.fill("max |y|: " + ", ".join(pk), 75) if pk else ""
        ax.set_title(title + ("\n" + head if head else ""), fontsize=9)
        ax.set_ylabel("y = actual − desired", fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("time [s] (each run its own clock)")
    _legend_below(fig, handles)
    extra = f"  (not run: {', '.join(missing)})" if missing else ""
    fig.suptitle(f"Fig. 6: prosthesis (separable) output errors, Model 1 vs Model 2 (+24.9 kg human){extra}")
    return fig


#: What the report says when the study skipped the Poincaré map, and how to compute it.
POINCARE_SKIPPED = ("Poincaré map skipped: this study was run with --no-poincare.\nTo compute the fixed point and its "
                    "eigenvalues, run mocap-id simulate without --no-poincare\n(about 30 two-step simulations more).")


def fig_poincare(c: _Ctx) -> Figure:
    """Non-trivial eigenvalues of the two-step Poincaré map in the complex plane with the unit circle: near the
    circle (left) and the whole spectrum (right; an unstable eigenvalue far outside would shrink the circle to
    a dot)."""
    st = c.study
    fig = new_figure(top=0.86, bottom=0.1, wspace=0.25)
    axes = fig.subplots(1, 2)
    th = np.linspace(0, 2 * np.pi, 361)
    fp = st.fixed_point
    ev = np.asarray(fp.eigenvalues, complex) if fp is not None else np.zeros(0, complex)
    r_all = max(1.15, 1.1 * float(np.max(np.abs(ev)))) if ev.size else 1.15
    for ax, r, sub in ((axes[0], 1.5, "near the unit circle"), (axes[1], r_all, "all non-trivial eigenvalues")):
        ax.plot(np.cos(th), np.sin(th), color="0.3", lw=1.0, label="unit circle |λ| = 1")
        if ev.size:
            ax.plot(ev.real, ev.imag, "x", color="#d62728", ms=9, mew=2, label=f"eigenvalues ({ev.size})")
            n_out = int(np.sum((np.abs(ev.real) > r) | (np.abs(ev.imag) > r)))
            if n_out:
                sub += f" ({n_out} outside this view)"
        ax.axhline(0, color="0.7", lw=0.5)
        ax.axvline(0, color="0.7", lw=0.5)
        ax.set_xlim(-r, r)
        ax.set_ylim(-r, r)
        ax.set_aspect("equal")
        ax.set_xlabel("Re λ")
        ax.set_ylabel("Im λ")
        ax.set_title(sub, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8.5, loc="upper left")
    if fp is not None and ev.size:
        verdict = "locally exponentially stable" if fp.spectral_radius < 1 else "NOT stable"
        mags = ", ".join(f"{m:.3g}" for m in sorted(np.abs(ev), reverse=True)[:8])
        head = (f"max |λ| = {fp.spectral_radius:.4g}: {verdict}; fixed point residual {fp.residual:.3g} "
                f"({'converged' if fp.converged else 'not converged'}); largest |λ|: {mags}")
    elif not st.settings.poincare:  # nothing to draw: say so on the page instead of two empty planes
        fig.clear()
        fig.text(0.5, 0.6, POINCARE_SKIPPED, ha="center", va="center", fontsize=12, wrap=True)
        fig.suptitle("Step-to-step stability: eigenvalues of the two-step Poincaré map of run 1 at its fixed point")
        return fig
    else:
        head = f"fixed point not found: {st.poincare_error}" if fp is None else "no non-trivial eigenvalue"
        _say(axes[0], head)
    fig.text(0.5, 0.925, head, ha="center", va="top", fontsize=9.5)
    fig.suptitle("Step-to-step stability: eigenvalues of the two-step Poincaré map of run 1 at its fixed point")
    return fig


def fig_contact(c: _Ctx) -> Figure:
    """Contact validity of run 1 over time, with the limits."""
    st = c.study
    sim = st.run1.sim
    fig = new_figure(top=0.92, bottom=0.13, hspace=0.12, left=0.1)
    axes = fig.subplots(4, 1, sharex=True)
    steps = [s for s in sim.steps if s.contact is not None]
    mu = steps[0].contact.mu if steps else sim.settings.mu
    tol = steps[0].contact.penetration_tol if steps else 0.0
    sole_mm = 1e3 * float(np.median(np.concatenate([s.contact.toe_x - s.contact.heel_x for s in steps]))) \
        if steps else 200.0
    # (attribute, label, limit, limit label, scale, fixed display range or None): the friction ratio and the
    # CoP margin diverge where F_y -> 0, so they get a physical range and the off-scale samples are counted
    panels = (("normal_force", "normal force F_y [N]", 0.0, "F_y > 0 (the ground only pushes)", 1.0, None),
              ("friction_ratio", "|F_x| / F_y", mu, f"≤ μ = {mu:g}", 1.0, (0.0, 3.0 * mu)),
              ("cop_margin", "CoP margin [mm]\n> 0 inside sole", 0.0, "CoP inside the sole (> 0)", 1e3,
               (-1.5 * sole_mm, 0.6 * sole_mm)),
              ("clearance", "swing clearance [mm]", -tol, f"≥ −{tol * 1e3:g} mm (penetration tolerance)", 1e3, None))
    for ax, (attr, ylab, limit, lim_label, scale, rng) in zip(axes, panels):
        _shade_domains(ax, sim)
        t, y = _stack(steps, lambda s, a=attr, f=scale: getattr(s.contact, a) * f)
        ax.plot(t, y, color="k", lw=1.0)
        ax.axhline(limit * scale, color="#d62728", ls="--", lw=1.1)
        fin = y[np.isfinite(y)]
        if rng is not None and fin.size:
            lo, hi = rng
            if fin.min() >= lo and fin.max() <= hi:  # all on scale: the data's own range
                pad = 0.1 * max(fin.max() - fin.min(), 1e-9)
                lo, hi = min(fin.min(), limit * scale) - pad, max(fin.max(), limit * scale) + pad
            ax.set_ylim(lo, hi)
            off = fin[(fin < lo) | (fin > hi)]
            if off.size:
                worst = off[np.argmax(np.abs(off - limit * scale))]
                lim_label += f"; {off.size} sample{'s' if off.size > 1 else ''} off scale (worst {worst:.3g})"
        ax.legend([Line2D([], [], color="#d62728", ls="--")], [lim_label], fontsize=8, loc="upper right")
        ax.set_ylabel(ylab, fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    cv = st.run1.contact_violations()
    _legend_below(fig, _domain_handles(), ncols=2)
    fig.suptitle("Contact validity of run 1 (stance foot; the swing foot for clearance): violations — "
                 + ", ".join(f"{k[2:]} {v}" for k, v in cv.items()))
    return fig


def fig_torque_limits(c: _Ctx) -> Figure:
    """Run 1's joint torques against their per-joint limits (docs/NOTATION.md signs)."""
    st = c.study
    sim = st.run1.sim
    lim = c.data.torque_limits_Nm
    names = [c.full.names[i] for i in c.full.actuated]
    fig = new_figure(top=0.9, bottom=0.12, hspace=0.15, wspace=0.18)
    axes = fig.subplots(3, 2, sharex=True)
    pros = set(c.full.spec.group_names("s"))
    for k, j in enumerate(names):
        kind, side = j.rsplit("_", 1)
        row = ("hip", "knee", "ankle").index(kind) if kind in ("hip", "knee", "ankle") else k % 3
        ax = axes[row, 0 if side == "l" else 1]
        _shade_domains(ax, sim)
        t, y = _stack(sim.steps, lambda s, k=k: s.u[:, k])
        ax.plot(t, y, color="k", lw=0.9)
        L = lim[j]
        ax.axhline(L, color="#d62728", ls="--", lw=1.0)
        ax.axhline(-L, color="#d62728", ls="--", lw=1.0)
        over = int(sum(np.count_nonzero(np.abs(s.u[:, k]) > L) for s in sim.steps))
        who = "prosthesis" if j in pros else "human"
        ax.set_title(f"{j} ({who}): limit ±{L:g} N·m, {over} samples over", fontsize=9)
        ax.set_ylabel(f"{j} [N·m]\n{TORQUE_SIGN.get(kind, '')}", fontsize=8.5)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    _legend_below(fig, [Line2D([], [], color="k", lw=0.9, label="run 1 torque u"),
                        Line2D([], [], color="#d62728", ls="--", label="± limit"), *_domain_handles()], ncols=4)
    fig.suptitle("Joint torques of run 1 (net internal moments) against their limits")
    return fig


def fig_realistic(c: _Ctx) -> Figure:
    """The sampled prosthesis law on the compliant socket: max |held − exact| prosthesis torque against the sensor
    rate, at both ends of the socket stiffness range and per domain, with the 10 N·m target, the device limit
    and the verdict in words (``summary.json["realistic_mode"]``, computed by the simulation)."""
    import textwrap

    fig = new_figure(top=0.9, bottom=0.36)
    ax = fig.subplots(1, 1)
    rm = c.realistic
    if not rm or "ends" not in rm:
        _say(ax, "realistic mode not run (mocap-id simulate --sensor-rates / --sensor-sweep)")
        return fig
    styles = {"stiff": "-", "soft": "--"}
    limit = max(c.data.torque_limits_Nm.get(n, 0.0) for n in c.models.full.spec.group_names("s")) \
        if c.data is not None else 120.0
    for label, e in rm["ends"].items():
        per = e["rates"]
        rates = np.array([float(r) for r in per])
        for d in ("pt", "pw"):
            du = np.array([per[r]["max_abs_dev_by_domain"].get(d, np.nan) for r in per])
            open_ = [per[r]["status"] != "completed" for r in per]
            ax.plot(rates, du, "o" + styles.get(label, ":"), color=DOMAIN_COLORS.get(d, "k"),
                    mfc="none" if any(open_) else None,
                    label=f"{label} socket ({e['socket']['k_x_N_m'] / 1e3:g} kN/m, {e['socket']['k_rz_Nm_rad']:g} "
                          f"N·m/rad), {DOMAIN_NAMES.get(d, d)}" + (" — run not completed" if any(open_) else ""))
    ax.axhline(rm.get("target_Nm", 10.0), color="#2ca02c", ls=":", lw=1.2, label=f"target {rm.get('target_Nm', 10):g} N·m")
    ax.axhline(limit, color="#d62728", ls="--", lw=1.2, label=f"device limit {limit:g} N·m")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("sensor rate f_s [Hz] (load cell, IMU and phase sampled, zero-order hold)")
    ax.set_ylabel("max |u_s held − u_s exact| [N·m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper right")
    fig.text(0.06, 0.02, "\n".join(textwrap.wrap("Verdict: " + rm.get("verdict", ""), 150)), fontsize=7.5,
             va="bottom", ha="left")
    fig.suptitle("Sampled sensors on a compliant socket: the held prosthesis torque against theorem mode")
    return fig


#: (anchor, title, builder) of the report's figures, in order.
SIMULATION_FIGURES: tuple[tuple[str, str, Callable[[_Ctx], Figure]], ...] = (
    ("fig4", "Fig. 4: prosthesis torques, full-system vs subsystem law, and the theorem difference", fig4_torques),
    ("fig5", "Fig. 5: prosthesis phase portraits, run 1 and the subsystem replay", fig5_phase),
    ("fig6", "Fig. 6: prosthesis output tracking, Model 1, Model 2 and the nominal-model contrast", fig6_tracking),
    ("poincare", "Step-to-step stability (Poincaré eigenvalues)", fig_poincare),
    ("contact", "Contact validity over time (run 1)", fig_contact),
    ("torques", "Joint torques against their limits (run 1)", fig_torque_limits),
    ("realistic", "Realistic mode: sampled sensors on a compliant socket against theorem mode", fig_realistic),
)
_TEXT_PAGES = ("Simulation study: model, gait and settings", "Key numbers")


def simulation_pdf_pages(study: Any = None) -> list[str]:
    """Titles of the PDF's pages, in order (fixed: a skipped part of the study is said in its panel)."""
    return list(_TEXT_PAGES) + [t for _, t, _ in SIMULATION_FIGURES]


# --------------------------------------------------------------------------------------------- pages


def _title(models) -> str:
    return f"mocap_id simulation study: {models.full.spec.name}"


def simulation_html_string(study, models, gait, *, data, dpi: int = 80, images: Sequence[bytes] | None = None,
                           realistic: dict | None = None) -> str:
    """The report as one self-contained HTML string (``data``: :func:`mocap_id.simulate.study.report_data` of the
    study; ``images``: PNGs of :data:`SIMULATION_FIGURES`, in order, if already rendered)."""
    from mocap_id._version import __version__

    c = _Ctx(study, models, gait, data, realistic)
    sections = [("title-block", _TEXT_PAGES[0], kv_table(title_rows(study, models, gait))),
                ("key-numbers", _TEXT_PAGES[1], table(KEY_HEADER, key_rows(study, data.torque_limits_Nm), numeric_from=1,
                                                      table_id="table-key-numbers"))]
    for k, (anchor, title, fn) in enumerate(SIMULATION_FIGURES):
        png = images[k] if images is not None else png_bytes(fn(c), dpi=dpi)
        body = img_tag(png, title)
        if anchor == "realistic" and realistic and realistic.get("verdict"):
            body = f'<p class="verdict"><strong>Verdict.</strong> {escape(realistic["verdict"])}</p>' + body
        sections.append((anchor, title, body))
    sections.append(("notes", "How to read it", "<ul>" + "".join(f"<li>{escape(n)}</li>" for n in NOTES) + "</ul>"))
    return page(_title(models), sections, __version__)


NOTES = (
    ("Run 1 applies the full-system feedback-linearizing law u(x) to every joint; run 2 applies its human rows and "
    "the separable subsystem law ū_s(𝒳), fed only the socket pose/velocity, the load-cell wrench F_f and (pw) the "
    "phase 𝒯 — Theorems 1 and 2 say the prosthesis torques are the same function of the state."),
    ("The theorem difference is logged at every controller evaluation of run 2 (the integrator's trial stages "
    "included), at the same state for both laws; docs/FORMATS.md §Tolerances bounds it by 1e-9 N·m."),
    ("Runs 1 and 2 differ only in the algebra of the loop closure: their states agree to about the integrator "
    "tolerance."),
    ("Output errors are y = actual − desired with the phase from the state; the separable outputs are the "
    "prosthesis ones (pt: hip velocity and stance calf; pw: prosthesis knee and ankle)."),
    "Signs (docs/NOTATION.md): knee + flexion / + flexor moment, ankle + dorsiflexion / + dorsiflexor moment.",
)


def _key_page(study, torque_limits_Nm: dict[str, float]) -> Figure:
    from mocap_id.report.pdf_report import _H_PT, _MARGIN_PT, _table

    rows = _plain_rows(key_rows(study, torque_limits_Nm))
    fig = new_figure()
    fig.set_layout_engine(None)
    fig.text(0.5, 1 - _MARGIN_PT / _H_PT, "Key numbers", ha="center", va="top", fontsize=13, weight="bold")
    ax = fig.add_axes((0.03, 0.05, 0.94, 0.86))
    h = min(1.0, (len(rows) + 1) * 15.5 / (0.86 * 8.27 * 72))
    _table(ax, KEY_HEADER, rows, fontsize=7.5, col_widths=[0.38, 0.17, 0.3, 0.15], bbox=(0, 1 - h, 1, h))
    return fig


def _pdf_plan(c: _Ctx) -> list[tuple[str, Callable[[], Figure]]]:
    from mocap_id.report.pdf_report import _rows_page

    plan: list[tuple[str, Callable[[], Figure]]] = [
        (_TEXT_PAGES[0], lambda: _rows_page(
            f"{_title(c.models)}  (sagittal plane only)",
            [(_TEXT_PAGES[0], _plain_rows(title_rows(c.study, c.models, c.gait))),
             ("How to read it", [(f"{i + 1}.", _plain(n)) for i, n in enumerate(NOTES)])],
            footer="Signs (docs/NOTATION.md): knee + flexion / + flexor moment, ankle + dorsiflexion / + dorsiflexor moment; "
                   "SI units.")),
        (_TEXT_PAGES[1], lambda: _key_page(c.study, c.data.torque_limits_Nm)),
    ]
    for _, title, fn in SIMULATION_FIGURES:
        plan.append((title, lambda fn=fn: fn(c)))
    return plan


def render_simulation_report(study, models, gait, folder: str | os.PathLike,
                             formats: Iterable[str] = ("html", "pdf"), *, data, dpi: int = 80,
                             realistic: dict | None = None) -> dict[str, Path]:
    """Write ``report.html`` and/or ``report.pdf`` of a simulation study into ``folder`` (created if missing),
    each atomically (a temporary file in the folder, then renamed: an earlier report stays intact until the new
    one is complete). Each figure is built once for both formats.

    Parameters
    ----------
    study : mocap_id.simulate.study.StudyResult
    models : SystemModels
        The nominal models the study ran on.
    gait : Gait
    folder : path
    formats : iterable of {"html", "pdf"}
    data : mocap_id.simulate.study.StudyReportData
        What the study computed for the report (:func:`mocap_id.simulate.study.report_data`): the separable
        output errors of runs 2, 4 and 5 and the joints' torque limits. The report itself computes nothing.
    dpi : int
        Resolution of the HTML's PNG figures.
    realistic : dict, optional
        The realistic-mode curve (``summary.json["realistic_mode"]`` of :func:`mocap_id.app.walking.simulate_study`).

    Returns
    -------
    dict
        ``{"html": path, "pdf": path}`` of what was written.
    """
    from mocap_id.io.atomic import atomic_write, atomic_write_text
    from mocap_id.report.pdf_report import write_pdf

    fmts = [f for f in SIMULATION_REPORT_FILES if f in set(formats)]
    out: dict[str, Path] = {}
    if not fmts:
        return out
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    c = _Ctx(study, models, gait, data, realistic)
    figs = [fn(c) for _, _, fn in SIMULATION_FIGURES]
    if "html" in fmts:
        images = [png_bytes(f, dpi=dpi) for f in figs]
        out["html"] = atomic_write_text(folder / SIMULATION_REPORT_FILES["html"],
                                        simulation_html_string(study, models, gait, data=data, dpi=dpi, images=images,
                                                               realistic=realistic),
                                        "simulation report")
    if "pdf" in fmts:
        plan = _pdf_plan(c)
        n_text = len(_TEXT_PAGES)
        pages = [build for _, build in plan[:n_text]]

        def write(tmp: str) -> None:
            write_pdf([p() for p in pages] + figs, Path(tmp), _title(models), expected=len(plan))

        out["pdf"] = atomic_write(folder / SIMULATION_REPORT_FILES["pdf"], write, "simulation report PDF",
                                  suffix=".pdf")
    return out
