"""Issue 12 item 4: the derivative filter fitted to each trial (Winter's residual analysis), reported, and an
explicit setting always winning."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mocap_id.io.settings import AnalysisSettings, settings_from_mapping
from mocap_id.kinematics.residual_analysis import (
    equivalent_window,
    fitted_derivative_options,
    residual_cutoff,
    window_gain,
)

FS = 100.0
T = np.arange(1000) / FS  # 10 s at 100 Hz
SIGNAL = np.column_stack([np.sin(2 * np.pi * T) + 0.3 * np.sin(2 * np.pi * 3 * T), 0.5 * np.sin(2 * np.pi * 2 * T)])


def test_residual_analysis_finds_the_noise_and_a_cutoff_between_signal_and_noise():
    noise_sd = 0.005
    x = SIGNAL + np.random.default_rng(1).normal(0.0, noise_sd, SIGNAL.shape)
    r = residual_cutoff(T, x)
    # the intercept estimates the white noise's RMS: within 10 % (the noise region's 0.2-0.4 fs holds ~40 % of
    # white noise's power, the line's extrapolation to 0 Hz recovers the rest; seen 0.0049 and 0.0052)
    np.testing.assert_allclose(r["noise_rms"], noise_sd, rtol=0.10)
    # the cut-off lies above the signal's highest component (3 Hz, 2 Hz) and well below Nyquist (seen 7.6, 5.7)
    assert all(3.0 < fc < 15.0 for fc in r["cutoff_hz"]), r["cutoff_hz"]
    assert "Winter" in r["method"]


def test_more_noise_gives_a_lower_cutoff():
    rng = np.random.default_rng(2)
    low = residual_cutoff(T, SIGNAL[:, 0] + rng.normal(0, 0.001, T.size))["cutoff_hz"][0]
    high = residual_cutoff(T, SIGNAL[:, 0] + rng.normal(0, 0.02, T.size))["cutoff_hz"][0]
    assert high < low


def test_equivalent_window_is_minus_3_db_at_the_cutoff():
    for fc, fs in ((6.0, 100.0), (6.0, 1000.0), (17.4, 100.0), (300.0, 10000.0)):
        w = equivalent_window(fc, fs)
        n = w["window_samples"]
        assert n % 2 == 1 and n >= 3
        assert w["window_s"] == pytest.approx((n - 1) / fs)
        # the chosen odd N is the one closest to -3 dB: its neighbours are farther
        target = 1 / math.sqrt(2)
        for other in (n - 2, n + 2):
            if other >= 3:
                assert abs(window_gain(other, fc, fs) - target) >= abs(w["gain_at_cutoff"] - target)
    # fine sampling: (N - 1) / fs -> 0.443 / fc (sinc(0.443) = 0.707); 3 %: N is odd, so it moves in steps of
    # 2 samples, 2.7 % of N ~ 74 (0.072 s found, 0.0738 s the continuous value)
    assert equivalent_window(6.0, 1000.0)["window_s"] == pytest.approx(0.443 / 6.0, rel=0.03)


def test_explicit_values_win_and_fitted_ones_are_reported():
    opts, fit = fitted_derivative_options(T, SIGNAL, "window", {"window_s": 0.05})
    assert opts == {"window_s": 0.05} and fit is None
    opts, fit = fitted_derivative_options(T, SIGNAL, "butterworth", {"cutoff_hz": 6.0, "order": 2})
    assert opts["cutoff_hz"] == 6.0 and fit is None
    opts, fit = fitted_derivative_options(T, SIGNAL, "window", {"window_s": "fitted"})
    assert fit["fitted"] == "window_s" and opts["window_s"] == fit["value"] and len(fit["cutoff_hz_per_coordinate"]) == 2
    opts, fit = fitted_derivative_options(T, SIGNAL, "butterworth", {"cutoff_hz": "fitted", "order": 2})
    assert opts["cutoff_hz"] == fit["value"] == fit["cutoff_hz"]
    json.dumps(fit)  # lands in summary.json


def test_settings_default_is_fitted_and_the_paper_window_is_one_setting_away():
    assert AnalysisSettings().window_s == "fitted" and AnalysisSettings().cutoff_hz == "fitted"
    assert settings_from_mapping({"window_s": 0.05}).derivative_options() == {"window_s": 0.05}
    with pytest.raises(Exception, match='positive number or "fitted"'):
        AnalysisSettings(window_s="auto")


def test_gait_c3d_summary_reports_the_fit(tmp_path):
    import subprocess
    import sys

    from mocap_id import sample

    cli = Path(sys.executable).parent / "mocap-id"

    def run(out, *extra):
        r = subprocess.run([str(cli), "analyze", str(sample.path("Gait.c3d")), "--subject",
                            str(sample.path("gait_subject.toml")), "--out", str(out), "--format", "csv", *extra],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        return json.loads(next(Path(out).rglob("summary.json")).read_text())

    s = run(tmp_path / "fitted")
    d = s["derivatives"]
    assert s["settings"]["window_s"] == "fitted"  # what the user asked
    assert d["fitted"]["fitted"] == "window_s" and d["window_s"] == d["fitted"]["value"]
    # Gait.c3d at 100 Hz: median cut-off 17.4 Hz over the 12 coordinates -> 3 samples (0.02 s); 0.5 Hz is
    # the spacing of the cut-offs tried there (80 log-spaced, 0.5-40 Hz: 5.7 % apart)
    assert d["fitted"]["cutoff_hz"] == pytest.approx(17.4, abs=0.5) and d["window_samples"] == 3
    toml = tmp_path / "paper.toml"
    toml.write_text("window_s = 0.05\n")
    s = run(tmp_path / "paper", "--settings", str(toml))
    assert s["derivatives"]["window_s"] == 0.05 and s["derivatives"]["fitted"].startswith("no")


def test_a_smoothed_away_impact_is_warned_with_its_numbers():
    import warnings

    from mocap_id.app.pipeline import _warn_if_peak_smoothed
    from mocap_id.kinematics.derivatives import differentiate, smooth_like

    t = np.arange(300) / FS
    stance = np.where((t > 1.0) & (t < 1.6), 700.0 * np.sin(np.pi * (t - 1.0) / 0.6), 0.0)  # a 0.6 s stance
    impact = stance + np.where(np.abs(t - 1.03) < 0.015, 800.0, 0.0)  # a 30 ms, 800 N heel-strike transient
    settings = differentiate(t, np.sin(t), window_s=0.05).settings
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        _warn_if_peak_smoothed(t, stance, smooth_like(t, stance, settings).values, settings)
    assert not got  # a 5-sample average keeps a 0.6 s half-sine's peak to 1 %
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        _warn_if_peak_smoothed(t, impact, smooth_like(t, impact, settings).values, settings)
    (w,) = got
    # 3 samples (1.02-1.04 s) carry the 800 N: the 5-sample mean keeps ~3/5 of it; the 946 N peak (at 1.04 s,
    # on the rising half-sine) loses 26 %, over the 10 % that warns
    msg = str(w.message)
    assert "window_s = 0.05" in msg and "from 946 N (t = 1.040 s" in msg and "(26 % removed)" in msg
