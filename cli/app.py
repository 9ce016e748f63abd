"""``mocap-id``: the typer application.

Each command parses its arguments, calls exactly one library function, prints, and returns an exit code
(docs/FORMATS.md §Command line): 0 success; 1 a problem with the user's data or files (any
:class:`mocap_id.MocapIdError`, printed as one line on stderr, never a traceback); 2 a usage error
(typer/click's own). Heavy modules (pinocchio, numpy, pandas) are imported inside the commands so that
``mocap-id --help`` answers fast.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from mocap_id.cli._output import Output, QuietOpt, VerboseOpt, show_warning

app = typer.Typer(
    name="mocap-id",
    help="Joint torques from human-prosthesis motion capture: full-system and equivalent-subsystem "
    "inverse dynamics (Gehlhar, Reher & Ames). Sagittal plane only; SI units.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
model_app = typer.Typer(help="Build, inspect, check and export the scaled human-prosthesis model.",
                        no_args_is_help=True)
app.add_typer(model_app, name="model")
gait_app = typer.Typer(help="Design walking gaits for the simulation (Bézier outputs and hip velocity).",
                       no_args_is_help=True)
app.add_typer(gait_app, name="gait")


def _version_callback(value: bool) -> None:
    if value:
        from mocap_id._version import __version__

        typer.echo(f"mocap-id {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """mocap-id: inverse dynamics both ways for human-prosthesis gait."""


SubjectOpt = typer.Option(None, "--subject", help="Subject TOML (height m, mass kg incl. prosthesis, sex, side). "
                          "Default: the paper's subject (female, 65.8 kg, 1.73 m, right transfemoral).")
ProsthesisOpt = typer.Option(None, "--prosthesis", help="Prosthesis TOML or URDF file, or a shipped name "
                             "('ampro3', 'osl-v2'). Default: ampro3 (AMPRO3-informed estimates).")


def _emit_json(obj: dict) -> None:
    sys.stdout.write(json.dumps(obj, indent=2, allow_nan=True) + "\n")


@app.command("analyze")
def analyze_cmd(
    trials: Optional[list[Path]] = typer.Argument(None, help="Trial files (.c3d, .trc, or OpenSim IK coordinates "
                                                  ".mot/.sto). None: the embedded sample "
                                                  "amputee_sim.c3d (simulated human-prosthesis walking) with its "
                                                  "subject file."),
    subject: Optional[Path] = SubjectOpt,
    prosthesis: Optional[str] = ProsthesisOpt,
    markers: Optional[str] = typer.Option(None, "--markers", help="Marker map: a shipped name (plugin_gait, "
                                          "plugin_gait_prosthesis, cast_landmarks, opensim_walk, opensim_run, leg2d, "
                                          "leg2d_hkat) or a TOML file. Default: the shipped map whose labels the "
                                          "trial has (results say which and why)."),
    settings: Optional[Path] = typer.Option(None, "--settings", help="Analysis settings TOML (derivative method, "
                                            "window/cut-off, thresholds, axis overrides)."),
    derivative: Optional[str] = typer.Option(None, "--derivative", help="window (paper: 0.05 s window-averaged "
                                             "accelerations, default) | butterworth (6 Hz) | savgol."),
    static: Optional[Path] = typer.Option(None, "--static", help="Static trial: segment lengths, and the joint "
                                         "centres of a marker map's cluster landmarks."),
    grf: Optional[Path] = typer.Option(None, "--grf", help="OpenSim ground reactions (.mot/.sto) for a .trc or IK "
                                       "trial (same clock as the trial)."),
    loads: Optional[Path] = typer.Option(None, "--loads", help="OpenSim ExternalLoads .xml for --grf: which force "
                                         "set acts on which foot (calcn_r/l). Without it each set goes to the foot "
                                         "under its COP."),
    time_range: Optional[str] = typer.Option(None, "--time-range", help="T0,T1 in s: analyze only these frames "
                                             "(like the time_range of OpenSim's ID setup)."),
    allow_truncated: bool = typer.Option(False, "--allow-truncated", help="Read the frames a truncated C3D file "
                                         "holds (with a warning) instead of refusing it."),
    prosthesis_only: bool = typer.Option(False, "--prosthesis-only", help="Subsystem only: socket kinematics + "
                                         "prosthesis GRF or load cell, no human model."),
    legs: Optional[str] = typer.Option(None, "--legs", help="r | l | both (default: the settings' legs, both): "
                                       "the legs the trial has markers for. One leg is analyzed as the subsystem "
                                       "below its (virtual) socket, e.g. the whole leg with segment = \"hip\"."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output root (default ./reports); results go to "
                                       "<out>/<trial-stem>/."),
    fmt: str = typer.Option("csv,sto,html,pdf", "--format", help="Comma-separated: csv, parquet, sto, html "
                            "(self-contained report), pdf, c3d (a copy of the input C3D with the angles, moments "
                            "and powers added as Nexus-style points; C3D trials only)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    quiet: bool = QuietOpt,
    verbose: bool = VerboseOpt,
) -> None:
    """Joint torques of a trial, full system and equivalent subsystem, written to ./reports/<trial-stem>/."""
    from mocap_id.app.analyze import analyze
    from mocap_id.cli._details import analysis_lines

    with Output.open(quiet, verbose, as_json=as_json) as o, o.progress(len(trials) if trials else 1) as advance:
        def progress(entry, result, done, total):
            o.details(analysis_lines(entry, result.metadata))
            advance()

        outcome = analyze(trials, subject=subject, prosthesis=prosthesis, settings=settings, static=static,
                          prosthesis_only=prosthesis_only, out=out,
                          formats=[f for f in fmt.split(",") if f.strip()], marker_map=markers,
                          derivative=derivative, progress=progress, grf=grf, loads=loads,
                          time_range=time_range, allow_truncated=allow_truncated, legs=legs)
    if as_json:
        _emit_json(outcome.to_dict())
    else:
        o.result(outcome.to_text())


@app.command("report")
def report_cmd(
    results_dir: Path = typer.Argument(..., help="A results folder written by 'mocap-id analyze' (with its csv "
                                       "tables and summary.json), or a 'mocap-id batch' output folder (its "
                                       "cohort report)."),
    fmt: str = typer.Option("html,pdf", "--format", help="html and/or pdf."),
    quiet: bool = QuietOpt,
    verbose: bool = VerboseOpt,
) -> None:
    """Re-render report.html / report.pdf of a results folder (cohort.html / cohort.pdf of a batch output folder)
    without recomputing."""
    import time

    from mocap_id.app.analyze import rerender_report

    formats = [f.strip() for f in fmt.split(",") if f.strip()]
    t0 = time.perf_counter()
    with Output.open(quiet, verbose) as o:
        paths = rerender_report(results_dir, formats=formats)
    o.detail(f"report: {results_dir}: re-rendered {', '.join(paths) or 'nothing'} from its tables and summary.json "
             f"(nothing recomputed) in {time.perf_counter() - t0:.2f} s")
    o.result("\n".join(f"wrote {path}" for path in paths.values()))


@app.command("sample")
def sample_cmd(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    regenerate: bool = typer.Option(False, "--regenerate", help="Re-create the generated samples "
                                    "(amputee_sim.c3d and its subject file: 4 simulated steps of the shipped "
                                    "optimized gait, a few seconds) in the sample folder, then list."),
    out: Optional[Path] = typer.Option(None, "--out", help="With --regenerate: write into this existing folder "
                                       "instead of the installed sample folder."),
) -> None:
    """List the embedded sample trials and files (installed with the package)."""
    from mocap_id.app.samples import list_samples, regenerate_samples

    if out is not None and not regenerate:
        raise typer.BadParameter("--out needs --regenerate", param_hint="--out")
    if regenerate:
        written = regenerate_samples(out)
        for p in written.values():
            typer.echo(f"wrote {p}", err=True)
    s = list_samples()
    if as_json:
        _emit_json(s.to_dict())
    else:
        typer.echo(s.to_text())


@model_app.command("show")
def model_show(
    subject: Optional[Path] = SubjectOpt,
    prosthesis: Optional[str] = ProsthesisOpt,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout instead of a table."),
) -> None:
    """Print the scaled model: each segment's mass (kg), length (m), COM (m), inertia (kg·m²) and source."""
    from mocap_id.app.models import describe_model

    desc = describe_model(subject=subject, prosthesis=prosthesis)
    if as_json:
        _emit_json(desc.to_dict())
    else:
        typer.echo(desc.to_text())


@model_app.command("check")
def model_check(
    subject: Optional[Path] = SubjectOpt,
    prosthesis: Optional[str] = ProsthesisOpt,
    states: int = typer.Option(200, "--states", min=1, help="Number of random states to test."),
    seed: int = typer.Option(0, "--seed", help="Random seed for the states."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    """Numerical checks of the paper's identities on random states (docs/FORMATS.md §Tolerances)."""
    from mocap_id.app.models import check_model

    report = check_model(subject=subject, prosthesis=prosthesis, n_states=states, seed=seed)
    if as_json:
        _emit_json(report.to_dict())
    else:
        typer.echo(report.to_text())
    if not report.passed:
        raise typer.Exit(1)


@model_app.command("export-urdf")
def model_export_urdf(
    file: Path = typer.Argument(..., help="URDF file to write."),
    subject: Optional[Path] = SubjectOpt,
    prosthesis: Optional[str] = ProsthesisOpt,
    which: str = typer.Option("full", "--which", help="'full' (human + prosthesis) or 'subsystem'."),
) -> None:
    """Write the scaled model as URDF (planar joints as prismatic x, prismatic y, revolute z)."""
    from mocap_id.app.models import export_urdf

    path = export_urdf(file, subject=subject, prosthesis=prosthesis, which=which)
    typer.echo(f"wrote {path}", err=True)


@app.command("simulate")
def simulate_cmd(
    steps: int = typer.Option(100, "--steps", min=2, help="Steps (domains) of each run; the paper runs 100."),
    gait: Optional[Path] = typer.Option(None, "--gait", help="Gait TOML (from 'mocap-id gait optimize'). Default: "
                                        "the shipped optimized gait for the default subject."),
    subject: Optional[Path] = SubjectOpt,
    prosthesis: Optional[str] = ProsthesisOpt,
    out: Optional[Path] = typer.Option(None, "--out", help="Results folder (default ./reports/simulate)."),
    fmt: str = typer.Option("csv,html,pdf", "--format", help="Any of csv, html, pdf (summary.json always)."),
    poincare: bool = typer.Option(True, "--poincare/--no-poincare", help="Find the periodic orbit and its "
                                  "eigenvalues (about 30 two-step simulations)."),
    model2: bool = typer.Option(True, "--model2/--no-model2", help="Run Model 2 (human 24.9 kg heavier) and the "
                                "nominal-model contrast."),
    sensor_rates: str = typer.Option("1000", "--sensor-rates", help="Realistic-mode sensor rates, Hz, "
                                     "comma-separated ('' to skip): the sampled prosthesis law on the compliant "
                                     "socket, both ends of the stiffness range, two steps per rate."),
    sensor_sweep: bool = typer.Option(False, "--sensor-sweep", help="The full sweep 250,500,1000,2000 Hz "
                                      "(replaces --sensor-rates; about 4x the time of the plain 1 kHz)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    quiet: bool = QuietOpt,
    verbose: bool = VerboseOpt,
) -> None:
    """Simulate walking under the full-system and the separable subsystem controllers (paper Sec. V): runs 1-5,
    the theorem check at every controller evaluation, contact validity, the periodic orbit; writes
    summary.json, time series, and a report with the paper's Figs. 4-6."""
    import time

    from mocap_id.app.walking import simulate_study

    formats = [f.strip().lower() for f in fmt.split(",") if f.strip()]
    bad = [f for f in formats if f not in ("csv", "html", "pdf")]
    if bad:
        raise typer.BadParameter(f"unknown format(s) {', '.join(bad)}; choose from csv, html, pdf",
                                 param_hint="--format")
    try:
        rates = [float(x) for x in ("250,500,1000,2000" if sensor_sweep else sensor_rates).split(",") if x.strip()]
    except ValueError:
        raise typer.BadParameter(f"expected comma-separated rates in Hz, got {sensor_rates!r}",
                                 param_hint="--sensor-rates") from None
    t0 = time.perf_counter()
    with Output.open(quiet, verbose, as_json=as_json) as o:
        def stage(name: str) -> None:
            o.detail(f"simulate: {name} (t = {time.perf_counter() - t0:.0f} s)")

        res = simulate_study(gait, subject, prosthesis, steps=steps, out=out, formats=formats, poincare=poincare,
                             model2=model2, contrast=model2, sensor_rates=rates, progress=stage)
    if as_json:
        _emit_json(res.to_dict())
    else:
        o.result(res.to_text())


@gait_app.command("fit")
def gait_fit_cmd(
    trial: Optional[Path] = typer.Argument(None, help="Walking trial (.c3d) with at least one complete stride of the "
                                           "prosthesis (or virtual-socket) side. Default: the embedded Gait.c3d."),
    trial_subject: Optional[Path] = typer.Option(None, "--trial-subject", help="Subject TOML of the trial (default "
                                                 "for the embedded trial: its gait_subject.toml)."),
    subject: Optional[Path] = SubjectOpt,
    prosthesis: Optional[str] = ProsthesisOpt,
    out: Path = typer.Option(Path("gait_fitted.toml"), "--out", help="Gait file to write (.toml)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    quiet: bool = QuietOpt,
    verbose: bool = VerboseOpt,
) -> None:
    """Fit the Bézier outputs and hip velocities to one stride of a real trial, and say how far that gait is
    from physically valid on the flat-foot model (the optimizer's starting point)."""
    from mocap_id.app.walking import fit_gait_file

    with Output.open(quiet, verbose, as_json=as_json) as o:
        res = fit_gait_file(trial, trial_subject, subject, prosthesis, out=out)
    if as_json:
        _emit_json(res.to_dict())
    else:
        o.result(res.to_text())


@gait_app.command("optimize")
def gait_optimize_cmd(
    speed: Optional[float] = typer.Option(None, "--speed", min=0.0, help="Target mean walking speed, m/s."),
    step_length: Optional[float] = typer.Option(None, "--step-length", min=0.0, help="Target mean step length, m."),
    subject: Optional[Path] = SubjectOpt,
    prosthesis: Optional[str] = ProsthesisOpt,
    start: Optional[Path] = typer.Option(None, "--start", help="Gait TOML to start from (default: the gait fitted to "
                                         "the embedded Gait.c3d stride)."),
    out: Path = typer.Option(Path("gait.toml"), "--out", help="Gait file to write (.toml)."),
    cost: str = typer.Option("torque", "--cost", help="torque (mean squared normalized torque) or cot (mechanical "
                             "cost of transport)."),
    reference_weight: float = typer.Option(0.1, "--reference-weight", min=0.0, help="Weight of the distance to "
                                           "the start gait's outputs (human-likeness)."),
    max_iter: int = typer.Option(300, "--max-iter", min=1, help="SLSQP iterations per phase."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    quiet: bool = QuietOpt,
    verbose: bool = VerboseOpt,
) -> None:
    """Optimize a physically valid gait (centre of pressure in the sole, friction, torque, range and velocity
    limits, hybrid invariance) and write it with its constraint report. Exit 1 when the request is infeasible
    (the file is still written, naming the binding constraints)."""
    from mocap_id.app.walking import optimize_gait_file

    if cost not in ("torque", "cot"):
        raise typer.BadParameter("choose torque or cot", param_hint="--cost")
    with Output.open(quiet, verbose, as_json=as_json) as o:
        def prog(phase: str, it: int, value: float) -> None:
            if it % 10 == 0:
                o.detail(f"gait optimize: {phase} iteration {it}: {value:.4g}")

        res = optimize_gait_file(subject, prosthesis, speed=speed, step_length=step_length, start=start, out=out,
                                 cost=cost, reference_weight=reference_weight, max_iter=max_iter, progress=prog)
    if as_json:
        _emit_json(res.to_dict())
    else:
        o.result(res.to_text())
    if not res.feasible:
        from mocap_id.errors import ValidationError

        raise ValidationError(f"infeasible gait request: the report in {res.out} ([design]) lists every "
                              "constraint group and its violation")


@app.command("batch")
def batch_cmd(
    manifest: Path = typer.Argument(..., help="Manifest, TOML (\\[\\[subjects]]: id, height_m, mass_kg, sex, side, "
                                    "prosthesis, trials = paths or globs relative to it) or CSV (one row per "
                                    "subject or per trial)."),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="Local worker processes (default: the "
                                          "number of CPUs, at most the number of trials)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:8786) "
                                            "instead of local processes; needs dask\\[distributed]."),
    resume: bool = typer.Option(False, "--resume", help="Skip trials whose file (SHA-256), subject, settings and "
                                "formats are unchanged and whose result folder is complete."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output root (default ./reports); results go to "
                                       "<out>/<subject-id>/<trial-stem>/, the batch record to "
                                       "<out>/batch_summary.json and the cohort table to <out>/cohort.csv."),
    settings: Optional[Path] = typer.Option(None, "--settings", help="Analysis settings TOML for every trial."),
    fmt: str = typer.Option("csv,sto", "--format", help="Comma-separated: csv, parquet, sto, html, pdf."),
    cohort: str = typer.Option("html,pdf", "--cohort-report", help="Cohort report formats: html and/or pdf, or "
                               "'' for none (the PDF is text-heavy: ~4 s for 40 trials)."),
    trial_timeout: Optional[float] = typer.Option(None, "--trial-timeout", metavar="SECONDS", help="Stop a trial "
                                                  "still running after this wall time (its worker is killed and "
                                                  "replaced) and record it as failed (TrialTimeout). Default: the "
                                                  "settings' trial_timeout_s, 600 s."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (the batch summary) on stdout."),
    quiet: bool = QuietOpt,
    verbose: bool = VerboseOpt,
) -> None:
    """Analyze every trial of a manifest in parallel; failed trials are recorded, never fatal.

    Exit code 0 when the batch ran, even if some trials failed (they are counted in the output and listed in
    batch_summary.json); 1 when the manifest, settings or output folder is unusable (nothing runs then).
    """
    import time

    from mocap_id.app.batch import run_batch
    from mocap_id.cli._details import batch_record_line

    t0 = time.perf_counter()
    with Output.open(quiet, verbose, as_json=as_json) as o, o.progress(None) as advance:
        def progress(record, done, total):
            o.detail(batch_record_line(record, done, total))
            if not record.reused:  # a reused trial's warnings were printed when it was computed
                for w in record.warnings:
                    o.warning(f"{record.out}: {w}")
            advance(total=total)

        cohort_formats = [c.strip().lower() for c in cohort.split(",") if c.strip()]
        if any(c not in ("html", "pdf") for c in cohort_formats):
            raise typer.BadParameter(f"choose html and/or pdf, got {cohort!r}", param_hint="--cohort-report")
        summary = run_batch(manifest, out if out is not None else Path("reports"), workers=workers,
                            scheduler=scheduler, resume=resume, settings=settings,
                            formats=[f for f in fmt.split(",") if f.strip()], progress=progress,
                            cohort_report=cohort_formats, trial_timeout_s=trial_timeout)
    o.detail(f"batch: {summary.counts['trials']} trials on {summary.backend} in {time.perf_counter() - t0:.2f} s; "
             f"record {summary.summary_path}")
    if as_json:
        _emit_json(summary.to_dict())
    else:
        o.result(summary.to_text())


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point: run the app, mapping library errors to exit code 1.

    Click's standalone mode handles usage errors itself (message + exit code 2) and ``--help``.
    """
    import warnings

    from mocap_id.errors import MocapIdError

    warnings.showwarning = show_warning  # one line per warning, no source (commands with -q/-v refine this)
    # A terminal or CI log with an ASCII locale must not turn "N·m" or "θ" into a crash: replace what the stream
    # cannot encode.
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure") and (stream.encoding or "").lower().replace("-", "") != "utf8":
            stream.reconfigure(errors="replace")
    try:
        app(args=argv, standalone_mode=True, prog_name="mocap-id")
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except MocapIdError as exc:
        typer.echo(f"mocap-id: error: {exc}", err=True)
        return 1
    except KeyboardInterrupt:
        typer.echo("mocap-id: interrupted", err=True)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
