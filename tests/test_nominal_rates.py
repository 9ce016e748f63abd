"""Issue 12 item 6: time stamps that are the nominal rate rounded (OpenSim TRC at 60 Hz printed to 1 ms: 0.017,
0.033, 0.050 ...) are replaced by the exact stamps, and the results say so."""

import numpy as np
import pytest

from mocap_id.errors import DataQualityError
from mocap_id.kinematics.derivatives import differentiate, smooth_like
from mocap_id.kinematics.time_stamps import nominal_time_stamps

T_EXACT = np.arange(600) / 60.0  # 10 s at 60 Hz
T_TRC = np.round(T_EXACT, 3)  # steps 0.016 / 0.017 s: 5.9 % spread


def test_butterworth_accepts_a_60_hz_trc_and_uses_the_exact_stamps():
    x = np.sin(2 * np.pi * 1.0 * T_EXACT)
    d = differentiate(T_TRC, x, method="butterworth", cutoff_hz=6.0)  # refused before: "step deviation 5.88 %"
    np.testing.assert_allclose(d.time, T_EXACT, rtol=0, atol=1e-12)
    assert d.settings["sample_rate_hz"] == pytest.approx(60.0, rel=1e-12)  # not 58.82 Hz (1 / 0.017 s)
    note = d.settings["time_stamps"]
    assert note.startswith("nominal rate 60 Hz") and "rounded to 0.001 s" in note
    # and the derivatives are those of the true grid: the same as differentiating on the exact stamps
    ref = differentiate(T_EXACT, x, method="butterworth", cutoff_hz=6.0)
    np.testing.assert_array_equal(d.acceleration, ref.acceleration)
    assert ref.settings["time_stamps"] == "as in the file"


def test_window_method_on_rounded_stamps_is_no_longer_jittered():
    # central differences on the printed steps take the rounding for timing; with the exact stamps the
    # accelerations are those of the true grid, to rounding (1e-9 of the 39.5 m/s² amplitude)
    x = np.sin(2 * np.pi * T_EXACT)
    d = differentiate(T_TRC, x, method="window", window_s=0.05)
    ref = differentiate(T_EXACT, x, method="window", window_s=0.05)
    np.testing.assert_allclose(d.acceleration, ref.acceleration, rtol=0, atol=1e-9 * (2 * np.pi) ** 2)
    # what the rounded steps would have given (the window method's earlier behaviour): errors of several %
    from mocap_id.kinematics.derivatives import central_differences

    _, a_rounded = central_differences(T_TRC, x)
    _, a_exact = central_differences(T_EXACT, x)
    assert np.abs(a_rounded - a_exact).max() > 0.05 * (2 * np.pi) ** 2


def test_smooth_like_uses_the_same_stamps():
    d = differentiate(T_TRC, np.sin(T_EXACT), method="savgol", savgol_window_s=0.1)
    s = smooth_like(T_TRC, 700.0 + 0.0 * T_TRC, d.settings)
    np.testing.assert_allclose(s.time, T_EXACT, rtol=0, atol=1e-12)
    assert s.settings["time_stamps"].startswith("nominal rate 60 Hz")


@pytest.mark.parametrize(
    ("t", "why"),
    [
        (np.delete(T_TRC, 100), "a dropped frame is a real gap, not rounding"),
        (T_EXACT + np.where(np.arange(600) % 3 == 0, 2e-4, 0.0) + 1.234567e-7, "jitter, not printed decimals"),
        (np.round(np.arange(600) / 60.0 * 1.01, 3), "60.6 Hz is not a round rate (nor 0.01 Hz)") ,
    ],
)
def test_anything_else_is_left_as_it_is(t, why):
    out, note = nominal_time_stamps(t)
    assert out is t or np.array_equal(out, t), why
    assert note == "as in the file", why


def test_refusal_still_names_real_non_uniform_steps():
    t = np.delete(T_TRC, 100)
    with pytest.raises(DataQualityError, match="needs uniformly sampled time stamps"):
        differentiate(t, np.sin(t), method="butterworth")
