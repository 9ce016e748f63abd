"""OpenSim TRC / MOT / STO readers and writers: round trips, unit and sign conversion, bad input, and
OpenSim's own reader as an independent check that the files we write are what OpenSim expects."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from mocap_id.errors import InputFileError, MissingFieldError, MissingFileError, MocapIdError, ValidationError
from mocap_id.io.opensim import (
    load_coordinate_map,
    read_grf_mot,
    read_mot,
    read_sto,
    read_trc,
    write_mot,
    write_sto,
    write_trc,
)
from mocap_id.io.trial import Trial

try:  # independent reader, tests only
    import opensim  # type: ignore[import-not-found]

    opensim.Logger.removeFileSink()  # otherwise OpenSim writes opensim.log into the current directory
    opensim.Logger.setLevelString("warn")
except Exception:  # pragma: no cover - depends on the environment
    opensim = None

needs_opensim = pytest.mark.skipif(
    opensim is None,
    reason="opensim Python package not importable; the OpenSim "
    "cross-check of our TRC/STO/MOT files is skipped",
)

TRC_KEYS = (
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames"
)


def _trc_text(
    values: str = "100\t100\t3\t2\tmm\t100\t10\t3",
    labels: str = "Frame#\tTime\tA\t\t\tB\t\t",
    rows: list[str] | None = None,
) -> str:
    rows = (
        rows
        if rows is not None
        else [
            "10\t0.00\t1000\t2000\t3000\t4\t5\t6",
            "11\t0.01\t\t\t\t4.5\t5.5\t6.5",  # marker A missing (empty cells)
            "12\t0.02\t1001\t2001\t3001\tNaN\t5\t6",  # one NaN coordinate: the whole B sample is missing
        ]
    )
    return (
        "\n".join(
            [
                "PathFileType\t4\t(X/Y/Z)\tprobe.trc",
                TRC_KEYS,
                values,
                labels,
                "\t\tX1\tY1\tZ1\tX2\tY2\tZ2",
                "",
                *rows,
            ]
        )
        + "\n"
    )


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _mot_text(header: list[str], labels: str, rows: list[str]) -> str:
    return "\n".join([*header, labels, *rows]) + "\n"


# -------------------------------------------------------------------------------------------------------- TRC


def test_read_trc_converts_mm_to_m_keeps_frames_and_marks_missing_samples(tmp_path):
    trial = read_trc(_write(tmp_path / "a.trc", _trc_text()))
    assert isinstance(trial, Trial)
    assert trial.n_frames == 3
    np.testing.assert_array_equal(trial.time, [0.0, 0.01, 0.02])
    assert list(trial.markers) == ["A", "B"]
    # mm -> m is one multiplication by 1e-3 on a number read exactly; 1e-15 relative covers its rounding
    np.testing.assert_allclose(trial.markers["A"][0], [1.0, 2.0, 3.0], rtol=1e-15)
    np.testing.assert_allclose(trial.markers["B"][1], [0.0045, 0.0055, 0.0065], rtol=1e-15)
    assert np.all(np.isnan(trial.markers["A"][1])), "empty cells are a missing sample"
    assert np.all(np.isnan(trial.markers["B"][2])), "a sample with one NaN coordinate is missing as a whole"
    assert trial.metadata["units"] == "mm" and trial.metadata["length_scale_to_m"] == 1e-3
    np.testing.assert_array_equal(trial.metadata["frames"], [10, 11, 12])
    assert trial.metadata["data_rate_hz"] == 100.0
    assert trial.rate == pytest.approx(100.0, rel=1e-12)  # stamps printed exactly to 0.01 s


@pytest.mark.parametrize("units, scale", [("cm", 1e-2), ("m", 1.0), ("MM", 1e-3)])
def test_read_trc_other_length_units(tmp_path, units, scale):
    trial = read_trc(_write(tmp_path / "u.trc", _trc_text(values=f"100\t100\t3\t2\t{units}\t100\t10\t3")))
    np.testing.assert_allclose(trial.markers["A"][0], np.array([1000.0, 2000.0, 3000.0]) * scale, rtol=1e-15)


def test_write_trc_then_read_trc_round_trips_exactly(tmp_path):
    rng = np.random.default_rng(0)
    n = 50
    markers = {"RHEE": rng.normal(size=(n, 3)), "R TOE": rng.normal(size=(n, 3))}
    markers["RHEE"][5:9] = np.nan
    markers["R TOE"][-1] = (
        np.nan
    )  # a missing *last* marker: OpenSim refuses trailing empty cells, we write NaN
    src = Trial(
        source="synthetic",
        time=0.3 + np.arange(n) / 120.0,
        markers=markers,
        metadata={"frames": np.arange(36, 36 + n)},
    )
    path = write_trc(tmp_path / "rt.trc", src)
    back = read_trc(path)
    np.testing.assert_array_equal(
        back.time, src.time
    )  # repr() text is the shortest exact decimal: no tolerance
    for name in markers:
        np.testing.assert_array_equal(back.markers[name], markers[name])
    np.testing.assert_array_equal(back.metadata["frames"], np.arange(36, 36 + n))
    assert back.metadata["units"] == "m"
    assert back.metadata["data_rate_hz"] == pytest.approx(
        120.0, rel=1e-9
    )  # written with 10 significant digits


@pytest.mark.parametrize(
    "text, match",
    [
        (_trc_text(values="100\t100\t3\t2\tmm"), r"TRC header line 3 has 5 values, expected 8"),
        (_trc_text(values="fast\t100\t3\t2\tmm\t100\t10\t3"), r"line 3 .*DataRate='fast' is not a number"),
        (
            _trc_text(values="100\t100\t3\ttwo\tmm\t100\t10\t3"),
            r"line 3 .*NumMarkers='two' is not an integer",
        ),
        (
            _trc_text(values="100\t100\t3\t2\tinch\t100\t10\t3"),
            r"line 3 .*Units='inch', expected one of mm, cm, m",
        ),
        (_trc_text(labels="Frame#\tTime\tA\t\t\t\t\t"), r"line 4 has 1 marker labels, expected NumMarkers=2"),
        (
            _trc_text(
                rows=["10\t0.00\t1\t2\t3\t4\t5", "11\t0.01\t1\t2\t3\t4\t5\t6", "12\t0.02\t1\t2\t3\t4\t5\t6"]
            ),
            r"line 7 has 7 fields, expected 8",
        ),
        (
            _trc_text(rows=["10\t0.00\t1\t2\t3\t4\t5\t6", "11\t0.01\t1\t2\t3\t4\t5\t6"]),
            r"NumFrames=3 but 2 data rows",
        ),
        (
            _trc_text(
                rows=[
                    "10\t0.00\t1\t2\t3\t4\t5\t6",
                    "11\t0.01\t1\tabc\t3\t4\t5\t6",
                    "12\t0.02\t1\t2\t3\t4\t5\t6",
                ]
            ),
            r"bad.trc:8:11: cell 'abc' in field 4 \('A.Y'\) is not a plain decimal number",
        ),
        (
            "Something\t4\n" + _trc_text().split("\n", 1)[1],
            r"line 1 starts with 'Something', expected 'PathFileType'",
        ),
    ],
)
def test_read_trc_bad_input_names_the_line(tmp_path, text, match):
    with pytest.raises(InputFileError, match=match) as info:
        read_trc(_write(tmp_path / "bad.trc", text))
    assert "bad.trc" in str(info.value)


def test_read_trc_missing_file(tmp_path):
    with pytest.raises(MissingFileError, match="does not exist"):
        read_trc(tmp_path / "nope.trc")


# ---------------------------------------------------------------------------------------------------- MOT/STO

IK_HEADER = [
    "Coordinates",
    "version=1",
    "nRows=3",
    "nColumns=7",
    "inDegrees=yes",
    "",
    "Units are S.I. units (second, meters, Newtons, ...)",
    "",
    "endheader",
]
IK_LABELS = "time\tpelvis_tilt\tpelvis_tx\thip_flexion_r\tknee_angle_r\tankle_angle_r\tknee_angle_l"
IK_ROWS = [
    "0.00\t-10\t0.50\t20\t-30\t5\t-60",
    "0.01\t-11\t0.51\t21\t-31\t6\t-61",
    "0.02\t-12\t0.52\t22\t-32\t7\t-62",
]


def test_read_mot_converts_degrees_keeps_translations_and_flips_the_knee(tmp_path):
    trial = read_mot(_write(tmp_path / "ik.mot", _mot_text(IK_HEADER, IK_LABELS, IK_ROWS)))
    c = trial.coordinates
    d2r = math.pi / 180
    # one multiplication by pi/180 (and a sign change): 1e-15 relative covers its rounding
    np.testing.assert_allclose(c["hip_r"], np.array([20, 21, 22]) * d2r, rtol=1e-15)
    np.testing.assert_allclose(
        c["knee_r"], np.array([30, 31, 32]) * d2r, rtol=1e-15
    )  # -knee_angle_r: flexion +
    np.testing.assert_allclose(c["knee_l"], np.array([60, 61, 62]) * d2r, rtol=1e-15)
    np.testing.assert_allclose(c["ankle_r"], np.array([5, 6, 7]) * d2r, rtol=1e-15)  # dorsiflexion + in both
    np.testing.assert_array_equal(
        c["pelvis_tx"], [0.50, 0.51, 0.52]
    )  # a translation: stays in m, not * pi/180
    np.testing.assert_allclose(
        c["pelvis_tilt"], np.array([-10, -11, -12]) * d2r, rtol=1e-15
    )  # unmapped: file name
    assert "knee_angle_r" not in c, "a mapped column appears once, under its project name"
    m = trial.metadata
    assert m["in_degrees"] is True and m["angle_unit_in_file"] == "deg"
    assert m["coordinate_map"]["knee_r"] == {"column": "knee_angle_r", "sign": -1, "kind": "rotation"}
    assert m["coordinate_map_source"].endswith("opensim_gait2392.toml")
    assert set(m["coordinate_map_absent"]) == {"hip_l", "ankle_l"}
    assert m["translation_columns"] == ["pelvis_tx"]
    assert set(m["unmapped_columns"]) == {"pelvis_tilt", "pelvis_tx"}


def test_default_map_flips_only_the_knee_and_rajagopal_map_does_not(tmp_path):
    default, _ = load_coordinate_map(None)
    assert {k: v["sign"] for k, v in default.items()} == {
        "hip_r": 1,
        "knee_r": -1,
        "ankle_r": 1,
        "hip_l": 1,
        "knee_l": -1,
        "ankle_l": 1,
    }
    raj, _ = load_coordinate_map("opensim_rajagopal")
    assert all(v["sign"] == 1 for v in raj.values())
    # Rajagopal-family file (knee_angle + in flexion) read with the default map: warned; right with its map
    rows = ["0.00\t0\t0\t20\t30\t5\t60", "0.01\t0\t0\t21\t31\t6\t61", "0.02\t0\t0\t22\t32\t7\t62"]
    path = _write(tmp_path / "raj.mot", _mot_text(IK_HEADER, IK_LABELS, rows))
    with pytest.warns(UserWarning, match="opensim_rajagopal"):
        wrong = read_mot(path)
    assert np.all(wrong.coordinates["knee_r"] < 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        right = read_mot(path, coordinate_map="opensim_rajagopal")
    np.testing.assert_allclose(right.coordinates["knee_r"], np.radians([30, 31, 32]), rtol=1e-15)


def test_read_mot_in_radians_is_not_converted_and_map_from_toml(tmp_path):
    header = [h.replace("inDegrees=yes", "inDegrees=no") for h in IK_HEADER]
    path = _write(tmp_path / "rad.sto", _mot_text(header, IK_LABELS, IK_ROWS))
    map_file = _write(
        tmp_path / "map.toml",
        'knee_r = { column = "knee_angle_r", sign = -1 }\n'
        'base_x = { column = "pelvis_tx", kind = "translation" }\n'
        'hip_r = "hip_flexion_r"\n',
    )
    trial = read_mot(path, coordinate_map=map_file)
    np.testing.assert_array_equal(
        trial.coordinates["knee_r"], [30.0, 31.0, 32.0]
    )  # already rad: only the sign
    np.testing.assert_array_equal(trial.coordinates["hip_r"], [20.0, 21.0, 22.0])
    np.testing.assert_array_equal(trial.coordinates["base_x"], [0.50, 0.51, 0.52])
    assert trial.metadata["format"] == "STO" and trial.metadata["coordinate_map_source"] == str(map_file)


def test_read_mot_explicit_map_with_absent_column_is_a_missing_field(tmp_path):
    path = _write(tmp_path / "ik.mot", _mot_text(IK_HEADER, IK_LABELS, IK_ROWS))
    with pytest.raises(MissingFieldError, match=r"ankle_l <- 'ankle_angle_l'") as info:
        read_mot(
            path,
            coordinate_map={"knee_r": {"column": "knee_angle_r", "sign": -1}, "ankle_l": "ankle_angle_l"},
        )
    assert "ik.mot" in str(info.value) and isinstance(info.value, KeyError)


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"knee_r": {"column": "knee_angle_r", "sign": 2}}, r"sign = 2, expected 1 or -1"),
        ({"knee_r": {"col": "knee_angle_r"}}, r"unknown keys \['col'\]"),
        ({"knee_r": "knee_angle_r", "knee_l": "knee_angle_r"}, r"column 'knee_angle_r' is mapped twice"),
        ({"knee_r": {"column": "knee_angle_r", "kind": "hinge"}}, r"kind = 'hinge'"),
    ],
)
def test_bad_coordinate_maps_are_validation_errors(bad, match):
    with pytest.raises(ValidationError, match=match):
        load_coordinate_map(bad)


def test_unknown_shipped_map_is_a_missing_file():
    with pytest.raises(MissingFileError, match="no shipped coordinate map named 'gait9999'"):
        load_coordinate_map("gait9999")


@pytest.mark.parametrize(
    "header, labels, rows, match",
    [
        (
            ["Coordinates", "version=1", "nRows=3", "nColumns=7", "inDegrees=yes"],
            IK_LABELS,
            IK_ROWS,
            r"no 'endheader' line",
        ),
        (
            [h.replace("nColumns=7", "nColumns=8") for h in IK_HEADER],
            IK_LABELS,
            IK_ROWS,
            r"nColumns=8 but line 10 has 7 column labels",
        ),
        (IK_HEADER, IK_LABELS, [IK_ROWS[0], "0.01\t1\t2", IK_ROWS[2]], r"line 12 has 3 fields, expected 7"),
        (
            [h.replace("nRows=3", "nRows=4") for h in IK_HEADER],
            IK_LABELS,
            IK_ROWS,
            r"nRows=4 but 3 data rows",
        ),
        (
            IK_HEADER,
            IK_LABELS.replace("time", "frame"),
            IK_ROWS,
            r"line 10: first column label is 'frame', expected "
            r"'time'",
        ),
        (
            IK_HEADER,
            IK_LABELS,
            [IK_ROWS[1], IK_ROWS[0], IK_ROWS[2]],
            r"line 12: time 0.0 s does not increase",
        ),
        (
            [h for h in IK_HEADER if not h.startswith("inDegrees")],
            IK_LABELS,
            IK_ROWS,
            r"no 'inDegrees=yes\|no' line",
        ),
    ],
)
def test_read_mot_bad_input_names_the_line(tmp_path, header, labels, rows, match):
    with pytest.raises(InputFileError, match=match) as info:
        read_mot(_write(tmp_path / "bad.mot", _mot_text(header, labels, rows)))
    assert "bad.mot" in str(info.value)


def test_in_degrees_argument_only_fills_a_missing_header_line(tmp_path):
    no_flag = _write(
        tmp_path / "old.mot",
        _mot_text([h for h in IK_HEADER if not h.startswith("inDegrees")], IK_LABELS, IK_ROWS),
    )
    trial = read_mot(no_flag, in_degrees=True)
    np.testing.assert_allclose(trial.coordinates["hip_r"], np.radians([20, 21, 22]), rtol=1e-15)
    flagged = _write(tmp_path / "new.mot", _mot_text(IK_HEADER, IK_LABELS, IK_ROWS))
    with pytest.raises(ValidationError, match="contradicts the header inDegrees=yes"):
        read_mot(flagged, in_degrees=False)


def test_write_sto_round_trip_in_radians_and_in_degrees(tmp_path):
    rng = np.random.default_rng(1)
    n = 40
    time = np.arange(n) / 100.0
    cols = {
        "knee_angle_r": rng.uniform(-1.5, 0.1, n),
        "pelvis_ty": rng.uniform(0.9, 1.0, n),
        "lumbar_bending": rng.normal(size=n),
    }
    cols["lumbar_bending"][3] = np.nan
    p_rad = write_sto(tmp_path / "rad.sto", time, cols, metadata={"source": "walk 01.c3d"})
    header, t_back, raw = read_sto(p_rad)
    assert header["inDegrees"] == "no" and header["version"] == "1" and header["source"] == "walk 01.c3d"
    assert header["nRows"] == str(n) and header["nColumns"] == "4" and header["name"] == "rad"
    np.testing.assert_array_equal(t_back, time)
    for k in cols:  # exact: values written as their shortest round-trip decimal
        np.testing.assert_array_equal(raw[k], cols[k])

    p_deg = write_mot(tmp_path / "deg.mot", time, cols, in_degrees=True, name="ik results")
    header, _, raw = read_sto(p_deg)
    assert header["inDegrees"] == "yes" and header["name"] == "ik results"
    np.testing.assert_allclose(raw["knee_angle_r"], np.degrees(cols["knee_angle_r"]), rtol=1e-15)
    np.testing.assert_array_equal(raw["pelvis_ty"], cols["pelvis_ty"])  # translation: not converted
    back = read_mot(p_deg, coordinate_map={})
    # rad -> deg -> rad: two correctly rounded multiplications, <= a few ulp
    np.testing.assert_allclose(back.coordinates["knee_angle_r"], cols["knee_angle_r"], rtol=4e-16 * 4)
    np.testing.assert_array_equal(back.coordinates["pelvis_ty"], cols["pelvis_ty"])
    assert np.isnan(back.coordinates["lumbar_bending"][3])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"columns": {"a": np.zeros(3)}}, r"column 'a' has shape \(3,\), expected \(4,\)"),
        ({"columns": {"time": np.zeros(4)}}, r"'time' is written from the time argument"),
        ({"columns": {"a\tb": np.zeros(4)}}, r"column label 'a\\tb'"),
        ({"columns": {"a": np.zeros(4)}, "metadata": {"nRows": 5}}, r"metadata key 'nRows' is reserved"),
        ({"columns": {"a": np.zeros(4)}, "time": np.array([0, 1, 1, 2.0])}, r"finite, increasing seconds"),
    ],
)
def test_write_sto_rejects_bad_input_and_leaves_the_old_file(tmp_path, kwargs, match):
    target = _write(tmp_path / "keep.sto", "old content\n")
    args = {"time": np.arange(4) / 10.0, **kwargs}
    with pytest.raises(ValidationError, match=match):
        write_sto(target, args.pop("time"), args.pop("columns"), **args)
    assert target.read_text() == "old content\n"


def test_writers_are_atomic_and_refuse_missing_folders(tmp_path):
    target = _write(tmp_path / "out.sto", "old\n")
    write_sto(target, np.arange(3) / 10.0, {"a": np.ones(3)})
    assert read_sto(target)[2]["a"].tolist() == [1.0, 1.0, 1.0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.sto"], "no temporary file left behind"
    with pytest.raises(MissingFileError, match="folder .* does not exist"):
        write_sto(tmp_path / "no" / "such" / "dir.sto", np.arange(3) / 10.0, {"a": np.ones(3)})
    with pytest.raises(ValidationError, match="has no markers"):
        write_trc(tmp_path / "empty.trc", Trial(source="x", time=np.arange(3) / 10.0))


# -------------------------------------------------------------------------------------------------------- GRF


def _grf_columns(n: int = 6) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    time = np.arange(n) / 1000.0
    vy_right = np.array([0.0, 5.0, 300.0, 700.0, 650.0, 10.0])[:n]
    vy_left = np.array([600.0, 400.0, 19.9, 20.0, 0.0, 0.0])[:n]
    cols: dict[str, np.ndarray] = {}
    for pre, vy, x0 in (("", vy_right, 1.0), ("1_", vy_left, 2.0)):
        cols[f"{pre}ground_force_vx"] = 0.1 * vy
        cols[f"{pre}ground_force_vy"] = vy
        cols[f"{pre}ground_force_vz"] = -0.02 * vy
        cols[f"{pre}ground_force_px"] = x0 + 0.01 * np.arange(n)
        cols[f"{pre}ground_force_py"] = np.zeros(n)
        cols[f"{pre}ground_force_pz"] = np.full(n, 0.1 if pre else -0.1)
    for pre in ("", "1_"):
        for ax in "xyz":
            cols[f"{pre}ground_torque_{ax}"] = np.full(n, 0.5 if ax == "y" else 0.0)
    cols["emg_soleus"] = np.linspace(0, 1, n)
    return time, cols


def test_read_grf_mot_one_plate_per_column_set(tmp_path):
    time, cols = _grf_columns()
    trial = read_grf_mot(write_mot(tmp_path / "walk_grf.mot", time, cols))
    assert [fp.name for fp in trial.force_plates] == ["ground", "1"]
    right, left = trial.force_plates
    np.testing.assert_array_equal(right.force[:, 1], cols["ground_force_vy"])
    np.testing.assert_array_equal(left.force[:, 0], cols["1_ground_force_vx"])
    np.testing.assert_array_equal(right.free_moment[:, 1], np.full(6, 0.5))
    # COP NaN where |vy| < 20 N (right: frames 0, 1, 5; left: 2 (19.9 N), 4, 5), kept elsewhere
    np.testing.assert_array_equal(np.isnan(right.cop[:, 0]), [True, True, False, False, False, True])
    np.testing.assert_array_equal(np.isnan(left.cop[:, 0]), [False, False, True, False, True, True])
    np.testing.assert_array_equal(right.cop[3], [1.03, 0.0, -0.1])
    assert right.threshold_N == 20.0 and right.plate_type is None
    np.testing.assert_array_equal(right.time, time)
    assert list(trial.analogs) == ["emg_soleus"]  # a column of no set is kept, not dropped
    assert trial.metadata["plate_columns"]["1"]["p"] == [
        "1_ground_force_px",
        "1_ground_force_py",
        "1_ground_force_pz",
    ]
    assert trial.metadata["plate_feet"] == {}
    trial = read_grf_mot(tmp_path / "walk_grf.mot", feet={"ground": "right", "1": "l"})
    assert trial.metadata["plate_feet"] == {"ground": "right", "1": "left"}


def test_read_grf_mot_side_prefixes_and_infixes(tmp_path):
    time, cols = _grf_columns()
    renamed = {}
    for k, v in cols.items():
        if k.startswith("1_"):
            renamed["l_" + k[2:]] = v  # l_ground_force_vx ...
        elif k.startswith("ground_"):
            renamed[
                k.replace("ground_force_", "ground_force_r_").replace("ground_torque_", "ground_torque_r_")
            ] = v
        else:
            renamed[k] = v
    trial = read_grf_mot(write_mot(tmp_path / "sides.mot", time, renamed))
    assert sorted(fp.name for fp in trial.force_plates) == ["l", "r"]
    assert trial.metadata["plate_feet"] == {"r": "right", "l": "left"}
    left = next(fp for fp in trial.force_plates if fp.name == "l")
    np.testing.assert_array_equal(left.force[:, 1], cols["1_ground_force_vy"])


def test_read_grf_mot_bad_sets(tmp_path):
    time, cols = _grf_columns()
    del cols["1_ground_force_pz"]
    path = write_mot(tmp_path / "partial.mot", time, cols)
    with pytest.raises(MissingFieldError, match=r"force set '1' lacks ground_force_p\{z\}"):
        read_grf_mot(path)
    time, cols = _grf_columns()
    path = write_mot(tmp_path / "ok.mot", time, cols)
    with pytest.raises(MissingFieldError, match=r"feet names force set 'r'"):
        read_grf_mot(path, feet={"r": "right"})
    with pytest.raises(ValidationError, match=r"feet\['1'\]='middle'"):
        read_grf_mot(path, feet={"1": "middle"})
    with pytest.raises(InputFileError, match="no ground_force_vx/vy/vz columns"):
        read_grf_mot(write_mot(tmp_path / "none.mot", time, {"a": np.ones(6)}))


def test_every_error_is_a_mocap_id_error(tmp_path):
    with pytest.raises(MocapIdError):
        read_mot(tmp_path / "absent.mot")


# ----------------------------------------------------------------------------------- OpenSim as a cross-check


@needs_opensim
def test_opensim_reads_our_sto_and_mot_with_the_same_values(tmp_path):
    rng = np.random.default_rng(2)
    n = 25
    time = 1.0 + np.arange(n) / 200.0
    cols = {
        "hip_flexion_r": rng.normal(size=n),
        "pelvis_tx": rng.normal(size=n),
        "knee_angle_r": rng.normal(size=n),
    }
    for suffix, writer, deg in ((".sto", write_sto, False), (".mot", write_mot, True)):
        path = writer(tmp_path / f"ours{suffix}", time, cols, in_degrees=deg, metadata={"source": "test"})
        table = opensim.TimeSeriesTable(str(path))
        assert list(table.getColumnLabels()) == list(cols)
        assert table.getTableMetaDataAsString("inDegrees") == ("yes" if deg else "no")
        np.testing.assert_array_equal(np.array(table.getIndependentColumn()), time)
        for k, v in cols.items():
            expected = np.degrees(v) if deg and k != "pelvis_tx" else v
            # OpenSim parses our shortest-repr decimals with strtod: exact
            np.testing.assert_array_equal(table.getDependentColumn(k).to_numpy(), expected)
        storage = opensim.Storage(str(path))
        assert storage.getSize() == n and storage.isInDegrees() == deg


@needs_opensim
def test_opensim_reads_our_trc_with_the_same_values(tmp_path):
    rng = np.random.default_rng(3)
    n = 30
    markers = {"LASI": rng.normal(size=(n, 3)), "RASI": rng.normal(size=(n, 3))}
    markers["LASI"][4] = np.nan
    markers["RASI"][7] = np.nan  # last marker missing: the case empty cells would break in OpenSim 4.6
    path = write_trc(tmp_path / "ours.trc", Trial(source="x", time=np.arange(n) / 100.0, markers=markers))
    table = opensim.TimeSeriesTableVec3(str(path))
    assert list(table.getColumnLabels()) == ["LASI", "RASI"]
    assert table.getTableMetaDataAsString("Units") == "m"
    assert table.getNumRows() == n
    for j, name in enumerate(["LASI", "RASI"]):
        got = np.array([[table.getRowAtIndex(i)[j][k] for k in range(3)] for i in range(n)])
        np.testing.assert_array_equal(got, markers[name])  # exact decimals, NaN where missing
