"""The cohort report of a batch: ``cohort.html`` (self-contained, offline) and ``cohort.pdf`` (matplotlib
``PdfPages``) across trials and subjects, read from what :func:`mocap_id.app.batch.run_batch` wrote — the batch record
(``batch_summary.json``), ``cohort.csv``, ``cohort_cycles.csv`` and each successful trial's ``summary.json`` (for
its subject and which side is the prosthetic one). Nothing is recomputed; the numbers in the tables are
``cohort.csv``'s, formatted like the per-trial report (torques ``.4g``, spatiotemporal ``.3g``, equivalence ``.3e``).

Sections: the batch (manifest, date, version, settings, trials ok / failed), the failed trials with their recorded
errors, every trial, peak torques (N·m and N·m/kg) per subject and per trial, the equivalence
``equivalence_max_abs_Nm`` across trials (log scale, the 1e-9 N·m bound drawn), spatiotemporal parameters with
the intact-vs-prosthetic symmetry index per subject and per trial, and the gait-cycle curves (mean ± SD over
strides) of joint angles and torques per subject, overlaid, prosthetic and intact side.

Symmetry follows the per-trial report: SI = 100 · (intact − prosthetic) / mean; for an able-bodied subject
"prosthetic" is the virtual-socket side (the side of the subsystem joints) and "intact" the other side.

>>> # doctest: +SKIP
>>> from mocap_id.report.cohort import render_cohort_reports
>>> render_cohort_reports("reports/batch")           # mocap-id report reports/batch
{'html': PosixPath('reports/batch/cohort.html'), 'pdf': PosixPath('reports/batch/cohort.pdf')}
"""

from __future__ import annotations

import datetime as _dt
import itertools
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle as plt_rectangle

from mocap_id.io.cohort_folder import CohortData, TrialSide, load_cohort  # noqa: F401 - the report's input
from mocap_id.report import content
from mocap_id.report.figures import (
    ANGLE_SIGN,
    EQUIVALENCE_BOUND_NM,
    JOINT_KINDS,
    LOG_FLOOR_NM,
    TORQUE_SIGN,
    _no_data,
    _outside_legend,
    new_figure,
    png_bytes,
    set_title,
)
from mocap_id.report.html_report import escape, img_tag, kv_table, page, table

#: The files the cohort report writes in the batch output folder, per format.
COHORT_REPORT_FILES = {"html": "cohort.html", "pdf": "cohort.pdf"}
#: Table rows per PDF page (a longer table continues on the next page; the page list says so).
ROWS_PER_PAGE = 26

_SIDES = ("l", "r")
_SIDE_NAME = {"l": "left", "r": "right"}
PEAK_HEADER_UNITS = ("max N·m", "min N·m", "max N·m/kg", "min N·m/kg")
_PEAK_KEYS = ("max_Nm", "min_Nm", "max_Nm_per_kg", "min_Nm_per_kg")
CURVES_NOTE = ("Mean ± SD over all strides of a subject's trials (the trials' per-stride means and SDs pooled, "
               "weighted by their stride counts); no band where a subject has one stride. Torques are divided by "
               "the subject's body mass (N·m/kg) so that subjects compare.")


# ------------------------------------------------------------------------------------------------- content


def _num(x: Any, spec: str) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "–"
    return format(v, spec) if math.isfinite(v) else "–"


def _col(row: Mapping[str, Any] | pd.Series, key: str) -> float:
    v = row.get(key) if hasattr(row, "get") else None
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def title_rows(data: CohortData) -> list[tuple[str, str]]:
    """(label, value) rows of the batch's title block."""
    b = data.batch
    c = b.get("counts") or {}
    sw = b.get("software") or {}
    rows = [("Manifest", str(b.get("manifest", "?"))), ("Output folder", str(b.get("out", data.folder))),
            ("Report date (UTC)", _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M")),
            ("Software", f"{sw.get('name', 'mocap_id')} {sw.get('version', '?')}, batch record {b.get('schema', '?')}"),
            ("Batch", f"state {b.get('state', '?')}, backend {b.get('backend', '?')}"),
            ("Trials", (f"{c.get('trials', len(data.records))} trials: {c.get('ok', 0)} ok ({c.get('computed', 0)} "
                        f"computed, {c.get('reused', 0)} reused), {c.get('failed', 0)} failed"
                        + (f", {c['pending']} pending" if c.get("pending") else "")))]
    per = {s: [t for t in data.records if str(t.get("subject_id")) == s] for s in data.subjects}
    rows.append(("Subjects", f"{len(per)}: " + ", ".join(
        f"{s} ({sum(t.get('status') == 'ok' for t in ts)} of {len(ts)} trials ok)" for s, ts in per.items())))
    for s in data.subjects:
        side = next((v for (sid, _), v in data.sides.items() if sid == s), None)
        if side is None or not side.subject:
            continue
        subj = side.subject
        vs = subj.get("virtual_socket")
        amp = subj.get("side") or "none (able-bodied)"
        rows.append((f"  {s}", (f"height {_num(subj.get('height_m'), '.3g')} m, mass {_num(subj.get('mass_kg'), '.3g')} "
                                f"kg, sex {subj.get('sex', '?')}, amputated side {amp}"
                                + (f", virtual socket {vs.get('side')} {vs.get('segment')} at {vs.get('fraction')}"
                                   if isinstance(vs, Mapping) else "")
                                + (f"; prosthetic side {_SIDE_NAME.get(side.prosthetic, '?')}"
                                   if not side.able_bodied else ""))))
    key = next((t.get("key") for t in data.records if isinstance(t.get("key"), Mapping)), None) or {}
    st = key.get("settings")
    if isinstance(st, Mapping):
        rows.append(("Settings", "; ".join(f"{k} = {v}" for k, v in st.items())))
    if key.get("formats"):
        rows.append(("Result formats", ", ".join(map(str, key["formats"]))))
    eq = data.table["equivalence_max_abs_Nm"] if "equivalence_max_abs_Nm" in data.table else pd.Series([], dtype=float)
    if len(eq):
        rows.append(("Equivalence, max over trials",
                     f"{eq.astype(float).max():.3e} N·m (bound {EQUIVALENCE_BOUND_NM:g} N·m)"))
    rows.append(("Analysis", ("full system and equivalent subsystem; SAGITTAL PLANE ONLY (planar model, x forward, "
                              "y up; out-of-plane motion ignored)")))
    rows.append(("Tables", (f"{b.get('cohort_csv', 'cohort.csv')}, {b.get('cohort_cycles_csv', 'cohort_cycles.csv')} "
                            "(the numbers of this report)")))
    return rows


def failure_rows(data: CohortData) -> list[list[str]]:
    """subject, trial, error type, error message, trial file."""
    return [[str(t.get("subject_id")), str(t.get("stem")), str(t.get("error_type")), str(t.get("error_message")),
             str(t.get("trial"))] for t in data.failures]


FAILURE_HEADER = ["subject", "trial", "error", "message", "file"]
TRIALS_HEADER = ["subject", "trial", "status", "prosthetic side", "body mass kg", "equivalence max N·m",
                 "result folder"]


def trial_rows(data: CohortData) -> list[list[str]]:
    """Every trial of the batch (failed and pending too), in manifest order."""
    by = {(r["subject_id"], r["trial"]): r for _, r in data.table.iterrows()}
    out = []
    for t in data.records:
        sid, stem = str(t.get("subject_id")), str(t.get("stem"))
        r = by.get((sid, stem), {})
        side = data.sides.get((sid, stem))
        ps = "–" if side is None or side.prosthetic is None else \
            f"{_SIDE_NAME[side.prosthetic]}" + (" (virtual socket)" if side.able_bodied else "")
        status = str(t.get("status")) + (f": {t.get('error_type')}" if t.get("status") == "failed" else "") + \
            (" (reused)" if t.get("reused") else "")
        files = t.get("files") or ()
        folder = str(t.get("out")) + (" (report.html)" if "report.html" in files else "")
        out.append([sid, stem, status, ps, _num(_col(r, "body_mass_kg"), ".4g"),
                    _num(_col(r, "equivalence_max_abs_Nm"), ".3e"), folder])
    return out


def _joints(df: pd.DataFrame) -> list[str]:
    return [f"{k}_{s}" for s in _SIDES for k in JOINT_KINDS if f"{k}_{s}_max_Nm" in df]


PEAKS_TRIAL_HEADER = ["subject", "trial", "joint", "side", *PEAK_HEADER_UNITS]
PEAKS_SUBJECT_HEADER = ["subject", "joint", "side", "trials", *(f"mean {u}" for u in PEAK_HEADER_UNITS)]


#: Marks a peak on a frame whose foot load was estimated off the plates (as the trial report's peak table).
ESTIMATED_MARK = content.ESTIMATED_MARK
PEAKS_NOTE = ("Net internal joint moments: + flexor (hip, knee), + dorsiflexor (ankle); N·m/kg by the subject's "
              f"mass. '{ESTIMATED_MARK.strip()}': the peak lies on a frame whose ground reaction was estimated off "
              "the plates (computed, not measured).")
PEAKS_SUBJECT_NOTE = ("Net internal joint moments: + flexor (hip, knee), + dorsiflexor (ankle). Means over the "
                      "subject's trials of the measured peaks only: a peak on a frame whose ground reaction was "
                      "estimated off the plates is left out, and 'trials' says how many there are (e.g. '3 (1 "
                      "est.)'); when every trial's peak is estimated, their mean is shown marked "
                      f"'{ESTIMATED_MARK.strip()}'.")


def _estimated(row: Mapping[str, Any] | pd.Series, j: str, k: str) -> bool:
    """Whether peak ``k`` (one of :data:`_PEAK_KEYS`) of joint ``j`` lies on an estimated frame."""
    v = row.get(f"{j}_{k.split('_', 1)[0]}_from_estimated") if hasattr(row, "get") else None
    return bool(v) and not (isinstance(v, float) and math.isnan(v)) and str(v).lower() not in ("false", "0")


def peak_trial_rows(data: CohortData) -> list[list[str]]:
    """Per trial and joint: the full system's peak torques, as in cohort.csv (``.4g``); a peak on a frame whose
    foot load was estimated off the plates is marked :data:`ESTIMATED_MARK`."""
    df = data.table
    rows = []
    for _, r in df.iterrows():
        side = data.side(r["subject_id"], r["trial"])
        for j in _joints(df):
            rows.append([r["subject_id"], r["trial"], j, side.role(j[-1]),
                         *(_num(_col(r, f"{j}_{k}"), ".4g")
                           + (ESTIMATED_MARK if _estimated(r, j, k) and math.isfinite(_col(r, f"{j}_{k}")) else "")
                           for k in _PEAK_KEYS)])
    return rows


def _subject_groups(data: CohortData):
    df = data.table
    for s in data.subjects:
        g = df[df["subject_id"] == s]
        if len(g):
            yield s, g, data.side(s, str(g["trial"].iloc[0]))


def peak_subject_rows(data: CohortData) -> list[list[str]]:
    """Per subject and joint: the mean over the subject's trials of each measured peak (:data:`PEAKS_SUBJECT_NOTE`:
    peaks on estimated frames left out and counted; all estimated: their mean, marked)."""
    rows = []
    for s, g, side in _subject_groups(data):
        for j in _joints(data.table):
            cells, n_est = [], 0
            for k in _PEAK_KEYS:
                x = g[f"{j}_{k}"].astype(float)
                est = np.array([_estimated(r, j, k) for _, r in g.iterrows()], bool) & np.isfinite(x.to_numpy())
                n_est = max(n_est, int(est.sum()))
                if est.all() and est.any():
                    cells.append(_num(x.mean(), ".4g") + ESTIMATED_MARK)
                else:
                    cells.append(_num(x[~est].mean(), ".4g"))
            rows.append([s, j, side.role(j[-1]), str(len(g)) + (f" ({n_est} est.)" if n_est else ""),
                         *cells])
    return rows


def _equivalence_joints(df: pd.DataFrame) -> list[str]:
    return [c[len("equivalence_"):-len("_max_abs_Nm")] for c in df.columns
            if c.startswith("equivalence_") and c.endswith("_max_abs_Nm") and c != "equivalence_max_abs_Nm"]


def equivalence_header(data: CohortData) -> list[str]:
    """Header of the equivalence table: subject, trial, max |u_s − ū|, within the bound, then per joint."""
    return ["subject", "trial", "max |u_s − ū| N·m", f"≤ {EQUIVALENCE_BOUND_NM:g} N·m",
            *(f"{j} N·m" for j in _equivalence_joints(data.table))]


def equivalence_rows(data: CohortData) -> list[list[str]]:
    """Rows of the equivalence table, one per trial (N·m; ``"NO"`` where over the bound)."""
    rows = []
    for _, r in data.table.iterrows():
        m = _col(r, "equivalence_max_abs_Nm")
        ok = "yes" if m <= EQUIVALENCE_BOUND_NM else ("–" if math.isnan(m) else "NO")
        rows.append([r["subject_id"], r["trial"], _num(m, ".3e"), ok,
                     *(_num(_col(r, f"equivalence_{j}_max_abs_Nm"), ".3e") for j in _equivalence_joints(data.table))])
    return rows


ST_TRIAL_HEADER = ["subject", "trial", "parameter", "unit", "intact (other side)", "prosthetic (virtual socket side)",
                   "SI %"]
ST_SUBJECT_HEADER = ["subject", "parameter", "unit", "trials", "mean intact (other side)",
                     "mean prosthetic (virtual socket side)", "mean SI %"]


def _st_present(df: pd.DataFrame) -> list[tuple[str, str, str]]:
    return [p for p in content.SPATIOTEMPORAL_ROWS
            if any(f"{p[0]}_{s}_mean" in df for s in _SIDES) or f"{p[0]}_si_pct" in df]


def spatiotemporal_trial_rows(data: CohortData) -> list[list[str]]:
    """Per trial and parameter: the intact and prosthetic sides' means and the symmetry index (cohort.csv)."""
    rows = []
    for _, r in data.table.iterrows():
        side = data.side(r["subject_id"], r["trial"])
        for key, label, unit in _st_present(data.table):
            rows.append([r["subject_id"], r["trial"], label, unit, _num(_col(r, f"{key}_{side.intact}_mean"), ".3g"),
                         _num(_col(r, f"{key}_{side.prosthetic_or_right}_mean"), ".3g"),
                         content.symmetry_text(_col(r, f"{key}_si_pct"))])
    return rows


def _mean(g: pd.DataFrame, c: str) -> float:
    return g[c].astype(float).mean() if c in g else math.nan


def spatiotemporal_subject_rows(data: CohortData) -> list[list[str]]:
    """Per subject and parameter: means over the subject's trials."""
    rows = []
    for s, g, side in _subject_groups(data):
        for key, label, unit in _st_present(data.table):
            rows.append([s, label, unit, str(len(g)), _num(_mean(g, f"{key}_{side.intact}_mean"), ".3g"),
                         _num(_mean(g, f"{key}_{side.prosthetic_or_right}_mean"), ".3g"),
                         content.symmetry_text(_mean(g, f"{key}_si_pct"))])
    return rows


# ------------------------------------------------------------------------------------------------- figures


def fig_equivalence_trials(data: CohortData) -> Figure:
    """``equivalence_max_abs_Nm`` of every successful trial on a log axis, per subsystem joint and the max, with
    the 1e-9 N·m bound."""
    df = data.table
    fig = new_figure(bottom=0.24, top=0.9)
    if df.empty or "equivalence_max_abs_Nm" not in df:
        return _no_data(fig, "Equivalence across trials", "No successful trial: nothing to plot.")
    ax = fig.add_subplot()
    x = np.arange(len(df))
    top = 0.0
    n_zero = 0
    for k, j in enumerate(_equivalence_joints(df)):
        v = df[f"equivalence_{j}_max_abs_Nm"].astype(float).to_numpy()
        n_zero += int(np.sum(v == 0))
        ax.semilogy(x, np.maximum(v, LOG_FLOOR_NM), ls="none", marker="o", ms=6, color=f"C{k}", alpha=0.8,
                    label=f"{j} (subsystem joint)")
    m = df["equivalence_max_abs_Nm"].astype(float).to_numpy()
    top = float(np.nanmax(m)) if np.isfinite(m).any() else 0.0
    ax.semilogy(x, np.maximum(m, LOG_FLOOR_NM), color="k", lw=0.8, marker="_", ms=14, label="max over the joints")
    ax.axhline(EQUIVALENCE_BOUND_NM, color="k", ls="--", lw=1.0, label=f"bound {EQUIVALENCE_BOUND_NM:g} N·m")
    ax.set_ylim(LOG_FLOOR_NM / 3, max(1e-6, top * 10))
    ax.set_xticks(x, [f"{a}/{b}" for a, b in zip(df["subject_id"], df["trial"])], rotation=30, ha="right",
                  fontsize=8 if len(df) < 30 else 6)
    ax.set_xlim(-0.5, len(df) - 0.5)
    ax.set_ylabel(r"max $|u_s - \bar u|$ over the trial [N·m] (log)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=9, loc="upper right")
    set_title(ax, f"exact zeros ({n_zero}) drawn at {LOG_FLOOR_NM:g} N·m", fontsize=9)
    fig.suptitle("Equivalence across trials: full-system minus subsystem torques (subsystem fed the full "
                 "system's F_f), max per trial")
    return fig


def _pooled(blocks: Sequence[tuple[np.ndarray, np.ndarray, int]]) -> tuple[np.ndarray, np.ndarray, int]:
    """Mean and SD over all strides from per-trial (mean, SD, n strides): the SD of the union of the strides."""
    n = np.array([b[2] for b in blocks], float)
    N = float(n.sum())
    M = sum(b[0] * b[2] for b in blocks) / N
    within = sum(np.where(np.isfinite(b[1]), b[1], 0.0) ** 2 * (b[2] - 1) for b in blocks)
    between = sum(b[2] * (b[0] - M) ** 2 for b in blocks)
    sd = np.sqrt((within + between) / (N - 1)) if N >= 2 else np.full_like(M, np.nan)
    return M, sd, int(N)


def curve_data(data: CohortData, prosthetic: bool) -> dict[str, dict[str, Any]]:
    """Per subject: percent grid and, per ``<kind>_<quantity>``, the pooled (mean, SD) of the prosthetic (or
    intact) side; angles in degrees, torques in N·m/kg. Also ``n`` strides, ``trials`` and ``side``."""
    C = data.cycles
    out: dict[str, dict[str, Any]] = {}
    if C.empty or "percent" not in C:
        return out
    mass = {(r["subject_id"], r["trial"]): _col(r, "body_mass_kg") for _, r in data.table.iterrows()}
    grid = np.arange(0.0, 101.0)
    for s in data.subjects:
        blocks: dict[str, list] = {}
        trials, side_used = set(), None
        for (sid, trial, side), B in C[C["subject_id"] == s].groupby(["subject_id", "trial", "side"], sort=False):
            ts = data.side(sid, trial)
            if (side == ts.prosthetic_or_right) != prosthetic:
                continue
            p = B["percent"].to_numpy(float)
            n = int(B["n_strides"].iloc[0]) if "n_strides" in B else 1
            kg = mass.get((sid, trial), math.nan)
            for kind in JOINT_KINDS:
                for q, scale in (("angle", 180.0 / np.pi), ("torque", 1.0 / kg if kg and np.isfinite(kg) else 1.0)):
                    col = f"{kind}_{side}_{q}"
                    if f"{col}_mean" not in B:
                        continue
                    m = np.interp(grid, p, B[f"{col}_mean"].to_numpy(float)) * scale
                    sd = np.interp(grid, p, B[f"{col}_sd"].to_numpy(float)) * abs(scale) if f"{col}_sd" in B \
                        else np.full_like(grid, np.nan)
                    blocks.setdefault(f"{kind}_{q}", []).append((m, sd, n))
            trials.add(trial)
            side_used = side
        if not blocks:
            continue
        entry: dict[str, Any] = {"percent": grid, "trials": len(trials), "side": side_used}
        for k, bl in blocks.items():
            M, sd, N = _pooled(bl)
            entry[k] = (M, sd)
            entry["n"] = N
        out[s] = entry
    return out


def fig_cohort_cycles(data: CohortData, prosthetic: bool) -> Figure:
    """Per gait cycle, one side (prosthetic or intact): joint angles and torques (N·m/kg) per subject, mean ± SD
    over strides, subjects overlaid."""
    which = "prosthetic (or virtual socket) side" if prosthetic else "intact (or other) side"
    fig = new_figure(wspace=0.22, hspace=0.12, top=0.91, bottom=0.13)
    curves = curve_data(data, prosthetic)
    if not curves:
        return _no_data(fig, f"Per gait cycle, {which}", "No complete stride in any successful trial: no "
                                                          "per-cycle curves.")
    axes = fig.subplots(3, 2, sharex=True)
    for i, (s, e) in enumerate(curves.items()):
        color = f"C{i % 10}"
        side = data.side(s, next(iter(t for (sid, t) in data.sides if sid == s), ""))
        lab = (f"{s}: {_SIDE_NAME.get(e['side'], e['side'])} ({side.role(e['side'])}), n = {e['n']} stride"
               f"{'s' if e['n'] != 1 else ''} in {e['trials']} trial{'s' if e['trials'] != 1 else ''}"
               + (" (no SD)" if e["n"] < 2 else ""))
        for r, kind in enumerate(JOINT_KINDS):
            for c, q in enumerate(("angle", "torque")):
                if f"{kind}_{q}" not in e:
                    continue
                m, sd = e[f"{kind}_{q}"]
                ax = axes[r, c]
                ax.plot(e["percent"], m, color=color, lw=1.4, label=lab)
                if e["n"] >= 2 and np.isfinite(sd).any():
                    ax.fill_between(e["percent"], m - sd, m + sd, color=color, alpha=0.18, lw=0)
    for r, kind in enumerate(JOINT_KINDS):
        for c, (q, unit, sign) in enumerate((("angle", "deg", ANGLE_SIGN[kind]),
                                             ("torque", "N·m/kg", TORQUE_SIGN[kind]))):
            ax = axes[r, c]
            ax.axhline(0, color="0.6", lw=0.5)
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{kind} {q} [{unit}]\n{sign}", fontsize=8)
            ax.tick_params(labelsize=8)
            ax.set_xlim(0, 100)
            if r == 0:
                set_title(ax, "joint angle" if q == "angle" else "joint torque per body mass (net internal moment)",
                             fontsize=10)
            if r == 2:
                ax.set_xlabel("gait cycle [%] (0 % = foot strike)")
    _outside_legend(fig, [axes[0, 0], axes[0, 1]])
    fig.suptitle(f"Per gait cycle, {which}: mean ± SD over strides per subject")
    return fig


CohortFigureFn = Callable[[CohortData], Figure]

#: (anchor, section title, builder) of the cohort report's figures, in report order.
COHORT_FIGURES: tuple[tuple[str, str, CohortFigureFn], ...] = (
    ("equivalence", "Equivalence across trials (log scale)", fig_equivalence_trials),
    ("cycles-prosthetic", "Per gait cycle, prosthetic side (mean ± SD per subject)",
     lambda d: fig_cohort_cycles(d, True)),
    ("cycles-intact", "Per gait cycle, intact side (mean ± SD per subject)", lambda d: fig_cohort_cycles(d, False)),
)


# ------------------------------------------------------------------------------------------------- HTML


def _sections(data: CohortData) -> list[tuple[str, str, str, list[list[str]], int, str]]:
    """(anchor, title, header, rows, numeric_from, note) of the report's tables, in order."""
    si = content.SI_NOTE
    return [
        ("trials", "Trials", TRIALS_HEADER, trial_rows(data), 4, ""),
        ("failed", "Failed trials and their errors", FAILURE_HEADER, failure_rows(data), 99,
         "Recorded by the batch (batch_summary.json); a failed trial never stops the others."),
        ("peaks-subject", "Peak torques per subject (full system, mean over trials)", PEAKS_SUBJECT_HEADER,
         peak_subject_rows(data), 3, PEAKS_SUBJECT_NOTE),
        ("peaks-trial", "Peak torques per trial (full system)", PEAKS_TRIAL_HEADER, peak_trial_rows(data), 4,
         PEAKS_NOTE),
        ("equivalence-table", "Equivalence per trial", equivalence_header(data), equivalence_rows(data), 2,
         "max over the trial of |u_s − ū| per subsystem joint: full system vs the subsystem fed its F_f."),
        ("spatiotemporal-subject", "Spatiotemporal parameters and symmetry per subject (mean over trials)",
         ST_SUBJECT_HEADER, spatiotemporal_subject_rows(data), 3, si),
        ("spatiotemporal-trial", "Spatiotemporal parameters and symmetry per trial", ST_TRIAL_HEADER,
         spatiotemporal_trial_rows(data), 4, si),
    ]


def cohort_html_string(data: CohortData, *, dpi: int = 80, images: Sequence[bytes] | None = None) -> str:
    """The cohort report as one self-contained HTML string (``images``: PNGs of :data:`COHORT_FIGURES`, in
    order, if already rendered)."""
    figs = {a: (t, fn) for a, t, fn in COHORT_FIGURES}
    pngs = dict(zip((a for a, _, _ in COHORT_FIGURES), images)) if images is not None else {}

    def fig_html(anchor: str) -> str:
        t, fn = figs[anchor]
        return img_tag(pngs[anchor] if anchor in pngs else png_bytes(fn(data), dpi=dpi), t)

    out: list[tuple[str, str, str]] = [("title-block", "Batch, settings and trials", kv_table(title_rows(data)))]
    for anchor, title, header, rows, numeric_from, note in _sections(data):
        if anchor == "failed" and not rows:
            body = "<p>No failed trial.</p>"
        elif not rows:
            body = "<p>No successful trial: nothing to tabulate.</p>"
        else:
            body = table(header, rows, numeric_from=numeric_from, table_id=f"table-{anchor}")
        if note:
            body += f"<p class=\"small\">{escape(note)}</p>"
        out.append((anchor, title, body))
        if anchor == "equivalence-table":
            out.insert(len(out) - 1, ("equivalence", figs["equivalence"][0], fig_html("equivalence")))
    for anchor in ("cycles-prosthetic", "cycles-intact"):
        out.append((anchor, figs[anchor][0], fig_html(anchor) + f"<p class=\"small\">{escape(CURVES_NOTE)}</p>"))
    version = (data.batch.get("software") or {}).get("version", "?")
    return page(f"mocap_id cohort report: {Path(str(data.batch.get('manifest', 'batch'))).name}", out, version)


# ------------------------------------------------------------------------------------------------- PDF


def _chunks(rows: list, n: int = ROWS_PER_PAGE) -> list[list]:
    return [rows[i:i + n] for i in range(0, len(rows), n)] or [[]]


def _area(fig: Figure, rect: tuple[float, float, float, float]):
    """The transform of a rectangle of ``fig`` (figure fractions ``(x, y, w, h)``) as a unit square: what a
    table page draws in, without an ``Axes`` (an axes with its hidden axis and ticks cost ~0.1 s a page to build;
    a cohort PDF has dozens of table pages)."""
    from matplotlib.transforms import Bbox, BboxTransformTo, TransformedBbox

    return BboxTransformTo(TransformedBbox(Bbox.from_bounds(*rect), fig.transFigure))


def _line_table(fig: Figure, area, header: Sequence[str], rows: Sequence[Sequence[str]], chars: Sequence[int],
                fontsize: float, top: float, row_h: float, left_col: Sequence[int] = (0,)) -> None:
    """A table drawn as one monospace line of text per row (plus light rules) instead of one artist per cell:
    the cohort PDF has thousands of cells, and matplotlib's Table spent ~1.6 ms on each (9 s of a 40-trial
    batch's report); this draws the same grid in a few ms a page. ``area``: the transform of the table's
    rectangle (:func:`_area`); ``chars``: column widths in characters; ``row_h``: row height as a fraction of
    the area, the table hanging from ``top``."""
    from matplotlib.collections import LineCollection

    n = len(rows)

    def line(cells):
        return "".join((str(c)[:w - 1].ljust(w) if k in left_col else str(c)[:w - 1].center(w))
                       for k, (c, w) in enumerate(zip(cells, chars)))

    fig.add_artist(plt_rectangle((0.0, top - row_h), 1.0, row_h, facecolor="#eeeeee", edgecolor="none",
                                 transform=area))
    ys = top - row_h * np.arange(n + 2)
    fig.add_artist(LineCollection([[(0.0, y), (1.0, y)] for y in ys], colors="0.8", linewidths=0.5,
                                  transform=area))
    kw = {"family": "monospace", "fontsize": fontsize, "va": "center", "ha": "left", "transform": area}
    fig.text(0.003, top - row_h / 2, line(header), weight="bold", **kw)
    for k, r in enumerate(rows):
        fig.text(0.003, top - row_h * (k + 1.5), line(r), **kw)


def _table_page(title: str, header: Sequence[str], rows: Sequence[Sequence[str]], note: str = "",
                empty: str = "None.") -> Figure:
    from mocap_id.report.pdf_report import _H_PT, _MARGIN_PT

    fig = new_figure()
    fig.set_layout_engine(None)
    fig.text(0.5, 1 - _MARGIN_PT / _H_PT, title, ha="center", va="top", fontsize=13, weight="bold")
    area = _area(fig, (0.03, 0.08, 0.94, 0.82))
    if not rows:
        fig.text(0.5, 0.9, empty, ha="center", fontsize=11, transform=area)
    else:
        # each row ~17 pt high (0.82 of 595 pt holds ROWS_PER_PAGE + header), the table hangs from the top
        row_h = min(1.0 / (len(rows) + 1), 17.0 / (0.82 * 8.27 * 72))
        widths = [max(len(str(c)) for c in [hd, *(r[i] for r in rows)]) + 2 for i, hd in enumerate(header)]
        widths = [min(w, MAX_COLUMN_CHARS) for w in widths]
        left = [0] + ([list(header).index("message")] if "message" in header else [])  # prose reads left-aligned
        # a monospace character is ~0.6 em wide: the font size that fits the row in the axes' width
        width_pt = 0.94 * fig.get_figwidth() * 72 * 0.99
        size = min(7.5 if len(header) < 8 else 7.0, width_pt / (0.6 * sum(widths)))
        _line_table(fig, area, list(header), [list(r) for r in rows], widths, fontsize=size, top=1.0, row_h=row_h,
                    left_col=left)
    if note:
        fig.text(0.03, 0.045, note, fontsize=7.5, color="0.3", va="top", wrap=True)
    return fig


#: Widest column of a PDF table page, characters (with its 2 characters of padding); a cell is cut at one less.
MAX_COLUMN_CHARS = 70
#: Width the failure messages are wrapped to in the PDF: the widest column minus its padding, so that no wrapped
#: line is cut (wrapping at 110 into a 70-character column dropped the end of every line).
MESSAGE_CHARS = MAX_COLUMN_CHARS - 2


def _short_failures(rows: list[list[str]]) -> list[list[str]]:
    """The PDF's failure table: the message wrapped (a table cell does not wrap), the file path dropped."""
    import textwrap

    out = []
    for sid, stem, typ, msg, _ in rows:
        lines = textwrap.wrap(msg, MESSAGE_CHARS) or [""]
        out.append([sid, stem, typ, lines[0]])
        out += [["", "", "", ln] for ln in lines[1:]]
    return out


def _plan(data: CohortData, figures: Mapping[str, Figure] | None = None) -> list[tuple[str, Callable[[], Figure]]]:
    """(page title, builder) of every PDF page, in order (``figures``: :data:`COHORT_FIGURES` already built, by
    anchor)."""
    from mocap_id.report.pdf_report import _rows_page

    def fig(anchor: str, fn: CohortFigureFn) -> Callable[[], Figure]:
        return (lambda: figures[anchor]) if figures and anchor in figures else (lambda: fn(data))

    plan: list[tuple[str, Callable[[], Figure]]] = [
        ("Batch, settings and trials", lambda: _rows_page(
            f"{_pdf_title(data)}  (sagittal plane only)", [("Batch, settings and trials", title_rows(data))],
            footer="Signs (docs/NOTATION.md): hip/knee + flexion, ankle + dorsiflexion; torques are internal net joint "
                   "moments, + flexor / + dorsiflexor."))]
    for anchor, title, header, rows, _, note in _sections(data):
        if anchor == "failed":
            header, rows = FAILURE_HEADER[:4], _short_failures(rows)
        chunks = _chunks(rows)
        for k, chunk in enumerate(chunks):
            t = title + (f" ({k + 1} of {len(chunks)})" if len(chunks) > 1 else "")
            empty = "No failed trial." if anchor == "failed" else "No successful trial: nothing to tabulate."
            plan.append((t, lambda t=t, h=header, c=chunk, n=note, e=empty: _table_page(t, h, c, n, e)))
        if anchor == "equivalence-table":
            plan.append((COHORT_FIGURES[0][1], fig(*COHORT_FIGURES[0][::2])))
    for a, title, fn in COHORT_FIGURES[1:]:
        plan.append((title, fig(a, fn)))
    return plan


def cohort_pdf_pages(data: CohortData) -> list[str]:
    """Titles of the cohort PDF's pages, in order (a table longer than :data:`ROWS_PER_PAGE` rows continues on
    the next page, titled "(k of n)")."""
    return [t for t, _ in _plan(data)]


# ------------------------------------------------------------------------------------------------- files


def pdf_page_split(data: CohortData, parts: int) -> tuple[list[int], list[list[int]]]:
    """Split the PDF's page indices for drawing in several processes: the figure pages (:data:`COHORT_FIGURES`,
    drawn where their figures are built, once, for the HTML too) and the table pages in at most ``parts``
    contiguous runs of about equal length (table pages cost about the same), in page order."""
    figure_titles = {t for _, t, _ in COHORT_FIGURES}
    titles = cohort_pdf_pages(data)
    figures = [k for k, t in enumerate(titles) if t in figure_titles]
    tables = [k for k, t in enumerate(titles) if t not in figure_titles]
    n = max(1, min(int(parts), len(tables)))
    cuts = [len(tables) * k // n for k in range(n + 1)]  # floor: no run is empty
    return figures, [tables[a:b] for a, b in itertools.pairwise(cuts)]


def _pdf_title(data: CohortData) -> str:
    return f"mocap_id cohort report: {Path(str(data.batch.get('manifest', 'batch'))).name}"


def _write_pages(plan: Sequence[tuple[str, Callable[[], Figure]]], path: Path, title: str) -> None:
    from mocap_id.report.pdf_report import write_pdf

    # standard fonts: the report is mostly table text, which they draw ~3x faster than embedded glyphs
    write_pdf((build() for _, build in plan), path, title, core_fonts=True, expected=len(plan))


def render_cohort_pdf_part(folder: str, batch: Mapping[str, Any], pages: Sequence[int], path: str) -> int:
    """Draw the cohort PDF's pages ``pages`` (indices into :func:`cohort_pdf_pages`, in order) of ``folder`` into
    ``path``; returns the page count. A worker-process task of :func:`render_cohort_reports` (top level, so a
    ``spawn`` worker can import it)."""
    data = load_cohort(folder, batch)
    plan = _plan(data)
    _write_pages([plan[k] for k in pages], Path(path), _pdf_title(data))
    return len(pages)


def _merge_pdfs(parts: Sequence[tuple[str, Sequence[int]]], path: str, title: str) -> int:
    """Write ``path`` from the PDFs ``parts`` — (file, the page indices it holds, in order) — taking the pages in
    index order (pypdf); returns the page count."""
    from pypdf import PdfReader, PdfWriter

    where = {}
    for name, pages in parts:
        reader = PdfReader(name)
        where.update({k: (reader, pos) for pos, k in enumerate(pages)})
    w = PdfWriter()
    for k in sorted(where):
        reader, pos = where[k]
        w.add_page(reader.pages[pos])
    w.add_metadata({"/Title": title, "/Creator": "mocap_id"})
    with open(path, "wb") as fh:
        w.write(fh)
    return len(w.pages)


def render_cohort_reports(folder: str | os.PathLike, formats: Iterable[str] = ("html", "pdf"), *,
                          batch: Mapping[str, Any] | None = None, dpi: int = 80, executor: Any = None,
                          parts: int = 1) -> dict[str, Path]:
    """Write ``cohort.html`` and/or ``cohort.pdf`` into the batch output ``folder``, atomically (a temporary
    file in the folder, then renamed: an earlier report stays intact until the new one is complete).

    Parameters
    ----------
    folder : path
        A batch output folder (``batch_summary.json``, ``cohort.csv``, ``cohort_cycles.csv``).
    formats : iterable of {"html", "pdf"}
    batch : Mapping, optional
        The batch record to use instead of reading ``batch_summary.json`` (what ``run_batch`` passes).
    dpi : int
        Resolution of the HTML's PNG figures.
    executor : concurrent.futures.Executor, optional
        With ``parts`` > 1, the PDF's table pages are drawn in ``parts`` runs (:func:`pdf_page_split`) by this
        executor's worker processes while this process builds the figures, once, for the HTML's PNGs and the
        PDF's figure pages; the pages are then put in order (pypdf). Same pages, same order, same text as drawn
        here alone. What ``run_batch`` passes with two or more workers: the tables are most of a long cohort's
        report.
    parts : int
        How many runs to split the table pages into when ``executor`` is given.

    Returns
    -------
    dict
        ``{"html": path, "pdf": path}`` of what was written.
    """
    from mocap_id.io.atomic import atomic_write, atomic_write_text

    fmts = [f for f in COHORT_REPORT_FILES if f in set(formats)]
    data = load_cohort(folder, batch)
    out: dict[str, Path] = {}
    if not fmts:
        return out
    title = _pdf_title(data)
    fig_pages, runs = pdf_page_split(data, parts) if "pdf" in fmts and executor is not None and parts > 1 else ([], [])
    names: list[str] = []
    futures: list = []
    try:
        if len(runs) > 1:  # the table pages start in the pool now, while the figures are built here
            for _ in range(len(runs) + 1):  # one file per run, and one for the figure pages
                fd, name = tempfile.mkstemp(prefix=".cohort.pdf.part-", suffix=".pdf", dir=data.folder)
                os.close(fd)
                names.append(name)
            futures = [executor.submit(render_cohort_pdf_part, str(data.folder), dict(data.batch), run, nm)
                       for run, nm in zip(runs, names)]
        # each figure built once for both formats: a PNG for the HTML, a vector page for the PDF
        figs = {a: fn(data) for a, _, fn in COHORT_FIGURES}
        if "html" in fmts:
            images = [png_bytes(figs[a], dpi=dpi) for a, _, _ in COHORT_FIGURES]
            out["html"] = atomic_write_text(data.folder / COHORT_REPORT_FILES["html"],
                                            cohort_html_string(data, dpi=dpi, images=images), "cohort report")
        if "pdf" in fmts:
            plan = _plan(data, figs)

            def write(tmp: str) -> None:
                if not futures:
                    _write_pages(plan, Path(tmp), title)
                    return
                pieces = list(zip(names, runs))
                if fig_pages:
                    _write_pages([plan[k] for k in fig_pages], Path(names[-1]), title)
                    pieces.append((names[-1], fig_pages))
                for f in futures:
                    f.result()
                total = _merge_pdfs(pieces, tmp, title)
                if total != len(plan):  # a programming error, not bad input
                    raise RuntimeError(f"cohort PDF has {total} pages from its parts, page list says {len(plan)}")

            out["pdf"] = atomic_write(data.folder / COHORT_REPORT_FILES["pdf"], write, "cohort report PDF")
    finally:
        for f in futures:
            f.cancel()
        for f in futures:  # a part still being drawn must finish before its file can be removed
            if not f.cancelled():
                f.exception()
        for nm in names:
            Path(nm).unlink(missing_ok=True)
    return out
