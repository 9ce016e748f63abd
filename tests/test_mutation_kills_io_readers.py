"""Fast tests that kill the mutants benchmarks/mutation.py found alive in the io readers (issue 15).

Each builds its input by hand — a C3D written with ezc3d's own API and patched byte by byte where the C3D
specification (c3d.org, *The C3D File Format User Guide*) says a word lives, a TRC/STO/MOT/URDF text — so the
expected value is the one written into the file (or the spec's definition), never the reader's own output.
"""

from __future__ import annotations

import math
import re
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

from mocap_id.errors import DataQualityError, InputFileError, ValidationError
from mocap_id.io.c3d import read_c3d

# ------------------------------------------------------------------------------------------------------- C3D


def _int_parameter(c, group: str, name: str, values) -> None:
    """An INT (C3D type 2) parameter: ezc3d's ``add_parameter`` stores Python ints as floats."""
    import ezc3d

    arr = np.asarray(values, dtype=np.int64).reshape(-1 if np.ndim(values) < 2 else np.shape(values))
    param = ezc3d.ezc3d.Parameter(name)
    param.set(ezc3d.ezc3d.VecInt([int(v) for v in arr.reshape(-1, order="F")]), list(arr.shape))
    c["parameters"].add_parameter(group, param)


def _c3d(path: Path, *, n: int = 20, rate: float = 100.0, per: int = 10, fz: np.ndarray | None = None,
         force_unit: str = "N", analog_rate: float | None = None, labels=("A", "B"),
         zero=(0, 0)) -> Path:
    """One type-2 plate (corners 0.6 × 0.4 m, Z-up lab), channels Fx1..Mz1 = 1..6, markers at (0.5, 0.5, 0.5) m.

    ``fz`` (n·per,) is the Fz channel as written (plate axes: z down, so +Fz is the foot pushing down)."""
    import ezc3d

    c = ezc3d.c3d()
    par = c["parameters"]
    par["POINT"]["RATE"]["value"] = [rate]
    par["POINT"]["LABELS"]["value"] = tuple(labels)
    par["POINT"]["UNITS"]["value"] = ("m",)
    pts = np.ones((4, len(labels), n))
    pts[:3] = 0.5
    c["data"]["points"] = pts
    par["ANALOG"]["RATE"]["value"] = [analog_rate if analog_rate else rate * per]
    par["ANALOG"]["LABELS"]["value"] = ("Fx1", "Fy1", "Fz1", "Mx1", "My1", "Mz1")
    par["ANALOG"]["UNITS"]["value"] = (force_unit,) * 3 + (force_unit + "m",) * 3
    a = np.zeros((1, 6, n * per))
    a[0, 2] = np.full(n * per, 500.0) if fz is None else fz
    c["data"]["analogs"] = a
    _int_parameter(c, "FORCE_PLATFORM", "USED", [1])
    _int_parameter(c, "FORCE_PLATFORM", "TYPE", [2])
    _int_parameter(c, "FORCE_PLATFORM", "ZERO", list(zero))
    corners = np.array([[0.6, 0, 0], [0, 0, 0], [0, 0.4, 0], [0.6, 0.4, 0]]).T  # z = (c1-c2)x(c1-c4): down
    c.add_parameter("FORCE_PLATFORM", "CORNERS", corners.reshape(3, 4, 1).tolist())
    c.add_parameter("FORCE_PLATFORM", "ORIGIN", [[0.0], [0.0], [-0.04]])
    _int_parameter(c, "FORCE_PLATFORM", "CHANNEL", np.arange(1, 7).reshape(6, 1))
    c.write(str(path))
    return path


def _read(path, **kw):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        trial = read_c3d(path, isolate=False, **kw)
    return trial, [str(w.message) for w in got]


def _word(buf: bytes, word: int) -> int:
    """Header word ``word`` (1-based, 16-bit little-endian: ezc3d writes Intel files)."""
    return struct.unpack_from("<H", buf, 2 * (word - 1))[0]


@pytest.mark.parametrize("unit, factor", [("kN", 1e3), ("lbf", 4.4482216152605)])  # SI: k = 1e3; 1 lbf exact
def test_plate_channels_in_kn_or_lbf_give_forces_in_newtons(tmp_path, unit, factor):
    """ezc3d reports every plate's force unit as "N" and does not convert: the channels' ANALOG:UNITS must."""
    trial, _ = _read(_c3d(tmp_path / "k.c3d", force_unit=unit, fz=np.full(200, 0.5)))
    vertical = trial.force_plates[0].force @ [0.0, 0.0, 1.0]
    # 0.5 unit written as float32 (exact): the product is exact to 1e-12 relative
    np.testing.assert_allclose(np.abs(vertical), 0.5 * factor, rtol=1e-12)
    # the same channel read as an analog, converted by its unit: both routes agree
    np.testing.assert_allclose(np.abs(trial.analogs["Fz1"]), 0.5 * factor, rtol=1e-12)


def test_frame_numbers_read_are_the_header_first_frame_and_count(tmp_path):
    path = _c3d(tmp_path / "f.c3d")
    buf = bytearray(path.read_bytes())
    n = _word(buf, 5) - _word(buf, 4) + 1
    struct.pack_into("<HH", buf, 6, 5, 5 + n - 1)  # header words 4-5: first and last frame
    path.write_bytes(bytes(buf))
    trial, _ = _read(path)
    md = trial.metadata
    assert (md["first_frame_read"], md["last_frame_read"], md["frames_read"]) == (5, 24, 20)
    # frame 5 of a capture starting at t = 0; one division of a float32 rate of 100 (exact): 1e-12 s is rounding
    assert trial.time[0] == pytest.approx(4 / 100.0, abs=1e-12)


def test_zero_frames_median_covers_exactly_the_declared_frames(tmp_path):
    """FORCE_PLATFORM:ZERO = 1, 2 → samples 0..19 (10 per frame). One sample of exactly 0 N makes ezc3d's COP
    non-finite there, so the offset is reported (not removed) as the median of those 20 vertical samples."""
    fz = np.full(200, -400.0)  # loaded after frame 2 (plate axes: -Fz is upward on the plate → action stored)
    fz[:10] = -5.0  # frame 1
    fz[0] = 0.0
    fz[10:20] = -30.0  # frame 2
    trial, _ = _read(_c3d(tmp_path / "z.c3d", fz=fz, zero=(1, 2)), plate_force_convention="reaction")
    md = trial.metadata["plates"][0]
    assert not isinstance(md.get("zero_baseline"), dict)
    # sorted: 10 × 30 N, 9 × 5 N, 0 → median (30 + 5) / 2 = 17.5 N; frame 2 alone would be 30 N
    # integers and halves are exact in float32 and float64: 1e-9 N only absorbs the plate-frame projection
    assert abs(md["baseline_vertical_N"]) == pytest.approx(17.5, abs=1e-9)


def test_an_analog_rate_equal_to_frame_rate_times_samples_to_float32_is_not_reported(tmp_path):
    """NTSC 59.94 Hz × 20: ANALOG:RATE 1198.8 and POINT:RATE 59.94 agree to float32 rounding (6e-8 relative)."""
    trial, warns = _read(_c3d(tmp_path / "r.c3d", rate=59.94, per=20, analog_rate=1198.8))
    assert not [w for w in warns if "disagrees" in w]
    # the file's float32 1198.8 (rounding 6e-8 relative) kept as written: 1e-6 relative is that with margin
    assert trial.metadata["analog_rate_Hz"] == pytest.approx(1198.8, rel=1e-6)


def test_plate_sign_warning_only_under_the_auto_convention(tmp_path):
    fz = np.where(np.arange(200) < 100, 500.0, -500.0)  # half the loaded samples push each way
    _, warns = _read(_c3d(tmp_path / "s.c3d", fz=fz))
    assert [w for w in warns if "pulling the body down" in w]
    for told in ("action", "reaction"):
        _, warns = _read(_c3d(tmp_path / f"s_{told}.c3d", fz=fz), plate_force_convention=told)
        assert not [w for w in warns if "pulling the body down" in w], told


def test_plate_channels_named_from_force_platform_channel(tmp_path):
    trial, _ = _read(_c3d(tmp_path / "c.c3d"))
    assert trial.metadata["plates"][0]["channels"] == ["Fx1", "Fy1", "Fz1", "Mx1", "My1", "Mz1"]


def test_repeated_point_label_note_counts_from_one(tmp_path):
    trial, warns = _read(_c3d(tmp_path / "d.c3d", labels=("A", "A")))
    assert any("#2 'A' -> 'A_2'" in w for w in warns)
    assert list(trial.markers) == ["A", "A_2"]


def test_data_start_on_the_parameter_block_is_refused(tmp_path):
    path = _c3d(tmp_path / "p.c3d")
    buf = bytearray(path.read_bytes())
    struct.pack_into("<H", buf, 16, buf[0])  # header word 9 (data start) := byte 1 (parameter block)
    path.write_bytes(bytes(buf))
    with pytest.raises(InputFileError, match=rf"data at block {buf[0]} .*expected after the parameter section"):
        read_c3d(path, isolate=False)


def test_truncated_file_message_names_the_data_start_byte(tmp_path):
    path = _c3d(tmp_path / "t.c3d")
    buf = path.read_bytes()
    start = (_word(buf, 9) - 1) * 512  # the spec: blocks of 512 bytes numbered from 1
    path.write_bytes(buf[:start + 100])
    with pytest.raises(InputFileError, match=rf"from byte {start}\)"):
        read_c3d(path, isolate=False)


def test_dimensions_past_the_next_record_name_its_file_byte(tmp_path):
    path = _c3d(tmp_path / "n.c3d")
    buf = bytearray(path.read_bytes())
    pstart = (buf[0] - 1) * 512
    pos = pstart + 4  # the section's 4-byte header, then records: nchar, id, name, offset word, ...
    while True:
        nchar, gid = struct.unpack_from("<bb", buf, pos)
        p = pos + 2 + abs(nchar)
        offset = struct.unpack_from("<h", buf, p)[0]
        if gid > 0:  # the first parameter record (groups have negative ids)
            break
        pos = p + offset
    buf[p + 3] = 255  # its dimension count: 255 dimensions cannot fit before the next record
    path.write_bytes(bytes(buf))
    with pytest.raises(InputFileError, match=rf"running past the next record at byte {p + offset}\b"):
        read_c3d(path, isolate=False)


# ---------------------------------------------------------------------------------------------- TRC / STO / MOT

_TRC = ("PathFileType\t4\t(X/Y/Z)\tprobe.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n"
        "100\t100\t3\t1\tmm\t100\t1\t3\nFrame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n\n")


def test_trc_file_name_rate_and_cut_last_row(tmp_path):
    from mocap_id.io.opensim.trc import read_trc

    path = tmp_path / "ok.trc"
    path.write_text(_TRC + "1\t0.00\t1\t2\t3\n2\t0.01\t1\t2\t3\n3\t0.02\t1\t2\t3\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # DataRate 100 Hz and the 0.01 s stamps agree: no warning
        trial = read_trc(path)
    assert trial.metadata["file_name"] == "probe.trc"  # line 1's fourth field
    path.write_text(_TRC + "1\t0.00\t1\t2\t3\n2\t0.01\t1\t2\t3\n3\t0.02\t1\t2\n")
    with pytest.raises(InputFileError, match=r"line 9 has 4 fields.*the file ends there: cut mid-row"):
        read_trc(path)


_STO = "Coordinates\nversion=1\nnRows={n}\nnColumns=3\ninDegrees=yes\nendheader\ntime\tknee_angle_r\tother\n"


def test_sto_time_jump_of_two_steps_is_reported(tmp_path):
    from mocap_id.io.opensim.storage import read_sto

    t = [0.00, 0.01, 0.02, 0.04, 0.05]  # one 10 ms sample missing before line 11 (0.04 s)
    path = tmp_path / "j.sto"
    path.write_text(_STO.format(n=len(t)) + "".join(f"{x:.2f}\t1\t2\n" for x in t))
    with pytest.warns(UserWarning, match=r"line 11: time jumps by 0.02 s"):
        header, _, _ = read_sto(path)
    assert header["time_jumps"] == 1


def test_mot_knee_slightly_extended_is_not_called_hyperextended(tmp_path):
    """gait2392: knee_angle_r < 0 in flexion, so +2 deg is 2 deg of extension, inside the 5 deg warning limit."""
    from mocap_id.io.opensim.storage import read_mot

    path = tmp_path / "k.mot"
    path.write_text(_STO.format(n=3) + "".join(f"{x:.2f}\t2\t0\n" for x in (0.0, 0.01, 0.02)))
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        trial = read_mot(path)
    assert not [w for w in got if "hyperextended" in str(w.message)]
    # one multiplication by pi/180 and a sign: 1e-15 relative is its rounding
    np.testing.assert_allclose(trial.coordinates["knee_r"], -math.radians(2.0), rtol=1e-15)
    path.write_text(_STO.format(n=3) + "".join(f"{x:.2f}\t6\t0\n" for x in (0.0, 0.01, 0.02)))
    with pytest.warns(UserWarning, match="hyperextended"):
        read_mot(path)


def test_printable_escapes_delete():
    from mocap_id.io.opensim._common import printable

    assert "\\x7f" in printable("a\x7fb")  # DEL (0x7f) is a control character, not printable ASCII (0x20-0x7e)
    assert "~" in printable("~")  # 0x7e is


# --------------------------------------------------------------------------------------------------- delimited

_SPEC_TOML = """[file]
delimiter = "auto"
[time]
column = "t"
uniform = true
[markers]
column = "{label}.{axis}"
axes = { X = "x", Y = "y" }
"""


def test_delimiter_auto_read_from_a_toml_spec(tmp_path):
    from mocap_id.io.delimited import read_delimited

    spec = tmp_path / "s.toml"
    spec.write_text(_SPEC_TOML)
    data = tmp_path / "d.txt"
    data.write_text("t,A.X,A.Y\n" + "".join(f"{0.01 * k:.2f},1,2\n" for k in range(5)))
    trial = read_delimited(data, spec)
    np.testing.assert_allclose(trial.markers["A"][:, :2], [[1.0, 2.0]] * 5, rtol=0, atol=0)  # parsed integers: exact


def test_uniform_refit_refuses_a_stamp_a_third_of_a_step_off(tmp_path):
    """0.1 dt is the limit: a stamp 0.3 dt off the grid (a jitter no rounding explains) is refused."""
    from mocap_id.io.delimited import read_delimited

    spec = tmp_path / "s.toml"
    spec.write_text(_SPEC_TOML)
    t = 0.01 * np.arange(6)
    t[3] += 0.003
    data = tmp_path / "d.txt"
    data.write_text("t,A.X,A.Y\n" + "".join(f"{x:.4f},1,2\n" for x in t))
    with pytest.raises(DataQualityError, match="not a uniform grid"):
        read_delimited(data, spec)


# ------------------------------------------------------------------------------------------------ trial, URDF


def test_rate_of_a_trial_without_frames_is_nan_without_a_numpy_warning():
    from mocap_id.io.trial import Trial

    trial = Trial(source="empty", time=np.zeros(0), markers={})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isnan(trial.rate)


def test_prosthesis_urdf_error_names_the_shank_joint(tmp_path):
    from mocap_id.io.definitions import load_prosthesis, load_prosthesis_urdf
    from mocap_id.model.urdf import prosthesis_to_urdf

    text = prosthesis_to_urdf(load_prosthesis("osl-v2"))
    shank = re.search(r'<link name="shank">.*?</link>', text).group(0)
    text = text.replace(shank, re.sub(r'izz="[^"]*"', 'izz="1e-9"', shank))
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    knee = re.search(r'<joint name="([^"]+)"[^>]*><parent link="socket"/>', text).group(1)
    with pytest.raises(ValidationError, match=rf"link {knee}: izz = 1e-09"):
        load_prosthesis_urdf(path)
