"""The report's text content, read from a result's ``summary()`` and ``tables()``: the title block (what was
analyzed, with which settings, what was detected), the notes, and the spatiotemporal/symmetry table. Shared by
the HTML and the PDF so both say the same thing."""

from __future__ import annotations

import datetime as _dt
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mocap_id.report.figures import prosthesis_side, side_label

#: Spatiotemporal rows every clinical gait report shows, in order: (parameter, label, unit).
SPATIOTEMPORAL_ROWS = (
    ("speed_m_s", "Walking speed", "m/s"),
    ("cadence_steps_min", "Cadence", "steps/min"),
    ("step_length_m", "Step length", "m"),
    ("stride_length_m", "Stride length", "m"),
    ("step_time_s", "Step time", "s"),
    ("stride_time_s", "Stride time", "s"),
    ("stance_pct", "Stance", "% cycle"),
    ("swing_pct", "Swing", "% cycle"),
    ("double_support_pct", "Double support", "% cycle"),
)


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "–"
    if isinstance(x, (float, np.floating)):
        if not np.isfinite(x):
            return "–"
        return f"{x:.{digits}g}"
    return str(x)


#: What an unset setting means, said in the report instead of Python's ``None``.
SETTING_DEFAULTS = {"marker_map": "the shipped map whose labels the trial has (see 'Marker map')",
                    "vertical": "detected", "forward": "detected", "channel_map": "the standard channel names"}


def setting_text(key: str, value: Any) -> str:
    """One analysis setting as a reader reads it: ``None`` says what is used instead, lists are joined, booleans
    are yes/no, numbers are short (no Python repr ever reaches a report).

    Parameters
    ----------
    key : str
        The settings key (docs/FORMATS.md §Settings).
    value : Any
        Its value as ``summary.json`` holds it.

    Returns
    -------
    str
        ``"<key>: <value>"``.
    """
    if value is None:
        text = SETTING_DEFAULTS.get(key, "not set")
    elif isinstance(value, bool):
        text = "yes" if value else "no"
    elif isinstance(value, (list, tuple)):
        text = " > ".join(str(v) for v in value) if key == "event_precedence" else ", ".join(map(str, value))
    elif isinstance(value, float):
        text = f"{value:g}"
    else:
        text = str(value)
    unit = (" s" if key.endswith("_s") else " Hz" if key.endswith("_hz") else " N" if key.endswith("_N") else
            " frames" if key == "max_gap" else "")
    return f"{key}: {text}{unit if value is not None and not isinstance(value, (bool, list, tuple)) else ''}"


def symmetry_text(si_pct: Any) -> str:
    """A symmetry index, %, to 0.01 % (a difference below that is symmetric: floating-point noise such as 4.73e-06
    reads "0.00"); "–" when it was not computed."""
    try:
        v = float(si_pct)
    except (TypeError, ValueError):
        return "–"
    if not np.isfinite(v):
        return "–"
    v = round(v, 2)
    return f"{v + 0.0:.2f}"  # + 0.0: no "-0.00"


def ratio_text(ratio: Any) -> str:
    """A prosthetic/intact ratio to 3 decimals; "–" when not computed."""
    try:
        v = float(ratio)
    except (TypeError, ValueError):
        return "–"
    return f"{v:.3f}" if np.isfinite(v) else "–"


def title_block(result: Any, summary: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(label, value) rows of the title block."""
    sw = summary.get("software", {})
    subj = summary.get("subject") or {}
    pros = summary.get("prosthesis")
    f = summary.get("file") or {}
    fr = summary.get("sagittal_frame") or {}
    der = summary.get("derivatives") or {}
    gr = summary.get("ground_reactions") or {}
    af = summary.get("analyzed_frames") or {}
    rows: list[tuple[str, str]] = []
    trial = str(summary.get("trial", getattr(result, "trial", "?")))
    rows.append(("Trial", f"{Path(trial).name}  ({trial})"))
    if af:
        rows.append(("Analyzed frames", (f"{af.get('count')} of {af.get('of')} (from frame {af.get('first')}), "
                                         f"t = {_fmt(af.get('t0_s'), 4)} – {_fmt(af.get('t1_s'), 4)} s")))
    rows.append(("Report date (UTC)", _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M")))
    rows.append(("Software", (f"{sw.get('name', 'mocap_id')} {sw.get('version', '?')}, results schema "
                              f"{summary.get('schema_version', '?')}")))
    if subj:
        sid = subj.get("id", "")
        side = subj.get("side")
        rows.append(("Subject", (f"{sid}  height {_fmt(subj.get('height_m'))} m, mass {_fmt(subj.get('mass_kg'))} kg, "
                                 f"sex {subj.get('sex', '?')}, amputated side: {side or 'none (able-bodied)'}")))
        if subj.get("virtual_socket"):
            vs = subj["virtual_socket"]
            rows.append(("Virtual socket", f"{vs.get('side')} {vs.get('segment')} at {vs.get('fraction')}"))
    if pros is not None or "prosthesis" in summary:
        rows.append(("Prosthesis", "none" if pros is None else _short(pros)))
    if summary.get("model"):
        rows.append(("Model", str(summary["model"])))
    if "subsystem_joints" in summary:
        rows.append(("Subsystem joints", ", ".join(summary["subsystem_joints"])))
    if summary.get("subsystem_source"):
        rows.append(("F_f source", str(summary["subsystem_source"])))
    kind = summary.get("analysis", "full system and equivalent subsystem")
    rows.append(("Analysis", (f"{kind}; SAGITTAL PLANE ONLY (planar model, x forward, y up; out-of-plane motion "
                              "ignored)")))
    # what was detected
    if fr:
        rows.append(("Lab axes (detected)", f"vertical {fr.get('vertical_axis')}, forward {fr.get('forward_axis')}"
                     + ("; progression reverses" if fr.get("progression_reverses") else "")))
        for k, v in (fr.get("method") or {}).items():
            rows.append((f"  how ({k})", str(v)))
    if f:
        units = f.get("point_units")
        rows.append(("File", (f"{f.get('format', '?')}, points {f.get('point_rate_Hz', '?')} Hz in "
                              f"{units if units else '?'}"
                              + (f" ({f['point_units_status']})" if f.get("point_units_status") else "")
                              + ", analogs "
                              f"{f.get('analog_rate_Hz', '–')} Hz")))
        if f.get("manufacturer"):
            m = f["manufacturer"]
            rows.append(("Recorded with", " ".join(str(m.get(k, "")) for k in ("company", "software", "version"))))
    if gr:
        types = (f.get("plate_types") or [])
        plates = ", ".join(f"{p}" + (f" (type {types[i]})" if i < len(types) else "")
                           for i, p in enumerate(gr.get("plates", []))) or "none"
        thr, noise = gr.get("threshold_N"), gr.get("plate_noise") or {}
        if isinstance(thr, Mapping):  # per plate (since the fitted threshold)
            thr = ", ".join(f"{p} {_fmt(v, 3)} N" + (f" (noise {_fmt(noise[p].get('noise_N'), 2)} N)"
                                                      if isinstance(noise.get(p), Mapping) else "")
                            for p, v in thr.items()) or "–"
            how = (" fitted to each plate's unloaded noise" if gr.get("threshold_setting") == "fitted"
                   else " as set")
            rows.append(("Force plates", plates + f"; threshold{how}: {thr}"))
        else:
            rows.append(("Force plates", plates + f"; threshold {_fmt(thr)} N"))
        for a in gr.get("assignment", []) or []:
            rows.append((f"  {a.get('plate')} →", (f"foot {a.get('side')}, {_fmt(a.get('start_s'), 4)} – "
                                                   f"{_fmt(a.get('end_s'), 4)} s, peak {_fmt(a.get('peak_N'), 4)} N "
                                                   f"({a.get('reason', '')})")))
        if not gr.get("assignment"):
            rows.append(("  assignment", "no plate assigned to a foot"))
    if der:
        extra = {k: der[k] for k in ("window_s", "cutoff_hz", "window_samples", "order") if k in der}
        fit = der.get("fitted")
        how = (f" ({fit.get('fitted')} fitted to the trial: Winter's residual analysis, cut-off "
               f"{_fmt(fit.get('cutoff_hz'), 3)} Hz)" if isinstance(fit, Mapping) else "")
        rows.append(("Derivatives", f"method {der.get('method')}" + "".join(f", {k} = {v}" for k, v in extra.items())
                     + how))
    ev = summary.get("events")
    if isinstance(ev, Mapping):
        rows.append(("Gait events", f"{ev.get('count')} from {', '.join(ev.get('sources', [])) or '–'}"))
    cc = summary.get("contact_constraints")
    if cc:
        rows.append(("Contact-constraint frames", ", ".join(f"{side_label(result, s)}: {n}" for s, n in cc.items())))
    mm = summary.get("marker_map") or {}
    if mm.get("name"):  # which map placed the landmarks, and why it was the one (chosen from the labels or given)
        why = (mm.get("choice") or {}).get("why")
        rows.append(("Marker map", f"{mm['name']}" + (f" ({why})" if why else "")))
        kin = mm.get("kinematics") or {}
        if kin.get("method"):
            rows.append(("Joint angles", f"{kin['method']}" + (f" ({kin['why']})" if kin.get("why") else "")))
    if summary.get("segment_lengths_source"):
        rows.append(("Segment lengths from", str(summary["segment_lengths_source"])))
    st = summary.get("settings")
    if st:
        rows.append(("Settings", "; ".join(setting_text(k, v) for k, v in st.items())))
    return rows


def _short(d: Mapping[str, Any]) -> str:
    """A prosthesis as a reader names it: "AMPRO3-informed, 6.34 kg (joints knee, ankle)"."""
    parts = [str(d.get("name") or d.get("id") or d.get("kind") or "prosthesis")]
    try:
        parts.append(f"{float(d['mass_kg']):.3g} kg")
    except (KeyError, TypeError, ValueError):
        pass
    joints = d.get("joints")
    text = ", ".join(parts)
    if isinstance(joints, (list, tuple)) and joints:
        text += f" (joints {', '.join(map(str, joints))})"
    src = d.get("source")
    return text + (f"; {src}" if src else "")


def notes(summary: Mapping[str, Any]) -> list[str]:
    """The segment-table notes, kinematics notes and file warnings, as written by the pipeline."""
    out = [str(n) for n in summary.get("notes", []) or []]
    out += [str(n) for n in (summary.get("kinematics") or {}).get("notes", []) or []]
    out += [f"file: {w}" for w in (summary.get("file") or {}).get("warnings", []) or []]
    return out


def key_numbers(summary: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Equivalence, load-cell difference, residuals: the numbers a reader checks first."""
    rows = []
    for j, v in (summary.get("equivalence_max_abs_Nm") or {}).items():
        rows.append((f"equivalence |u_s − ū| max, {j}", f"{v:.3e} N·m"))
    for j, v in (summary.get("load_cell_torque_diff_max_abs_Nm") or {}).items():
        rows.append((f"load-cell ū vs u_s, |Δu| max, {j}", f"{v:.3e} N·m"))
    for k, v in (summary.get("residuals_max_abs") or {}).items():
        rows.append((f"base residual max |{k.split('_')[0]}|", f"{v:.4g} {k.split('_')[1].replace('Nm', 'N·m')}"))
    return rows


_SIDE_NAMES = {"l": "left", "r": "right"}

#: Marks a peak that falls on a frame whose ground reaction was estimated off the plates (:func:`peak_note`).
ESTIMATED_MARK = " (est.)"


def peak_rows(summary: Mapping[str, Any]) -> list[tuple[str, str, str, str, str]]:
    """Per actuated joint: max and min torque, N·m and N·m/kg, formatted; a peak on an estimated frame is marked
    :data:`ESTIMATED_MARK`, a joint with no valid frame says so."""
    out = []
    for j, p in (summary.get("peak_torques") or {}).items():
        if not p:
            out.append((j, "not computed (no valid frame)", "–", "–", "–"))
            continue
        mx = ESTIMATED_MARK if p.get("max_from_estimated") else ""
        mn = ESTIMATED_MARK if p.get("min_from_estimated") else ""
        out.append((j, f"{p['max_Nm']:.4g}{mx}", f"{p['min_Nm']:.4g}{mn}", f"{p['max_Nm_per_kg']:.3g}{mx}",
                    f"{p['min_Nm_per_kg']:.3g}{mn}"))
    return out


def peak_note(summary: Mapping[str, Any]) -> str | None:
    """What the peak table stands on: frames per side by load source and validity, and what ``(est.)`` means;
    ``None`` when the summary has no per-frame status (an older results folder)."""
    fs = summary.get("frame_status") or {}
    if not fs:
        return None
    counts = "; ".join(f"{_SIDE_NAMES.get(side, side)} {c.get('plate', 0)} / {c.get('estimated', 0)} / "
                       f"{c.get('swing', 0)} / {c.get('invalid', 0)}" for side, c in fs.items())
    return (f"Frames per side, plate / estimated / swing / invalid: {counts}. Torques of invalid frames are not "
            f"reported and no peak comes from them;{ESTIMATED_MARK} marks a peak on a frame whose ground reaction "
            "was estimated off the plates, not measured (tables/frame_status.csv says why per frame).")


def spatiotemporal_rows(result: Any, T: Mapping[str, pd.DataFrame]) -> tuple[list[str], list[list[str]]] | None:
    """Header and rows: parameter, unit, left mean ± SD (n), right mean ± SD (n), symmetry index %."""
    S = T.get("spatiotemporal_summary")
    if S is None or S.empty:
        return None
    Y = T.get("symmetry")
    header = ["Parameter", "Unit"] + [side_label(result, s) for s in ("l", "r")] + symmetry_header(result)
    rows = []
    for key, label, unit in SPATIOTEMPORAL_ROWS:
        r = [label, unit]
        for s in ("l", "r"):
            m = S[(S["parameter"] == key) & (S["side"] == s)]
            if m.empty:
                r.append("–")
                continue
            mean, sd, n = float(m["mean"].iloc[0]), float(m["sd"].iloc[0]), int(m["n"].iloc[0])
            if n == 0 or not np.isfinite(mean):
                r.append("not computed (no complete stride)")
            else:
                r.append(f"{mean:.3g} ± {sd:.2g} (n={n})" if np.isfinite(sd) else f"{mean:.3g} (n={n}, no SD)")
        if Y is not None and not Y.empty and key in set(Y["parameter"]):
            y = Y[Y["parameter"] == key].iloc[0]
            r += [symmetry_text(y["si_pct"]), ratio_text(y["ratio"])]
        else:
            r += ["–", "–"]
        rows.append(r)
    return header, rows


def symmetry_header(result: Any) -> list[str]:
    """The symmetry columns' headers: intact vs prosthetic for an amputee; for an able-bodied subject the sides by
    name (the other side vs the virtual-socket side), since neither leg is a prosthesis."""
    ps = prosthesis_side(result)
    able = getattr(result, "metadata", {}).get("prosthesis") is None
    if ps is None or not able:
        return ["Symmetry index SI % (intact − prosthetic)/mean", "Ratio prosthetic/intact"]
    names = {"l": "left", "r": "right"}
    other, sock = names["r" if ps == "l" else "l"], names[ps]
    return [f"Symmetry index SI % ({other} − {sock})/mean", f"Ratio {sock}/{other}"]


SI_NOTE = ("Symmetry index SI = 100 · (intact − prosthetic) / mean(intact, prosthetic); 0 % is symmetric. For an "
           "able-bodied trial the sides are named: the other side in place of 'intact', the virtual-socket side in "
           "place of 'prosthetic'. A side with one stride has no SD.")
