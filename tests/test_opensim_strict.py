"""OpenSim readers on the real Rajagopal files and on broken variants made from them here: liberal in what OpenSim
accepts (header spacing, the older Storage header), strict about what is broken (cells, counts, time)."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from mocap_id.errors import InputFileError
from mocap_id.io.opensim import read_grf_mot, read_mot, read_sto, read_trc


def _lines(path):
    return path.read_text(encoding="utf-8").split("\n")


def _write(tmp_path, name, lines):
    p = tmp_path / name
    p.write_text("\n".join(lines), encoding="utf-8")
    return p


# ---------------------------------------------------------------------------------------------- what loads


@pytest.mark.parametrize("name,frames,n_markers", [("motion_capture_walk.trc", 238, 41),
                                                   ("static_walk_1.trc", 287, 64),
                                                   ("motion_capture_run.trc", 510, 42),
                                                   ("static_run.trc", 397, 64)])
def test_rajagopal_trc_files_load(raj, name, frames, n_markers):
    # the walking files' line 1 is "PathFileType  4" (spaces) and their line 3 has doubled tabs: OpenSim reads
    # both word by word
    if "walk" in name:
        assert lines_start(raj / "ExpData" / name).startswith("PathFileType  4")
    if name == "motion_capture_walk.trc":
        assert "\t\t" in (raj / "ExpData" / name).read_text(encoding="utf-8").split("\n")[2]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # these files have no gaps: no warning either
        t = read_trc(raj / "ExpData" / name)
    assert t.n_frames == frames and len(t.markers) == n_markers
    assert t.metadata["units"] == "mm" and t.metadata["point_units"] == "mm"
    # mm -> m: a walking subject's markers lie within a few metres of the lab origin, not thousands
    xyz = np.concatenate([v for v in t.markers.values()])
    assert np.nanmax(np.abs(xyz)) < 10.0


def lines_start(p):
    return p.read_text(encoding="utf-8").split("\n", 1)[0]


def test_both_storage_header_styles_load_and_are_counted(raj):
    h, t, c = read_sto(raj / "ExpData" / "grf_walk.mot")  # version=1, nRows=, nColumns=
    assert t.size == 4778 and len(c) == 18 and h["nRows"] == "4778"
    h, t, c = read_sto(raj / "ExpData" / "grf_run.mot")  # name / datacolumns / datarows / range / endheader
    assert t.size == 5091 and len(c) == 18
    assert h["datarows"] == "5091" and h["datacolumns"] == "19" and h["name"] == "grf_run.mot"
    assert "older" in h["header_style"]
    g = read_grf_mot(raj / "ExpData" / "grf_run.mot")
    assert [p.name for p in g.force_plates] == ["R", "L"]
    # the running subject's peak vertical force is a few body weights (72.8 kg): N, not kN or g
    assert 1500 < float(np.nanmax(g.force_plates[0].force[:, 1])) < 3000


# ------------------------------------------------------------------------------------------------ cells


@pytest.mark.parametrize("cell", ["inf", "-Infinity", "1e400", "1_234.5", "\uff11\uff12", "0x10", "nan(ind)"])
def test_a_cell_that_is_not_a_plain_decimal_is_refused_at_file_line_column(raj, tmp_path, cell):
    lines = _lines(raj / "ExpData" / "motion_capture_walk.trc")
    row = lines[10].split("\t")
    row[3] = cell  # field 4: the Y of the first marker
    lines[10] = "\t".join(row)
    p = _write(tmp_path, "odd.trc", lines)
    col = len("\t".join(row[:3])) + 2
    with pytest.raises(InputFileError) as e:
        read_trc(p)
    msg = str(e.value)
    assert f"odd.trc:11:{col}:" in msg and "field 4" in msg and "R.Shoulder.Y" in msg
    assert msg.isascii() or "\u2026" in msg  # full-width digits are shown escaped, never as look-alike digits
    assert "\uff11" not in msg and "\n" not in msg


def test_gaps_are_counted_per_marker_and_a_marker_missing_everywhere_says_so(raj, tmp_path):
    lines = _lines(raj / "ExpData" / "motion_capture_walk.trc")
    data = [i for i, ln in enumerate(lines) if i >= 5 and ln.strip()]
    for k, i in enumerate(data):
        row = lines[i].split("\t")
        row[2:5] = ["", "", ""]  # R.Shoulder: empty in every frame
        if k < 7:
            row[5:8] = ["NaN", "NaN", "NaN"]  # L.Shoulder: 7 frames missing
        lines[i] = "\t".join(row)
    p = _write(tmp_path, "gaps.trc", lines)
    with pytest.warns(UserWarning) as rec:
        t = read_trc(p)
    text = " | ".join(str(w.message) for w in rec)
    assert "1 markers missing in all 238 rows: R.Shoulder" in text
    assert "L.Shoulder 7/238" in text
    assert t.metadata["missing_samples"] == {"R.Shoulder": 238, "L.Shoulder": 7}
    assert np.isnan(t.markers["R.Shoulder"]).all() and np.isnan(t.markers["L.Shoulder"][:7]).all()


def test_storage_gaps_are_counted_per_column(raj, tmp_path):
    lines = _lines(raj / "ExpData" / "grf_walk.mot")
    for i in (8, 9, 10):
        row = lines[i].split("\t")
        row[2] = "NaN"
        lines[i] = "\t".join(row)
    p = _write(tmp_path, "g.mot", lines)
    with pytest.warns(UserWarning, match=r"1 columns with missing samples .*ground_force_r_vy 3/4778"):
        h, _, _ = read_sto(p)
    assert h["missing_samples"] == {"ground_force_r_vy": 3}


# ------------------------------------------------------------------------------------------ header counts


@pytest.mark.parametrize("keep", [0, 100])
def test_a_trc_cut_short_says_how_many_rows_were_expected_and_found(raj, tmp_path, keep):
    lines = _lines(raj / "ExpData" / "motion_capture_walk.trc")
    p = _write(tmp_path, "cut.trc", lines[:6 + keep])  # 5 header lines, one blank line, then rows
    with pytest.raises(InputFileError, match=rf"NumFrames=238 but {keep} data rows .*expected 238, found {keep}"):
        read_trc(p)


def test_a_trc_cut_mid_row_says_so(raj, tmp_path):
    text = (raj / "ExpData" / "motion_capture_walk.trc").read_text(encoding="utf-8")
    p = tmp_path / "midrow.trc"
    p.write_text(text[: len(text) // 2], encoding="utf-8")
    with pytest.raises(InputFileError, match=r"the file ends there: cut mid-row"):
        read_trc(p)


@pytest.mark.parametrize("name,keep,key,n", [("grf_run.mot", 4591, "datarows", 5091),
                                             ("grf_run.mot", 0, "datarows", 5091),
                                             ("grf_walk.mot", 4000, "nRows", 4778)])
def test_storage_row_counts_are_checked_in_both_header_styles(raj, tmp_path, name, keep, key, n):
    lines = _lines(raj / "ExpData" / name)
    end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    p = _write(tmp_path, name, lines[: end + 2 + keep])
    with pytest.raises(InputFileError, match=rf"header says {key}={n} but {keep} data rows .*expected {n}, "
                                             rf"found {keep}.*cut short"):
        read_sto(p)


def test_storage_column_count_of_the_older_header_is_checked(raj, tmp_path):
    lines = _lines(raj / "ExpData" / "grf_run.mot")
    lines[1] = "datacolumns 20"
    p = _write(tmp_path, "c.mot", lines)
    with pytest.raises(InputFileError, match=r"datacolumns=20 but line 6 has 19 column labels"):
        read_sto(p)
    lines[1] = "datacolumns nineteen"
    p = _write(tmp_path, "c.mot", lines)
    with pytest.raises(InputFileError, match=r"datacolumns='nineteen' is not a count"):
        read_sto(p)


# -------------------------------------------------------------------------------------------------- time


def test_a_time_jump_with_consecutive_frame_numbers_is_refused(raj, tmp_path):
    lines = _lines(raj / "ExpData" / "motion_capture_walk.trc")
    data = [i for i, ln in enumerate(lines) if i >= 5 and ln.strip()]
    for i in data[100:]:  # +1 s from frame 101 on, frame numbers untouched
        row = lines[i].split("\t")
        row[1] = f"{float(row[1]) + 1.0:.6f}"
        lines[i] = "\t".join(row)
    p = _write(tmp_path, "jump.trc", lines)
    with pytest.raises(InputFileError, match=rf"line {data[100] + 1}: time jumps by 1.01 s .* Frame# goes "
                                             r"from 100 to 101"):
        read_trc(p)


def test_time_that_does_not_increase_is_refused_and_a_storage_jump_is_reported(raj, tmp_path):
    lines = _lines(raj / "ExpData" / "grf_walk.mot")
    rows = [ln for ln in lines[7:] if ln.strip()]
    back = list(lines)
    back[20] = back[19]  # a repeated row: time stands still
    with pytest.raises(InputFileError, match=r"line 21: time .* does not increase"):
        read_sto(_write(tmp_path, "b.mot", back))
    jump = lines[:7] + rows[:1000] + rows[1500:]  # 0.25 s of samples missing
    jump[2] = f"nRows={len(jump) - 7}"
    with pytest.warns(UserWarning, match=r"line 1008: time jumps by 0.2505 s .*samples are missing"):
        h, t, _ = read_sto(_write(tmp_path, "j.mot", jump))
    assert h["time_jumps"] == 1 and t.size == len(jump) - 7


def test_in_degrees_with_a_bad_value_is_named_not_reported_missing(tmp_path):
    p = _write(tmp_path, "ik.mot", ["Coordinates", "version=1", "nRows=2", "nColumns=2", "inDegrees=maybe",
                                    "endheader", "time\thip_flexion_r", "0\t1", "0.01\t2"])
    with pytest.raises(InputFileError, match=r"inDegrees='maybe' is not a valid value \(expected inDegrees=yes"):
        read_mot(p)


def test_file_bytes_in_header_messages_are_escaped(tmp_path):
    p = _write(tmp_path, "ctl.trc", ["Path\x1bFileType\t4\t(X/Y/Z)\tx", "a", "b", "c", "d"])
    with pytest.raises(InputFileError) as e:
        read_trc(p)
    assert "\\x1b" in str(e.value) and "\x1b" not in str(e.value)
    assert re.search(r"expected 'PathFileType'", str(e.value))
