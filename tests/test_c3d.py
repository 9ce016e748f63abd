"""mocap_id.io.c3d: the shared C3D files, hostile input, and the writer round trip.

The shared files live in ``../shared/data`` beside the repository (see its README.md for what each holds);
tests that need them skip when the folder is absent (a fresh clone). Everything else builds its own files.
"""

from __future__ import annotations

import os
import signal
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from mocap_id.errors import InputFileError, MissingFieldError, MissingFileError, MocapIdError, ValidationError
from mocap_id.io import c3d as c3dmod
from mocap_id.io.c3d import (
    C3DWarning,
    load_channel_map,
    read_c3d,
    require_channels,
    require_markers,
    write_c3d,
)
from mocap_id.io.c3d import prepass as c3d_prepass
from mocap_id.io.c3d import worker as c3d_worker
from mocap_id.io.trial import Event, ForcePlate, Trial

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def shared(rel: str) -> Path:
    path = DATA / rel
    if not path.exists():
        pytest.skip(f"{path} is not available (../shared/data is absent, e.g. in a fresh clone)")
    return path


def read(path, **kwargs) -> tuple[Trial, list[str]]:
    """read_c3d, returning the C3DWarning messages it emitted."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trial = read_c3d(path, **kwargs)
    return trial, [str(w.message) for w in caught if issubclass(w.category, C3DWarning)]


def assert_plates_physical(trial: Trial, min_load_N: float = 100.0) -> int:
    """Loaded plates push the body up, the COP lies on the plate and the free moment is along its normal.

    Each check fails if the reaction sign, the length unit or the plate geometry were mishandled. The COP
    margin is 5 mm: corners are digitised and the COP of a real plate is accurate to a few mm. Returns the
    number of plates that were loaded.
    """
    n_loaded = 0
    for plate, meta in zip(trial.force_plates, trial.metadata["plates"], strict=True):
        if plate.corners is None:
            continue
        up = np.asarray(meta["up_vector"])
        vertical = plate.force @ up
        loaded = vertical >= min_load_N
        if not loaded.any():
            continue
        n_loaded += 1
        contact = np.abs(vertical) >= plate.threshold_N
        assert np.mean(vertical[contact] > 0) > 0.95, f"{plate.name}: the ground pulls the body down"
        lo, hi = plate.corners.min(axis=0) - 0.005, plate.corners.max(axis=0) + 0.005
        inside = np.all((plate.cop[loaded] >= lo) & (plate.cop[loaded] <= hi), axis=1)
        assert inside.mean() > 0.99, f"{plate.name}: COP off the plate ({inside.mean():.3f} inside)"
        assert np.all(np.isnan(plate.cop[~contact]))
        free = plate.free_moment[loaded]
        tangential = free - np.outer(free @ up, up)
        # ezc3d builds Tz as R @ (0, 0, tz): only rounding (1e-12 of the moment scale) leaves the normal
        assert np.abs(tangential).max() <= 1e-9 * max(1.0, np.abs(free).max())
    return n_loaded


# ------------------------------------------------------------------------------------------------------------
# The shared C3D files, one by one, against data/README.md
# ------------------------------------------------------------------------------------------------------------


def test_gait_c3d_rates_markers_plates_and_units():
    import ezc3d

    path = shared("gait-c3d/Gait.c3d")
    trial, warns = read(path)
    m = trial.metadata
    assert m["point_rate_Hz"] == 100.0 and trial.n_frames == 487 and m["frames_promised"] == 487
    assert m["processor"] == "DEC"  # exercises the DEC float decoding of the pre-pass
    assert len(trial.markers) == 33 and m["point_units"] == "mm"
    assert m["axis_hints"]["Y_SCREEN"] == "+Z" and m["axis_hints"]["plate_up"] == ["+Z"]
    assert m["plate_types"] == [4, 4] and m["n_plates"] == 2
    assert m["analog_rate_Hz"] == 1000.0 and len(trial.analogs) == 28 and trial.analog_time.size == 4870
    assert trial.events == ()
    assert np.allclose(trial.time, np.arange(487) / 100.0, rtol=0, atol=1e-12)
    # repeated labels (RKNE, RANK, LKNE, LANK, RFOO, LFOO) are renamed deterministically, with a warning
    for label in ("RKNE", "RKNE_2", "RANK_2", "LKNE_2", "LANK_2", "RFOO_2", "LFOO_2"):
        assert label in trial.markers
    assert any("RKNE" in w and "renamed" in w for w in warns)
    # mm -> m and invalid samples -> NaN, against ezc3d's own numbers (exact: one multiplication)
    c = ezc3d.c3d(str(path))
    labels = c["parameters"]["POINT"]["LABELS"]["value"]
    raw = c["data"]["points"][:3, labels.index("RASI"), :].T
    np.testing.assert_allclose(trial.markers["RASI"], raw / 1000.0, rtol=1e-15, atol=0)
    assert np.isnan(trial.markers["RASI"]).any() == np.isnan(raw).any()
    # analogs: N stays, N·mm becomes N·m
    alabels = c["parameters"]["ANALOG"]["LABELS"]["value"]
    j = alabels.index("M1X")
    assert trial.analog_units["M1X"] == "N.m" and trial.analog_units["F1X"] == "N"
    np.testing.assert_allclose(trial.analogs["M1X"], c["data"]["analogs"][0, j] * 1e-3, rtol=1e-15)
    assert m["manufacturer"]["company"] == "Motion Analysis Corp."
    assert assert_plates_physical(trial) == 2


def test_qualisys_events_frames_and_origin_warning():
    trial, warns = read(shared("c3d-vendor-corpus/Qualisys.c3d"))
    m = trial.metadata
    assert m["point_rate_Hz"] == 200.0 and trial.n_frames == 340 and len(trial.markers) == 55
    # header words are 1-based (705-1044); README's 704-1043 is ezc3d's 0-based count; t = (frame - 1) / rate
    assert (m["first_frame"], m["last_frame"]) == (705, 1044)
    assert trial.time[0] == pytest.approx(704 / 200.0, abs=1e-12)
    assert m["plate_types"] == [2, 2] and m["axis_hints"]["plate_up"] == ["+Z"]
    expected = [("LHS", 3.590), ("RTO", 3.685), ("RHS", 4.050), ("LTO", 4.160), ("LHS", 4.535),
                ("RTO", 4.650), ("RHS", 5.030)]
    assert [e.label for e in trial.events] == [lab for lab, _ in expected]
    # EVENT:TIMES are 32-bit floats: 5.03 s is stored to within 2.4e-7 s
    np.testing.assert_allclose([e.time for e in trial.events], [t for _, t in expected], rtol=0, atol=1e-6)
    assert all(trial.time[0] <= e.time <= trial.time[-1] for e in trial.events)
    assert m["events_from"] == "EVENT" and all(e.source == "file" for e in trial.events)
    # QTM writes ORIGIN with z > 0 (AMTI's own sign): detected, reported, read negated
    assert [p["origin_sign_corrected"] for p in m["plates"]] == [True, True]
    assert sum("FORCE_PLATFORM:ORIGIN" in w for w in warns) == 2
    assert all(p["origin_used_m"][2] < 0 for p in m["plates"])
    assert m["manufacturer"]["company"] == "Qualisys"
    assert assert_plates_physical(trial) == 2


def test_bts_six_type2_plates_y_up():
    trial, warns = read(shared("c3d-vendor-corpus/BTS.c3d"))
    m = trial.metadata
    assert m["point_rate_Hz"] == 100.0 and m["plate_types"] == [2] * 6
    assert m["axis_hints"]["Y_SCREEN"] == "+Y" and m["axis_hints"]["plate_up"] == ["+Y"]
    assert m["analog_units_not_si"] and set(m["analog_units_not_si"].values()) == {"mV"}
    assert any("not SI" in w for w in warns)
    assert assert_plates_physical(trial) == 3  # three of the six plates are stepped on


def test_kistler_forces_only_type3_mm_guess_and_action_sign():
    trial, warns = read(shared("c3d-vendor-corpus/Kistler.c3d"))
    m = trial.metadata
    assert trial.markers == {} and m["n_points"] == 0
    assert m["plate_types"] == [3, 3]
    assert m["point_rate_Hz"] == pytest.approx(60.0)  # POINT:RATE is 0: ANALOG:RATE 600 / 10 per frame
    assert any("POINT:RATE" in w for w in warns)
    # POINT:UNITS is missing; ezc3d assumes m, the 600-unit plate says mm
    assert [p["position_unit_guessed"] for p in m["plates"]] == ["mm", "mm"]
    # this Kistler file stores the force on the plate: the reader negates it
    assert [p["stored_force"] for p in m["plates"]] == ["action", "action"]
    assert assert_plates_physical(trial) == 2
    with pytest.raises(MissingFieldError, match="no marker"):
        require_markers(trial)


def test_fp_type1_points_in_metres_and_implausible_corners():
    import ezc3d

    path = shared("c3d-vendor-corpus/FP_Type1.c3d")
    trial, warns = read(path)
    m = trial.metadata
    assert m["point_units"] == "m" and m["plate_types"] == [1, 1, 1, 1]
    c = ezc3d.c3d(str(path))
    np.testing.assert_array_equal(trial.markers["sacrum"], c["data"]["points"][:3, 0, :].T)  # m: not scaled
    # plates 2-4 have corners like 1e10 m in the file: refused (NaN), never silently used
    assert [p["corners_valid"] for p in m["plates"]] == [True, False, False, False]
    for plate in trial.force_plates[1:]:
        assert plate.corners is None and np.all(np.isnan(plate.force))
    assert sum("CORNERS" in w for w in warns) == 3


def test_fp_type3_two_frames():
    trial, _ = read(shared("c3d-vendor-corpus/FP_Type3.c3d"))
    assert trial.n_frames == 2 and trial.metadata["plate_types"] == [3, 3]
    fz = trial.force_plates[0].force @ np.asarray(trial.metadata["plates"][0]["up_vector"])
    assert np.all(fz > 880)  # someone stands on plate 1 (886-887 N), pushed up by the ground


def test_vicon_no_plates():
    trial, _ = read(shared("c3d-vendor-corpus/Vicon.c3d"))
    assert trial.force_plates == () and trial.metadata["n_plates"] == 0
    assert len(trial.markers) == 51 and trial.metadata["point_rate_Hz"] == 100.0
    assert trial.metadata["manufacturer"]["company"] == "Vicon"


def test_optotrak_is_truncated_and_per_point_units():
    path = shared("c3d-vendor-corpus/Optotrak.c3d")
    # the header promises 1149 frames; the 28640-byte file holds 29 of them
    with pytest.raises(InputFileError, match=r"frames 1-1149.*holds 29"):
        read_c3d(path)
    trial, warns = read(path, allow_truncated=True)
    m = trial.metadata
    assert m["point_rate_Hz"] == 30.0 and trial.n_frames == 29 and len(trial.markers) == 54
    assert m["point_units"] == ["mm"] * 54  # Optotrak writes UNITS once per point
    assert m["frames_promised"] == 1149 and m["frames_read"] == 29
    assert any("truncated" in w for w in warns)
    finite = np.concatenate([v[np.isfinite(v)] for v in trial.markers.values()])
    assert 0.01 < np.abs(finite).max() < 10  # metres, not mm


def test_rotation_example_has_no_markers_and_refuses_kinematics():
    trial, _ = read(shared("c3d-vendor-corpus/C3DRotationExample.c3d"))
    assert trial.markers == {} and trial.n_frames == 340 and trial.metadata["point_rate_Hz"] == 85.0
    assert trial.metadata["rotations"] == {"count": 21, "frames": 340}
    with pytest.raises(MissingFieldError, match=r"C3DRotationExample\.c3d.*no marker.*21 rotation"):
        require_markers(trial)


def test_read_notworking2_regression_file():
    trial, _ = read(shared("c3d-vendor-corpus/read_NOTworking2.c3d"))
    assert trial.metadata["point_rate_Hz"] == 25.0 and trial.n_frames == 670 and len(trial.markers) == 23


def test_sample01_header_events_and_analog_scaling_from_raw_bytes():
    path = shared("c3d-org-samples/Sample01_Eb015pi.c3d")
    trial, warns = read(path)
    m = trial.metadata
    assert m["point_rate_Hz"] == 50.0 and m["plate_types"] == [2, 2] and m["data_format"] == "integer"
    # no EVENT group: the header's events are used
    assert m["events_from"] == "header"
    assert [e.label for e in trial.events] == ["RIC", "RHS", "RTO"]
    np.testing.assert_allclose([e.time for e in trial.events], [2.72, 5.40, 7.32], atol=1e-6)  # float32
    # ezc3d applies (raw - OFFSET) * SCALE * GEN_SCALE: decode frame 1 of this Intel integer file by hand
    raw = np.frombuffer(path.read_bytes()[(11 - 1) * 512:][: 2 * (4 * 26 + 4 * 16)], dtype="<i2")
    first = raw[4 * 26:4 * 26 + 16].astype(float)  # first analog subframe, 16 channels
    scale = np.array([-0.86, -0.884, -1.488, -239.36, -227.74, -92.9])  # ANALOG:SCALE of FX1..MZ1
    expected = (first[:6] - 2048) * scale * 0.5  # OFFSET 2048, GEN_SCALE 0.5
    got = [trial.analogs[k][0] for k in ("FX1", "FY1", "FZ1")] + \
          [trial.analogs[k][0] * 1e3 for k in ("MX1", "MY1", "MZ1")]  # ntmm -> N.m
    np.testing.assert_allclose(got, expected, rtol=1e-6)  # SCALE is stored as float32
    assert trial.analog_units["FX1"] == "N" and trial.analog_units["MX1"] == "N.m"  # 'nt', 'ntmm'
    # the plates carry a ~20-30 N offset in the frames FORCE_PLATFORM:ZERO calls unloaded: removed (issue 12
    # item 4, as Visual3D does) and recorded, so no warning any more
    assert not any("FORCE_PLATFORM:ZERO" in w for w in warns)
    base = [p["baseline_vertical_N"] for p in m["plates"]]
    np.testing.assert_allclose(base, [21.6, 30.5], atol=0.05)  # medians over the ZERO frames, as read
    assert all(p["zero_baseline"]["force_N"][2] > 20 for p in m["plates"])  # their means, subtracted
    assert assert_plates_physical(trial) == 2


def test_sample02_wrong_origin_sign_is_detected_and_corrected():
    trial, warns = read(shared("c3d-org-samples/Sample02_pc_real.c3d"))
    plates = trial.metadata["plates"]
    assert [p["origin_as_written"][2] > 0 for p in plates] == [True, True]
    assert [p["origin_sign_corrected"] for p in plates] == [True, True]
    np.testing.assert_allclose(plates[0]["origin_used_m"], [-4.4e-3, 1.9e-3, -21.6e-3], atol=1e-7)
    assert sum("ORIGIN" in w and "z > 0" in w for w in warns) == 2
    assert trial.metadata["analogs_not_on_plates"] == ["CH7", "CH8", "CH15", "CH16"]  # the "ghost" inputs
    assert assert_plates_physical(trial) == 2


def test_every_shared_file_loads_or_raises_a_specific_error():
    files = sorted(DATA.glob("*/*.c3d")) if DATA.exists() else []
    if not files:
        pytest.skip(f"no C3D files under {DATA}")
    for path in files:
        try:
            trial, _ = read(path)
        except InputFileError as exc:
            assert path.name in str(exc)
            continue
        assert isinstance(trial, Trial) and trial.metadata["file"] == str(path)
        assert trial.time.shape == (trial.n_frames,)
        assert all(v.shape == (trial.n_frames, 3) for v in trial.markers.values())
        assert all(v.shape == trial.analog_time.shape for v in trial.analogs.values())


# ------------------------------------------------------------------------------------------------------------
# Hostile input: the pre-pass, the worker, and fuzzing
# ------------------------------------------------------------------------------------------------------------


def test_truncated_copy_names_promised_and_held_frames(tmp_path):
    src = shared("gait-c3d/Gait.c3d").read_bytes()
    half = tmp_path / "half.c3d"
    half.write_bytes(src[: len(src) // 2])
    with pytest.raises(InputFileError, match=r"half\.c3d.*frames 1-487.*holds 240"):
        read_c3d(half)
    trial, warns = read(half, allow_truncated=True)
    assert trial.n_frames == 240 and any("truncated" in w for w in warns)


def test_text_file_renamed_zero_byte_short_and_missing(tmp_path):
    text = tmp_path / "notes.c3d"
    text.write_text("# just some text\n" * 100)
    with pytest.raises(InputFileError, match=r"notes\.c3d.*not a C3D file"):
        read_c3d(text)
    empty = tmp_path / "empty.c3d"
    empty.write_bytes(b"")
    with pytest.raises(InputFileError, match=r"empty\.c3d.*empty \(0 bytes\)"):
        read_c3d(empty)
    short = tmp_path / "short.c3d"
    short.write_bytes(b"\x02\x50" + b"\x00" * 298)
    with pytest.raises(InputFileError, match="shorter than the 512-byte"):
        read_c3d(short)
    with pytest.raises(MissingFileError, match="does not exist"):
        read_c3d(tmp_path / "absent.c3d")


def test_bad_processor_byte_and_damaged_parameter_record(tmp_path):
    src = bytearray(shared("gait-c3d/Gait.c3d").read_bytes())
    bad = bytearray(src)
    bad[512 + 3] = 0  # processor type byte of the parameter section (block 2)
    (tmp_path / "proc.c3d").write_bytes(bad)
    with pytest.raises(InputFileError, match="processor type 0"):
        read_c3d(tmp_path / "proc.c3d")
    damaged = bytearray(src)
    damaged[3394] = 182  # ANALOG:LABELS declares 182 dimensions: ezc3d 1.7 segfaults on it
    (tmp_path / "dims.c3d").write_bytes(damaged)
    with pytest.raises(InputFileError, match="damaged parameter section.*LABELS.*182 dimensions"):
        read_c3d(tmp_path / "dims.c3d")


def _bypass_parameter_checks(monkeypatch):
    """Let a damaged parameter section through the pre-pass so that ezc3d itself meets it (in the worker)."""
    monkeypatch.setattr(c3d_prepass, "_walk_parameters", lambda buf, base, processor: ({}, False, None))


def test_ezc3d_segfault_is_contained_and_the_next_read_works(tmp_path, monkeypatch):
    gait = shared("gait-c3d/Gait.c3d")
    damaged = bytearray(gait.read_bytes())
    damaged[3394] = 182  # the segfault found by fuzzing ezc3d 1.7.2
    (tmp_path / "segv.c3d").write_bytes(damaged)
    _bypass_parameter_checks(monkeypatch)
    with pytest.raises(InputFileError, match=r"ezc3d crashed.*segv\.c3d|exited with code.*segv\.c3d"):
        read_c3d(tmp_path / "segv.c3d", timeout_s=10)
    monkeypatch.undo()
    trial, _ = read(gait)  # a fresh worker
    assert trial.n_frames == 487


def test_ezc3d_hang_is_stopped_by_the_timeout(tmp_path, monkeypatch):
    damaged = bytearray(shared("c3d-org-samples/Sample02_pc_real.c3d").read_bytes())
    damaged[3695] = 134  # SUBJECT:DOB description length past its record: ezc3d 1.7.2 loops
    (tmp_path / "loop.c3d").write_bytes(damaged)
    _bypass_parameter_checks(monkeypatch)
    c3dmod.warm_up_reader()
    start = time.monotonic()
    with pytest.raises(InputFileError, match=r"did not finish reading '.*loop\.c3d' within 1 s"):
        read_c3d(tmp_path / "loop.c3d", timeout_s=1.0)
    # 1 s of reading plus the worker's start-up (excluded from the timeout) on a loaded CI machine
    assert time.monotonic() - start < 15
    monkeypatch.undo()
    assert read(shared("gait-c3d/Gait.c3d"))[0].n_frames == 487


def test_timeout_on_a_slow_read_and_recovery():
    kistler = shared("c3d-vendor-corpus/Kistler.c3d")  # about 0.4 s to read
    with pytest.raises(InputFileError, match="did not finish"):
        read_c3d(kistler, timeout_s=0.01)
    assert read(kistler)[0].metadata["plate_types"] == [3, 3]


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="POSIX signals")
def test_worker_killed_while_idle_is_replaced():
    gait = shared("gait-c3d/Gait.c3d")
    read(gait)
    pid = c3d_worker._WORKER.pid
    assert pid is not None and pid != os.getpid()  # ezc3d really runs in another process
    os.kill(pid, signal.SIGKILL)
    deadline = time.monotonic() + 5
    while c3d_worker._WORKER.pid is not None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert read(gait)[0].n_frames == 487
    assert c3d_worker._WORKER.pid not in (None, pid)


def test_ezc3d_exceptions_become_input_file_errors_in_both_modes(tmp_path):
    damaged = bytearray(shared("gait-c3d/Gait.c3d").read_bytes())
    damaged[554] = 255  # ezc3d raises OSError("The format is not standard ...")
    (tmp_path / "odd.c3d").write_bytes(damaged)
    for isolate in (True, False):
        with pytest.raises(InputFileError, match=r"ezc3d could not read '.*odd\.c3d'"):
            read_c3d(tmp_path / "odd.c3d", isolate=isolate)


def test_in_process_read_matches_the_worker():
    gait = shared("gait-c3d/Gait.c3d")
    a, _ = read(gait)
    b, _ = read(gait, isolate=False)
    assert list(a.markers) == list(b.markers)
    for k in a.markers:
        np.testing.assert_array_equal(a.markers[k], b.markers[k])
    for pa, pb in zip(a.force_plates, b.force_plates, strict=True):
        np.testing.assert_array_equal(pa.force, pb.force)
        np.testing.assert_array_equal(pa.cop, pb.cop)


FUZZ_SOURCES = ("gait-c3d/Gait.c3d", "c3d-vendor-corpus/Qualisys.c3d", "c3d-org-samples/Sample01_Eb015pi.c3d",
                "c3d-org-samples/Sample02_pc_real.c3d", "c3d-vendor-corpus/FP_Type3.c3d")


def _fuzz(tmp_path, region: str, seeds: range, timeout: float = 4.0) -> dict[str, int]:
    """Mutate 20 bytes of real files per seed; every read must give a Trial or a MocapIdError in time."""
    outcome = {"trial": 0, "pre-pass": 0, "ezc3d": 0}
    for seed in seeds:
        rel = FUZZ_SOURCES[seed % len(FUZZ_SOURCES)]
        data = bytearray(shared(rel).read_bytes())
        rng = np.random.default_rng(seed)
        data_start = (int.from_bytes(data[16:18], "little") - 1) * 512  # every source is Intel or DEC
        lo, hi = (0, min(5120, len(data))) if region == "header" else (data_start, len(data))
        for pos in rng.integers(lo, hi, size=20):
            data[int(pos)] = int(rng.integers(0, 256))
        path = tmp_path / f"{region}_{seed}_{Path(rel).name}"
        path.write_bytes(data)
        c3dmod.warm_up_reader()
        start = time.monotonic()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", C3DWarning)
                trial = read_c3d(path, timeout_s=timeout)
            assert isinstance(trial, Trial)
            outcome["trial"] += 1
        except MocapIdError as exc:
            assert path.name in str(exc)
            outcome["ezc3d" if "ezc3d" in str(exc) else "pre-pass"] += 1
        # anything else (RuntimeError, OSError, a dead interpreter) fails the test by itself
        assert time.monotonic() - start < timeout + 10  # + worker start-up on a loaded machine
    return outcome


def test_fuzzed_headers_and_parameters_give_a_trial_or_a_mocap_id_error(tmp_path):
    outcome = _fuzz(tmp_path, "header", range(30))
    assert outcome["trial"] and outcome["pre-pass"] and outcome["ezc3d"]  # all paths taken by these seeds


def test_fuzzed_files_past_the_pre_pass_cannot_hurt_the_caller(tmp_path, monkeypatch):
    """The same mutations with the parameter checks off: ezc3d meets them all (these seeds make it loop 4
    times and raise 12 times); the worker turns every failure into an InputFileError within the timeout."""
    _bypass_parameter_checks(monkeypatch)
    outcome = _fuzz(tmp_path, "header", range(30), timeout=2.0)
    assert outcome["ezc3d"] >= 5


def test_fuzzed_data_sections_give_a_trial_or_a_mocap_id_error(tmp_path):
    outcome = _fuzz(tmp_path, "data", range(100, 110))
    assert sum(outcome.values()) == 10


# ------------------------------------------------------------------------------------------------------------
# Writer
# ------------------------------------------------------------------------------------------------------------


def plate_corners(x0: float, y0: float, length: float = 0.6, width: float = 0.4) -> np.ndarray:
    """Corners (4, 3) m in C3D order for a Z-up lab: z = (c1 - c2) × (c1 - c4) points down into the plate."""
    return np.array([[x0 + length, y0, 0.0], [x0, y0, 0.0], [x0, y0 + width, 0.0],
                     [x0 + length, y0 + width, 0.0]])


def synthetic_trial(rate: float = 100.0, k: int = 10, duration_s: float = 2.0, t0: float = 0.5,
                    extra_analogs: dict[str, tuple[np.ndarray, str]] | None = None) -> Trial:
    """Markers with a gap, two analogs, two stepped-on plates (force on body, COP, free moment), 4 events."""
    rng = np.random.default_rng(7)
    n = round(duration_s * rate)
    t = t0 + np.arange(n) / rate
    markers = {}
    for i in range(6):
        base = rng.uniform(-1, 1, 3) + np.array([0.0, 0.0, 1.0])
        wave = np.sin(2 * np.pi * 0.5 * (i + 1) * (t - t0))[:, None]
        markers[f"M{i}"] = base + 0.05 * wave * np.array([1.0, 0.5, 0.2])
    markers["M0"][10:15] = np.nan
    ta = t0 + np.arange(n * k) / (rate * k)
    plates = []
    for ip, (x0, start, stop) in enumerate([(0.0, 0.2, 1.0), (0.7, 0.9, 1.7)]):
        s = np.clip((ta - t0 - start) / (stop - start), 0, 1)
        stance = (s > 0) & (s < 1)
        force = np.column_stack([120 * np.sin(2 * np.pi * s), 25 * np.sin(np.pi * s),
                                 800 * np.sin(np.pi * s)])
        force[~stance] = 0.0
        cop = np.column_stack([x0 + 0.1 + 0.4 * s, 0.3 + 0.02 * np.sin(np.pi * s), np.zeros_like(s)])
        cop[~stance] = np.nan
        free = np.zeros_like(force)
        free[:, 2] = np.where(stance, 4.0 * np.sin(2 * np.pi * s), 0.0)
        plates.append(ForcePlate(name=f"FP{ip + 1}", time=ta, force=force, cop=cop, free_moment=free,
                                 plate_type=2, corners=plate_corners(x0, 0.1)))
    analogs = {"EMG1": 1e-3 * np.sin(2 * np.pi * 50 * ta), "LoadCell.Fx": 300 * np.cos(2 * np.pi * ta)}
    units = {"EMG1": "V", "LoadCell.Fx": "N"}
    for name, (values, unit) in (extra_analogs or {}).items():
        analogs[name] = values(ta) if callable(values) else values
        units[name] = unit
    events = (Event("Foot Strike", "Right", t0 + 0.2), Event("Foot Strike", "Left", t0 + 0.9),
              Event("Foot Off", "Right", t0 + 1.0), Event("Foot Off", "Left", t0 + 1.7))
    return Trial(source="synthetic", time=t, markers=markers, analog_time=ta, analogs=analogs,
                 analog_units=units, force_plates=tuple(plates), events=events)


@pytest.mark.parametrize("point_units", ["mm", "m"])
def test_write_read_round_trip(tmp_path, point_units):
    import ezc3d

    trial = synthetic_trial()
    origins = [(0.001, -0.002, -0.040), (0.0, 0.0, -0.035)]  # non-zero: exercises the moment transfer
    path = write_c3d(tmp_path / "synthetic.c3d", trial, point_units=point_units, plate_origins=origins)
    back, warns = read(path)
    assert warns == []
    # Tolerance 1e-6 relative: C3D stores 32-bit floats (2**-24 ≈ 6e-8 relative per value); the moment
    # transfer to the transducer origin and back, and the COP division, cost a few ulps more (seen <= 3e-7).
    rel = 1e-6
    np.testing.assert_allclose(back.time, trial.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.analog_time, trial.analog_time, rtol=0, atol=1e-12)
    assert list(back.markers) == list(trial.markers)
    for name, xyz in trial.markers.items():
        np.testing.assert_array_equal(np.isnan(back.markers[name]), np.isnan(xyz))
        np.testing.assert_allclose(back.markers[name], xyz, rtol=0, atol=rel * 2.0)  # |coordinates| < 2 m
    for name, values in trial.analogs.items():
        assert back.analog_units[name] == trial.analog_units[name]
        np.testing.assert_allclose(back.analogs[name], values, rtol=0, atol=rel * np.abs(values).max())
    assert len(back.force_plates) == 2 and back.metadata["plate_types"] == [2, 2]
    for a, b in zip(trial.force_plates, back.force_plates, strict=True):
        np.testing.assert_allclose(b.corners, a.corners, rtol=0, atol=rel)
        peak = np.abs(a.force).max()
        np.testing.assert_allclose(b.force, a.force, rtol=0, atol=rel * peak)
        loaded = np.abs(a.force[:, 2]) >= b.threshold_N
        np.testing.assert_array_equal(np.isnan(b.cop[:, 0]), ~loaded)
        np.testing.assert_allclose(b.cop[loaded], a.cop[loaded], rtol=0, atol=rel)  # m; plate < 1 m
        # the free moment is what remains of moments of size |F|·|r| (r up to the plate diagonal, 0.72 m)
        np.testing.assert_allclose(b.free_moment[loaded], a.free_moment[loaded], rtol=0,
                                   atol=rel * peak * 0.72)
    assert [p["stored_force"] for p in back.metadata["plates"]] == ["reaction", "reaction"]
    np.testing.assert_allclose(back.metadata["plate_origins_m"], origins, rtol=0, atol=1e-9)
    assert [(e.label, e.context) for e in back.events] == [(e.label, e.context) for e in trial.events]
    np.testing.assert_allclose([e.time for e in back.events], [e.time for e in trial.events], atol=1e-6)
    # integer parameters are INT (C3D type 2), as readers require: _set_int_parameter's job
    params = ezc3d.c3d(str(path))["parameters"]
    for group, name in (("FORCE_PLATFORM", "USED"), ("FORCE_PLATFORM", "TYPE"), ("FORCE_PLATFORM", "ZERO"),
                        ("FORCE_PLATFORM", "CHANNEL"), ("EVENT", "USED")):
        assert params[group][name]["type"] == 2, f"{group}:{name}"
    assert params["FORCE_PLATFORM"]["CHANNEL"]["value"].shape == (6, 2)
    assert params["POINT"]["UNITS"]["value"] == [point_units]


def test_writer_fixes_reversed_corner_order(tmp_path):
    trial = synthetic_trial()
    plates = tuple(ForcePlate(name=p.name, time=p.time, force=p.force, cop=p.cop, free_moment=p.free_moment,
                              plate_type=2, corners=p.corners[[0, 3, 2, 1]]) for p in trial.force_plates)
    reversed_trial = Trial(source="reversed", time=trial.time, markers=trial.markers,
                           analog_time=trial.analog_time, force_plates=plates)
    with pytest.warns(C3DWarning, match="corners reordered"):
        path = write_c3d(tmp_path / "rev.c3d", reversed_trial)
    back, _ = read(path)
    for a, b in zip(plates, back.force_plates, strict=True):
        np.testing.assert_allclose(b.force, a.force, atol=1e-6 * np.abs(a.force).max())


def test_writer_is_atomic(tmp_path, monkeypatch):
    import ezc3d

    dest = tmp_path / "keep.c3d"
    dest.write_bytes(b"previous content")

    def broken_write(self, path, **kwargs):  # a crash half-way through writing
        Path(path).write_bytes(b"half a file")
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(ezc3d.c3d, "write", broken_write)
    with pytest.raises(ValidationError, match="disk on fire"):
        write_c3d(dest, synthetic_trial())
    assert dest.read_bytes() == b"previous content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.c3d"]  # no temporary file left behind
    monkeypatch.undo()
    write_c3d(dest, synthetic_trial())
    assert read(dest)[0].n_frames == 200
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.c3d"]


def test_writer_refuses_what_it_cannot_write(tmp_path):
    trial = synthetic_trial()
    uneven = Trial(source="uneven", time=trial.time ** 1.01, markers=trial.markers)
    with pytest.raises(ValidationError, match="uniformly sampled"):
        write_c3d(tmp_path / "u.c3d", uneven)
    p = trial.force_plates[0]
    no_corners = Trial(source="nc", time=trial.time, markers=trial.markers, analog_time=trial.analog_time,
                       force_plates=(ForcePlate(p.name, p.time, p.force, p.cop, p.free_moment, 2, None),))
    with pytest.raises(ValidationError, match="no corners"):
        write_c3d(tmp_path / "nc.c3d", no_corners)
    assert not any(tmp_path.iterdir())


# ------------------------------------------------------------------------------------------------------------
# docs/FORMATS.md §Sensor channels
# ------------------------------------------------------------------------------------------------------------


def _sensor_file(tmp_path) -> Path:
    extra = {
        "Thigh.Angle": (lambda t: 30.0 * np.sin(t), "deg"),  # degrees in the file, rad once read
        "SOCKET_MZ": (lambda t: 5000.0 * np.cos(t), "Nmm"),  # found under its canonical name (docs/FORMATS.md §Sensor channels), N·mm -> N·m
    }
    return write_c3d(tmp_path / "sensors.c3d", synthetic_trial(extra_analogs=extra))


def test_sensor_channels_by_map_and_by_name(tmp_path):
    path = _sensor_file(tmp_path)
    trial, warns = read(path, channel_map={"SOCKET_FX": "LoadCell.Fx", "THIGH_ANGLE_Z": "thigh.angle"})
    assert trial.metadata["sensor_channels"] == {"SOCKET_FX": "LoadCell.Fx", "SOCKET_MZ": "SOCKET_MZ",
                                                 "THIGH_ANGLE_Z": "Thigh.Angle"}
    assert "LoadCell.Fx" not in trial.analogs and "Thigh.Angle" not in trial.analogs
    t = trial.analog_time
    np.testing.assert_allclose(trial.analogs["SOCKET_FX"], 300 * np.cos(2 * np.pi * t), atol=1e-6 * 300)
    np.testing.assert_allclose(trial.analogs["THIGH_ANGLE_Z"], np.radians(30.0 * np.sin(t)), atol=1e-6)
    np.testing.assert_allclose(trial.analogs["SOCKET_MZ"], 5.0 * np.cos(t), atol=1e-6 * 5)
    assert [trial.analog_units[k] for k in ("SOCKET_FX", "SOCKET_MZ", "THIGH_ANGLE_Z")] == ["N", "N.m", "rad"]
    assert warns == []
    assert set(require_channels(trial, ["SOCKET_FX", "SOCKET_MZ"])) == {"SOCKET_FX", "SOCKET_MZ"}
    with pytest.raises(MissingFieldError, match="SOCKET_FY.*sensors.c3d"):
        require_channels(trial, ["SOCKET_FY"])


def test_channel_map_from_toml_and_bad_maps(tmp_path):
    path = _sensor_file(tmp_path)
    toml = tmp_path / "lab.toml"
    toml.write_text('[channels]\nSOCKET_FX = "LoadCell.Fx"\nTHIGH_GYRO_Z = "Gyro.Z"\n')
    assert load_channel_map(toml) == {"SOCKET_FX": "LoadCell.Fx", "THIGH_GYRO_Z": "Gyro.Z"}
    trial, warns = read(path, channel_map=toml)
    assert trial.metadata["sensor_channels"]["SOCKET_FX"] == "LoadCell.Fx"
    assert any("THIGH_GYRO_Z -> 'Gyro.Z'" in w for w in warns)  # mapped but absent: said, not fatal
    with pytest.raises(ValidationError, match="unknown sensor channel 'SOCKET_Q'"):
        read_c3d(path, channel_map={"SOCKET_Q": "x"})
    (tmp_path / "bad.toml").write_text("SOCKET_FX = \n")
    with pytest.raises(InputFileError, match="not valid TOML"):
        load_channel_map(tmp_path / "bad.toml")
    with pytest.raises(MissingFileError):
        load_channel_map(tmp_path / "nope.toml")


def test_bad_arguments_are_validation_errors(tmp_path):
    with pytest.raises(ValidationError, match="plate_threshold_N"):
        read_c3d(tmp_path / "x.c3d", plate_threshold_N=-1)
    with pytest.raises(ValidationError, match="timeout_s"):
        read_c3d(tmp_path / "x.c3d", timeout_s=0)
    with pytest.raises(ValidationError, match="plate_force_convention"):
        read_c3d(tmp_path / "x.c3d", plate_force_convention="up")
