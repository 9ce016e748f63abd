"""Issue 12 item 5: the ground reactions go through the same linear operator as the accelerations, for every
derivative method, so that Newton's law holds on the filtered signals (docs/THEORY.md §Pipeline item 4).

A 1 kg mass pushed by a 60 N force for 0.2 s (an acceleration step on and off, the shape of an impact), sampled
at 1 kHz; the steps fall between samples. ``m a`` from the method's accelerations of the position and the
method's smoothing of the sampled force must agree at every sample, ends included (the mass moves at constant
velocity at the ends, which every method's edge rule keeps).
"""

import numpy as np
import pytest

from mocap_id.kinematics.derivatives import differentiate, smooth_like

FS, MASS, ACC = 1000.0, 1.0, 60.0  # Hz, kg, m/s²
T_ON, T_OFF = 0.4003, 0.6007  # s, between samples


def _trial():
    t = np.arange(1001) / FS
    x = np.where(t > T_ON, 0.5 * ACC * (t - T_ON) ** 2, 0.0)
    x = np.where(t > T_OFF, 0.5 * ACC * (T_OFF - T_ON) ** 2 + ACC * (T_OFF - T_ON) * (t - T_OFF), x)
    force = np.where((t > T_ON) & (t <= T_OFF), MASS * ACC, 0.0)
    return t, x, force


CASES = [
    ("window", {"window_s": 0.05}),
    ("window", {"window_s": 0.01}),
    ("butterworth", {"cutoff_hz": 6.0}),
    ("butterworth", {"cutoff_hz": 50.0}),
    ("savgol", {"savgol_window_s": 0.1, "savgol_order": 3}),
    ("savgol", {"savgol_window_s": 0.021, "savgol_order": 3}),
    ("savgol", {"savgol_window_s": 0.011, "savgol_order": 2}),
]


@pytest.mark.parametrize(("method", "options"), CASES)
def test_newton_holds_on_the_filtered_signals(method, options):
    t, x, force = _trial()
    d = differentiate(t, x, method=method, **options)
    residual = MASS * d.acceleration - smooth_like(t, force, d.settings).values
    # The bound. Both signals go through one linear operator S, so m a - S(F) = S(m D2x - F), D2 the
    # three-point second difference. m D2x equals the sampled force except on the two samples around each step
    # (the kink falls between them), where they differ by at most m ACC. Hence |m a - S(F)| <= 2 m ACC max|s|
    # with s the operator's largest weight, read here from its response to a unit impulse at the step
    # (2.0-21 N for the settings here; measured 0.2-2.1 N).
    impulse = np.zeros_like(t)
    impulse[int(round(T_ON * FS))] = 1.0
    weight = float(np.abs(smooth_like(t, impulse, d.settings).values).max())
    bound = 2 * MASS * ACC * weight
    assert np.abs(residual).max() <= bound, (np.abs(residual).max(), bound)
    # The bound above is loose for short windows, so also in absolute terms: 2.2 N (3.7 % of the 60 N step),
    # what the window and Butterworth methods reach at their shortest settings here (1.3-1.6 N) with room for
    # order-2 Savitzky-Golay (2.1 N). The deriv=0 Savitzky-Golay smoothing used before gave 6.1 N (0.1 s) and
    # 6.4 N (0.021 s), and fails both checks.
    assert np.abs(residual).max() < 2.2


def test_savgol_force_smoothing_keeps_a_constant_and_a_ramp():
    """The smoothing of the forces has unit gain at zero frequency and no lag: a load that is constant or
    changes linearly passes unchanged at every sample, ends included (rounding: 1e-9 of 700 N)."""
    t = np.arange(400) / FS
    d = differentiate(t, np.sin(t), method="savgol", savgol_window_s=0.021, savgol_order=3)
    for load in (700.0 + 0.0 * t, 700.0 + 500.0 * t):
        np.testing.assert_allclose(smooth_like(t, load, d.settings).values, load, rtol=0, atol=7e-7)
