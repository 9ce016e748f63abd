"""Many trials at once: a manifest of subjects and trials, analyzed in a local process pool or on a Dask cluster,
resumable, with failures isolated and a cohort table across trials and subjects
(docs/FORMATS.md §Batch output, §Command line).

Output, under ``out``::

    <out>/<subject-id>/<trial-stem>/   one result folder per trial (mocap_id.app.analyze.write_results_and_reports)
    <out>/batch_summary.json           the batch record: one entry per trial (ok / failed / pending), counts,
                                       the cohort summary; rewritten atomically after every finished trial
    <out>/batch_summary.csv            the same entries as a table
    <out>/cohort.csv                   one row per successful trial: peak torques (N·m, N·m/kg), equivalence
                                       max, spatiotemporal means per side, symmetry indices (%)
    <out>/cohort_cycles.csv            the trials' gait-cycle curves (mean and SD over strides, 0-100 %), one
                                       block per trial and side: subject_id, trial, side, percent, ...
    <out>/cohort.html, cohort.pdf      the cohort report (mocap_id.report.cohort): failures with their errors,
                                       peaks, equivalence, spatiotemporal symmetry, gait-cycle curves per subject

Failure isolation. A trial that raises (a bad file, bad data, a bug) is recorded with its error type and message
and the batch goes on. A worker *process* that dies (segfault, ``os._exit``, out-of-memory kill) breaks a
``ProcessPoolExecutor``; the batch then restarts the pool and reruns every trial that was in flight, each one
alone in a fresh single-worker pool, so the trial that kills its process is recorded as ``WorkerProcessDied``
and the innocent neighbours are computed normally. On Dask, a worker that dies is retried by the scheduler and
reported as ``KilledWorker`` after its allowed failures; that is recorded the same way.

Resume. With ``resume=True`` a trial is skipped when its previous entry in ``batch_summary.json`` is ``ok``, its
key is unchanged — trial path, SHA-256 of the trial file, subject definition, prosthesis (name, or file path and
SHA-256), settings, output formats and the software version — and its result folder is complete (every file
listed in the entry is present and ``summary.json`` has the SHA-256 recorded when it was written). Failed and
pending trials are always rerun. The cohort table is always built from the result folders on disk, so a
resumed batch's ``cohort.csv`` and result tables are byte-identical to an uninterrupted batch's.
"""

from __future__ import annotations

import json
import os
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from mocap_id.errors import InputFileError, ValidationError

BATCH_SCHEMA = "mocap_id.batch/1"
SUMMARY_JSON = "batch_summary.json"
SUMMARY_CSV = "batch_summary.csv"
COHORT_CSV = "cohort.csv"
COHORT_CYCLES_CSV = "cohort_cycles.csv"
_CSV_FIELDS = ("subject_id", "trial", "status", "reused", "out", "error_type", "error_message")


@dataclass(frozen=True)
class TrialRecord:
    """What the batch knows about one trial.

    Attributes
    ----------
    subject_id, trial, stem : str
        Subject id, absolute trial path and its stem.
    status : {"ok", "failed", "pending"}
    out : str
        The result folder relative to the batch output, ``<subject-id>/<trial-stem>``.
    reused : bool
        ``True`` when resume found the result complete and did not recompute it.
    key : Mapping or None
        The resume key (see the module docstring).
    summary_sha256 : str or None
        SHA-256 of the result's ``summary.json`` as written.
    files : tuple of str
        Files of the result folder, relative to it.
    error_type, error_message : str or None
        For a failed trial.
    warnings : tuple of str
        Warnings raised while analyzing (each message once).
    seconds : float or None
        Wall time of the analysis in its worker, s.
    """

    subject_id: str
    trial: str
    stem: str
    status: str
    out: str
    reused: bool = False
    key: Mapping[str, Any] | None = None
    summary_sha256: str | None = None
    files: tuple[str, ...] = ()
    error_type: str | None = None
    error_message: str | None = None
    warnings: tuple[str, ...] = ()
    seconds: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready) of the record, as in ``batch_summary.json``."""
        return {"subject_id": self.subject_id, "trial": self.trial, "stem": self.stem, "status": self.status,
                "out": self.out, "reused": self.reused, "key": self.key, "summary_sha256": self.summary_sha256,
                "files": list(self.files), "error_type": self.error_type, "error_message": self.error_message,
                "warnings": list(self.warnings), "seconds": self.seconds}


@dataclass(frozen=True)
class BatchSummary:
    """The outcome of :func:`run_batch` (also written to ``<out>/batch_summary.json``)."""

    manifest: Path
    out: Path
    records: tuple[TrialRecord, ...]
    state: str
    cohort: Mapping[str, Any] = field(default_factory=dict)
    backend: str = "processes"

    @property
    def counts(self) -> dict[str, int]:
        """Number of trials in all, ok, failed, pending, reused and computed."""
        r = self.records
        return {"trials": len(r), "ok": sum(x.status == "ok" for x in r),
                "failed": sum(x.status == "failed" for x in r),
                "pending": sum(x.status == "pending" for x in r),
                "reused": sum(x.reused for x in r),
                "computed": sum(x.status == "ok" and not x.reused for x in r)}

    @property
    def failures(self) -> tuple[TrialRecord, ...]:
        """The records of the failed trials."""
        return tuple(x for x in self.records if x.status == "failed")

    @property
    def summary_path(self) -> Path:
        """``<out>/batch_summary.json``."""
        return self.out / SUMMARY_JSON

    @property
    def cohort_path(self) -> Path:
        """``<out>/cohort.csv``."""
        return self.out / COHORT_CSV

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready): what ``batch_summary.json`` holds."""
        from mocap_id._version import __version__

        return {"schema": BATCH_SCHEMA, "software": {"name": "mocap_id", "version": __version__},
                "manifest": str(self.manifest), "out": str(self.out), "state": self.state,
                "backend": self.backend, "counts": self.counts, "cohort_csv": COHORT_CSV,
                "cohort_cycles_csv": COHORT_CYCLES_CSV,
                "cohort": dict(self.cohort), "trials": [x.to_dict() for x in self.records]}

    def to_text(self) -> str:
        """What ``mocap-id batch`` prints: counts, failures and where the results and reports went."""
        c = self.counts
        lines = [f"batch: {c['trials']} trials, {c['ok']} ok ({c['computed']} computed, {c['reused']} reused), "
                 f"{c['failed']} failed" + (f", {c['pending']} pending" if c["pending"] else "")]
        for x in self.failures:
            lines.append(f"  failed: {x.out}: {x.error_type}: {x.error_message}")
        lines.append(f"results: {self.out}/<subject-id>/<trial-stem>/")
        lines.append(f"cohort table: {self.cohort_path} (gait cycles: {self.out / COHORT_CYCLES_CSV})")
        rep = self.cohort.get("report") or {}
        if rep:
            lines.append("cohort report: " + ", ".join(str(self.out / f) for f in rep.values()))
        if self.cohort.get("report_error"):
            lines.append(f"cohort report not written: {self.cohort['report_error']}")
        lines.append(f"batch summary: {self.summary_path}")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------- the worker side


def run_trial(job: Mapping[str, Any]) -> dict[str, Any]:
    """Analyze one trial and write its result folder; never raises for a problem of the trial.

    Top-level (importable by a ``spawn`` worker or a Dask worker). ``job`` holds ``trial`` (path), ``subject``
    (mapping: a subject file's fields, or ``id`` and ``osim``, a scaled OpenSim model), ``subject_source``,
    ``prosthesis``, ``settings`` (:class:`AnalysisSettings`), ``folder``, ``formats`` and optionally ``grf``,
    ``loads``, ``static`` and ``legs`` (``"r"``/``"l"``: a one-leg trial, its equivalent subsystem only).
    Returns ``{"status": "ok", "summary_sha256", "files", "warnings", "seconds"}`` or
    ``{"status": "failed", "error_type", "error_message", "warnings", "seconds"}``.
    """
    import warnings

    t0 = time.perf_counter()
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            from mocap_id.app.analyze import write_results_and_reports
            from mocap_id.app.pipeline import analyze_file
            from mocap_id.io.manifest import file_sha256, result_files
            from mocap_id.model.subject import subject_from_mapping

            d = job["subject"]
            if "osim" in d:  # a scaled OpenSim model (io.manifest): its body, under the manifest's id
                from mocap_id.io.definitions import load_subject

                subject = replace(load_subject(d["osim"]), id=d["id"])
            else:
                subject = subject_from_mapping(d, source=job["subject_source"])
            result = analyze_file(job["trial"], subject, job["prosthesis"], job["settings"], grf=job.get("grf"),
                                  loads=job.get("loads"), legs=job.get("legs"), static=job.get("static"))
            folder = write_results_and_reports(result, job["folder"], job["formats"])
            out = {"status": "ok", "summary_sha256": file_sha256(folder / "summary.json"),
                   "files": result_files(folder)}
    except Exception as exc:  # the batch records every failure of a trial; it never stops the others
        out = {"status": "failed", "error_type": type(exc).__name__, "error_message": str(exc) or repr(exc)}
    out["warnings"] = list(dict.fromkeys(str(w.message) for w in caught))
    out["seconds"] = time.perf_counter() - t0
    return out


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _worker_init() -> None:
    """One BLAS thread per worker process (unless the user set otherwise): the pool is the parallelism, and
    worker processes each running a multi-threaded BLAS would fight over the same cores. Runs before the
    worker imports numpy (this module imports none at the top)."""
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")


def _died(exc: BaseException, how: str) -> dict[str, Any]:
    return {"status": "failed", "error_type": "WorkerProcessDied",
            "error_message": f"the worker process analyzing this trial died ({how}: {exc})"}


#: ``error_type`` of a trial stopped by the per-trial timeout (``trial_timeout_s``, ``--trial-timeout``).
TIMEOUT_ERROR = "TrialTimeout"


def _timed_out(limit_s: float, elapsed_s: float) -> dict[str, Any]:
    return {"status": "failed", "error_type": TIMEOUT_ERROR, "seconds": elapsed_s,
            "error_message": f"still running after {elapsed_s:.1f} s, over the trial timeout of {limit_s:g} s "
                             "(settings trial_timeout_s, mocap-id batch --trial-timeout): its worker process was "
                             "killed and replaced"}


def _kill_pool(ex) -> None:
    """Kill every worker process of the ``ProcessPoolExecutor`` ``ex`` (one of them hangs) and drop the pool.

    ``concurrent.futures`` cannot cancel a running call, so the hung worker is killed; its neighbours go with it
    (the pool is broken once any worker dies) and the caller reruns their trials in a new pool.
    """
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for proc in procs:
        try:
            proc.kill()
        except (OSError, ValueError, AttributeError):  # already gone
            pass
    ex.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        try:
            proc.join(5)
        except (OSError, ValueError, AssertionError, AttributeError):
            pass


# --------------------------------------------------------------------------------------------- executors

Task = Callable[[Mapping[str, Any]], Mapping[str, Any]]
OnDone = Callable[[int, Mapping[str, Any]], None]


def _run_local(jobs: Sequence[tuple[int, dict]], workers: int, task: Task, on_done: OnDone,
               then: Callable[[Any], None] | None = None, timeout: float | None = None) -> bool:
    """A ``spawn`` process pool; a pool broken by a dying worker is replaced and its in-flight trials rerun
    one at a time, so only the trial that kills its process is recorded as failed.

    ``timeout`` (s): a trial running longer (counted from when it was handed to a worker) is recorded as
    :data:`TIMEOUT_ERROR`; the pool is killed and replaced and the other trials that were in flight rerun first
    in the new pool (they are known innocent). ``then(executor)``, if given, is called once every trial is
    settled, with the pool still up and its workers warm (they have imported what the trials needed), unless the
    last pool was broken or killed. Returns whether it was called."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")  # never fork a parent holding pinocchio/BLAS threads
    queue = deque(jobs)
    while queue:
        suspects: list[tuple[int, dict]] = []
        ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
        inflight: dict = {}
        started: dict = {}
        killed = False

        def fill() -> None:
            while queue and len(inflight) < workers:
                i, job = queue.popleft()
                f = ex.submit(task, job)
                inflight[f] = (i, job)
                started[f] = time.monotonic()

        try:
            while queue or inflight:
                fill()
                left = None if timeout is None else max(0.0, min(started[f] for f in inflight) + timeout
                                                        - time.monotonic())
                done, _ = wait(inflight, timeout=left, return_when=FIRST_COMPLETED)
                settled = []
                for f in sorted(done, key=lambda f: inflight[f][0]):
                    i, job = inflight.pop(f)
                    try:
                        settled.append((i, f.result()))
                    except BrokenProcessPool:
                        suspects.append((i, job))
                    except Exception as exc:  # e.g. the job or its answer could not be pickled
                        settled.append((i, {"status": "failed", "error_type": type(exc).__name__,
                                            "error_message": str(exc)}))
                if not suspects:
                    fill()  # the idle workers get their next trial before the results are recorded (fsync'd)
                for i, res in settled:
                    on_done(i, res)
                if suspects:  # the pool is dead: every trial in flight is a suspect
                    suspects += list(inflight.values())
                    inflight.clear()
                    break
                now = time.monotonic()
                expired = [] if timeout is None else [f for f in inflight
                                                      if not f.done() and now - started[f] >= timeout]
                if expired:  # a hung trial: kill the pool; the others in flight rerun first in a new one
                    for f in sorted(expired, key=lambda f: inflight[f][0]):
                        i, _job = inflight.pop(f)
                        on_done(i, _timed_out(timeout, now - started[f]))
                    queue.extendleft(sorted(inflight.values(), key=lambda s: s[0], reverse=True))
                    inflight.clear()
                    killed = True
                    break
            if not suspects and not killed and not queue and then is not None:
                then(ex)
                ex.shutdown(wait=True)
                return True
        except BaseException:
            ex.shutdown(wait=True, cancel_futures=True)
            raise
        if killed:
            _kill_pool(ex)
            continue
        ex.shutdown(wait=True)
        if suspects:
            _run_alone(sorted(suspects, key=lambda s: s[0]), ctx, task, on_done, timeout)
    return False


def _run_alone(suspects: list[tuple[int, dict]], ctx, task: Task, on_done: OnDone,
               timeout: float | None = None) -> None:
    """Rerun trials one at a time in a single-worker pool, replaced whenever one of them kills it or runs over
    ``timeout`` (s)."""
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures import TimeoutError as FutureTimeout
    from concurrent.futures.process import BrokenProcessPool

    pending = deque(suspects)
    while pending:
        ex = ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_worker_init)
        killed = False
        try:
            while pending:
                i, job = pending.popleft()
                t0 = time.monotonic()
                try:
                    res = ex.submit(task, job).result(timeout=timeout)
                except BrokenProcessPool as exc:
                    on_done(i, _died(exc, "it was the only trial in its process"))
                    break
                except FutureTimeout:
                    on_done(i, _timed_out(timeout, time.monotonic() - t0))
                    killed = True
                    break
                except Exception as exc:
                    res = {"status": "failed", "error_type": type(exc).__name__, "error_message": str(exc)}
                on_done(i, res)
        except BaseException:
            ex.shutdown(wait=True, cancel_futures=True)
            raise
        if killed:
            _kill_pool(ex)
        else:
            ex.shutdown(wait=True)


def _run_dask(address: str, jobs: Sequence[tuple[int, dict]], task: Task, on_done: OnDone) -> None:
    """Submit every trial to the Dask scheduler at ``address`` (the files must be visible to its workers)."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ValidationError("a Dask scheduler was given but dask.distributed is not installed; install the "
                              "optional extra: pip install 'mocap-id[dask]' (or 'dask[distributed]')") from None
    try:
        client = Client(address, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValidationError(f"cannot connect to the Dask scheduler at '{address}': {exc}") from None
    try:
        futs = {client.submit(task, job, pure=False): i for i, job in jobs}
        try:
            for f in as_completed(list(futs), loop=client.loop):
                try:
                    res = f.result()
                except Exception as exc:  # KilledWorker, a lost connection, an unpicklable answer
                    res = {"status": "failed", "error_type": type(exc).__name__, "error_message": str(exc)}
                on_done(futs[f], res)
        except BaseException:
            client.cancel(list(futs))
            raise
    finally:
        client.close()


# --------------------------------------------------------------------------------------------- the batch


def _canon(x: Any) -> str:
    return json.dumps(x, sort_keys=True, default=str)


def _resolve_settings(settings):
    from mocap_id.io.settings import AnalysisSettings, load_settings

    if settings is None or isinstance(settings, AnalysisSettings):
        return settings or AnalysisSettings()
    return load_settings(settings)


def run_batch(manifest: str | Path, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
              resume: bool = False, settings=None, formats: Iterable[str] = ("csv", "sto"),
              progress: Callable[[TrialRecord, int, int], None] | None = None,
              cohort_report: Iterable[str] = ("html", "pdf"), trial_timeout_s: float | None = None,
              _task: Task | None = None) -> BatchSummary:
    """Analyze every trial of a manifest; results in ``<out>/<subject-id>/<trial-stem>/``.

    Parameters
    ----------
    manifest : path
        TOML or CSV manifest (schema: :mod:`mocap_id.io.manifest`).
    out : path
        Output root (created if needed).
    workers : int, optional
        Worker processes of the local pool (default: the number of CPUs, at most the number of trials).
        Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); needs the optional ``dask[distributed]``.
    resume : bool
        Skip trials whose key is unchanged and whose result folder is complete (module docstring).
    settings : AnalysisSettings, path or None
        Analysis settings for every trial (``None``: the defaults).
    formats : iterable of str
        Result formats (``csv``, ``parquet``, ``sto``).
    progress : callable, optional
        ``progress(record, n_finished, n_total)`` after each trial is settled (reused ones first). An exception
        it raises stops the batch, leaving a consistent ``batch_summary.json`` (state ``interrupted``).
    cohort_report : iterable of {"html", "pdf"}
        The cohort report's formats (``<out>/cohort.html``, ``<out>/cohort.pdf``), written once every trial is
        settled; empty for none. A report that cannot be written is a warning and an entry
        ``cohort.report_error`` in the summary, never a lost batch.
    trial_timeout_s : float, optional
        Wall time, s, after which a trial still running in the local pool is stopped (its worker killed and
        replaced) and recorded as failed with ``error_type`` :data:`TIMEOUT_ERROR`; the others finish.
        Default: the settings' ``trial_timeout_s`` (600 s). Not applied on a Dask cluster.

    Returns
    -------
    BatchSummary

    Raises
    ------
    MocapIdError
        Only for a bad manifest, settings, formats or output folder, or an unreachable scheduler — before any
        trial runs. Problems of single trials are recorded, never raised.
    """
    from mocap_id._version import __version__
    from mocap_id.io import manifest as mf
    from mocap_id.io.results import FORMATS

    man = mf.load_manifest(manifest)
    st = _resolve_settings(settings)
    fmts = sorted({f.strip().lower() for f in formats if f.strip()})
    bad = [f for f in fmts if f not in FORMATS]
    if bad or not fmts:
        raise ValidationError(f"batch: output format(s) {', '.join(bad) or '(none)'} not supported; expected some "
                              f"of {', '.join(FORMATS)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValidationError(f"batch: workers must be a positive integer, got {workers!r}")
    timeout = st.trial_timeout_s if trial_timeout_s is None else trial_timeout_s
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0 < timeout < float("inf"):
        raise ValidationError(f"batch: the trial timeout must be a positive number of seconds, got {timeout!r}")
    root = Path(out)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(f"cannot create output folder '{root}': {exc}") from None
    root = root.resolve()
    previous: dict[tuple[str, str], Mapping] = {}
    if resume:
        old = mf.read_json(root / SUMMARY_JSON)
        if isinstance(old, Mapping) and isinstance(old.get("trials"), list):
            previous = {(t.get("subject_id"), t.get("trial")): t for t in old["trials"] if isinstance(t, Mapping)}

    pros_hash: dict[str, str | None] = {}
    records: list[TrialRecord] = []
    jobs: list[tuple[int, dict]] = []
    for s, trial in man.jobs():
        p = s.prosthesis
        if p is not None and p not in pros_hash:
            pros_hash[p] = mf.file_sha256(p) if Path(p).is_file() else None
        try:
            digest = mf.file_sha256(trial)
        except OSError as exc:
            digest = f"unreadable: {exc}"
        extra = s.inputs_of(trial) if hasattr(s, "inputs_of") else {}
        leg = s.legs_of(trial) if hasattr(s, "legs_of") else "both"
        key = {"trial": str(trial), "sha256": digest, "subject": s.definition,
               **({"inputs": {k: {"path": str(v), "sha256": mf.file_sha256(v)} for k, v in extra.items()}}
                  if extra else {}),
               **({"legs": leg} if leg != "both" else {}),  # both legs: the key of earlier versions
               "prosthesis": None if p is None else {"spec": p, "sha256": pros_hash[p]},
               "settings": {k: v for k, v in st.to_dict().items() if k != "trial_timeout_s"},  # changes no result
               "formats": fmts, "software_version": __version__}
        key = json.loads(_canon(key))
        rec = TrialRecord(subject_id=s.id, trial=str(trial), stem=trial.stem, status="pending",
                          out=f"{s.id}/{trial.stem}", key=key)
        prev = previous.get((s.id, str(trial)))
        if prev is not None and _reusable(prev, key, root / rec.out):
            rec = replace(rec, status="ok", reused=True, summary_sha256=prev["summary_sha256"],
                          files=tuple(prev["files"]), warnings=tuple(prev.get("warnings") or ()),
                          seconds=prev.get("seconds"))
        else:
            jobs.append((len(records), {"trial": str(trial), "subject": dict(s.definition),
                                        "subject_source": s.source, "prosthesis": p, "settings": st,
                                        "folder": str(root / rec.out), "formats": fmts,
                                        **{k: str(v) for k, v in extra.items()},
                                        **({"legs": leg} if leg != "both" else {})}))
        records.append(rec)

    backend = f"dask {scheduler}" if scheduler else "processes"
    total = len(records)
    state = {"finished": 0}

    def save(status: str, cohort: Mapping | None = None) -> BatchSummary:
        b = BatchSummary(manifest=man.path, out=root, records=tuple(records), state=status, cohort=cohort or {},
                         backend=backend)
        try:
            # rewritten after every trial: not fsync'd (a power cut costs at most a recomputation on --resume)
            sync = status != "running"
            mf.write_json_atomic(root / SUMMARY_JSON, b.to_dict(), fsync=sync)
            mf.write_csv_atomic(root / SUMMARY_CSV, list(_CSV_FIELDS),
                                [[getattr(r, k) if getattr(r, k) is not None else "" for k in _CSV_FIELDS]
                                 for r in records], fsync=sync)
        except OSError as exc:
            raise InputFileError(f"cannot write the batch summary in '{root}': {exc}") from None
        return b

    def on_done(i: int, res: Mapping[str, Any]) -> None:
        r = records[i]
        if res.get("status") == "ok":
            records[i] = replace(r, status="ok", summary_sha256=res["summary_sha256"], files=tuple(res["files"]),
                                 warnings=tuple(res.get("warnings", ())), seconds=res.get("seconds"))
        else:
            records[i] = replace(r, status="failed", error_type=str(res.get("error_type")),
                                 error_message=str(res.get("error_message")), warnings=tuple(res.get("warnings", ())),
                                 seconds=res.get("seconds"))
        save("running")
        state["finished"] += 1
        if progress is not None:
            progress(records[i], state["finished"], total)

    formats_report = [f for f in cohort_report if f]
    finished: dict[str, Any] = {}

    def finish(executor=None, parts: int = 1) -> None:
        """The cohort tables, then its report: in the pool's warm workers when there is one (``executor``)."""
        cohort = build_cohort(root, [r for r in records if r.status == "ok"])
        if formats_report:
            done = BatchSummary(manifest=man.path, out=root, records=tuple(records), state="finished",
                                cohort=cohort, backend=backend)
            cohort = {**cohort, **write_cohort_report(root, done.to_dict(), formats_report, executor=executor,
                                                      parts=parts)}
        finished["cohort"] = cohort

    save("running")
    try:
        for r in records:
            if r.reused:
                state["finished"] += 1
                if progress is not None:
                    progress(r, state["finished"], total)
        for _, job in jobs:
            mf.remove_stale_partials(Path(job["folder"]).parent, Path(job["folder"]).name)
        if jobs:
            task = _task or run_trial
            if scheduler:
                _run_dask(scheduler, jobs, task, on_done)
            else:
                n = max(1, min(workers or (os.cpu_count() or 1), len(jobs)))
                # The cohort report is drawn here, after the pool: since its table pages stopped building an Axes
                # each, drawing them in the pool's workers (each re-reading the cohort) cost more than it saved
                # (measured, benchmarks/batch.py: the cohort tail 6.3 s here vs 9.7 s pooled for 160 trials,
                # 7.4 s vs 8.5 s for 40). render_cohort_reports(executor=...) still can.
                _run_local(jobs, n, task, on_done, timeout=float(timeout))
        if "cohort" not in finished:
            finish()
    except BaseException:
        save("interrupted")
        raise
    return save("finished", finished["cohort"])


def write_cohort_report(root: Path, batch: Mapping[str, Any], formats: Iterable[str], *, executor: Any = None,
                        parts: int = 1) -> dict[str, Any]:
    """Render the cohort report (``executor``, ``parts``: see :func:`~mocap_id.report.cohort.render_cohort_reports`);
    returns ``{"report": {format: file name}}``, or ``{"report_error": ...}`` (and a warning) when rendering
    fails — the trials' results and the cohort tables are already on disk then."""
    import warnings

    from mocap_id.report.cohort import render_cohort_reports

    try:
        paths = render_cohort_reports(root, formats, batch=batch, executor=executor, parts=parts)
    except Exception as exc:  # a report bug or a full disk must not lose a finished batch
        msg = f"{type(exc).__name__}: {exc}"
        warnings.warn(f"the cohort report of '{root}' was not written: {msg}", stacklevel=3)
        return {"report_error": msg}
    return {"report": {k: p.name for k, p in paths.items()}}


def _reusable(prev: Mapping, key: Mapping, folder: Path) -> bool:
    from mocap_id.io.manifest import file_sha256

    if prev.get("status") != "ok" or _canon(prev.get("key")) != _canon(key):
        return False
    files = prev.get("files")
    summary = folder / "summary.json"
    if not isinstance(files, list) or "summary.json" not in files or not summary.is_file():
        return False
    if not all((folder / f).is_file() for f in files):
        return False
    return file_sha256(summary) == prev.get("summary_sha256")


# --------------------------------------------------------------------------------------------- the cohort


def cohort_table(root: str | Path, records: Sequence[TrialRecord]):
    """One row per successful trial, read back from its result folder (so that a resumed batch gives the same
    bytes): peak torques, equivalence, spatiotemporal means per side and symmetry indices.

    Columns: ``subject_id``, ``trial``, ``body_mass_kg``, ``equivalence_max_abs_Nm`` (max over the subsystem
    joints) and ``equivalence_<joint>_max_abs_Nm``; ``<joint>_{max,min}_Nm`` and ``..._Nm_per_kg`` (full
    system) and ``<joint>_{max,min}_from_estimated`` (the peak lies on a frame whose foot load was estimated off
    the plates); ``<parameter>_<side>_mean`` from ``spatiotemporal_summary``; ``<parameter>_si_pct`` from
    ``symmetry`` (intact vs prosthetic side). A column absent for a trial is empty.
    """
    import math

    import pandas as pd

    from mocap_id.io.manifest import read_json, read_result_table

    rows = []
    for r in records:
        folder = Path(root) / r.out
        s = read_json(folder / "summary.json") or {}
        row: dict[str, Any] = {"subject_id": r.subject_id, "trial": r.stem,
                               "body_mass_kg": (s.get("subject") or {}).get("mass_kg")}
        eq = s.get("equivalence_max_abs_Nm") or {}
        vals = [v for v in eq.values() if isinstance(v, (int, float))]
        row["equivalence_max_abs_Nm"] = max(vals) if vals else math.nan
        for j, v in eq.items():
            row[f"equivalence_{j}_max_abs_Nm"] = v
        for j, pk in (s.get("peak_torques") or {}).items():
            for k in ("max_Nm", "min_Nm", "max_Nm_per_kg", "min_Nm_per_kg"):
                row[f"{j}_{k}"] = (pk or {}).get(k)  # a joint with no valid frame has no peak (null)
            for k in ("max", "min"):  # the peak's frame had its foot load estimated off the plates
                row[f"{j}_{k}_from_estimated"] = bool((pk or {}).get(f"{k}_from_estimated", False))
        sp = read_result_table(folder, "spatiotemporal_summary")
        if sp is not None and {"parameter", "side", "mean"} <= set(sp.columns):
            for _, x in sp.iterrows():
                row[f"{x['parameter']}_{x['side']}_mean"] = x["mean"]
        sy = read_result_table(folder, "symmetry")
        if sy is not None and {"parameter", "si_pct"} <= set(sy.columns):
            for _, x in sy.iterrows():
                row[f"{x['parameter']}_si_pct"] = x["si_pct"]
        rows.append(row)
    if not rows:
        return pd.DataFrame(columns=["subject_id", "trial"])
    return pd.DataFrame(rows)


def cohort_cycles(root: str | Path, records: Sequence[TrialRecord]):
    """The per-trial gait-cycle tables (``cycles_<side>``: joint angle, torque and power, mean and SD over
    strides at 0-100 % of the cycle) stacked, with ``subject_id``, ``trial`` and ``side`` columns first."""
    import pandas as pd

    from mocap_id.io.manifest import read_result_table

    blocks = []
    for r in records:
        for side in ("l", "r"):
            t = read_result_table(Path(root) / r.out, f"cycles_{side}")
            if t is None:
                continue
            t.insert(0, "side", side)
            t.insert(0, "trial", r.stem)
            t.insert(0, "subject_id", r.subject_id)
            blocks.append(t)
    if not blocks:
        return pd.DataFrame(columns=["subject_id", "trial", "side", "percent"])
    return pd.concat(blocks, ignore_index=True, sort=False)


def build_cohort(root: str | Path, records: Sequence[TrialRecord]) -> dict[str, Any]:
    """Write ``<root>/cohort.csv`` and ``<root>/cohort_cycles.csv``; return the short cohort summary kept in
    ``batch_summary.json``."""
    import math

    from mocap_id.io.manifest import write_table_atomic

    df = cohort_table(root, records)
    write_table_atomic(Path(root) / COHORT_CSV, df)
    write_table_atomic(Path(root) / COHORT_CYCLES_CSV, cohort_cycles(root, records))

    def num(x) -> float | None:
        x = float(x)
        return x if math.isfinite(x) else None

    summary: dict[str, Any] = {"n_trials": int(len(df)), "n_subjects": int(df["subject_id"].nunique())}
    if len(df):
        summary["equivalence_max_abs_Nm"] = num(df["equivalence_max_abs_Nm"].max())
        cols = [c for c in df.columns if c.endswith(("_Nm_per_kg", "_si_pct"))]
        means, excluded = {}, {}
        for c in cols:
            x = df[c].astype(float)
            flag = c.replace("_Nm_per_kg", "_from_estimated")
            if c.endswith("_Nm_per_kg") and flag in df:  # peaks on estimated frames are not measurements
                est = df[flag].astype(bool).to_numpy()
                excluded[c] = int(est.sum())
                x = x[~est]
            means[c] = num(x.mean())
        summary["mean_over_trials"] = means
        summary["mean_over_trials_estimated_excluded"] = excluded
        summary["trials_per_subject"] = {str(k): int(v) for k, v in df.groupby("subject_id", sort=False).size().items()}
    return summary
