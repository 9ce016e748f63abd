"""The file side of :mod:`mocap_id.app.batch`: reading a batch manifest (TOML or CSV) and writing/reading the batch
record (``batch_summary.json`` / ``.csv``, ``cohort.csv``) and result folders.

Manifest, TOML (paths and globs relative to the manifest's folder)::

    [[subjects]]
    id = "S01"                  # the output folder name: <out>/S01/<trial-stem>/
    height_m = 1.73
    mass_kg = 65.8              # total, with the prosthesis for an amputee
    sex = "female"              # female | male | average
    side = "right"              # amputated side: right | left | none (able-bodied)
    residual_fraction = 0.5     # optional (amputee)
    prosthesis = "ampro3"       # optional: shipped name (ampro3, osl-v2) or a .toml/.urdf file
    trials = ["S01/walk*.c3d", "extra/S01_fast.c3d"]
    [subjects.virtual_socket]   # optional, able-bodied subjects (docs/THEORY.md §Model)
    side = "right"
    segment = "thigh"
    fraction = 0.5

    [[subjects]]                # OpenSim files: a trial is a table with its ground reactions
    id = "W01"
    height_m = 1.83
    mass_kg = 85.1
    sex = "male"
    side = "none"
    loads = "W01/grf.xml"       # optional ExternalLoads for every trial of the subject (a trial's own wins)
    trials = [{ file = "W01/walk.trc", grf = "W01/walk_grf.mot" },
              { file = "W01/ik_walk2.mot", grf = "W01/walk2_grf.mot", loads = "W01/grf2.xml" }]
    [subjects.virtual_socket]
    side = "right"
    segment = "thigh"
    fraction = 0.5

    [[subjects]]                # a subject from a scaled OpenSim model: its body from the model
    id = "W02"
    osim = "W02/subject_scaled.osim"
    trials = [{ file = "W02/walk.trc", grf = "W02/walk_grf.mot" },
              { file = "W02/leg2d.trc", legs = "r" }]   # one leg: its equivalent subsystem

Any other field of a subject file (``[segment_lengths]``, ``[tables]``) is accepted too; every subject is
validated by :func:`mocap_id.model.subject.subject_from_mapping`, or read from its ``osim`` model by
:func:`mocap_id.io.definitions.load_subject` (then only ``id``, ``trials``, ``grf``, ``loads`` and ``legs`` may
sit beside it: the body, side and socket are the model's). ``static`` (a subject's, for all its trials, or a
trial table's own; a CSV column for the row's trials) is the static trial of a marker trial, as ``--static``.
``legs`` (``both``, ``r``, ``l``; a subject's, or a
trial table's own) names the legs a marker trial has; default ``both``.

Manifest, CSV (header row, one row per subject or per trial; rows sharing a ``subject_id`` are merged, their
subject columns must agree or be left empty)::

    subject_id,height_m,mass_kg,sex,side,residual_fraction,prosthesis,virtual_socket_side,
    virtual_socket_segment,virtual_socket_fraction,trials,grf,loads,osim,legs,static

``trials`` holds one path or glob, or several separated by ``;``; ``grf`` (an OpenSim ground-reaction
``.mot``/``.sto``) and ``loads`` (its ExternalLoads ``.xml``) belong to the row's trial, so a row with ``grf``
names exactly one trial file (no glob); ``legs`` belongs to the row's trials too; ``osim`` replaces the subject
columns (leave them empty; with an ``osim`` column only ``subject_id`` and ``trials`` are required). In TOML a subject's ``grf`` likewise needs exactly one trial, and a
subject's ``loads`` applies to each of its trials that has a ``grf``. Columns other than ``subject_id``,
``height_m``, ``mass_kg``, ``sex``, ``side`` and ``trials`` are optional. (``id`` is accepted for
``subject_id`` and ``trial`` for ``trials``.)

Every problem raises a :class:`mocap_id.errors.MocapIdError` naming the manifest, the entry (TOML) or line
(CSV) with its subject id, and the field; a glob that matches no file, or a listed file that does not exist, is
an error naming the pattern.
"""

from __future__ import annotations

import csv
import glob
import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from mocap_id.errors import InputFileError, MissingFieldError, MissingFileError, MocapIdError, ValidationError
from mocap_id.io.toml import read_toml

CSV_COLUMNS = ("subject_id", "height_m", "mass_kg", "sex", "side", "residual_fraction", "prosthesis",
               "virtual_socket_side", "virtual_socket_segment", "virtual_socket_fraction", "trials", "grf", "loads",
               "osim", "legs", "static")
_CSV_ALIASES = {"id": "subject_id", "trial": "trials"}
_CSV_REQUIRED = ("subject_id", "height_m", "mass_kg", "sex", "side", "trials")
_CSV_NUMBERS = ("height_m", "mass_kg", "residual_fraction", "virtual_socket_fraction")
_LEGS = ("both", "r", "l")
#: Fields a subject read from an OpenSim model (``osim``) may have beside it: everything else is the model's.
_OSIM_FIELDS = {"id", "osim"}
_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass(frozen=True)
class ManifestSubject:
    """One subject of a manifest.

    Attributes
    ----------
    id : str
        Subject id, also the output folder name.
    definition : Mapping[str, Any]
        The subject mapping (the fields of a subject TOML file), already validated.
    source : str
        Where it came from, for error messages ("manifest 'm.toml' subject 'S01' (entry 1)").
    prosthesis : str or None
        A shipped prosthesis name or an absolute file path; ``None`` for the default.
    trials : tuple of Path
        Absolute trial paths, in manifest order (globs expanded and sorted), without duplicates.
    inputs : Mapping[Path, Mapping[str, Path]]
        Trial -> its other input files: ``grf`` (OpenSim ground reactions), ``loads`` (ExternalLoads XML) and
        ``static`` (the static trial of a marker trial), absolute; trials without any are absent.
    legs : Mapping[Path, str]
        Trial -> ``"r"`` or ``"l"`` for a one-leg trial; trials with both legs are absent.
    """

    id: str
    definition: Mapping[str, Any]
    source: str
    prosthesis: str | None
    trials: tuple[Path, ...]
    inputs: Mapping[Path, Mapping[str, Path]] = None  # type: ignore[assignment]
    legs: Mapping[Path, str] = None  # type: ignore[assignment]

    def inputs_of(self, trial: Path) -> dict[str, Path]:
        """The ``grf`` / ``loads`` files of one trial (empty when it has none)."""
        return dict((self.inputs or {}).get(trial, {}))

    def legs_of(self, trial: Path) -> str:
        """The legs of one trial: ``"both"``, ``"r"`` or ``"l"``."""
        return (self.legs or {}).get(trial, "both")


@dataclass(frozen=True)
class Manifest:
    """A validated batch manifest."""

    path: Path
    subjects: tuple[ManifestSubject, ...]

    def jobs(self) -> list[tuple[ManifestSubject, Path]]:
        """(subject, trial) pairs in manifest order."""
        return [(s, t) for s in self.subjects for t in s.trials]


def load_manifest(path: str | Path) -> Manifest:
    """Read and validate a batch manifest (``.toml`` or ``.csv``; schema in the module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"manifest '{p}' does not exist")
    suf = p.suffix.lower()
    if suf == ".toml":
        entries = _entries_from_toml(p)
    elif suf == ".csv":
        entries = _entries_from_csv(p)
    else:
        raise InputFileError(f"manifest '{p}': expected a .toml or .csv file, got '{suf or p.name}'")
    if not entries:
        raise MissingFieldError(f"manifest '{p}': no subjects (expected [[subjects]] tables or CSV rows)")
    subjects = []
    seen: dict[str, str] = {}
    for where, sid, d, prosthesis, patterns in entries:
        if sid in seen:
            raise ValidationError(f"{where}: subject id '{sid}' is repeated (first in {seen[sid]})")
        seen[sid] = where
        subjects.append(_subject(p, where, sid, d, prosthesis, patterns))
    return Manifest(path=p.resolve(), subjects=tuple(subjects))


def _check_id(where: str, sid: Any) -> str:
    if not isinstance(sid, str) or not _ID_RE.match(sid):
        raise ValidationError(f"{where}: field 'id' must be a folder-safe name (letters, digits, '.', '_', '-'), "
                              f"got {sid!r}")
    return sid


def _entries_from_toml(p: Path) -> list:
    doc = read_toml(p, "manifest")
    unknown = sorted(set(doc) - {"subjects"})
    if unknown:
        raise ValidationError(f"manifest '{p}': unknown top-level field(s) {', '.join(unknown)}; expected "
                              "[[subjects]] tables")
    subs = doc.get("subjects")
    if subs is None:
        raise MissingFieldError(f"manifest '{p}': required [[subjects]] tables are missing")
    if not isinstance(subs, list) or not all(isinstance(s, Mapping) for s in subs):
        raise ValidationError(f"manifest '{p}': 'subjects' must be an array of tables ([[subjects]])")
    out = []
    for k, s in enumerate(subs, start=1):
        where = f"manifest '{p}' entry {k}"
        if "id" not in s:
            raise MissingFieldError(f"{where}: required field 'id' is missing")
        sid = _check_id(where, s["id"])
        where = f"manifest '{p}' subject '{sid}' (entry {k})"
        d = {key: v for key, v in s.items() if key not in ("trials", "prosthesis", "grf", "loads", "legs", "static")}
        if "trials" not in s:
            raise MissingFieldError(f"{where}: required field 'trials' is missing (paths or globs)")
        trials = s["trials"]
        if isinstance(trials, (str, Mapping)):
            trials = [trials]
        if not isinstance(trials, list) or not trials:
            raise ValidationError(f"{where}: field 'trials' must be a non-empty list of paths or globs, "
                                  f"got {s['trials']!r}")
        trials = [_trial_entry(where, t, s.get("grf"), s.get("loads"), len(trials), s.get("legs"), s.get("static"))
                  for t in trials]
        pros = s.get("prosthesis")
        if pros is not None and not (isinstance(pros, str) and pros):
            raise ValidationError(f"{where}: field 'prosthesis' must be a shipped name or a file, got {pros!r}")
        out.append((where, sid, d, pros, trials))
    return out


def _entries_from_csv(p: Path) -> list:
    try:
        with p.open(newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputFileError(f"manifest '{p}' cannot be read as CSV: {exc}") from None
    if not rows:
        raise InputFileError(f"manifest '{p}' is empty (expected a header row: {','.join(CSV_COLUMNS)})")
    header = [_CSV_ALIASES.get(h.strip().lower(), h.strip().lower()) for h in rows[0]]
    unknown = [h for h in header if h not in CSV_COLUMNS]
    if unknown:
        raise ValidationError(f"manifest '{p}' line 1: unknown column(s) {', '.join(unknown)}; expected some of "
                              f"{', '.join(CSV_COLUMNS)}")
    # a subject from an OpenSim model has no subject columns of its own
    missing = [c for c in (_CSV_REQUIRED if "osim" not in header else ("subject_id", "trials")) if c not in header]
    if missing:
        raise MissingFieldError(f"manifest '{p}' line 1: required column(s) {', '.join(missing)} missing")
    if len(set(header)) != len(header):
        raise ValidationError(f"manifest '{p}' line 1: a column is repeated: {', '.join(rows[0])}")
    merged: dict[str, list] = {}
    for line, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise ValidationError(f"manifest '{p}' line {line}: {len(row)} fields, the header has {len(header)}")
        cells = {h: c.strip() for h, c in zip(header, row)}
        where = f"manifest '{p}' line {line}"
        if not cells["subject_id"]:
            raise MissingFieldError(f"{where}: required field 'subject_id' is empty")
        sid = _check_id(where, cells["subject_id"])
        where = f"manifest '{p}' line {line} (subject '{sid}')"
        fields: dict[str, Any] = {}
        for h, c in cells.items():
            if h in ("subject_id", "trials") or c == "":
                continue
            if h in _CSV_NUMBERS:
                try:
                    fields[h] = float(c)
                except ValueError:
                    raise ValidationError(f"{where}: field '{h}' must be a number, got {c!r}") from None
            else:
                fields[h] = c
        for k in ("grf", "loads", "legs", "static"):
            fields.pop(k, None)
        patterns = [t.strip() for t in cells["trials"].split(";") if t.strip()]
        if not patterns:
            raise MissingFieldError(f"{where}: required field 'trials' is empty")
        patterns = [_trial_entry(where, t, cells.get("grf") or None, cells.get("loads") or None, len(patterns),
                                 cells.get("legs") or None, cells.get("static") or None) for t in patterns]
        if sid not in merged:
            merged[sid] = [where, fields, patterns]
            continue
        first_where, first, pats = merged[sid]
        for h, v in fields.items():
            if h in first and first[h] != v:
                raise ValidationError(f"{where}: field '{h}' = {v!r} disagrees with {first[h]!r} of the same "
                                      f"subject in {first_where}")
            first.setdefault(h, v)
        pats.extend(patterns)
    out = []
    for sid, (where, f, pats) in merged.items():
        d: dict[str, Any] = {"id": sid}
        vs = {}
        for h, v in f.items():
            if h.startswith("virtual_socket_"):
                vs[h[len("virtual_socket_"):]] = v
            elif h != "prosthesis":
                d[h] = v
        if vs:
            d["virtual_socket"] = vs
        out.append((where, sid, d, f.get("prosthesis"), pats))
    return out


def _subject(p: Path, where: str, sid: str, d: dict, prosthesis: str | None, patterns: list[str]) -> ManifestSubject:
    from mocap_id.model.prosthesis import SHIPPED
    from mocap_id.model.subject import subject_from_mapping

    base = p.parent
    if "osim" in d:
        d = _osim_subject(base, where, d, prosthesis)
    tables = d.get("tables")
    if isinstance(tables, Mapping):  # table files are relative to the manifest (to a subject file's folder there)
        tables = dict(tables)
        for k, v in tables.items():
            if (k.endswith("_table") and isinstance(v, str) and (v.endswith(".csv") or "/" in v)
                    and not Path(v).is_absolute()):
                tables[k] = str((base / v).resolve())
        d = {**d, "tables": tables}
    if "osim" not in d:
        subject_from_mapping(d, source=where)  # raises naming `where` and the field
    pros = None
    if prosthesis is not None:
        if prosthesis.lower() in SHIPPED:
            pros = prosthesis.lower()
        else:
            f = Path(prosthesis)
            f = f if f.is_absolute() else base / f
            if not f.is_file():
                raise MissingFileError(f"{where}: field 'prosthesis' = '{prosthesis}' is neither a shipped name "
                                       f"({', '.join(SHIPPED)}) nor an existing file (looked for '{f}')")
            from mocap_id.io.definitions import load_prosthesis

            try:
                load_prosthesis(f)
            except MocapIdError as exc:
                raise type(exc)(f"{where}: field 'prosthesis': {exc}") from None
            pros = str(f.resolve())
    trials: list[Path] = []
    seen: set[Path] = set()
    inputs: dict[Path, dict[str, Path]] = {}
    legs: dict[Path, str] = {}
    for pat, extra in patterns:
        files = {}
        leg = extra.pop("legs", "both")
        for k, v in extra.items():
            f = Path(v) if Path(v).is_absolute() else base / v
            if not f.is_file():
                raise MissingFileError(f"{where}: field '{k}' of trial '{pat}': the file '{v}' does not exist "
                                       f"(looked for '{f}')")
            files[k] = f.resolve()
        full = pat if Path(pat).is_absolute() else str(base / pat)
        if any(ch in pat for ch in "*?["):
            hits = sorted(Path(h) for h in glob.glob(full, recursive=True) if Path(h).is_file())
            if not hits:
                raise MissingFileError(f"{where}: field 'trials': the pattern '{pat}' matches no file "
                                       f"(relative to '{base}')")
        else:
            hits = [Path(full)]
            if not hits[0].is_file():
                raise MissingFileError(f"{where}: field 'trials': the file '{pat}' does not exist (looked for "
                                       f"'{hits[0]}')")
        for h in hits:
            h = h.resolve()
            if h not in seen:
                seen.add(h)
                trials.append(h)
                if files:
                    inputs[h] = files
                if leg != "both":
                    legs[h] = leg
    stems: dict[str, Path] = {}
    for t in trials:
        if t.stem in stems:
            raise ValidationError(f"{where}: field 'trials': '{stems[t.stem]}' and '{t}' have the same stem "
                                  f"'{t.stem}' and would share the output folder {sid}/{t.stem}/")
        stems[t.stem] = t
    return ManifestSubject(id=sid, definition=d, source=where, prosthesis=pros, trials=tuple(trials),
                           inputs=inputs, legs=legs)


def _osim_subject(base: Path, where: str, d: Mapping[str, Any], prosthesis: str | None) -> dict[str, Any]:
    """The definition of a subject read from a scaled OpenSim model: ``{"id", "osim": absolute path, "osim_sha256"}``
    (the digest makes a changed model a changed ``--resume`` key), the model read once here to check it."""
    other = sorted(set(d) - _OSIM_FIELDS)
    if other:
        raise ValidationError(f"{where}: field(s) {', '.join(other)} cannot be given with osim: a subject from an "
                              "OpenSim model takes its body, side and socket from the model (drop them, or drop osim "
                              "and describe the subject with the fields)")
    if prosthesis is not None:
        raise ValidationError(f"{where}: field 'prosthesis': a subject from an OpenSim model is able-bodied (side = "
                              "\"none\"); a prosthesis needs an amputee subject described with the fields")
    v = d["osim"]
    if not isinstance(v, str) or not v:
        raise ValidationError(f"{where}: field 'osim' must be the path of a .osim file, got {v!r}")
    f = Path(v) if Path(v).is_absolute() else base / v
    if f.suffix.lower() != ".osim":
        raise ValidationError(f"{where}: field 'osim' = '{v}' must name an OpenSim model (.osim)")
    if not f.is_file():
        raise MissingFileError(f"{where}: field 'osim': the file '{v}' does not exist (looked for '{f}')")
    from mocap_id.io.definitions import load_subject

    try:
        load_subject(f)
    except MocapIdError as exc:
        raise type(exc)(f"{where}: field 'osim': {exc}") from None
    return {"id": d["id"], "osim": str(f.resolve()), "osim_sha256": file_sha256(f)}


def _trial_entry(where: str, entry: Any, grf: Any, loads: Any, n: int, legs: Any = None,
                 static: Any = None) -> tuple[str, dict[str, str]]:
    """One trial of a manifest: ``(pattern, {"grf": ..., "loads": ..., "static": ..., "legs": ...})`` from a path or
    a TOML table ``{ file, grf, loads, static, legs }``; the subject's (or CSV row's) are the defaults."""
    if isinstance(entry, Mapping):
        unknown = sorted(set(entry) - {"file", "grf", "loads", "legs", "static"})
        if unknown or not isinstance(entry.get("file"), str) or not entry.get("file"):
            raise ValidationError(f"{where}: a trial table needs file = \"...\" and may have grf, loads, static and "
                                  f"legs; got {dict(entry)!r}")
        pat, own = entry["file"], {k: entry[k] for k in ("grf", "loads", "static") if k in entry}
        legs = entry.get("legs", legs)
    elif isinstance(entry, str) and entry:
        pat, own = entry, {}
    else:
        raise ValidationError(f"{where}: field 'trials' must hold paths, globs or {{ file, grf, loads }} tables, "
                              f"got {entry!r}")
    extra: dict[str, str] = {}
    if legs is not None:
        if legs not in _LEGS:
            raise ValidationError(f"{where}: field 'legs' of trial '{pat}' must be one of {', '.join(_LEGS)}; got "
                                  f"{legs!r}")
        extra["legs"] = legs
    for k, default in (("grf", grf), ("loads", loads), ("static", static)):
        v = own.get(k, default)
        if v is None:
            continue
        if not isinstance(v, str) or not v:
            raise ValidationError(f"{where}: field '{k}' must be a file path, got {v!r}")
        extra[k] = v
    if "grf" in own or (grf is not None and "grf" in extra):
        if "grf" not in own and n != 1:
            raise ValidationError(f"{where}: field 'grf' belongs to one trial but the subject lists {n}; give each "
                                  "trial as { file = ..., grf = ... }")
        if any(ch in pat for ch in "*?["):
            raise ValidationError(f"{where}: trial '{pat}' with a grf must be one file, not a glob")
    if "loads" in extra and "grf" not in extra:
        if "loads" in own:
            raise ValidationError(f"{where}: trial '{pat}' has loads but no grf (the ExternalLoads file applies a "
                                  "ground-reaction file)")
        del extra["loads"]  # a subject's loads apply to its trials that have ground reactions
    return pat, extra


# ------------------------------------------------------------------------------------------------ batch record


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_atomic(path: str | Path, text: str, *, fsync: bool = True) -> Path:
    """Write ``text`` atomically (:func:`mocap_id.io.atomic.atomic_write_text`)."""
    from mocap_id.io.atomic import atomic_write_text

    return atomic_write_text(path, text, "file", fsync=fsync)


def write_json_atomic(path: str | Path, obj: Any, *, fsync: bool = True) -> Path:
    """Write ``obj`` as indented JSON (NaN refused) atomically."""
    return write_atomic(path, json.dumps(obj, indent=2, allow_nan=False) + "\n", fsync=fsync)


def write_csv_atomic(path: str | Path, header: list[str], rows: Iterable[list[Any]], *, fsync: bool = True) -> Path:
    """Write a CSV file of ``header`` and ``rows`` atomically."""
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return write_atomic(path, buf.getvalue(), fsync=fsync)


def read_json(path: str | Path) -> Any:
    """Parse a JSON file; ``None`` when it is absent or unreadable (a record that cannot be trusted)."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def result_files(folder: str | Path) -> list[str]:
    """Relative paths (POSIX, sorted) of the files in a result folder."""
    f = Path(folder)
    return sorted(q.relative_to(f).as_posix() for q in f.rglob("*") if q.is_file())


def read_result_table(folder: str | Path, name: str):
    """A result table (``tables/<name>.csv``, else ``.parquet``) as a DataFrame, or ``None`` if absent."""
    import pandas as pd

    t = Path(folder) / "tables"
    if (t / f"{name}.csv").is_file():
        return pd.read_csv(t / f"{name}.csv")
    if (t / f"{name}.parquet").is_file():
        return pd.read_parquet(t / f"{name}.parquet").reset_index()
    return None


def write_table_atomic(path: str | Path, df) -> Path:
    """Write a DataFrame as CSV (``%.10g``, like the result tables) atomically."""
    return write_atomic(path, df.to_csv(index=False, float_format="%.10g", lineterminator="\n"))


def remove_stale_partials(folder: str | Path, stem: str) -> None:
    """Remove temporary folders ``.<stem>.partial-*`` left by a killed writer (never a complete result)."""
    import shutil

    f = Path(folder)
    if f.is_dir():
        for q in f.glob(f".{glob.escape(stem)}.partial-*"):
            shutil.rmtree(q, ignore_errors=True)
