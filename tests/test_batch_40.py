"""Issue 5's overnight-batch scenario at full size: 40 trials (39 copies of the sample and one corrupted file),
the CLI process killed with SIGKILL halfway, rerun with --resume: nothing done is recomputed and every numeric
table is byte-identical to an uninterrupted run's. Slow (two 40-trial batches): run with --run-slow."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mocap_id import sample
from mocap_id.app.batch import run_batch

_CLI = Path(sys.executable).parent / "mocap-id"
N_SUBJECTS, PER_SUBJECT = 4, 10  # 40 trials
BROKEN = ("S03", "walk07")


def make(root: Path) -> Path:
    data = sample.path("Gait.c3d").read_bytes()
    text = []
    for s in range(N_SUBJECTS):
        sid = f"S{s + 1:02d}"
        (root / sid).mkdir(parents=True)
        for k in range(PER_SUBJECT):
            stem = f"walk{k + 1:02d}"
            body = data[: len(data) // 3] if (sid, stem) == BROKEN else data
            (root / sid / f"{stem}.c3d").write_bytes(body)
        text.append(f'[[subjects]]\nid = "{sid}"\nheight_m = {1.60 + 0.05 * s:.2f}\nmass_kg = {58.0 + 5 * s:.1f}\n'
                    f'sex = "average"\nside = "none"\ntrials = ["{sid}/*.c3d"]\n')
    m = root / "manifest.toml"
    m.write_text("\n".join(text), encoding="utf-8")
    return m


def numeric(out: Path) -> dict[str, bytes]:
    files = sorted(out.glob("*/*/tables/*.csv")) + sorted(out.glob("*/*/*.sto"))
    files += [out / "cohort.csv", out / "cohort_cycles.csv"]
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in files}


@pytest.mark.slow
def test_forty_trials_one_corrupted_killed_halfway_and_resumed(tmp_path):
    a = tmp_path / "a"
    a.mkdir()
    ref = run_batch(make(a), a / "out", workers=2)
    assert ref.counts["ok"] == 39 and ref.counts["failed"] == 1
    assert (ref.failures[0].subject_id, ref.failures[0].stem) == BROKEN
    assert (a / "out" / "cohort.html").is_file()

    b = tmp_path / "b"
    b.mkdir()
    m = make(b)
    out = b / "out"
    args = [str(_CLI), "batch", str(m), "--out", str(out), "--workers", "2", "-q"]
    proc = subprocess.Popen(args, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 600
    while len(list(out.glob("*/*/summary.json"))) < 15 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert proc.poll() is None, "the batch finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # the whole process group: CLI, pool workers, reader workers
    proc.wait(timeout=60)
    done_before = {p.parent for p in out.glob("*/*/summary.json")}
    assert 15 <= len(done_before) < 39
    r = subprocess.run(args + ["--resume", "--json"], capture_output=True, text=True, encoding="utf-8",
                       timeout=1200)
    assert r.returncode == 0, r.stderr  # a recorded trial failure is not a batch failure
    s = json.loads(r.stdout)
    assert s["counts"]["ok"] == 39 and s["counts"]["failed"] == 1
    # what finished before the kill is reused, not recomputed (a trial killed while being written is redone)
    assert s["counts"]["reused"] >= len(done_before) - 2 and s["counts"]["computed"] <= 39 - len(done_before) + 2
    assert numeric(out) == numeric(a / "out")
