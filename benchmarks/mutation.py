"""Mutation testing of the core modules with cosmic-ray: does the test suite fail when the code is wrong?

Not a test and not run by CI (it takes tens of minutes). Each mutant is one small change cosmic-ray's operators
make to one place of a module (``+`` into ``-``, ``<`` into ``<=``, a constant changed, a keyword swapped…). The
script

1. copies the repository's tracked files into a temporary folder (the working tree is never touched), with a
   link to ``../shared`` beside it when that exists, so the data-dependent tests run too;
2. lists every mutant of the modules below with ``cosmic-ray init`` / ``dump``;
3. draws a seeded random sample of them (``--sample``, ``--seed``; the whole list is several thousand, far more
   than an hour allows on 2 cores), leaving out the known-equivalent mutants of ``mutation_equivalent.toml``;
4. applies each with ``cosmic-ray apply`` in the copy, runs the fast tests of that module's floor (``-x``, with a
   timeout of 3 × the unmutated run + 30 s — a mutant that hangs counts as killed), and restores the file;
5. prints each survivor (module:line operator) and, as its last stdout line,
   ``mutation_score=<s> mutants=<n> survived=<k>`` (``%.4g``), with n the mutants run and s = (n − k) / n.

A survivor is either a missing test (write one that kills it) or an equivalent mutant (a change that cannot
alter any result, e.g. ``x * 1`` → ``x ** 1``): list it in ``mutation_equivalent.toml`` with a one-line reason.

Run: ``python -m pip install -e ".[mutation]"`` once, then
``python benchmarks/mutation.py [--sample 150] [--seed 0] [--module mocap_id/dynamics/inverse.py ...]``.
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

#: Modules under mutation, by floor, and the fast tests that guard them.
TARGETS = {
    "dynamics": (["mocap_id/dynamics/*.py"],
                 ["tests/test_dynamics.py", "tests/test_planar.py", "tests/test_ground_estimate.py",
                  "tests/test_pinned_outputs.py"]),
    "kinematics": (["mocap_id/kinematics/*.py"],
                   ["tests/test_derivatives.py", "tests/test_events.py", "tests/test_plates.py",
                    "tests/test_markers.py", "tests/test_coordinates.py", "tests/test_frame.py", "tests/test_ik.py"]),
    "io": (["mocap_id/io/c3d/reader.py", "mocap_id/io/c3d/prepass.py", "mocap_id/io/c3d/units.py",
            "mocap_id/io/opensim/trc.py", "mocap_id/io/opensim/storage.py", "mocap_id/io/opensim/_common.py",
            "mocap_id/io/delimited.py", "mocap_id/io/trial.py", "mocap_id/io/maps.py", "mocap_id/io/definitions.py"],
           ["tests/test_c3d.py", "tests/test_opensim_io.py", "tests/test_delimited.py", "tests/test_model.py"]),
    "model": (["mocap_id/model/*.py"], ["tests/test_model.py", "tests/test_pinned_outputs.py", "tests/test_dynamics.py"]),
    "anthropometry": (["mocap_id/anthropometry/*.py"], ["tests/test_anthropometry.py", "tests/test_model.py"]),
    "simulate": (["mocap_id/simulate/impact.py", "mocap_id/simulate/guard.py"], ["tests/test_simulate.py"]),
}
EQUIVALENT_FILE = Path(__file__).with_name("mutation_equivalent.toml")


def _floor_of(module: str) -> str:
    for floor, (patterns, _) in TARGETS.items():
        if any(Path(module).match(p) for p in patterns):
            return floor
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
    mods = sorted({str(p.relative_to(root)) for patterns, _ in TARGETS.values() for pat in patterns
                   for p in root.glob(pat) if p.name != "__init__.py"})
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
    out = []
    for line in dump.splitlines():
        item, _ = json.loads(line)
        for m in item["mutations"]:
            out.append({"module": m["module_path"], "operator": m["operator_name"],
                        "occurrence": int(m["occurrence"]), "line": int(m["start_pos"][0]),
                        "definition": m.get("definition_name")})
    return out


def _equivalent() -> set[tuple[str, str, int]]:
    if not EQUIVALENT_FILE.is_file():
        return set()
    doc = tomllib.loads(EQUIVALENT_FILE.read_text(encoding="utf-8"))
    return {(e["module"], e["operator"], int(e["line"])) for e in doc.get("equivalent", [])}


def _pytest(root: Path, tests: list[str], timeout: float) -> tuple[str, float]:
    env = {**os.environ, "PYTHONPATH": str(root)}
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                           cwd=root, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0
    return ("passed" if r.returncode == 0 else "failed"), time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=150, help="mutants to run (seeded random sample)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--module", action="append", default=[], help="only this module (repeatable)")
    args = ap.parse_args()
    if shutil.which("cosmic-ray") is None:
        print("cosmic-ray is not installed: python -m pip install -e '.[mutation]'")
        print("mutation_score=nan mutants=0 survived=0")
        return 0
    with tempfile.TemporaryDirectory(prefix="mocap-id-mutation-") as tmp:
        root = _copy_repo(Path(tmp))
        modules = _modules(root, args.module)
        every = _mutants(root, modules)
        equivalent = _equivalent()
        pool = [m for m in every if (m["module"], m["operator"], m["line"]) not in equivalent]
        rng = random.Random(args.seed)
        sample = rng.sample(pool, min(args.sample, len(pool)))
        print(f"{len(every)} mutants in {len(modules)} modules, {len(every) - len(pool)} known equivalent; "
              f"running {len(sample)} drawn with seed {args.seed}", file=sys.stderr)
        baseline = {}
        for floor in sorted({_floor_of(m["module"]) for m in sample}):
            status, seconds = _pytest(root, TARGETS[floor][1], timeout=1800)
            if status != "passed":
                print(f"the unmutated tests of {floor} do not pass ({status}): fix them first", file=sys.stderr)
                print("mutation_score=nan mutants=0 survived=0")
                return 0
            baseline[floor] = seconds
        survived = []
        for k, m in enumerate(sample, 1):
            path = root / m["module"]
            original = path.read_bytes()
            try:
                subprocess.run(["cosmic-ray", "apply", m["module"], m["operator"], str(m["occurrence"])],
                               cwd=root, check=True, capture_output=True)
                floor = _floor_of(m["module"])
                status, _ = _pytest(root, TARGETS[floor][1], timeout=3 * baseline[floor] + 30)
            finally:
                path.write_bytes(original)
            if status == "passed":
                survived.append(m)
                print(f"SURVIVED {m['module']}:{m['line']} {m['operator']} (occurrence {m['occurrence']}, in "
                      f"{m['definition']})")
            print(f"[{k}/{len(sample)}] {m['module']}:{m['line']} {m['operator']}: {status}", file=sys.stderr)
        n = len(sample)
        score = (n - len(survived)) / n if n else float("nan")
        print(f"mutation_score={score:.4g} mutants={n} survived={len(survived)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
