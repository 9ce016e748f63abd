"""Results and messages a user can trust (issue 16 item 6): an existing file is never replaced or hidden, a
signal leaves no partial or hidden folder, a prosthesis for an able-bodied subject is refused, C3D messages name
CLI options and tell a corrupt header from a truncated file."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mocap_id.errors import InputFileError
from tests.test_cli_analyze import run

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "sample"


def test_an_output_path_that_is_a_file_is_an_error_and_the_file_is_untouched(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "amputee_sim").write_text("my notes", encoding="utf-8")
    r = run("analyze", "--format", "csv", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "exists and is a file, not a folder; it is left untouched" in r.stderr
    assert (out / "amputee_sim").read_text(encoding="utf-8") == "my notes"
    assert sorted(p.name for p in out.iterdir()) == ["amputee_sim"]  # nothing hidden beside it (.old-, .partial-)


def test_atomic_folder_refuses_a_file_destination(tmp_path):
    from mocap_id.io.atomic import atomic_folder

    f = tmp_path / "x"
    f.write_text("keep", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"exists and is a file"):
        with atomic_folder(f):
            pass
    assert f.read_text(encoding="utf-8") == "keep" and sorted(p.name for p in tmp_path.iterdir()) == ["x"]


_HOLD = """
import sys, time
from pathlib import Path
from mocap_id.io.atomic import atomic_folder
dst = Path(sys.argv[1])
with atomic_folder(dst) as tmp:
    (tmp / "half.csv").write_text("partial")
    print("ready", flush=True)
    time.sleep(60)
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("existing", [False, True])
def test_a_signal_while_writing_leaves_no_partial_or_hidden_folder(tmp_path, sig, existing):
    dst = tmp_path / "Gait"
    if existing:  # an earlier result stays as it was
        dst.mkdir()
        (dst / "summary.json").write_text("{}", encoding="utf-8")
    p = subprocess.Popen([sys.executable, "-c", _HOLD, str(dst)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        assert any(c.name.startswith(".Gait.partial-") for c in tmp_path.iterdir())
        p.send_signal(sig)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode != 0
    left = sorted(c.name for c in tmp_path.iterdir())
    assert left == (["Gait"] if existing else [])
    if existing:
        assert [c.name for c in dst.iterdir()] == ["summary.json"]


@pytest.mark.parametrize("prosthesis", ["osl-v2", "/nonexistent/P.toml"])
def test_a_prosthesis_for_an_able_bodied_subject_is_an_error(tmp_path, prosthesis):
    """Never ignored: a real prosthesis is refused for the able-bodied subject; a path that does not exist is
    refused first, by the start-up checks, as any missing file is."""
    r = run("analyze", str(SAMPLE / "Gait.c3d"), "--subject", str(SAMPLE / "gait_subject.toml"), "--prosthesis",
            prosthesis, "--out", str(tmp_path / "o"), "--format", "csv", cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    if prosthesis == "osl-v2":
        assert "the subject is able-bodied" in r.stderr and "--prosthesis" in r.stderr
    else:
        assert "prosthesis '/nonexistent/P.toml' is neither a shipped name" in r.stderr
    assert not (tmp_path / "o").exists()


def _c3d_copy(tmp_path, name="t.c3d") -> Path:
    dst = tmp_path / name
    dst.write_bytes((SAMPLE / "Gait.c3d").read_bytes())
    return dst


def test_a_truncated_c3d_names_the_cli_option_and_the_option_reads_it(tmp_path):
    from mocap_id.io.c3d import read_c3d

    p = _c3d_copy(tmp_path)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) - 200_000])
    with pytest.raises(InputFileError) as e:
        read_c3d(p)
    msg = str(e.value)
    assert "is truncated" in msg and "--allow-truncated" in msg and "read_c3d(" not in msg
    r = run("analyze", str(p), "--subject", str(SAMPLE / "gait_subject.toml"), "--out", str(tmp_path / "o"),
            "--format", "csv", cwd=tmp_path)
    assert r.returncode == 1 and "--allow-truncated" in r.stderr
    r = run("analyze", str(p), "--subject", str(SAMPLE / "gait_subject.toml"), "--out", str(tmp_path / "o"),
            "--format", "csv", "--allow-truncated", cwd=tmp_path)
    # the frames that are there are read (a warning says so); the analysis may or may not find enough of them,
    # but the file is no longer refused as truncated
    assert "is truncated:" not in "\n".join(ln for ln in r.stderr.splitlines() if "error" in ln)


def test_a_corrupt_header_frame_word_is_not_called_truncation(tmp_path):
    from mocap_id.io.c3d import read_c3d

    p = _c3d_copy(tmp_path)
    raw = bytearray(p.read_bytes())
    first, last = struct.unpack("<2H", raw[6:10])
    raw[8:10] = struct.pack("<H", last + 500)  # header word 5, the last frame: corrupt
    p.write_bytes(bytes(raw))
    with pytest.raises(InputFileError) as e:
        read_c3d(p)
    msg = str(e.value)
    assert "corrupt header" in msg and "POINT:FRAMES" in msg and "not a truncated file" in msg


def test_ezc3d_messages_lose_their_python_only_advice_and_control_characters():
    from mocap_id.io.c3d.reader import ezc3d_message

    raw = ("Bad\nname\r in record. The format is not standard. If you want to ignore this error, set "
           "ignoreBadFormatting to true")
    out = ezc3d_message(RuntimeError(raw))
    assert "ignoreBadFormatting" not in out and "\n" not in out and "\r" not in out and "\\n" in out
    assert len(ezc3d_message("x" * 1000)) < 340


def test_time_range_parsing():
    from mocap_id.errors import ValidationError
    from mocap_id.io.time_range import parse_time_range

    assert parse_time_range("0.45,1.8") == (0.45, 1.8) and parse_time_range("0.45 1.8") == (0.45, 1.8)
    for bad in ("1.8,0.45", "a,b", "1", "nan,1"):
        with pytest.raises(ValidationError):
            parse_time_range(bad)


def test_sigterm_during_cli_analyze_leaves_nothing_hidden(tmp_path):
    # the embedded sample takes a few seconds: stop it part-way, then nothing but finished folders may remain
    exe = Path(sys.executable).parent / "mocap-id"
    p = subprocess.Popen([str(exe), "analyze", "--out", str(tmp_path / "o"), "--format", "csv,html"],
                         cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        o = tmp_path / "o"
        if o.exists() and any(c.name.startswith(".") for c in o.iterdir()):
            break
        time.sleep(0.01)
    if p.poll() is None:
        os.kill(p.pid, signal.SIGTERM)
    p.wait(timeout=60)
    o = tmp_path / "o"
    hidden = [c.name for c in o.iterdir() if c.name.startswith(".")] if o.exists() else []
    assert hidden == []


def test_a_c3d_record_name_with_control_characters_is_escaped_in_the_message(tmp_path):
    from mocap_id.io.c3d import read_c3d

    p = _c3d_copy(tmp_path)
    raw = bytearray(p.read_bytes())
    start = (raw[0] - 1) * 512 + 4  # the first parameter record: name length, group id, name ("POINT")
    raw[start + 1] = 0  # group id 0: a damaged section
    raw[start + 4] = 0x0A  # "PO\nNT"
    p.write_bytes(bytes(raw))
    with pytest.raises(InputFileError) as e:
        read_c3d(p)
    msg = str(e.value)
    assert "record 'PO\\x0aNT' at byte" in msg and "\n" not in msg


def test_time_range_cuts_a_marker_trial(tmp_path):
    import json

    r = run("analyze", str(SAMPLE / "Gait.c3d"), "--subject", str(SAMPLE / "gait_subject.toml"), "--time-range",
            "2.0,3.5", "--out", str(tmp_path / "o"), "--format", "csv", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "Gait" / "summary.json").read_text(encoding="utf-8"))
    fr = s["analyzed_frames"]
    assert fr["t0_s"] >= 2.0 and fr["t1_s"] <= 3.5 and s["file"]["time_range_s"] == [2.0, 3.5]
    assert max(s["equivalence_max_abs_Nm"].values()) <= 1e-9
