"""Mutation testing of the core modules with cosmic-ray: does the test suite fail when the code is wrong?

Not a test and not run by CI (a full run takes most of an hour). Each mutant is one small change cosmic-ray's
operators make to one place of a module (``+`` into ``-``, ``<`` into ``<=``, a number changed, ``not`` added, a
loop made empty…). The script

1. copies the repository's tracked files into a temporary folder (the working tree is never touched), with a
   link to ``../shared`` beside it when that exists, so the data-dependent tests run too;
2. lists every mutant of the modules of ``TARGETS`` with ``cosmic-ray init`` / ``dump`` (about 26 000);
3. draws a seeded sample **stratified per module**: module m, holding N_m of the N mutants, gets
   ``max(--min-per-module, round(--sample × N_m / N))`` of them (never more than N_m), drawn with
   ``random.Random(f"{seed}:{module}")`` so that each module's draw depends only on the seed and that module;
4. applies each with ``cosmic-ray apply`` in the copy and runs **that module's** fast tests (``TARGETS``: the test
   files that exercise it, never ``--run-slow``; ``-x``, timeout 3 × the unmutated run + 30 s — a mutant that
   hangs counts as killed), then restores the file and drops its byte code;
5. prints each survivor (module:line operator and the mutated source line) and, as its last stdout line,
   ``mutation_score=<s> mutants=<n> survived=<k>`` (``%.4g``): n the sampled mutants that are not listed as
   equivalent, k those of them no test killed, s = (n − k) / n.

Known-equivalent mutants (a change that cannot alter any result, e.g. a tolerance's last digit) are listed in
``mutation_equivalent.toml`` with a one-line reason, keyed by module, operator, column and the mutated source
line's text (so the list survives edits elsewhere in the module). They stay in the draw (the sample does not
shift when one is added) but are not run and not counted.

Batches: ``--log FILE`` appends each result as a JSON line and a later run with the same ``--log`` skips the
mutants already there (``--rerun-survivors`` runs its survivors again, e.g. after a test was added), so a sample can
be run in pieces (``--limit K`` new mutants per call); the last line is over every sampled mutant the log holds.

Run: ``python -m pip install -e ".[mutation]"`` once, then
``nice -n 10 python benchmarks/mutation.py [--sample 200] [--seed 0] [--module mocap_id/dynamics/inverse.py ...]``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_DYN = ["tests/test_dynamics.py", "tests/test_planar.py", "tests/test_pinned_outputs.py"]
_KIO = ["tests/test_mutation_kills_io.py", "tests/test_mutation_kills_io_readers.py"]
_KIN = "tests/test_mutation_kills_kinematics.py"
_C3D = ["tests/test_c3d.py", "tests/test_plate_zero_baseline.py", *_KIO, "-k",
        "not fuzzed_files_past and not every_shared_file and not timeout and not hang and not worker "
        "and not segfault"]
#: Each mutated module (glob) and the pytest arguments of the fast tests that exercise it: the files that import it
#: or whose known answers go through it, with the slowest tests that only repeat others' checks left out
#: (``-k``), so that a mutant costs seconds. First match wins.
TARGETS: list[tuple[str, list[str]]] = [
    ("mocap_id/dynamics/ground_estimate.py",
     ["tests/test_ground_estimate.py", "tests/test_mutation_kills_dynamics.py", "-k",
      "not gait_c3d and not removed_plate and not double_support or shares"]),
    ("mocap_id/dynamics/constrained.py", [*_DYN, "tests/test_simulate.py", "tests/test_control_fast.py"]),
    ("mocap_id/dynamics/subsystem_constrained.py", [*_DYN, "tests/test_control_fast.py",
                                                    "tests/test_mutation_kills_dynamics.py", "-k", "not shares"]),
    ("mocap_id/dynamics/*.py", [*_DYN, "tests/test_mutation_kills_dynamics.py", "-k", "not shares"]),
    ("mocap_id/kinematics/coordinates.py", [_KIN, "tests/test_coordinates.py", "tests/test_pinned_outputs.py"]),
    ("mocap_id/kinematics/defaults.py", [_KIN, "tests/test_fitted_defaults.py", "tests/test_derivatives.py"]),
    ("mocap_id/kinematics/derivatives.py", [_KIN, "tests/test_derivatives.py",
                                            "tests/test_derivative_consistency.py", "tests/test_nominal_rates.py"]),
    ("mocap_id/kinematics/events.py", [_KIN, "tests/test_events.py", "tests/test_treadmill_symmetry.py"]),
    ("mocap_id/kinematics/frame.py", [_KIN, "tests/test_frame.py", "tests/test_coordinates.py"]),
    ("mocap_id/kinematics/gait_cycles.py", [_KIN, "tests/test_events.py", "tests/test_treadmill_symmetry.py"]),
    ("mocap_id/kinematics/ik.py", [_KIN, "tests/test_ik.py"]),
    ("mocap_id/kinematics/markers.py", [_KIN, "tests/test_markers.py", "tests/test_coordinates.py"]),
    ("mocap_id/kinematics/plates.py", [_KIN, "tests/test_plates.py", "tests/test_events.py",
                                       "tests/test_pinned_outputs.py"]),
    ("mocap_id/kinematics/residual_analysis.py", [_KIN, "tests/test_fitted_defaults.py"]),
    ("mocap_id/kinematics/time_stamps.py", [_KIN, "tests/test_nominal_rates.py"]),
    ("mocap_id/io/c3d/reader.py", _C3D),
    ("mocap_id/io/c3d/prepass.py", _C3D),
    ("mocap_id/io/c3d/units.py", _C3D),
    ("mocap_id/io/opensim/trc.py", ["tests/test_opensim_io.py", *_KIO]),
    ("mocap_id/io/opensim/storage.py", ["tests/test_opensim_io.py", *_KIO]),
    ("mocap_id/io/opensim/_common.py", ["tests/test_opensim_io.py", *_KIO]),
    ("mocap_id/io/delimited.py", ["tests/test_delimited.py", *_KIO]),
    ("mocap_id/io/trial.py", ["tests/test_c3d.py", "tests/test_opensim_io.py", _KIO[1], "-k",
                              "not fuzzed and not every_shared"
                              " and not timeout and not hang and not worker and not segfault"]),
    ("mocap_id/io/maps.py", ["tests/test_markers.py", "tests/test_coordinates.py"]),
    ("mocap_id/io/definitions.py", ["tests/test_model.py", "tests/test_anthropometry.py", _KIO[1]]),
    ("mocap_id/model/*.py", ["tests/test_model.py", "tests/test_pinned_outputs.py", "tests/test_dynamics.py",
                             "tests/test_mutation_kills_model.py"]),
    ("mocap_id/anthropometry/*.py", ["tests/test_anthropometry.py", "tests/test_model.py",
                                     "tests/test_mutation_kills_model.py"]),
    ("mocap_id/simulate/impact.py", ["tests/test_simulate.py"]),
    ("mocap_id/simulate/guard.py", ["tests/test_simulate.py"]),
]
EQUIVALENT_FILE = Path(__file__).with_name("mutation_equivalent.toml")


def _tests_of(module: str) -> list[str]:
    for pattern, tests in TARGETS:
        if Path(module).match(pattern):
            return tests
    raise KeyError(module)


def _copy_repo(dest: Path) -> Path:
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    root = dest / "repo"
    for f in files:
        src = REPO / f
        if src.is_file():
            (root / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, root / f)
    if (REPO.parent / "shared").is_dir():
        os.symlink(REPO.parent / "shared", dest / "shared")
    return root


def _modules(root: Path, only: list[str]) -> list[str]:
    mods = sorted({str(p.relative_to(root)) for pat, _ in TARGETS for p in root.glob(pat) if p.name != "__init__.py"})
    return [m for m in mods if not only or m in only]


def _mutants(root: Path, modules: list[str]) -> list[dict]:
    cfg = root / "cosmic-ray.toml"
    paths = ", ".join(json.dumps(m) for m in modules)
    cfg.write_text(f'[cosmic-ray]\nmodule-path = [{paths}]\ntimeout = 60.0\nexcluded-modules = []\n'
                   'test-command = "true"\n\n[cosmic-ray.distributor]\nname = "local"\n', encoding="utf-8")
    session = root / "session.sqlite"
    subprocess.run(["cosmic-ray", "init", str(cfg), str(session)], cwd=root, check=True, capture_output=True)
    dump = subprocess.run(["cosmic-ray", "dump", str(session)], cwd=root, check=True, capture_output=True,
                          text=True).stdout
    lines = {m: (root / m).read_text(encoding="utf-8").splitlines() for m in modules}
    out = []
    for line in dump.splitlines():
        item, _ = json.loads(line)
        for m in item["mutations"]:
            row, col = int(m["start_pos"][0]), int(m["start_pos"][1])
            out.append({"module": m["module_path"], "operator": m["operator_name"],
                        "occurrence": int(m["occurrence"]), "line": row, "col": col,
                        "text": lines[m["module_path"]][row - 1].strip(), "definition": m.get("definition_name")})
    return out


def _draw(every: list[dict], sample: int, seed: int, min_per_module: int) -> list[dict]:
    """The stratified sample of the module docstring, in module order. cosmic-ray lists its work items in no
    fixed order, so each module's mutants are sorted (line, column, operator, occurrence) before the draw."""
    by_module: dict[str, list[dict]] = {}
    for m in sorted(every, key=lambda m: (m["module"], m["line"], m["col"], m["operator"], m["occurrence"])):
        by_module.setdefault(m["module"], []).append(m)
    out = []
    for module, ms in sorted(by_module.items()):
        k = min(len(ms), max(min_per_module, round(sample * len(ms) / len(every))))
        out += random.Random(f"{seed}:{module}").sample(ms, k)
    return out


def _key(m: dict) -> tuple:
    return (m["module"], m["operator"], m["col"], m["text"])


def _equivalent() -> dict[tuple, str]:
    if not EQUIVALENT_FILE.is_file():
        return {}
    doc = tomllib.loads(EQUIVALENT_FILE.read_text(encoding="utf-8"))
    return {(e["module"], e["operator"], int(e["col"]), e["text"]): e["reason"] for e in doc.get("equivalent", [])}


def _relocate(root: Path, todo: list[dict]) -> list[dict]:
    """The logged mutants' current occurrence and line. cosmic-ray numbers a module's mutants of one operator
    in source order, so an edit elsewhere in the module (a fix that adds a check) shifts the logged numbers;
    the key (module, operator, column, line text) finds each again. Where one key holds several (NumberReplacer's
    +1 and -1 of one number, consecutive occurrences from an even one), the logged occurrence's place among them
    is kept. One whose line is gone is not rerun."""
    now: dict[tuple, list[dict]] = {}
    for m in sorted(_mutants(root, sorted({m["module"] for m in todo})), key=lambda m: m["occurrence"]):
        now.setdefault(_key(m), []).append(m)
    out = []
    for m in todo:
        if _key(m) in now:
            group = now[_key(m)]
            new = group[m["occurrence"] % len(group)]
            out.append({**m, "occurrence": new["occurrence"], "line": new["line"]})
        else:
            print(f"{m['module']}:{m['line']} {m['operator']}: its line {m['text']!r} is no longer in the module: "
                  "not rerun (still counted as it was)", file=sys.stderr)
    return out


def _pytest(root: Path, tests: list[str], timeout: float, pycache: Path) -> tuple[str, float]:
    env = {**os.environ, "PYTHONPATH": str(root), "PYTHONPYCACHEPREFIX": str(pycache)}
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                           cwd=root, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0
    # 5: nothing collected (a -k that deselects everything) is a configuration error, not a kill.
    if r.returncode == 5:
        raise RuntimeError(f"no tests collected by {tests}")
    return ("passed" if r.returncode == 0 else "failed"), time.perf_counter() - t0


def _read_log(path: Path | None) -> dict[tuple, dict]:
    if path is None or not path.is_file():
        return {}
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip():
            rec = json.loads(line)
            out[_key(rec)] = rec
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=200, help="mutants to draw in all (stratified per module)")
    ap.add_argument("--min-per-module", type=int, default=2, help="at least this many from each module")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--module", action="append", default=[], help="only this module (repeatable)")
    ap.add_argument("--log", type=Path, help="JSON-lines file of results: appended to, and mutants in it are skipped")
    ap.add_argument("--rerun-survivors", action="store_true", help="run again the survivors the log holds")
    ap.add_argument("--limit", type=int, help="run at most this many new mutants in this call (batches)")
    ap.add_argument("--only", action="append", default=[],
                    help="run only the drawn mutants of modules starting with this path (repeatable; the draw is "
                         "that of the whole list, unlike --module)")
    ap.add_argument("--reverse", action="store_true",
                    help="run the sample from its end: a second call sharing the --log meets the first halfway")
    ap.add_argument("--timeout", type=float,
                    help="s per mutant; skips timing each test set's unmutated run first (they must pass: a failing "
                         "set would count every mutant as killed)")
    ap.add_argument("--from-log", action="store_true",
                    help="run nothing: print the survivors and the score line of the mutants the --log holds")
    args = ap.parse_args()
    if args.from_log:
        if args.log is None:
            ap.error("--from-log needs --log FILE")
        equivalent = _equivalent()
        log = _read_log(args.log)
        if args.rerun_survivors:  # apply the logged survivors again by their occurrence: no listing needed
            todo = [r for r in log.values() if r["status"] == "passed" and _key(r) not in equivalent]
            with tempfile.TemporaryDirectory(prefix="mocap-id-mutation-") as tmp:
                root = _copy_repo(Path(tmp))
                if _run(root, Path(tmp) / "pycache", _relocate(root, todo), log, args):
                    return 0
        return _report([r for r in log.values() if _key(r) not in equivalent])
    if shutil.which("cosmic-ray") is None:
        print("cosmic-ray is not installed: python -m pip install -e '.[mutation]'")
        print("mutation_score=nan mutants=0 survived=0")
        return 0
    with tempfile.TemporaryDirectory(prefix="mocap-id-mutation-") as tmp:
        root = _copy_repo(Path(tmp))
        pycache = Path(tmp) / "pycache"
        modules = _modules(root, args.module)
        every = _mutants(root, modules)
        sample = _draw(every, args.sample, args.seed, args.min_per_module)
        equivalent = _equivalent()
        counted = [m for m in sample if _key(m) not in equivalent]
        log = _read_log(args.log)
        done = {k: r for k, r in log.items() if not (args.rerun_survivors and r["status"] == "passed")}
        todo = [m for m in counted if _key(m) not in done]
        print(f"{len(every)} mutants in {len(modules)} modules; drew {len(sample)} with seed {args.seed} "
              f"({len(sample) - len(counted)} known equivalent, not counted); {len(counted) - len(todo)} already in "
              f"the log", file=sys.stderr)
        if args.only:
            todo = [m for m in todo if m["module"].startswith(tuple(args.only))]
        todo = (todo[::-1] if args.reverse else todo)[:args.limit]
        print(f"running {len(todo)}", file=sys.stderr)
        if _run(root, pycache, todo, log, args):
            return 0
        results = [log[_key(m)] for m in counted if _key(m) in log]
        if len(results) < len(counted):
            print(f"partial: {len(results)} of the {len(counted)} counted mutants have a result", file=sys.stderr)
        return _report(results)


def _run(root: Path, pycache: Path, todo: list[dict], log: dict, args: argparse.Namespace) -> bool:
    """Apply and test each mutant of ``todo`` in the copy at ``root``, recording into ``log`` (and the --log
    file). True if an unmutated test set failed (nothing can be scored)."""
    baseline: dict[tuple, float] = {}  # seconds of each test set's unmutated run, measured when first needed
    t_start = time.perf_counter()
    logf = args.log.open("a", encoding="utf-8") if args.log else None
    try:
        for k, m in enumerate(todo, 1):
            if args.log and not args.rerun_survivors and _key(m) in _read_log(args.log):
                log[_key(m)] = _read_log(args.log)[_key(m)]  # done meanwhile by another call on this log
                continue
            path = root / m["module"]
            original = path.read_bytes()
            tests = _tests_of(m["module"])
            if args.timeout:
                baseline[tuple(tests)] = (args.timeout - 30) / 3
            if tuple(tests) not in baseline:
                status, seconds = _pytest(root, tests, timeout=1800, pycache=pycache)
                if status != "passed":
                    print(f"the unmutated tests {tests} do not pass ({status}): fix them first", file=sys.stderr)
                    print("mutation_score=nan mutants=0 survived=0")
                    return True
                baseline[tuple(tests)] = seconds
                print(f"unmutated {' '.join(tests)}: {seconds:.1f} s", file=sys.stderr)
            try:
                subprocess.run(["cosmic-ray", "apply", m["module"], m["operator"], str(m["occurrence"])],
                               cwd=root, check=True, capture_output=True)
                status, seconds = _pytest(root, tests, 3 * baseline[tuple(tests)] + 30, pycache)
            finally:
                path.write_bytes(original)
                for pyc in pycache.rglob(f"{path.stem}.*.pyc"):
                    pyc.unlink()
            rec = {**m, "status": status, "seconds": round(seconds, 2)}
            log[_key(m)] = rec
            if logf:
                logf.write(json.dumps(rec) + "\n")
                logf.flush()
            print(f"[{k}/{len(todo)}] {m['module']}:{m['line']} {m['operator']}: {status} ({seconds:.1f} s)",
                  file=sys.stderr)
    finally:
        if logf:
            logf.close()
    if todo:
        print(f"{len(todo)} mutants in {(time.perf_counter() - t_start) / 60:.1f} min", file=sys.stderr)
    return False


def _report(results: list[dict]) -> int:
    """Print the survivors, the per-module counts (stderr) and the score line (last stdout line)."""
    survived = [r for r in results if r["status"] == "passed"]
    per: dict[str, list[int]] = {}
    for r in results:
        c = per.setdefault(r["module"], [0, 0])
        c[0] += 1
        c[1] += r["status"] == "passed"
    for module, (n_m, k_m) in sorted(per.items()):
        print(f"{module}: {n_m} run, {k_m} survived", file=sys.stderr)
    for r in survived:
        print(f"SURVIVED {r['module']}:{r['line']}:{r['col']} {r['operator']} (in {r['definition']}): {r['text']}")
    n = len(results)
    score = (n - len(survived)) / n if n else float("nan")
    print(f"mutation_score={score:.4g} mutants={n} survived={len(survived)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
