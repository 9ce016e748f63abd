"""Derivatives of sampled coordinates: central differences, the paper's window, Butterworth, Savitzky-Golay.

Known answers are analytic signals (polynomials, sinusoids) whose derivatives and filter responses are known
in closed form. Tolerances say why they have their size; "rounding" bounds scale with the float64 epsilon
times the signal size divided by the step (velocity) or the step squared (acceleration), which is how
differences amplify rounding.
"""

from __future__ import annotations

import doctest
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from mocap_id.errors import DataQualityError, MissingFieldError, MocapIdError, ValidationError
from mocap_id.kinematics import derivatives as D
from mocap_id.kinematics.derivatives import (
    central_differences,
    differentiate,
    smooth_like,
    window_average,
    winter_correction,
    zero_lag_butterworth,
)

EPS = np.finfo(float).eps


def rounding_bound(x: np.ndarray, h_min: float, order: int) -> float:
    """Worst-case rounding of a difference formula: weights up to ~4/h**order on values of size max|x|,
    with a safety factor of 64 for the accumulation over a few terms."""
    return 64 * EPS * float(np.max(np.abs(x)) + 1.0) / h_min**order


def jittered_grid(n: int, h: float, jitter: float, seed: int) -> np.ndarray:
    """n time stamps of step h, interior ones moved by up to +-jitter*h (increasing for jitter < 0.5)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    t[1:-1] += rng.uniform(-jitter, jitter, n - 2) * h
    return t


# ---------------------------------------------------------------------------------------------------- central


@pytest.mark.parametrize("jitter", [0.0, 0.4])
def test_central_differences_exact_for_quadratics_everywhere(jitter):
    t = jittered_grid(200, 0.01, jitter, seed=1) + 0.3
    x = np.column_stack([2.0 - 1.5 * t + 4.0 * t**2, -0.7 * t**2])
    v, a = central_differences(t, x)
    h_min = float(np.min(np.diff(t)))
    # Exact algebra for quadratics, ends included; only rounding remains.
    np.testing.assert_allclose(
        v, np.column_stack([-1.5 + 8.0 * t, -1.4 * t]), rtol=0, atol=rounding_bound(x, h_min, 1)
    )
    np.testing.assert_allclose(
        a, np.broadcast_to([8.0, -1.4], x.shape), rtol=0, atol=rounding_bound(x, h_min, 2)
    )


def test_acceleration_exact_for_cubics_on_uniform_grid_including_ends():
    # Symmetric second difference is exact for cubics; the 4-point one-sided end stencils are too.
    t = np.arange(150) * 0.004 - 0.2
    x = 0.5 * t**3 - t**2 + 3.0
    _, a = central_differences(t, x)
    np.testing.assert_allclose(a, 3.0 * t - 2.0, rtol=0, atol=rounding_bound(x, 0.004, 2))


@settings(max_examples=60, deadline=None)
@given(
    coeffs=st.tuples(*[st.floats(-10, 10, allow_nan=False) for _ in range(3)]),
    steps=st.lists(st.floats(0.002, 0.02), min_size=3, max_size=60),
    t0=st.floats(-2.0, 2.0),
)
def test_property_random_quadratic_on_random_increasing_grid(coeffs, steps, t0):
    c0, c1, c2 = coeffs
    t = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    x = c0 + c1 * t + c2 * t**2
    v, a = central_differences(t, x)
    h_min = min(steps)
    np.testing.assert_allclose(v, c1 + 2 * c2 * t, rtol=0, atol=rounding_bound(x, h_min, 1))
    np.testing.assert_allclose(a, np.full_like(t, 2 * c2), rtol=0, atol=rounding_bound(x, h_min, 2))


def test_second_order_convergence_on_a_sinusoid_uniform():
    f = 2.0
    w = 2 * np.pi * f
    errors = []
    for h in (0.01, 0.005, 0.0025):
        t = np.arange(int(round(1.0 / h)) + 1) * h
        # Phase 0.7 rad: on sin(w t) alone both ends (t = 0, 1 s) sit where the end stencils' leading error
        # term vanishes, and the ratio would show the next order instead.
        v, a = central_differences(t, np.sin(w * t + 0.7))
        errors.append(
            (np.max(np.abs(v - w * np.cos(w * t + 0.7))), np.max(np.abs(a + w**2 * np.sin(w * t + 0.7))))
        )
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    # O(h^2): halving h divides the max error (ends included) by 4; the next term is O((w h)^2) ~ 2 % here.
    assert np.all((ratios > 3.7) & (ratios < 4.3)), ratios


def test_velocity_second_order_on_jittered_grid():
    # The non-uniform three-point velocity is O(h1 h2) on any grid. The max error over a random grid is itself
    # random, so fit the log-log slope over five halvings (seen 1.92-2.07 over 8 seeds).
    f = 2.0
    w = 2 * np.pi * f
    hs = np.array([0.02, 0.01, 0.005, 0.0025, 0.00125])
    errs = []
    for k, h in enumerate(hs):
        t = jittered_grid(int(round(1.0 / h)) + 1, h, 0.3, seed=k)
        v, _ = central_differences(t, np.sin(w * t))
        errs.append(np.max(np.abs(v - w * np.cos(w * t))))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 1.8 < slope < 2.2, slope


def test_columns_are_independent_and_1d_stays_1d():
    t = jittered_grid(50, 0.01, 0.3, seed=3)
    x = np.column_stack([np.sin(t), t**3])
    v2, a2 = central_differences(t, x)
    v1, a1 = central_differences(t, x[:, 1])
    assert v1.shape == (50,) and v2.shape == (50, 2)
    np.testing.assert_array_equal(v2[:, 1], v1)
    np.testing.assert_array_equal(a2[:, 1], a1)


# ----------------------------------------------------------------------------------------------------- window


def test_window_attenuation_of_a_sinusoid_exact_on_uniform_grid():
    # 100 Hz, 0.05 s: the window holds 5 samples (offsets -2..2). On sin(w t) the second difference gives
    # the exact acceleration times sinc(f h)^2 and the 5-sample mean multiplies by
    # sin(5 pi f h) / (5 sin(pi f h)).
    f, h = 2.0, 0.01
    t = np.arange(301) * h
    w = 2 * np.pi * f
    d = differentiate(t, np.sin(w * t))
    assert d.settings["window_samples"] == 5
    factor = np.sinc(f * h) ** 2 * np.sin(5 * np.pi * f * h) / (5 * np.sin(np.pi * f * h))
    inner = slice(3, -3)  # windows that hold interior (central) discrete accelerations only
    # Rounding only: second differences amplify eps by ~4/h^2 = 4e4 against an amplitude w^2 = 158.
    np.testing.assert_allclose(
        d.acceleration[inner], -(w**2) * factor * np.sin(w * t[inner]), rtol=0, atol=1e-10 * w**2
    )
    assert factor == pytest.approx(0.98298, abs=1e-5)


def test_window_gain_tends_to_sinc_of_frequency_times_width():
    # At 900 Hz the 0.05 s window holds exactly 45 samples (45 h = 0.05 s), so the gain of the whole method on
    # a 2 Hz sinusoid is close to sinc(f w) = sin(pi f w)/(pi f w) = 0.98363; the discrete corrections are
    # (pi f h)^2 / 6 for the mean and (pi f h)^2 / 3 for the second difference, ~2.4e-5 together.
    f, h = 2.0, 1 / 900
    t = np.arange(2701) * h
    w = 2 * np.pi * f
    d = differentiate(t, np.sin(w * t))
    assert d.settings["window_samples"] == 45
    exact = -(w**2) * np.sin(w * t)
    inner = slice(30, -30)
    gain = d.acceleration[inner] @ exact[inner] / (exact[inner] @ exact[inner])
    assert gain == pytest.approx(np.sinc(f * 0.05), abs=5e-5)
    assert np.sinc(f * 0.05) == pytest.approx(0.98363, abs=1e-5)


def test_window_boundary_samples_are_included_despite_rounded_time_stamps():
    # At 200 Hz the samples at exactly +-0.025 s are in the window (11 samples), although i/200 is not exact.
    t = np.arange(101) / 200.0
    impulse = np.zeros(101)
    impulse[50] = 1.0
    y = window_average(t, impulse, 0.05)
    expected = np.where(np.abs(np.arange(101) - 50) <= 5, 1 / 11, 0.0)
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-15)  # sums of ones and zeros: rounding only


def test_window_average_matches_brute_force_on_non_uniform_time():
    t = jittered_grid(120, 0.01, 0.45, seed=7)
    x = np.column_stack([np.sin(7 * t), np.exp(t)])
    y = window_average(t, x, 0.05)
    expected = np.array([x[np.abs(t - ti) <= 0.025].mean(axis=0) for ti in t])
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-13)  # cumulative-sum rounding on values ~1


def test_window_edges_are_truncated_not_recentred():
    t = np.arange(7) * 0.01
    y = window_average(t, 10 * t, 0.05)
    # First sample: mean of samples 0, 1, 2 (one-sided window) = 0.1, not the data value 0.
    np.testing.assert_allclose(y, [0.1, 0.15, 0.2, 0.3, 0.4, 0.45, 0.5], rtol=0, atol=1e-14)


def test_window_method_averages_accelerations_only():
    t = jittered_grid(100, 0.01, 0.2, seed=5)
    x = np.sin(3 * t)
    d = differentiate(t, x)
    v, a = central_differences(t, x)
    np.testing.assert_array_equal(d.position, x)
    np.testing.assert_array_equal(d.velocity, v)
    np.testing.assert_array_equal(d.acceleration, window_average(t, a, 0.05))
    assert not np.array_equal(d.acceleration, a)
    assert d.settings["method"] == "window" and d.settings["window_s"] == 0.05


# ------------------------------------------------------------------------------------------------ butterworth


def test_winter_correction_factor():
    assert winter_correction() == pytest.approx(0.802, abs=5e-4)  # Winter's published 0.802
    assert winter_correction(passes=2, order=2) == pytest.approx((np.sqrt(2) - 1) ** 0.25, rel=1e-15)


@pytest.mark.parametrize("fs", [100.0, 1000.0])
def test_butterworth_minus_3db_at_nominal_cutoff(fs):
    # The response of the whole forward-backward filter to a unit impulse far from the ends is its impulse
    # response; its DFT is the (real, zero-phase) frequency response.
    n = 2**14 if fs > 500 else 2**12
    t = np.arange(n) / fs
    impulse = np.zeros(n)
    impulse[n // 2] = 1.0
    h = zero_lag_butterworth(t, impulse, 6.0)
    H = np.fft.rfft(np.roll(h, -n // 2))
    freqs = np.fft.rfftfreq(n, 1 / fs)
    gain = np.abs(H)
    # Zero phase: the response is real (imaginary part at the level of rounding).
    assert np.max(np.abs(H.imag)) < 1e-9
    # -3 dB crossing by linear interpolation of the gain between DFT bins (bin width 0.024 / 0.061 Hz).
    k = int(np.argmax(gain < 1 / np.sqrt(2)))
    f3 = freqs[k - 1] + (gain[k - 1] - 1 / np.sqrt(2)) / (gain[k - 1] - gain[k]) * (freqs[k] - freqs[k - 1])
    # The correction puts it at 6 Hz; without it the cascade would be -6 dB there and -3 dB at ~4.8 Hz.
    # 0.2 %: the interpolation error across one bin of a curved response.
    assert f3 == pytest.approx(6.0, rel=2e-3)
    assert np.interp(3.0, freqs, gain) > 0.95


def test_butterworth_gain_on_sinusoids_at_and_below_cutoff():
    fs, fc = 100.0, 6.0
    t = np.arange(2000) / fs
    inner = slice(300, -300)  # edge transients excluded (they decay within ~0.2 s)
    for f, lo, hi in [(fc, 0.7071 - 2e-3, 0.7071 + 2e-3), (fc / 2, 0.95, 1.0)]:
        s = np.sin(2 * np.pi * f * t)
        y = zero_lag_butterworth(t, s, fc)
        gain = y[inner] @ s[inner] / (s[inner] @ s[inner])
        assert lo < gain < hi, (f, gain)


def test_butterworth_is_zero_lag():
    rng = np.random.default_rng(11)
    fs = 100.0
    n = 3000
    t = np.arange(n) / fs
    # A smooth random signal: white noise low-passed at 10 Hz by a causal filter.
    x = signal.sosfilt(signal.butter(4, 10.0, fs=fs, output="sos"), rng.standard_normal(n))
    y = zero_lag_butterworth(t, x, 6.0)
    lags = np.arange(-20, 21)

    def peak_lag(a, b):
        a, b = a - a.mean(), b - b.mean()
        xc = [np.dot(a[100 + k : n - 100 + k], b[100 : n - 100]) for k in lags]
        return int(lags[int(np.argmax(xc))])

    assert peak_lag(y, x) == 0
    # The check can see a lag: the same 2nd-order filter run forward only delays the signal.
    sos = signal.butter(2, 6.0 / winter_correction(), fs=fs, output="sos")
    assert peak_lag(signal.sosfilt(sos, x), x) > 0


def test_butterworth_odd_padding_keeps_a_ramp_including_ends():
    # Odd reflection continues value and slope, and the filter has unit DC gain: a line passes unchanged.
    # The residual is the start-up transient of each pass after the 50-sample (0.5 s) padding: slope 2 m/s
    # times the pass's lag ~0.03 s, decayed by exp(-16) ~ 1e-7.
    t = np.arange(200) * 0.01
    x = 0.3 + 2.0 * t
    np.testing.assert_allclose(zero_lag_butterworth(t, x, 6.0), x, rtol=0, atol=1e-7)


def test_butterworth_method_settings_and_derivatives():
    fs = 100.0
    t = np.arange(500) / fs
    w = 2 * np.pi * 1.0
    d = differentiate(t, np.sin(w * t), method="butterworth")
    s = d.settings
    assert (s["method"], s["cutoff_hz"], s["order"], s["passes"], s["effective_order"]) == (
        "butterworth",
        6.0,
        2,
        2,
        4,
    )
    assert s["winter_correction"] == pytest.approx(0.8022, abs=1e-4)
    # Exact prewarped correction: (fs/pi) atan(tan(pi 6/100) / C) = 7.4309 Hz (6/C = 7.479 only for fs >> fc).
    assert s["cutoff_per_pass_hz"] == pytest.approx(7.4309, abs=1e-4)
    assert (s["padding"], s["pad_samples"]) == ("odd", 50)
    v, a = central_differences(t, d.position)
    np.testing.assert_array_equal(d.velocity, v)
    np.testing.assert_array_equal(d.acceleration, a)
    inner = slice(50, -50)
    # At 1 Hz the filter gain is 1 - 1.5e-4 and the differences' error (w h)^2/6 ~ 7e-5: 0.1 % of amplitude.
    np.testing.assert_allclose(d.velocity[inner], w * np.cos(w * t[inner]), rtol=0, atol=1e-3 * w)
    np.testing.assert_allclose(
        d.acceleration[inner], -(w**2) * np.sin(w * t[inner]), rtol=0, atol=1e-3 * w**2
    )


# ----------------------------------------------------------------------------------------------------- savgol


def test_savgol_exact_on_a_cubic_including_ends():
    t = np.arange(120) * 0.01 + 0.5
    x = np.column_stack([1.0 - 2.0 * t + 0.5 * t**2 - 0.8 * t**3, t**2])
    d = differentiate(t, x, method="savgol")
    assert (d.settings["window_samples"], d.settings["savgol_order"]) == (11, 3)
    v_true = np.column_stack([-2.0 + t - 2.4 * t**2, 2 * t])
    a_true = np.column_stack([1.0 - 4.8 * t, np.full_like(t, 2.0)])
    # A cubic is in the span of the order-3 fit, so value and derivatives are exact (ends too, mode='interp');
    # least-squares rounding on values ~3 amplified by 1/h^2.
    np.testing.assert_allclose(d.position, x, rtol=0, atol=rounding_bound(x, 0.01, 0))
    np.testing.assert_allclose(d.velocity, v_true, rtol=0, atol=rounding_bound(x, 0.01, 1))
    np.testing.assert_allclose(d.acceleration, a_true, rtol=0, atol=rounding_bound(x, 0.01, 2))


# ------------------------------------------------------------------------------------------------ smooth_like


def test_smooth_like_window_uses_the_same_window_at_the_force_rate():
    t_kin, t_grf = np.arange(201) * 0.01, np.arange(2001) * 0.001
    kin = differentiate(t_kin, np.sin(t_kin))
    grf = np.column_stack([np.sin(20 * t_grf), 700 + 50 * np.cos(9 * t_grf)])
    out = smooth_like(t_grf, grf, kin.settings)
    np.testing.assert_array_equal(out.values, window_average(t_grf, grf, 0.05))
    assert out.settings["window_s"] == 0.05 and out.settings["window_samples"] == 51


def test_smooth_like_butterworth_same_cutoff_at_the_force_rate():
    t_kin, t_grf = np.arange(201) * 0.01, np.arange(2001) * 0.001
    kin = differentiate(t_kin, np.sin(t_kin), method="butterworth", cutoff_hz=8.0)
    f = 4.0
    grf = np.sin(2 * np.pi * f * t_grf)
    out = smooth_like(t_grf, grf, kin.settings)
    np.testing.assert_array_equal(out.values, zero_lag_butterworth(t_grf, grf, 8.0))
    assert out.settings["cutoff_hz"] == 8.0 and out.settings["pad_samples"] == 375
    assert out.settings["sample_rate_hz"] == pytest.approx(1000.0)
    # Both rates are -3 dB at 8 Hz by design; elsewhere the bilinear design's gain is
    # 1 / (1 + (C tan(pi f / fs) / tan(pi fc / fs))^4), which at 4 Hz is 0.9763 at 100 Hz and 0.9748 at 1 kHz.
    C = winter_correction()
    for tt, y, x in [
        (
            t_kin,
            smooth_like(t_kin, np.sin(2 * np.pi * f * t_kin), kin.settings).values,
            np.sin(2 * np.pi * f * t_kin),
        ),
        (t_grf, out.values, grf),
    ]:
        fs = 1 / (tt[1] - tt[0])
        expected = 1 / (1 + (C * np.tan(np.pi * f / fs) / np.tan(np.pi * 8.0 / fs)) ** 4)
        inner = slice(len(tt) // 4, -len(tt) // 4)  # away from the edges
        gain = y[inner] @ x[inner] / (x[inner] @ x[inner])
        assert gain == pytest.approx(expected, abs=2e-4), fs  # projection over a whole number of ~periods


def test_smooth_like_savgol():
    t = np.arange(300) * 0.002
    x = np.sin(15 * t)
    kin = differentiate(t, x, method="savgol", savgol_window_s=0.04, savgol_order=2)
    # Issue 12 item 5: the ground reactions go through the operator of the accelerations, not the deriv=0
    # smoothing. The identity: smoothing the three-point second differences of x gives the Savitzky-Golay
    # acceleration, at every sample (ends included); 1e-9 of the 225 rad/s² amplitude is rounding.
    d2 = np.zeros_like(x)
    d2[1:-1] = (x[:-2] - 2 * x[1:-1] + x[2:]) / 0.002**2
    out = smooth_like(t, d2, kin.settings)
    np.testing.assert_allclose(out.values, kin.acceleration, rtol=0, atol=1e-9 * 225)
    assert not np.allclose(smooth_like(t, x, kin.settings).values, signal.savgol_filter(x, 21, 2, mode="interp"),
                           rtol=0, atol=1e-6)


def test_smooth_like_bad_settings():
    t = np.arange(100) * 0.01
    with pytest.raises(MissingFieldError, match="'method'"):
        smooth_like(t, t, {"window_s": 0.05})
    with pytest.raises(MissingFieldError, match=r"\['cutoff_hz'\]"):
        smooth_like(t, t, {"method": "butterworth", "order": 2})
    with pytest.raises(ValidationError, match="'spline'"):
        smooth_like(t, t, {"method": "spline"})


# -------------------------------------------------------------------------------------------------- bad input


def test_non_increasing_time():
    t = np.array([0.0, 0.01, 0.02, 0.02, 0.04, 0.05])
    with pytest.raises(DataQualityError, match=r"strictly increasing; t\[2\] = 0.02 s is followed by t\[3\]"):
        differentiate(t, np.zeros(6))


def test_nan_in_data_names_sample_and_column():
    t = np.arange(20) * 0.01
    x = np.zeros((20, 3))
    x[7, 1] = np.nan
    with pytest.raises(DataQualityError, match=r"1 value\(s\) are NaN/inf \(first at sample 7, column 1"):
        differentiate(t, x)
    with pytest.raises(DataQualityError, match="time stamps must be finite"):
        central_differences(np.where(t > 0.1, np.nan, t), x[:, 0])


def test_too_few_samples():
    with pytest.raises(DataQualityError, match="at least 4 samples.*got 3"):
        central_differences([0.0, 0.01, 0.02], [0.0, 1.0, 2.0])
    with pytest.raises(
        DataQualityError, match="shorter than window_s = 0.05 s; too few samples for the window"
    ):
        differentiate(np.arange(5) * 0.01, np.zeros(5))
    with pytest.raises(DataQualityError, match="holds 11 samples but the data have only 8"):
        differentiate(np.arange(8) * 0.01, np.zeros(8), method="savgol")


def test_length_mismatch():
    with pytest.raises(DataQualityError, match="has 9 samples but there are 10 time stamps"):
        differentiate(np.arange(10) * 0.01, np.zeros(9))


@pytest.mark.parametrize("cutoff", [50.0, 60.0])
def test_cutoff_at_or_above_nyquist(cutoff):
    with pytest.raises(ValidationError, match=f"below the Nyquist frequency 50 Hz.*got {cutoff:g} Hz"):
        differentiate(np.arange(100) * 0.01, np.zeros(100), method="butterworth", cutoff_hz=cutoff)


@pytest.mark.parametrize("method", ["butterworth", "savgol"])
def test_non_uniform_time_refused_naming_largest_deviation(method):
    t = np.delete(np.arange(101) * 0.01, 42)  # one dropped frame: the step 41 -> 42 is 0.02 s
    with pytest.raises(
        DataQualityError,
        match=r"largest step deviation is 0.01 s \(100 % .*between samples 41 and "
        r"42 \(t = 0.41 -> 0.43 s\)",
    ):
        differentiate(t, np.sin(t), method=method)
    differentiate(t, np.sin(t))  # the paper's method works on the real time stamps


def test_time_stamps_printed_with_four_decimals_are_uniform_enough():
    # 120 Hz written with 4 decimals (TRC/MOT style): steps of 0.0083 or 0.0084 s. Recognised as the nominal
    # 120 Hz rounded (issue 12 item 6), so the exact stamps i/120 are used, whatever uniform_rtol says.
    t = np.round(np.arange(360) / 120.0, 4)
    for rtol in (0.05, 0.01):
        d = differentiate(t, np.sin(t), method="butterworth", uniform_rtol=rtol)
        assert d.settings["sample_rate_hz"] == pytest.approx(120.0, rel=1e-12)
        assert d.settings["time_stamps"].startswith("nominal rate 120 Hz")
    # real jitter of the same size (not decimals rounded) is not rounding: kept, and refused at 1 %
    jitter = np.arange(360) / 120.0 + np.where(np.arange(360) % 2, 5e-5, 0.0) + 1.234567e-7
    with pytest.raises(DataQualityError, match="allowed 1 %"):
        differentiate(jitter, np.sin(jitter), method="butterworth", uniform_rtol=0.01)


def test_window_that_does_not_average_is_refused():
    t = np.arange(60) / 30.0  # 30 Hz: +-0.025 s holds only the sample itself
    with pytest.raises(ValidationError, match=r"averages only 1 sample\(s\)"):
        differentiate(t, np.sin(t))


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"method": "spline"}, "method must be one of 'window', 'butterworth', 'savgol', got 'spline'"),
        ({"method": "window", "cutoff_hz": 6.0}, r"unknown option\(s\) \['cutoff_hz'\] for method='window'"),
        ({"window_s": -0.05}, "window_s must be a positive finite number in s, got -0.05"),
        ({"method": "butterworth", "order": 2.5}, "order must be an integer >= 1, got 2.5"),
        ({"method": "savgol", "savgol_order": 1}, "savgol_order must be an integer >= 2, got 1"),
        ({"method": "savgol", "savgol_window_s": 0.03}, "holds 3 samples at 100 Hz; .*order 3 needs at least 4"),
    ],
)
def test_bad_settings(kwargs, pattern):
    with pytest.raises(ValidationError, match=pattern):
        differentiate(np.arange(100) * 0.01, np.zeros(100), **kwargs)


def test_errors_are_mocap_id_errors_and_value_errors():
    assert issubclass(DataQualityError, MocapIdError) and issubclass(DataQualityError, ValueError)
    assert issubclass(ValidationError, MocapIdError) and issubclass(ValidationError, ValueError)


# ---------------------------------------------------------------------------------------------------- results


def test_results_are_read_only_and_do_not_alias_inputs():
    t = np.arange(50) * 0.01
    x = np.sin(t)
    d = differentiate(t, x)
    assert t.flags.writeable and x.flags.writeable
    with pytest.raises(ValueError):
        d.position[0] = 1.0
    x[0] = 5.0
    assert d.position[0] == 0.0


def test_settings_say_what_was_done():
    t = np.arange(200) * 0.01
    common = {"method", "sample_rate_hz", "n_samples", "differentiation", "edges", "time_stamps"}
    expected = {
        "window": {"window_s", "window_rule", "window_samples", "averaged"},
        "butterworth": {
            "cutoff_hz",
            "order",
            "passes",
            "effective_order",
            "winter_correction",
            "cutoff_per_pass_hz",
            "padding",
            "pad_samples",
            "pad_s",
            "initial_conditions",
            "uniform_rtol",
        },
        "savgol": {"savgol_window_s", "window_samples", "savgol_order", "uniform_rtol", "force_smoothing"},
    }
    for method, keys in expected.items():
        assert set(differentiate(t, np.sin(t), method=method).settings) == common | keys


def test_settings_are_json_serialisable():
    import json

    t = np.arange(200) * 0.01
    for method in D.METHODS:
        s = differentiate(t, np.sin(t), method=method).settings
        assert json.loads(json.dumps(s)) == s


def test_doctests():
    result = doctest.testmod(D, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_math_core_imports_no_io_cli_or_plotting():
    code = (
        "import sys, mocap_id.kinematics.derivatives;"
        "bad = {'ezc3d', 'typer', 'matplotlib'} & set(sys.modules); assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
