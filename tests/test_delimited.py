"""Delimited text trials: the two shipped specs on the real files in ../shared/data (leg2d rawdata.txt,
Winter's Table A.1), the moment-about-origin -> COP conversion, generic specs, and bad files and specs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocap_id.errors import (
    DataQualityError,
    InputFileError,
    MissingFieldError,
    MissingFileError,
    ValidationError,
)
from mocap_id.io.delimited import load_spec, read_delimited, shipped_specs

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
LEG2D = DATA / "leg2d-winter-method" / "rawdata.txt"
WINTER = DATA / "winter-table-a1" / "WinterTableA1.txt"
G = 9.81
LEG2D_MASS_KG = 67.2  # data/README.md


def _need(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"shared test data {path} not present (a fresh clone has no ../shared)")
    return path


# ----------------------------------------------------------------------------------------------- leg2d (real)


@pytest.fixture(scope="module")
def leg2d():
    return read_delimited(_need(LEG2D), "leg2d")


def test_leg2d_frames_rate_and_markers_in_m(leg2d):
    assert leg2d.n_frames == 301
    assert leg2d.time[0] == 7.0 and leg2d.time[-1] == 10.0
    # stamps printed to 0.01 s; differences of such doubles are exact to ~1e-13 relative
    assert leg2d.rate == pytest.approx(100.0, rel=1e-9)
    assert list(leg2d.markers) == ["RSHO", "RGTRO", "RLEK", "RLM", "RHEE", "RMT5"]
    for xyz in leg2d.markers.values():
        assert xyz.shape == (301, 3)
        present = ~np.isnan(xyz).any(axis=1)
        assert np.all(xyz[present, 2] == 0.0), "2-D sagittal file: z = 0"
        assert np.all(np.isnan(xyz[~present])), "a missing sample is NaN in all three coordinates"
    # the file's own gaps ("NaN" cells), e.g. RLM at 7.38 s and 7.43-7.46 s
    gaps = {name: np.flatnonzero(np.isnan(xyz[:, 0])).tolist() for name, xyz in leg2d.markers.items()}
    assert gaps == {
        "RSHO": [50],
        "RGTRO": [52, 53],
        "RLEK": [55, 56, 57],
        "RLM": [38, 43, 44, 45, 46],
        "RHEE": [],
        "RMT5": [],
    }
    # first data row: RSHO.PosX 0.66164, RSHO.PosY 1.3865 (already m: factor 1, exact)
    np.testing.assert_array_equal(leg2d.markers["RSHO"][0], [0.66164, 1.3865, 0.0])
    np.testing.assert_array_equal(leg2d.markers["RMT5"][-1], [0.63579, 0.03792, 0.0])
    assert leg2d.metadata["planar"] is True and leg2d.metadata["plane"] == "xy"
    assert leg2d.metadata["units"]["length"] == "m" and leg2d.metadata["delimiter"] == "tab"
    assert leg2d.metadata["unused_columns"] == []


def test_leg2d_plate_is_the_vertical_reaction_on_the_foot(leg2d):
    (fp,) = leg2d.force_plates
    assert fp.name == "FP2"
    body_weight = LEG2D_MASS_KG * G
    peak = np.max(fp.force[:, 1])
    # walking: vertical reaction peaks at 1.0-1.3 body weights; the wrong sign would give a peak near 0
    assert 1.0 * body_weight < peak < 1.3 * body_weight
    assert np.min(fp.force[:, 1]) > -0.01 * body_weight, (
        "never pulls the foot down (swing noise only, < 1 % BW)"
    )
    stance = fp.force[:, 1] > 200.0
    # braking then propulsion within each stance: the first tenth of stance pushes back (-x), the last forward
    edges = np.flatnonzero(np.diff(stance.astype(int)))
    starts, ends = edges[::2] + 1, edges[1::2] + 1
    for s, e in zip(starts, ends, strict=False):
        k = max(1, (e - s) // 10)
        assert np.mean(fp.force[s : s + 2 * k, 0]) < 0 < np.mean(fp.force[e - 2 * k : e, 0])
    assert fp.plate_type is None and fp.threshold_N == 20.0


def test_leg2d_cop_from_moment_about_origin_lies_under_the_foot(leg2d):
    (fp,) = leg2d.force_plates
    stance = fp.force[:, 1] > 200.0
    heel, mt5 = leg2d.markers["RHEE"][:, 0], leg2d.markers["RMT5"][:, 0]
    cop = fp.cop[:, 0]
    # COP_x = MomZ / ForY must be under the foot: no more than 2 cm behind the heel marker and no more than
    # 12 cm ahead of the 5th-metatarsal marker (toe tip). -MomZ / ForY would be 0.7-1.7 m behind the heel.
    assert np.all(cop[stance] > heel[stance] - 0.02)
    assert np.all(cop[stance] < mt5[stance] + 0.12)
    np.testing.assert_array_equal(fp.cop[stance, 1], 0.0)  # on the plate surface y = 0
    np.testing.assert_array_equal(fp.cop[stance, 2], 0.0)
    unloaded = np.abs(fp.force[:, 1]) < 20.0
    assert unloaded.any() and np.all(np.isnan(fp.cop[unloaded]))
    np.testing.assert_array_equal(fp.free_moment, 0.0)  # 2-D: no free moment measured
    # the conversion is exact: COP x F reproduces the file's moment about the origin where loaded
    raw = np.loadtxt(LEG2D, comments="%")
    loaded = ~unloaded
    mz = cop[loaded] * fp.force[loaded, 1] - fp.cop[loaded, 1] * fp.force[loaded, 0]
    # one division and one multiplication: a few ulp of |MomZ| <= 550 N·m
    np.testing.assert_allclose(mz, raw[loaded, 15], rtol=1e-14, atol=1e-12)
    meta = leg2d.metadata["plates"]["FP2"]
    assert meta["input"] == "moment_about_origin" and meta["applied"] == "ground_on_body"
    np.testing.assert_array_equal(meta["wrench_about_origin"]["moment"][:, 2], raw[:, 15])
    np.testing.assert_array_equal(meta["wrench_about_origin"]["force"][:, :2], raw[:, 13:15])


# ---------------------------------------------------------------------------------------------- Winter (real)


def test_winter_table_a1_frames_markers_and_time_step():
    trial = read_delimited(_need(WINTER), "winter_table_a1")
    assert trial.n_frames == 106
    assert list(trial.markers) == [
        "RIB CAGE",
        "RIGHT HIP",
        "RIGHT KNEE",
        "RIGHT FIBULA",
        "RIGHT ANKLE",
        "RIGHT HEEL",
        "RIGHT MT5",
        "RIGHT TOE",
    ]
    # frame 1: RIB CAGE 46.98 104.41 cm; frame 106: RIGHT TOE 287.77 4.52 cm. One multiplication by 0.01.
    np.testing.assert_allclose(trial.markers["RIB CAGE"][0], [0.4698, 1.0441, 0.0], rtol=1e-15)
    np.testing.assert_allclose(trial.markers["RIGHT TOE"][-1], [2.8777, 0.0452, 0.0], rtol=1e-15)
    assert trial.metadata["units"]["length"] == "cm" and trial.metadata["planar"] is True
    np.testing.assert_array_equal(trial.metadata["frames"], np.arange(1, 107))
    dt = np.diff(trial.time)
    # Winter: ~70 Hz, dt = 0.01428 s to the 4 digits the README gives; 0.3 % covers that rounding
    assert np.median(dt) == pytest.approx(0.01428, rel=3e-3)
    assert np.ptp(dt) < 1e-12, "the refit grid is uniform"
    raw = trial.metadata["time_raw_s"]
    assert raw[1] == 0.014 and raw[2] == 0.029  # the printed stamps, kept
    # the printed stamps are rounded to 1 ms: every one within 0.5 ms (+ float slack) of the uniform grid
    assert np.max(np.abs(raw - trial.time)) <= 0.0005 + 1e-9
    assert trial.metadata["unused_columns"] == []


# ---------------------------------------------------------------------------------------------- shipped specs


def test_shipped_specs_load_through_importlib_resources():
    assert {"leg2d", "winter_table_a1"} <= set(shipped_specs())
    spec, source = load_spec("leg2d")
    assert source == "mocap_id.io/specs/leg2d.toml"
    assert spec["plates"][0]["moment_about_origin"] == {"z": "FP2.MomZ"}
    with pytest.raises(MissingFileError, match="no shipped spec named 'vicon9'"):
        load_spec("vicon9")


# ---------------------------------------------------------------------------------------------- generic specs


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


CSV_SPEC = {
    "file": {"delimiter": "auto", "header_rows": 2, "label_row": 2, "missing": ["-9999"]},
    "time": {"rate_hz": 50.0, "start_s": 1.0},
    "units": {"length": "mm", "force": "N", "moment": "N.mm"},
    "lab": {"vertical": "+z", "forward": "x"},
    "markers": {"column": "{label}_{axis}", "axes": {"X": "x", "Y": "y", "Z": "z"}},
    "plates": [
        {
            "name": "P1",
            "applied": "body_on_ground",
            "force": {"x": "Fx", "y": "Fy", "z": "Fz"},
            "cop": {"x": "Cx", "y": "Cy"},
            "free_moment": {"z": "Tz"},
            "surface_m": 0.002,
        }
    ],
}
CSV_TEXT = (
    "exported by a lab system\n"
    "A_X,A_Y,A_Z,B_X,B_Y,B_Z,Fx,Fy,Fz,Cx,Cy,Tz,extra\n"
    "1,2,3,4,5,6,10,20,-500,100,200,3000,7\n"
    "1.5,,3,4,5,6,10,20,-5,100,200,3000,7\n"
    "2,2,3,-9999,5,6,0,0,-700,150,250,-1000,7\n"
)


def test_generic_csv_spec_units_signs_missing_and_cop(tmp_path):
    trial = read_delimited(_write(tmp_path / "t.csv", CSV_TEXT), CSV_SPEC)
    assert trial.metadata["delimiter"] == "comma"  # auto-detected
    np.testing.assert_allclose(trial.time, [1.0, 1.02, 1.04], rtol=1e-15)
    np.testing.assert_allclose(trial.markers["A"][0], [0.001, 0.002, 0.003], rtol=1e-15)  # mm -> m
    assert np.all(np.isnan(trial.markers["A"][1])), "an empty cell makes the whole sample missing"
    assert np.all(np.isnan(trial.markers["B"][2])), "'-9999' is declared a missing-sample marker"
    (fp,) = trial.force_plates
    # body_on_ground: the plate felt (10, 20, -500) N, the body gets (-10, -20, 500) N
    np.testing.assert_array_equal(fp.force[0], [-10.0, -20.0, 500.0])
    np.testing.assert_allclose(fp.cop[0], [0.1, 0.2, 0.002], rtol=1e-15)  # COP in mm -> m, z = surface
    assert np.all(np.isnan(fp.cop[1])), "5 N < 20 N threshold"
    np.testing.assert_allclose(fp.free_moment[2], [0.0, 0.0, 1.0], rtol=1e-15)  # -(-1000 N·mm) = +1 N·m
    assert trial.metadata["planar"] is False and trial.metadata["plane"] is None
    assert trial.metadata["unused_columns"] == ["extra"]


def test_moment_about_origin_3d_conversion_recovers_cop_and_free_moment(tmp_path):
    rng = np.random.default_rng(4)
    n, h = 40, 0.015
    force = np.column_stack([rng.normal(0, 80, n), rng.normal(0, 60, n), rng.uniform(300, 900, n)])  # z up
    cop = np.column_stack([rng.uniform(-0.3, 0.3, n), rng.uniform(0.2, 0.8, n), np.full(n, h)])
    free = np.column_stack([np.zeros(n), np.zeros(n), rng.normal(0, 5, n)])
    force[[3, 17]] *= 0.01  # two unloaded frames (< 20 N vertical)
    moment = np.cross(cop, force) + free
    cols = np.column_stack([np.arange(n) / 1000.0, force, moment])
    text = (
        "t\tFx\tFy\tFz\tMx\tMy\tMz\n"
        + "\n".join("\t".join(repr(v) for v in row) for row in cols.tolist())
        + "\n"
    )
    spec = {
        "file": {"delimiter": "tab"},
        "time": {"column": "t"},
        "lab": {"vertical": "z"},
        "plates": [
            {
                "name": "FP",
                "applied": "ground_on_body",
                "force": {"x": "Fx", "y": "Fy", "z": "Fz"},
                "moment_about_origin": {"x": "Mx", "y": "My", "z": "Mz"},
                "surface_m": h,
            }
        ],
    }
    (fp,) = read_delimited(_write(tmp_path / "w.txt", text), spec).force_plates
    loaded = np.ones(n, bool)
    loaded[[3, 17]] = False
    # a cross product and a division on values of order 1e2-1e3: 1e-12 relative is ~1e4 ulp of headroom
    np.testing.assert_allclose(fp.cop[loaded], cop[loaded], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fp.free_moment[loaded], free[loaded], rtol=1e-12, atol=1e-10)
    assert np.all(np.isnan(fp.cop[~loaded])) and np.all(fp.free_moment[~loaded] == 0.0)


def test_label_and_axis_rows_with_aligned_labels_and_numbered_columns(tmp_path):
    text = "Frame\tTime\tHEEL\t\tTOE\t\n\t\tX\tY\tX\tY\n1\t0.0\t10\t20\t30\t40\n2\t0.5\t11\t21\t31\t41\n"
    spec = {
        "file": {"delimiter": "tab", "header_rows": 2, "label_row": 1, "axis_row": 2},
        "time": {"column": 2, "unit": "s"},
        "frames": {"column": 1},
        "units": {"length": "cm"},
        "markers": {"axes": {"X": "x", "Y": "y"}},
    }
    trial = read_delimited(_write(tmp_path / "a.txt", text), spec)
    assert list(trial.markers) == ["HEEL", "TOE"]  # discovered from the default "{label}:{axis}" columns
    np.testing.assert_allclose(trial.markers["TOE"][1], [0.31, 0.41, 0.0], rtol=1e-15)
    np.testing.assert_array_equal(trial.time, [0.0, 0.5])


# ------------------------------------------------------------------------------------------------- bad inputs


def test_spec_naming_an_absent_column_is_a_missing_field(tmp_path):
    spec = {
        **CSV_SPEC,
        "markers": {"column": "{label}_{axis}", "names": ["A", "C"], "axes": {"X": "x", "Y": "y", "Z": "z"}},
    }
    with pytest.raises(MissingFieldError, match=r"\[markers\] 'C' axis X: column 'C_X' is not in") as info:
        read_delimited(_write(tmp_path / "t.csv", CSV_TEXT), spec)
    assert "t.csv" in str(info.value) and "'A_X'" in str(info.value)  # lists the columns that exist


def test_winter_label_spanning_two_columns_needs_its_axis(tmp_path):
    spec, _ = load_spec("winter_table_a1")
    spec["time"] = {"column": "RIB CAGE"}
    with pytest.raises(MissingFieldError, match=r"'RIB CAGE' spans 2 columns: name one as 'RIB CAGE:X'"):
        read_delimited(_need(WINTER), spec)


@pytest.mark.parametrize(
    "patch, match",
    [
        ({"file": {"delimiter": "pipe"}}, r"\[file\] delimiter: 'pipe' is not one of tab, comma, semicolon"),
        ({"file": {"delimeter": "tab"}}, r"\[file\]: unknown keys \['delimeter'\]"),
        ({"units": {"length": "inch"}}, r"\[units\] length: 'inch' is not one of m, cm, mm"),
        ({"time": {"column": "t", "rate_hz": 100}}, r"\[time\]: give exactly one of column and rate_hz"),
        ({"time": {"rate_hz": -1}}, r"\[time\] rate_hz: -1 is not a rate > 0 Hz"),
        ({"lab": {}}, r"\[lab\] vertical: required when the spec has plates"),
        (
            {"markers": {"axes": {"X": "-x"}, "column": "{label}_{axis}"}},
            r"readers do not rotate or flip axes",
        ),
        (
            {"plates": [{"name": "P", "applied": "plate", "force": {"z": "Fz"}, "cop": {"x": "Cx"}}]},
            r"applied: 'plate'; expected 'ground_on_body'",
        ),
        (
            {"plates": [{"name": "P", "applied": "ground_on_body", "force": {"z": "Fz"}}]},
            r"give exactly one of moment_about_origin and cop",
        ),
    ],
)
def test_bad_specs_are_validation_errors(tmp_path, patch, match):
    spec = {**CSV_SPEC, **patch}
    with pytest.raises(ValidationError, match=match):
        read_delimited(_write(tmp_path / "t.csv", CSV_TEXT), spec)


def test_bad_spec_toml_file(tmp_path):
    bad = _write(tmp_path / "bad.toml", "[file\ndelimiter = 'tab'\n")
    with pytest.raises(InputFileError, match=r"spec '.*bad.toml' is not valid TOML"):
        read_delimited(_write(tmp_path / "t.csv", CSV_TEXT), bad)
    with pytest.raises(MissingFileError, match=r"spec file '.*absent.toml' does not exist"):
        read_delimited(tmp_path / "t.csv", tmp_path / "absent.toml")


@pytest.mark.parametrize(
    "text, match",
    [
        (
            CSV_TEXT.replace("1.5,,3,4,5,6,10,20,-5,100,200,3000,7", "1.5,2,3,4,5,6,10,20,-5"),
            r"line 4 has 9 fields, expected 13",
        ),
        (CSV_TEXT.replace("1.5,,3", "1.5,abc,3"), r"line 4, column 2 \('A_Y'\): 'abc' is not a number"),
        (
            CSV_TEXT.replace(",extra\n", "\n"),
            r"line 3 has 13 fields, expected 12 \(as the column labels on line 2",
        ),
        ("x\nA_X\n", r"has no data rows after its 2 header rows"),
    ],
)
def test_bad_files_are_input_file_errors_naming_the_line(tmp_path, text, match):
    with pytest.raises(InputFileError, match=match) as info:
        read_delimited(_write(tmp_path / "bad.csv", text), CSV_SPEC)
    assert "bad.csv" in str(info.value)


def test_missing_data_file(tmp_path):
    with pytest.raises(MissingFileError, match=r"delimited file '.*nope.txt' does not exist"):
        read_delimited(tmp_path / "nope.txt", "leg2d")


def test_uniform_refit_refuses_irregular_stamps(tmp_path):
    text = "t\tA.X\tA.Y\n0\t1\t1\n0.01\t1\t1\n0.02\t1\t1\n0.05\t1\t1\n0.06\t1\t1\n"  # a dropped frame pair
    spec = {
        "file": {"delimiter": "tab"},
        "time": {"column": "t", "uniform": True},
        "markers": {"column": "{label}.{axis}", "axes": {"X": "x", "Y": "y"}},
    }
    with pytest.raises(DataQualityError, match=r"not a uniform grid"):
        read_delimited(_write(tmp_path / "gap.txt", text), spec)


def test_decreasing_time_names_the_line(tmp_path):
    text = "t\tA.X\tA.Y\n0\t1\t1\n0.02\t1\t1\n0.01\t1\t1\n"
    spec = {
        "file": {"delimiter": "tab"},
        "time": {"column": "t"},
        "markers": {"column": "{label}.{axis}", "axes": {"X": "x", "Y": "y"}},
    }
    with pytest.raises(InputFileError, match=r"line 4: time 0.01 s does not increase"):
        read_delimited(_write(tmp_path / "back.txt", text), spec)


def test_empty_last_cell_is_a_missing_sample_and_trailing_delimiters_are_ignored(tmp_path):
    text = "t,A.X,A.Y,\n0,1,,\n0.01,1,2,\n"  # trailing comma on every line; A.Y missing in the first row
    spec = {
        "file": {"delimiter": "comma"},
        "time": {"column": "t"},
        "markers": {"column": "{label}.{axis}", "axes": {"X": "x", "Y": "y"}},
    }
    trial = read_delimited(_write(tmp_path / "e.csv", text), spec)
    assert np.all(np.isnan(trial.markers["A"][0]))
    np.testing.assert_array_equal(trial.markers["A"][1], [1.0, 2.0, 0.0])
