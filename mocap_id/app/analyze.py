"""The ``mocap-id analyze`` and ``mocap-id report`` use cases: trial files in, one results folder each out.

:func:`analyze` reads each trial, runs :mod:`mocap_id.app.pipeline`, writes the tables (:mod:`mocap_id.io.results`)
and renders the reports (:mod:`mocap_id.report`) into the same atomically replaced folder; :func:`rerender_report`
re-renders a folder's reports without recomputing.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mocap_id._plain import plain
from mocap_id.errors import ValidationError


@dataclass(frozen=True)
class AnalyzeOutcome:
    """What ``mocap-id analyze`` did for each trial: where the results went and the headline numbers."""

    trials: tuple[dict[str, Any], ...]
    default_sample: str | None

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready): ``default_sample`` and one entry per trial."""
        return {"default_sample": self.default_sample, "trials": [dict(t) for t in self.trials]}

    def to_text(self) -> str:
        """One line per trial (what ``mocap-id analyze`` prints by default; ``--verbose`` adds the details on
        stderr, ``--json`` prints :meth:`to_dict`)."""
        lines = []
        if self.default_sample:
            lines.append(f"no trial given: analyzing the embedded sample {self.default_sample}")
        for t in self.trials:
            eq = t.get("equivalence_max_abs_Nm") or {}
            eq_text = f", equivalence max |diff| {max(eq.values()):.1e} N·m" if eq else ""
            lines.append(f"{t['trial']}: {t['frames']} frames ({t['t0_s']:.2f}-{t['t1_s']:.2f} s), {t['analysis']}"
                         f"{eq_text} -> {t['out']}")
        return "\n".join(lines)


def analyze(trials=None, subject=None, prosthesis=None, settings=None, *, static=None, prosthesis_only=False,
            out=None, formats=("csv", "sto", "html", "pdf"), marker_map=None, derivative=None,
            progress=None, grf=None, loads=None, time_range=None, allow_truncated=False,
            legs=None) -> AnalyzeOutcome:
    """Analyze trial files and write one results folder each (``<out>/<trial-stem>/``, default ``./reports``).

    With no trial the embedded default sample is analyzed (``amputee_sim.c3d`` with its subject file: simulated
    human-prosthesis walking that passes the contact checks; ``Gait.c3d``, a real able-bodied trial, is the
    other sample) and the outcome says so. Each trial's entry records the wall time of
    its stages (``seconds``: read, analysis, write). ``progress(entry, result, n_done, n_total)``, if given, is
    called after each trial is written, with the :class:`~mocap_id.app.result.AnalysisResult` (or
    ``ProsthesisResult``) whose metadata says what was detected and decided (the CLI's ``--verbose``).

    OpenSim input: a trial ``.trc`` with ``grf`` (a ground-reaction ``.mot``/``.sto``) and optionally ``loads``
    (its ExternalLoads ``.xml``: which force set acts on which foot), or an IK coordinates ``.mot``/``.sto`` as
    the trial (analyzed by :func:`~mocap_id.app.pipeline.analyze_ik`, with the same ``grf`` and ``loads``).
    Every output folder ``<out>/<trial-stem>`` is checked before any analysis: an existing *file* of that name
    is an error and is left untouched. ``time_range`` ``(t0, t1)`` s (or ``"t0,t1"``) analyzes only those frames
    of each trial, like the ``time_range`` of OpenSim's ID setup. ``allow_truncated`` reads the frames a cut C3D
    file holds (with a warning) instead of refusing it. ``legs`` (``"both"``, ``"r"``, ``"l"``; default the
    settings' ``legs``) names the legs a trial has markers for: one leg is analyzed as the equivalent subsystem of
    that leg (prosthesis-only analysis; the subject's socket, virtual or not, must be on it).
    """
    import time
    from dataclasses import replace

    from mocap_id.io.settings import load_settings

    # Every input a user can get wrong is checked here, before the science is imported (scipy, pandas and
    # pinocchio take about a second): a typo answers in a fraction of a second (issue 14).
    check_inputs(trials, subject=subject, prosthesis=prosthesis, settings=settings, static=static,
                 formats=formats, marker_map=marker_map)
    st = settings if not isinstance(settings, (str, Path)) and settings is not None else load_settings(settings)
    if marker_map is not None:
        st = replace(st, marker_map=str(marker_map))
    if derivative is not None:
        st = replace(st, derivative=derivative)
    if legs is not None:
        from mocap_id.io.settings import LEGS

        if legs not in LEGS:
            raise ValidationError(f"--legs must be one of {', '.join(LEGS)}; got {legs!r}")
        st = replace(st, legs=legs)
    leg_set = ("l", "r") if st.legs == "both" else (st.legs,)
    default_sample = None
    paths = [Path(p) for p in (trials or [])]
    if not paths:
        import mocap_id.sample as sample

        paths = [sample.path(sample.DEFAULT_TRIAL)]
        default_sample = (f"{sample.DEFAULT_TRIAL} (simulated human-prosthesis walking, 4 steps of the shipped "
                          f"optimized gait; subject: {sample.DEFAULT_SUBJECT})")
        if subject is None:
            subject = sample.path(sample.DEFAULT_SUBJECT)
    if "c3d" in {str(f).strip().lower() for f in formats}:  # refused before any analysis, for every trial at once
        not_c3d = [str(p) for p in paths if p.suffix.lower() != ".c3d"]
        if not_c3d:
            raise ValidationError(f"output format c3d writes a copy of the input C3D with the results added; "
                                  f"{', '.join(not_c3d)} {'is' if len(not_c3d) == 1 else 'are'} not C3D (use csv, "
                                  f"sto or parquet for TRC input)")
    if isinstance(time_range, str):
        from mocap_id.io.time_range import parse_time_range

        time_range = parse_time_range(time_range)
    if loads is not None and grf is None:
        raise ValidationError("an ExternalLoads file (--loads) says how a ground-reaction file is applied; give the "
                              "ground-reaction file too (--grf GRF.mot)")
    from mocap_id.app.pipeline import analyze_prosthesis, analyze_trial, read_trial
    from mocap_id.io.definitions import resolve_prosthesis, resolve_subject

    subj = resolve_subject(subject)
    if prosthesis is not None and not subj.is_amputee:
        raise ValidationError(f"a prosthesis ({prosthesis}) was given but the subject is able-bodied (side = "
                              f"\"{subj.side}\"); give an amputee subject (side = \"right\" or \"left\") or drop "
                              "--prosthesis")
    pros = resolve_prosthesis(subj, prosthesis)
    one_leg = len(leg_set) == 1
    if one_leg:
        from mocap_id.app.pipeline import check_one_leg

        check_one_leg(subj, leg_set[0])
    out_root = Path(out) if out is not None else Path.cwd() / "reports"
    from mocap_id.io.results import check_output_folder

    for p in paths:
        check_output_folder(out_root / p.stem)
    stat = read_trial(static, channel_map=st.channel_map) if static is not None else None
    ground = None
    if grf is not None:
        from mocap_id.io.external_loads import read_ground_reactions

        ground = read_ground_reactions(grf, loads)
    done = []
    for i, p in enumerate(paths):
        t0 = time.perf_counter()
        ik = p.suffix.lower() in (".mot", ".sto")
        if ik:
            from mocap_id.app.opensim_input import is_ik_file
            from mocap_id.app.pipeline import analyze_ik

            if not is_ik_file(p):
                raise ValidationError(f"'{p}' holds ground reactions (ground_force_* columns), not a trial: give "
                                      "it with --grf next to the trial (a .trc, or an IK .mot)")
            if prosthesis_only:
                raise ValidationError(f"'{p}': --prosthesis-only needs socket markers; an IK coordinates file has "
                                      "none")
            if one_leg:
                raise ValidationError(f"'{p}': --legs {leg_set[0]} applies to marker trials; an IK coordinates file "
                                      "is analyzed with both legs (its pelvis gives the trunk)")
            if static is not None or marker_map is not None:
                raise ValidationError(f"'{p}' is an IK coordinates file: a static trial and a marker map (--static, "
                                      "--markers) apply to marker trials only; its segment lengths come from the "
                                      "subject file")
        else:
            trial = read_trial(p, channel_map=st.channel_map, allow_truncated=allow_truncated)
            if ground is not None:
                from mocap_id.io.external_loads import with_ground_reactions

                trial = with_ground_reactions(trial, ground)
            if time_range is not None:
                from mocap_id.io.time_range import clip_time_range

                trial = clip_time_range(trial, *time_range)
        t1 = time.perf_counter()
        if ik:
            res = analyze_ik(p, grf, subj, pros, st, coordinate_map="auto", loads=loads, time_range=time_range)
            kind = "full system and equivalent subsystem (from OpenSim IK coordinates)"
        elif prosthesis_only or one_leg:
            res = analyze_prosthesis(trial, subj, pros, st, static=stat, legs=leg_set)
            kind = f"prosthesis only (subsystem from {res.source}; no human model)"
            if one_leg:
                kind = f"one leg ({leg_set[0]}): equivalent subsystem only (subsystem from {res.source})"
        else:
            res = analyze_trial(trial, subj, pros, st, static=stat)
            kind = "full system and equivalent subsystem"
        t2 = time.perf_counter()
        folder = write_results_and_reports(res, out_root / p.stem, formats, parallel=True)
        seconds = {"read": t1 - t0, "analysis": t2 - t1, "write": time.perf_counter() - t2}
        md = res.metadata
        entry = {"trial": str(p), "out": str(folder), "analysis": kind, "frames": md["analyzed_frames"]["count"],
                 "t0_s": md["analyzed_frames"]["t0_s"], "t1_s": md["analyzed_frames"]["t1_s"],
                 "model": md["model"], "vertical_axis": md["sagittal_frame"]["vertical_axis"],
                 "forward_axis": md["sagittal_frame"]["forward_axis"], "derivative": md["derivatives"]["method"],
                 "seconds": seconds}
        if not (prosthesis_only or one_leg):
            entry["equivalence_max_abs_Nm"] = dict(res.equivalence_max_abs_Nm)
            entry["load_cell_torque_diff_max_abs_Nm"] = res.load_cell_torque_diff_max_abs_Nm
            entry["peak_torques"] = res.peak_torques()
        done.append(plain(entry))
        if progress is not None:
            progress(done[-1], res, i + 1, len(paths))
    return AnalyzeOutcome(trials=tuple(done), default_sample=default_sample)


#: The trial suffixes ``analyze`` reads (``mocap_id.app.pipeline.read_trial`` without a delimited-text spec; an
#: OpenSim ``.mot``/``.sto`` as the trial is an IK coordinates file).
TRIAL_SUFFIXES = (".c3d", ".trc", ".mot", ".sto")


def check_inputs(trials=None, *, subject=None, prosthesis=None, settings=None, static=None,
                 formats=("csv", "sto", "html", "pdf"), marker_map=None) -> None:
    """Check what a user names on the command line before any analysis module is imported.

    Standard library only, so that a missing file or a mistyped format is answered within a few tenths of a
    second; the readers check the files' contents later, with their own messages.

    Parameters
    ----------
    trials : iterable of str or Path, optional
        Trial files; each must exist and end in ``.c3d`` or ``.trc``.
    subject, settings, static : str or Path, optional
        Subject TOML, settings TOML and static trial; each must exist when given as a path.
    prosthesis : str or Path, optional
        A shipped name (``ampro3``, ``osl-v2``) or a TOML/URDF file that must exist.
    formats : iterable of str
        Output formats; each must be one of ``mocap_id.io.results.FORMATS``.
    marker_map : str, optional
        A shipped map name or a TOML file that must exist.

    Raises
    ------
    MissingFileError
        A named file does not exist.
    InputFileError
        A trial file has a suffix that ``analyze`` cannot read.
    ValidationError
        An unknown output format.
    """
    from mocap_id.errors import InputFileError, MissingFileError

    fmts = [str(f).strip().lower() for f in formats]
    from mocap_id.io.results import FORMATS as OUTPUT_FORMATS  # standard library only (numpy when exporting)
    from mocap_id.model.prosthesis import SHIPPED as SHIPPED_PROSTHESES

    bad = sorted(set(fmts) - set(OUTPUT_FORMATS))
    if bad:
        raise ValidationError(f"unknown output format(s) {', '.join(bad)}; expected some of "
                              f"{', '.join(OUTPUT_FORMATS)}")

    def exists(path, what: str) -> None:
        if path is not None and isinstance(path, (str, Path)) and not Path(path).is_file():
            raise MissingFileError(f"{what} '{path}' does not exist"
                                   + (" (it is a folder)" if Path(path).is_dir() else ""))

    for p in [*(trials or []), *([static] if static is not None else [])]:
        p = Path(p)
        what = "static trial" if static is not None and p == Path(static) else "trial file"
        if p.suffix.lower() not in TRIAL_SUFFIXES:
            if not p.exists():
                raise MissingFileError(f"{what} '{p}' does not exist")
            raise InputFileError(f"{what} '{p}': unknown format '{p.suffix.lower()}' (expected "
                                 f"{' or '.join(TRIAL_SUFFIXES)})")
        exists(p, what)
    exists(subject, "subject file")
    exists(settings, "settings file")
    if (isinstance(prosthesis, (str, Path)) and str(prosthesis).lower() not in SHIPPED_PROSTHESES
            and not Path(prosthesis).exists()):
        raise MissingFileError(f"prosthesis '{prosthesis}' is neither a shipped name "
                               f"({', '.join(SHIPPED_PROSTHESES)}) nor an existing file")
    if isinstance(marker_map, (str, Path)) and str(marker_map).lower().endswith(".toml"):
        exists(marker_map, "marker map")


def write_results_and_reports(result: Any, out_dir: str | Path, formats: Iterable[str], *,
                              parallel: bool = False) -> Path:
    """Write ``result``'s results folder with :mod:`mocap_id.io.results` and render its reports into it with
    :mod:`mocap_id.report`, all in one temporary folder that replaces ``out_dir`` in a single rename (the reports
    before ``summary.json``, which is written last and marks the folder complete). ``parallel``: draw the HTML
    and the PDF in two processes when the machine allows it (:func:`mocap_id.report.render_reports`)."""
    from mocap_id.io.atomic import atomic_folder
    from mocap_id.io.results import check_formats, write_result_files, write_summary

    fmts = check_formats(formats, result)
    out = Path(out_dir)
    with atomic_folder(out) as tmp:
        write_result_files(result, tmp, fmts)
        reports = [f for f in fmts if f in ("html", "pdf")]
        if reports:
            from mocap_id.report import render_reports

            render_reports(result, tmp, reports, parallel=parallel)
        write_summary(result, tmp)
    return out


def rerender_report(folder, formats=("html", "pdf")) -> dict[str, Path]:
    """Re-render ``report.html`` / ``report.pdf`` of a results folder from its tables and summary.json, without
    recomputing anything (``mocap-id report RESULTS_DIR``); for a batch output folder (``batch_summary.json``,
    ``cohort.csv``) the cohort report ``cohort.html`` / ``cohort.pdf``."""
    from mocap_id.io.result_folder import load_results
    from mocap_id.report import render_reports

    bad = sorted(set(formats) - {"html", "pdf"})
    if bad:
        raise ValidationError(f"report formats must be html and/or pdf; got {', '.join(bad)}")
    if (Path(folder) / "batch_summary.json").is_file() and not (Path(folder) / "summary.json").is_file():
        from mocap_id.report.cohort import render_cohort_reports

        return render_cohort_reports(folder, formats)
    return render_reports(load_results(folder), folder, formats=formats)
