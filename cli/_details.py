"""The ``--verbose`` lines: what was detected and decided, read from a result's metadata (never recomputed).

Each function returns plain lines (no prefix; :meth:`mocap_id.cli._output.Output.detail` adds ``mocap-id:``).
Every key is optional: a prosthesis-only result, an older ``summary.json`` or a TRC file without plates gives
fewer lines, never an error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping


def _g(d: Any, *keys, default=None):
    for k in keys:
        if not isinstance(d, Mapping) or k not in d:
            return default
        d = d[k]
    return d


def _num(x, fmt: str = "g") -> str:
    return format(x, fmt) if isinstance(x, (int, float)) and not isinstance(x, bool) else str(x)


def analysis_lines(entry: Mapping[str, Any], metadata: Mapping[str, Any]) -> list[str]:
    """What ``mocap-id analyze --verbose`` says about one trial: file and units, axes, plates, model and segment
    table, marker map, filter, events, contact, the equivalence and peaks, and the time of each stage."""
    name = Path(str(entry.get("trial", metadata.get("trial", "trial")))).name
    md = metadata
    lines: list[str] = []
    f = md.get("file") or {}
    if f:
        text = f"file: {f.get('format', '?')}"
        if f.get("point_rate_Hz") is not None:
            text += f", markers {_num(f['point_rate_Hz'])} Hz"
        if f.get("analog_rate_Hz"):
            text += f", analogs {_num(f['analog_rate_Hz'])} Hz"
        fr = md.get("analyzed_frames") or {}
        if fr:
            text += (f"; analyzed frames {fr.get('first')}..{_num(fr.get('first', 0) + fr.get('count', 0) - 1)} "
                     f"of {fr.get('of')}")
        lines.append(text)
        if f.get("angle_unit_in_file"):  # an OpenSim coordinates file
            units = (f"units: angles in {f['angle_unit_in_file']} (inDegrees="
                     f"{'yes' if f.get('in_degrees') else 'no'}), translations in m; coordinate map "
                     f"{f.get('coordinate_map_source', '?')}")
            why = _g(f, "coordinate_map_choice", "why")
            if why:
                units += f" ({why})"
        else:
            units = f"units: markers in {f.get('point_units', '?')}"
            if f.get("point_units_status"):
                units += f" ({f['point_units_status']})"
        units += ", converted to SI (m, N, N·m)"
        not_si = f.get("analog_units_not_si")
        if not_si:
            items = not_si.items() if isinstance(not_si, Mapping) else ((k, "") for k in not_si)
            units += "; analog units converted: " + ", ".join(f"{k} {v}".strip() for k, v in items)
        unknown = f.get("analog_units_unknown")
        if unknown:
            units += "; analog units unknown: " + ", ".join(map(str, unknown))
        lines.append(units)
        g = f.get("grf_file")
        if isinstance(g, Mapping):
            u = g.get("units") or {}
            lines.append(f"ground reactions: {g.get('source')} ({g.get('rows')} rows, {_num(g.get('rate_hz'), '.6g')} Hz; "
                         f"force {u.get('force', 'N')}, point {u.get('point', 'm')}, torque {u.get('torque', 'N·m')}, "
                         "lab frame)")
            feet = g.get("plate_feet") or {}
            for set_name, cols in (g.get("sets") or {}).items():
                colx = ", ".join(f"{c[0][:-1]}*" for c in cols.values() if c)
                to = f"-> {feet[set_name]} foot (ExternalLoads {g.get('feet_from')})" if set_name in feet else \
                    "-> the foot under its COP"
                lines.append(f"ground reactions: set {set_name} ({colx}) {to}")
    sf = md.get("sagittal_frame") or {}
    if sf:
        how = _g(sf, "method") or {}
        lines.append(f"axes: vertical {sf.get('vertical_axis')}"
                     + (f" ({how['vertical']})" if isinstance(how, Mapping) and how.get("vertical") else ""))
        lines.append(f"axes: forward {sf.get('forward_axis')}"
                     + (f" ({how['forward']})" if isinstance(how, Mapping) and how.get("forward") else "")
                     + ("; progression reverses" if sf.get("progression_reverses") else ""))
    gr = md.get("ground_reactions") or {}
    plates = gr.get("plates")
    if plates is not None:
        types = f.get("plate_types") or []
        named = [f"{p} (type {t})" for p, t in zip(plates, types)] if len(types) == len(plates) else list(plates)
        text = f"plates: {', '.join(map(str, named)) or 'none'}"
        thr = gr.get("threshold_N")
        if isinstance(thr, Mapping) and thr:  # per plate (fitted to its noise, or the setting)
            how = "fitted to each plate's noise" if gr.get("threshold_setting") == "fitted" else "as set"
            text += f"; contact threshold ({how}) " + ", ".join(f"{p} {_num(v, '.3g')} N" for p, v in thr.items())
        elif thr is not None and not isinstance(thr, Mapping):
            text += f"; contact threshold {_num(thr)} N"
        lines.append(text)
        for a in gr.get("assignment") or []:
            if isinstance(a, Mapping):
                side = {"l": "left foot", "r": "right foot"}.get(a.get("side"), a.get("side"))
                lines.append(f"plates: {a.get('plate')} -> {side} "
                             f"{_num(a.get('start_s'), '.2f')}-{_num(a.get('end_s'), '.2f')} s")
    if md.get("model"):
        lines.append(f"model: {md['model']}")
    table = _g(md, "model_metadata", "segment_table") or {}
    given = _g(md, "subject", "segments") or {}
    if isinstance(given, Mapping) and set(given) >= {"hat", "thigh", "shank", "foot"}:
        sources = {str(v.get("source", "")).split(":")[0] for v in given.values() if isinstance(v, Mapping)}
        lines.append(f"segment parameters: every segment given ({', '.join(sorted(sources))}); no table used")
    elif table:
        lines.append(f"segment table: preset {table.get('preset')}, sex {table.get('sex')}"
                     + (f"; tables {', '.join(table['tables'])}" if isinstance(table.get("tables"), Mapping) else "")
                     + (f"; absolute parameters for {', '.join(given)}" if given else ""))
    if md.get("segment_lengths_source"):
        lines.append(f"segment lengths: {md['segment_lengths_source']}")
    mm = md.get("marker_map") or {}
    if mm:
        why = _g(mm, "choice", "why")
        lines.append(f"marker map: {mm.get('name')} ({mm.get('source')})" + (f": {why}" if why else ""))
        for lm, c in (mm.get("calibration") or {}).items():
            lines.append(f"calibration: {lm} {c.get('how')}")
    kin = md.get("kinematics") or {}
    if kin.get("layout"):
        lines.append(f"kinematics: {kin['layout']}" + (f", socket {kin['socket']}" if kin.get("socket") else ""))
    how = mm.get("kinematics") if mm else None
    if isinstance(how, Mapping) and how.get("method") == "global_ik":
        rms = how.get("rms_residual_mm") or {}
        lines.append(f"kinematics: planar global IK, {how.get('markers')} markers placed on {how.get('placed_on')}; "
                     f"RMS marker residual median {rms.get('median')} mm, max {rms.get('max')} mm")
    d = md.get("derivatives") or {}
    if d:
        params = [f"{k} {_num(d[k])}" for k in ("window_s", "savgol_window_s", "window_samples", "cutoff_hz",
                                                "savgol_order") if k in d]
        if d.get("sample_rate_hz") is not None:
            params.append(f"at {_num(d['sample_rate_hz'], '.4g')} Hz")
        fit = d.get("fitted")
        how = (f"; {fit['fitted']} fitted to the trial (Winter's residual analysis: cut-off "
               f"{_num(fit['cutoff_hz'], '.3g')} Hz)" if isinstance(fit, dict) else "")
        lines.append(f"filter/derivatives: {d.get('method')}" + (f" ({', '.join(params)})" if params else "")
                     + how + ("; ground reactions filtered the same way" if gr else ""))
    ev = md.get("events") or {}
    if ev:
        prec = _g(md, "settings", "event_precedence")
        lines.append(f"events: {ev.get('count')} from {', '.join(ev.get('sources') or []) or 'none'}"
                     + (f" (precedence {' > '.join(prec)})" if prec else ""))
    cc = md.get("contact_constraints")
    if isinstance(cc, Mapping) and cc:
        lines.append("contact constraints (frames): " + ", ".join(f"{k} {v}" for k, v in cc.items()))
    if entry.get("equivalence_max_abs_Nm"):
        lines.append("equivalence (full system vs subsystem fed F_f), max |diff| N·m: "
                     + ", ".join(f"{k} {_num(v, '.1e')}" for k, v in entry["equivalence_max_abs_Nm"].items()))
    if entry.get("load_cell_torque_diff_max_abs_Nm"):
        lines.append("subsystem fed the measured load cell vs full system, max |diff| N·m: "
                     + ", ".join(f"{k} {_num(v, '.2f')}" for k, v in entry["load_cell_torque_diff_max_abs_Nm"].items()))
    if entry.get("peak_torques"):
        lines.append("joint moments N·m (+ flexor / dorsiflexor): "
                     + ", ".join(f"{k} {_num(v.get('min_Nm'), '.0f')}..{_num(v.get('max_Nm'), '.0f')}"
                                 for k, v in entry["peak_torques"].items()))
    sec = entry.get("seconds") or {}
    if sec:
        lines.append("timings: " + ", ".join(f"{k} {_num(v, '.2f')} s" for k, v in sec.items())
                     + f" (total {_num(sum(sec.values()), '.2f')} s)")
    lines.append("sagittal plane only; SI units")
    return [f"{name}: {line}" for line in lines]


def batch_record_line(record, done: int, total: int) -> str:
    """One line per settled trial of ``mocap-id batch --verbose``: status, time, warnings, or the error."""
    head = f"[{done}/{total}] {record.out}: "
    if record.status == "failed":
        return head + f"failed ({record.error_type}: {record.error_message})"
    text = "reused (unchanged since the last run)" if record.reused else record.status
    if record.seconds is not None and not record.reused:
        text += f" in {record.seconds:.2f} s"
    if record.warnings:
        text += f", {len(record.warnings)} warning(s)"
    return head + text
