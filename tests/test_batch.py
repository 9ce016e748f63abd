"""Batch runs (mocap_id.app.batch): failures isolated (a bad file, a worker process that dies), resume after a kill
or a deleted result recomputes only what is missing and gives byte-identical tables, bad manifests are refused
naming file, row and field, the CLI's exit codes, and a real Dask LocalCluster where dask is installed."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mocap_id import sample
from mocap_id.app.batch import run_batch, run_trial
from mocap_id.errors import MissingFieldError, MissingFileError, MocapIdError, ValidationError
from mocap_id.io.manifest import load_manifest

_CLI = Path(sys.executable).parent / "mocap-id"

SUBJECTS = """
[[subjects]]
id = "S01"
height_m = 1.67
mass_kg = 64.0
sex = "average"
side = "none"
trials = ["S01/*.c3d"]

[[subjects]]
id = "S02"
height_m = 1.75
mass_kg = 72.5
sex = "male"
side = "none"
trials = ["S02/walk1.c3d", "S02/walk2.c3d", "S02/walk3.c3d"]
[subjects.virtual_socket]
side = "left"
segment = "shank"
fraction = 0.4

[[subjects]]
id = "S03"
height_m = 1.60
mass_kg = 58.0
sex = "female"
side = "none"
trials = ["S03/*.c3d"]
"""


def make_batch(root: Path, layout: dict[str, list[str]], corrupt: tuple[str, ...] = (), text: str = SUBJECTS) -> Path:
    """Copies of the sample Gait.c3d in ``root/<subject>/<name>.c3d``; ``corrupt`` ones cut in half."""
    data = sample.path("Gait.c3d").read_bytes()
    for sid, names in layout.items():
        (root / sid).mkdir(parents=True, exist_ok=True)
        for n in names:
            body = data[: len(data) // 2] if f"{sid}/{n}" in corrupt else data
            (root / sid / f"{n}.c3d").write_bytes(body)
    m = root / "manifest.toml"
    m.write_text(text, encoding="utf-8")
    return m


LAYOUT = {"S01": ["walk1", "walk2", "walk3"], "S02": ["walk1", "walk2", "walk3"], "S03": ["walk1", "broken"]}
CORRUPT = ("S03/broken",)


def numeric_files(out: Path) -> dict[str, bytes]:
    """Every numeric table of a batch: the result CSV and .sto files and the cohort table."""
    files = sorted(out.glob("*/*/tables/*.csv")) + sorted(out.glob("*/*/*.sto"))
    files += [out / "cohort.csv", out / "cohort_cycles.csv"]
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in files}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch")
    m = make_batch(root, LAYOUT, CORRUPT)
    summary = run_batch(m, root / "out", workers=2)
    return m, root / "out", summary


def test_a_corrupted_file_is_one_recorded_failure_and_the_rest_finish(uninterrupted):
    _, out, b = uninterrupted
    assert b.counts == {"trials": 8, "ok": 7, "failed": 1, "pending": 0, "reused": 0, "computed": 7}
    (f,) = b.failures
    assert (f.subject_id, f.stem, f.error_type) == ("S03", "broken", "InputFileError")
    assert "broken.c3d" in f.error_message and "truncated" in f.error_message
    assert not (out / "S03" / "broken").exists()
    assert (out / "S03" / "walk1" / "summary.json").is_file()
    rec = json.loads((out / "batch_summary.json").read_text(encoding="utf-8"))
    assert rec["state"] == "finished" and rec["counts"]["failed"] == 1
    failed = [t for t in rec["trials"] if t["status"] == "failed"]
    assert failed[0]["error_type"] == "InputFileError" and failed[0]["out"] == "S03/broken"
    assert "InputFileError" in (out / "batch_summary.csv").read_text(encoding="utf-8")
    import pandas as pd

    cohort = pd.read_csv(out / "cohort.csv")
    assert list(cohort["subject_id"]) == ["S01"] * 3 + ["S02"] * 3 + ["S03"]
    # docs/FORMATS.md §Tolerances row 1: the equivalence holds in every trial (sum of ~1e-13 terms; 1e-9 is
    # that row's bound)
    assert cohort["equivalence_max_abs_Nm"].max() <= 1e-9
    assert {"hip_r_max_Nm_per_kg", "speed_m_s_l_mean", "stride_length_m_si_pct"} <= set(cohort.columns)
    # different body masses: the same torques in N·m, scaled per kg by each subject's mass
    s1, s2 = cohort.iloc[0], cohort.iloc[3]
    assert s1["body_mass_kg"] == 64.0 and s2["body_mass_kg"] == 72.5
    cycles = pd.read_csv(out / "cohort_cycles.csv")
    assert set(cycles["side"]) == {"l", "r"} and cycles.groupby(["subject_id", "trial"]).ngroups == 7
    assert {"percent", "knee_r_torque_mean", "knee_r_torque_sd", "n_strides"} <= set(cycles.columns)
    assert b.cohort["n_subjects"] == 3 and b.cohort["trials_per_subject"] == {"S01": 3, "S02": 3, "S03": 1}


class Stop(Exception):
    pass


def test_killed_batch_resumes_only_what_is_missing_byte_identical(uninterrupted, tmp_path):
    _, out_a, _ = uninterrupted
    m = make_batch(tmp_path, LAYOUT, CORRUPT)
    seen = []

    def stop_after_three(record, done, total):
        if record.status == "ok":
            seen.append(record.out)
        if len(seen) == 3:
            raise Stop

    with pytest.raises(Stop):
        run_batch(m, tmp_path / "out", workers=2, progress=stop_after_three)
    rec = json.loads((tmp_path / "out" / "batch_summary.json").read_text(encoding="utf-8"))
    assert rec["state"] == "interrupted"
    done_before = {t["out"] for t in rec["trials"] if t["status"] == "ok"}
    assert set(seen) <= done_before and len(done_before) >= 3

    b = run_batch(m, tmp_path / "out", workers=2, resume=True)
    assert b.counts["ok"] == 7 and b.counts["failed"] == 1
    assert {r.out for r in b.records if r.reused} == done_before
    assert b.counts["computed"] == 7 - len(done_before)

    # a deleted result folder: only that one is recomputed (the failed trial is retried and fails again)
    shutil.rmtree(tmp_path / "out" / "S02" / "walk2")
    b2 = run_batch(m, tmp_path / "out", workers=2, resume=True)
    assert [r.out for r in b2.records if r.status == "ok" and not r.reused] == ["S02/walk2"]
    assert b2.counts["failed"] == 1

    # a changed input file invalidates its entry (same path, new content)
    p = tmp_path / "S01" / "walk3.c3d"
    data = p.read_bytes()
    p.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))  # the last byte of a 512-byte block: padding
    b3 = run_batch(m, tmp_path / "out", workers=1, resume=True)
    assert [r.out for r in b3.records if r.status == "ok" and not r.reused] == ["S01/walk3"]

    # every numeric table equals the uninterrupted batch's, byte for byte (the input paths differ, so the
    # summaries do too; the tables do not depend on them)
    a, c = numeric_files(out_a), numeric_files(tmp_path / "out")
    assert sorted(a) == sorted(c) and len(a) > 7 * 10
    assert [k for k in a if a[k] != c[k]] == []


def die_on_walk2(job):
    """A worker task that kills its own process (no exception, no cleanup) for S01/walk2."""
    if job["folder"].replace(os.sep, "/").endswith("S01/walk2"):
        os._exit(13)
    return run_trial(job)


def test_a_worker_process_that_dies_is_recorded_and_the_others_finish(tmp_path):
    text = SUBJECTS.split('[[subjects]]\nid = "S03"')[0].replace(', "S02/walk2.c3d", "S02/walk3.c3d"', "")
    m = make_batch(tmp_path, {"S01": ["walk1", "walk2", "walk3"], "S02": ["walk1"]}, text=text)
    b = run_batch(m, tmp_path / "out", workers=2, _task=die_on_walk2)
    assert b.counts["ok"] == 3 and b.counts["failed"] == 1, b.to_text()
    (f,) = b.failures
    assert f.out == "S01/walk2" and f.error_type == "WorkerProcessDied"
    assert all((tmp_path / "out" / r.out / "summary.json").is_file() for r in b.records if r.status == "ok")
    # the dead worker's half-written temporary folder never looks like a result
    assert not (tmp_path / "out" / "S01" / "walk2").exists()


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_bad_manifests_name_the_file_the_row_and_the_field(tmp_path):
    make_batch(tmp_path, {"S01": ["walk1"]}, text="")
    good = SUBJECTS.split('[[subjects]]\nid = "S02"')[0]
    cases = [
        (good.replace("mass_kg = 64.0\n", ""), MissingFieldError, ["subject 'S01'", "mass_kg"]),
        (good.replace('sex = "average"', 'sex = "robot"'), ValidationError, ["subject 'S01'", "'sex'", "robot"]),
        (good.replace("S01/*.c3d", "S09/*.c3d"), MissingFileError, ["subject 'S01'", "S09/*.c3d", "matches no"]),
        (good.replace("S01/*.c3d", "S01/walk9.c3d"), MissingFileError, ["S01/walk9.c3d", "does not exist"]),
        (good.replace('side = "none"', 'side = "none"\nprosthesis = "no-such-leg"'), MissingFileError,
         ["prosthesis", "no-such-leg"]),
        (good + good, ValidationError, ["'S01'", "repeated"]),
        (good.replace('id = "S01"', 'id = "../S01"'), ValidationError, ["entry 1", "'id'"]),
        (good.replace("height_m = 1.67", "height_cm = 167"), ValidationError, ["height_cm"]),
    ]
    for k, (text, err, words) in enumerate(cases):
        m = write(tmp_path / f"bad{k}.toml", text)
        with pytest.raises(err) as ei:
            load_manifest(m)
        msg = str(ei.value)
        assert f"bad{k}.toml" in msg and all(w in msg for w in words), (k, msg)
    header = "subject_id,height_m,mass_kg,sex,side,trials\n"
    csv_cases = [
        (header + "S01,1.67,64,average,none,S01/walk1.c3d\nS02,1.7,,male,none,S01/walk1.c3d\n", MissingFieldError,
         ["line 3", "subject 'S02'", "mass_kg"]),
        (header + "S01,1.67,sixty,average,none,S01/walk1.c3d\n", ValidationError, ["line 2", "mass_kg", "sixty"]),
        (header + "S01,1.67,64,average,none,S01/walk1.c3d\nS01,1.67,65,average,none,S01/walk1.c3d\n",
         ValidationError, ["line 3", "mass_kg", "disagrees"]),
        ("subject_id,height_m,mass_kg,sex,side\n", MissingFieldError, ["line 1", "trials"]),
        (header.replace("side,", "side,colour,") + "S01,1.67,64,average,none,red,x.c3d\n", ValidationError,
         ["colour"]),
    ]
    for k, (text, err, words) in enumerate(csv_cases):
        m = write(tmp_path / f"bad{k}.csv", text)
        with pytest.raises(err) as ei:
            load_manifest(m)
        msg = str(ei.value)
        assert f"bad{k}.csv" in msg and all(w in msg for w in words), (k, msg)
    with pytest.raises(MocapIdError, match="expected a .toml or .csv"):
        load_manifest(write(tmp_path / "m.txt", "x"))


def test_csv_manifest_one_row_per_trial_or_per_subject(tmp_path):
    make_batch(tmp_path, {"S01": ["walk1", "walk2"], "S02": ["walk1"]}, text="")
    m = write(tmp_path / "m.csv", "subject_id,height_m,mass_kg,sex,side,virtual_socket_side,trials\n"
              "S01,1.67,64,average,none,left,S01/walk1.c3d\n"
              "S01,,,,,,S01/walk2.c3d\n"
              "S02,1.8,80,male,none,,S02/*.c3d;S01/walk2.c3d\n")
    man = load_manifest(m)
    assert [(s.id, [t.relative_to(tmp_path).as_posix() for t in s.trials]) for s in man.subjects] == [
        ("S01", ["S01/walk1.c3d", "S01/walk2.c3d"]), ("S02", ["S02/walk1.c3d", "S01/walk2.c3d"])]
    assert man.subjects[0].definition["virtual_socket"] == {"side": "left"}
    # a subject's own table files are relative to the manifest, like its trials
    t = write(tmp_path / "m.toml", SUBJECTS.split('[[subjects]]\nid = "S02"')[0]
              + '[subjects.tables]\nuser_table = "tables/lab.csv"\n')
    assert load_manifest(t).subjects[0].definition["tables"]["user_table"] == str(tmp_path / "tables" / "lab.csv")
    # two trials with the same stem would share an output folder
    bad = write(tmp_path / "dup.csv", "id,height_m,mass_kg,sex,side,trial\n"
                "S02,1.8,80,male,none,S02/walk1.c3d;S01/walk1.c3d\n")
    with pytest.raises(ValidationError, match="same stem 'walk1'"):
        load_manifest(bad)


def cli(*args, cwd):
    assert _CLI.exists(), "the mocap-id console script is not installed: run `pip install -e .` first"
    return subprocess.run([str(_CLI), *args], capture_output=True, text=True, encoding="utf-8", cwd=cwd,
                          timeout=300)


def test_cli_batch_exit_codes_and_json(tmp_path):
    text = SUBJECTS.split('[[subjects]]\nid = "S02"')[0]
    m = make_batch(tmp_path, {"S01": ["walk1", "bad"]}, corrupt=("S01/bad",), text=text)
    r = cli("batch", str(m), "--workers", "1", "--out", str(tmp_path / "o"), "--json", cwd=tmp_path)
    # decided: a batch that ran exits 0 even with failed trials (they are counted and recorded)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["counts"]["ok"] == 1 and d["counts"]["failed"] == 1 and d["state"] == "finished"
    assert (tmp_path / "o" / "S01" / "walk1" / "summary.json").is_file()
    r = cli("batch", str(m), "--resume", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 0 and "1 failed" in r.stdout and "1 reused" in r.stdout, r.stdout
    # a bad manifest: exit 1, one line naming file and field, nothing written
    bad = write(tmp_path / "bad.toml", text.replace('sex = "average"', 'sex = "robot"'))
    r = cli("batch", str(bad), "--out", str(tmp_path / "o2"), cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    (line,) = [x for x in r.stderr.splitlines() if x.strip()]
    assert line.startswith("mocap-id: error:") and "bad.toml" in line and "'sex'" in line
    assert not (tmp_path / "o2").exists()
    assert cli("batch", str(m), "--workers", "0", cwd=tmp_path).returncode == 2


def test_dask_local_cluster_gives_the_same_tables(uninterrupted, tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is not installed (optional extra)")
    m, out_a, _ = uninterrupted
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        b = run_batch(m, tmp_path / "out", scheduler=cluster.scheduler_address)
    assert b.counts["ok"] == 7 and b.counts["failed"] == 1 and b.backend.startswith("dask")
    a, c = numeric_files(out_a), numeric_files(tmp_path / "out")
    assert sorted(a) == sorted(c) and [k for k in a if a[k] != c[k]] == []


def test_dask_missing_is_a_clear_error(tmp_path, monkeypatch):
    if "distributed" in sys.modules or _importable("distributed"):
        pytest.skip("dask.distributed is installed; this checks the message without it")
    m = make_batch(tmp_path, {"S01": ["walk1"]}, text=SUBJECTS.split('[[subjects]]\nid = "S02"')[0])
    with pytest.raises(ValidationError, match=r"dask\[distributed\]"):
        run_batch(m, tmp_path / "out", scheduler="tcp://127.0.0.1:1")


def _importable(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None


def test_the_main_process_of_a_batch_loads_no_dynamics(tmp_path):
    """The main process only hands trials to its workers and tabulates what they wrote: loading scipy and
    pinocchio there (~1 s, serial before the pool starts) was pure overhead. Checked in a fresh interpreter,
    through a whole batch with its cohort report."""
    text = SUBJECTS.split('[[subjects]]\nid = "S02"')[0]
    m = make_batch(tmp_path, {"S01": ["walk1", "walk2"]}, text=text)
    code = ("import sys\n"
            "from mocap_id.app.batch import run_batch\n"
            f"b = run_batch({str(m)!r}, {str(tmp_path / 'out')!r}, workers=1)\n"
            "assert b.counts['ok'] == 2 and b.cohort['report']['pdf'] == 'cohort.pdf', b.to_text()\n"
            "print('LOADED=' + ','.join(k for k in ('scipy', 'pinocchio', 'ezc3d') if k in sys.modules))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path,
                       encoding="utf-8")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "LOADED=", r.stdout


def test_cohort_table_takes_a_joint_without_valid_frames(tmp_path):
    """A joint whose every frame is invalid has no peak (``null`` in summary.json): its cohort cells are empty,
    and the other joints are still tabulated."""
    import json

    from mocap_id.app.batch import TrialRecord, cohort_table

    folder = tmp_path / "S01" / "walk"
    folder.mkdir(parents=True)
    peaks = {"hip_l": None, "knee_l": {"max_Nm": 40.0, "min_Nm": -20.0, "max_Nm_per_kg": 0.6,
                                        "min_Nm_per_kg": -0.3}}
    (folder / "summary.json").write_text(json.dumps({"subject": {"mass_kg": 66.0}, "peak_torques": peaks,
                                                     "equivalence_max_abs_Nm": {"knee_r": 1e-13}}))
    rec = TrialRecord(subject_id="S01", trial=str(tmp_path / "walk.c3d"), stem="walk", status="ok",
                      out="S01/walk")
    df = cohort_table(tmp_path, [rec])
    assert df.loc[0, "knee_l_max_Nm"] == 40.0
    assert df["hip_l_max_Nm"].isna().all()
