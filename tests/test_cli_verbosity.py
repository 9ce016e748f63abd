"""`--quiet` / `--verbose` (issue 5): how much the long-running commands print, and where
(docs/FORMATS.md §Command line).

quiet: errors only (still one JSON object with --json); default: one summary line per trial on stdout, warnings
one line each on stderr; verbose: also what was detected and decided, on stderr. Both flags: usage error, exit 2.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

_CLI = Path(sys.executable).parent / "mocap-id"


def run(*args, cwd):
    assert _CLI.exists(), "the mocap-id console script is not installed: run `pip install -e .` first"
    return subprocess.run([str(_CLI), *args], capture_output=True, text=True, encoding="utf-8", cwd=cwd,
                          timeout=300)


def fast(tmp_path):  # the real embedded trial (it has warnings and plates to report), csv only: ~2 s
    from mocap_id import sample

    return ["analyze", str(sample.path("Gait.c3d")), "--subject", str(sample.path("gait_subject.toml")),
            "--out", str(tmp_path / "o"), "--format", "csv"]


def test_quiet_success_prints_nothing(tmp_path):
    r = run(*fast(tmp_path), "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""  # the sample's two warnings are not printed either
    assert (tmp_path / "o" / "Gait" / "summary.json").is_file()


def test_quiet_json_is_still_exactly_one_object(tmp_path):
    r = run(*fast(tmp_path), "-q", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)  # raises if anything else is on stdout
    assert Path(d["trials"][0]["out"]) == tmp_path / "o" / "Gait"
    assert set(d["trials"][0]["seconds"]) == {"read", "analysis", "write"}  # stage timings, s
    assert r.stderr == ""


def test_default_is_one_summary_line_per_trial_and_one_line_warnings(tmp_path):
    r = run(*fast(tmp_path), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 1
    assert "Gait.c3d: 194 frames" in lines[0] and lines[0].endswith(str(tmp_path / "o" / "Gait"))
    errs = [x for x in r.stderr.splitlines() if x.strip()]
    assert errs and all(x.startswith("mocap-id: warning: ") for x in errs), r.stderr  # no details, no source
    assert "axes:" not in r.stderr and "timings:" not in r.stderr


def test_verbose_says_what_was_detected_and_decided(tmp_path):
    r = run(*fast(tmp_path), "--verbose", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert len(r.stdout.splitlines()) == 1  # stdout is the same summary; the details go to stderr
    err = r.stderr
    for expected in ("mocap-id: Gait.c3d: axes: vertical +z", "mocap-id: Gait.c3d: axes: forward -x",
                     "units: markers in mm", "plates: FP1 (type 4), FP2 (type 4)", "plates: FP2 -> right foot",
                     # per plate, fitted to its noise (issue 12 item 4): Gait.c3d's quiet plates get the 2 N floor
                     "contact threshold (fitted to each plate's noise) FP1 2 N, FP2 2 N",
                     "segment table: preset paper", "filter/derivatives: window (window_s 0.02",  # fitted (issue 12 item 4): 3 samples at 100 Hz
                     "window_s fitted to the trial (Winter's residual analysis: cut-off 17.4 Hz)",
                     "events: 8 from kinematics, plate", "equivalence (full system vs subsystem fed F_f)",
                     "timings: read ", "mocap-id: warning: "):
        assert expected in err, (expected, err)
    # one line each: every stderr line is a prefixed message
    assert all(x.startswith("mocap-id: ") for x in err.splitlines() if x.strip()), err


def test_verbose_json_keeps_stdout_one_object(tmp_path):
    r = run(*fast(tmp_path), "-v", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    json.loads(r.stdout)
    assert "axes: vertical" in r.stderr


def test_quiet_and_verbose_together_is_a_usage_error(tmp_path):
    for args in (["analyze", "-q", "-v"], ["batch", str(tmp_path / "m.toml"), "--quiet", "--verbose"],
                 ["report", str(tmp_path), "-q", "--verbose"]):
        r = run(*args, cwd=tmp_path)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr and "--quiet" in r.stderr
    assert not (tmp_path / "reports").exists()  # nothing ran


def test_errors_are_still_one_line_and_exit_1_under_quiet(tmp_path):
    r = run("analyze", "-q", str(tmp_path / "missing.c3d"), cwd=tmp_path)
    assert r.returncode == 1 and r.stdout == ""
    (line,) = [x for x in r.stderr.splitlines() if x.strip()]
    assert line.startswith("mocap-id: error:") and "missing.c3d" in line
    r = run("report", "-q", str(tmp_path), cwd=tmp_path)  # not a results folder
    assert r.returncode == 1 and r.stdout == ""
    (line,) = [x for x in r.stderr.splitlines() if x.strip()]
    assert line.startswith("mocap-id: error:")


def test_batch_quiet_and_verbose(tmp_path):
    """A one-trial batch whose trial is not a C3D file (fast: it fails at reading and is recorded)."""
    (tmp_path / "S01").mkdir()
    (tmp_path / "S01" / "walk.c3d").write_text("not a c3d file\n" * 20)
    m = tmp_path / "m.toml"
    m.write_text('[[subjects]]\nid = "S01"\nheight_m = 1.67\nmass_kg = 64.0\nsex = "average"\nside = "none"\n'
                 'trials = ["S01/*.c3d"]\n')
    base = ["batch", str(m), "--workers", "1", "--out", str(tmp_path / "o")]
    r = run(*base, "-q", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout == "" and r.stderr == "", (r.stdout, r.stderr)
    r = run(*base, "-q", "--json", cwd=tmp_path)
    assert r.returncode == 0 and json.loads(r.stdout)["counts"]["failed"] == 1 and r.stderr == ""
    r = run(*base, "-v", cwd=tmp_path)
    assert r.returncode == 0 and "1 failed" in r.stdout
    assert "mocap-id: [1/1] S01/walk: failed (" in r.stderr and "mocap-id: batch: 1 trials on processes" in r.stderr


# ------------------------------------------------------------------ the helper itself (in-process, no analysis)


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_only_on_a_terminal_at_the_normal_level_and_ascii(monkeypatch, capsys):
    from mocap_id.cli._output import NORMAL, QUIET, VERBOSE, Output

    for level, tty, drawn in ((NORMAL, True, True), (NORMAL, False, False), (QUIET, True, False),
                              (VERBOSE, True, False)):
        err = _Tty() if tty else io.StringIO()
        monkeypatch.setattr(sys, "stderr", err)
        o = Output(level)
        with o.progress(3) as advance:
            advance()
            o.warning("plate FP2 unloaded\nbaseline offset")  # folded into one line
            advance(2)
        text = err.getvalue()
        assert ("trials" in text and "100%" in text) is drawn, (level, tty, text)
        text.encode("ascii")  # the bar (and the rest) is ASCII: fine in an LC_ALL=C terminal
        if level != QUIET:
            assert "mocap-id: warning: plate FP2 unloaded baseline offset\n" in text
        else:
            assert text == ""
    assert capsys.readouterr().out == ""  # never on stdout
    # one item: no bar, even on a terminal
    err = _Tty()
    monkeypatch.setattr(sys, "stderr", err)
    with Output(NORMAL).progress(1) as advance:
        advance()
    assert err.getvalue() == ""


def test_output_routes_warnings_only_inside_its_block():
    from mocap_id.cli._output import Output

    before = warnings.showwarning
    seen = []
    with Output.open(quiet=True) as o:
        o.warning = seen.append  # type: ignore[method-assign]
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.warn("marker RKNE has a gap")
    assert [str(m) for m in seen] == ["marker RKNE has a gap"]
    assert warnings.showwarning is before  # restored on leaving the block (matters under CliRunner)
    import typer

    with pytest.raises(typer.BadParameter):
        Output.open(quiet=True, verbose=True)
