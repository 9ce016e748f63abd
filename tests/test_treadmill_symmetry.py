"""Issue 12 item 7: treadmill trials get lengths and speeds from the belt speed (or none at all), and able-bodied
subjects' symmetry is left/right."""

import numpy as np
import pytest

from mocap_id.io.settings import AnalysisSettings
from mocap_id.kinematics.events import GaitEvent
from mocap_id.kinematics.gait_cycles import PARAMETERS, spatiotemporal
from mocap_id.kinematics.plates import FootLandmarks

T = np.arange(360) / 100.0
A = 0.25  # m, heel excursion about the treadmill's fixed lab position


def _trial():
    """Walking in place with a 1.0 s stride: left strikes at 0.5, 1.5, 2.5 s, right at 1.0, 2.0, 3.0 s; each
    heel oscillates with the stride's period, so its lab displacement between its strikes is exactly 0."""
    evs = [GaitEvent(x, s, k, "file") for s, k, x in [
        ("l", "strike", 0.5), ("l", "off", 1.1), ("l", "strike", 1.5), ("l", "off", 2.1), ("l", "strike", 2.5),
        ("r", "off", 0.6), ("r", "strike", 1.0), ("r", "off", 1.6), ("r", "strike", 2.0), ("r", "off", 2.6),
        ("r", "strike", 3.0)]]
    feet = {s: FootLandmarks(heel=np.column_stack([A * np.cos(2 * np.pi * (T - t0)), 0 * T]),
                             toe=np.column_stack([A * np.cos(2 * np.pi * (T - t0)) + 0.2, 0 * T]), ankle=None)
            for s, t0 in (("l", 0.5), ("r", 1.0))}
    return evs, feet


def test_treadmill_with_a_belt_speed():
    evs, feet = _trial()
    st = spatiotemporal(evs, feet, T, pelvis_x=0 * T, prosthesis_side="r", treadmill=True, belt_speed_m_s=1.1)
    per = st.per_stride
    # exact: the heels' lab displacement over a stride is 0 (periodic), the belt carries 1.1 m/s x 1.0 s;
    # a step (0.5 s, heels both at +A at their strikes) 0.55 m. Rounding only: 1e-9 m
    np.testing.assert_allclose(per["stride_length_m"], 1.1, rtol=0, atol=1e-9)
    np.testing.assert_allclose(per["speed_m_s"], 1.1, rtol=0, atol=1e-9)
    np.testing.assert_allclose(per["speed_pelvis_m_s"], 1.1, rtol=0, atol=1e-9)
    np.testing.assert_allclose(per["step_length_m"].dropna(), 0.55, rtol=0, atol=1e-9)
    assert "belt's travel at 1.1 m/s" in st.settings["progression"]


def test_treadmill_without_a_belt_speed_is_not_applicable():
    evs, feet = _trial()
    st = spatiotemporal(evs, feet, T, pelvis_x=0 * T, prosthesis_side="r", treadmill=True)
    per = st.per_stride
    for c in ("stride_length_m", "step_length_m", "speed_m_s", "speed_pelvis_m_s"):
        assert per[c].isna().all(), c  # not 0.0 m/s: the lab displacement of a treadmill walker means nothing
    np.testing.assert_allclose(per["stride_time_s"], 1.0, rtol=0, atol=1e-12)  # timing still applies
    assert "not applicable" in st.settings["progression"]
    # overground, the same data give the heel's (zero) displacement: what treadmill trials got before
    over = spatiotemporal(evs, feet, T, pelvis_x=0 * T, prosthesis_side="r")
    np.testing.assert_allclose(over.per_stride["stride_length_m"], 0.0, atol=1e-9)


def test_able_bodied_symmetry_is_left_right():
    evs, feet = _trial()
    st = spatiotemporal(evs, feet, T, prosthesis_side="r", able_bodied=True)
    assert list(st.symmetry.columns) == ["left", "right", "si_pct", "ratio", "unit"]
    assert set(st.symmetry.index) == set(PARAMETERS)
    assert st.settings["prosthesis_side"] is None and "X_left - X_right" in st.settings["symmetry_index"]
    # a virtual socket on the left: the same orientation as the reports (other side first), named by side
    st = spatiotemporal(evs, feet, T, prosthesis_side="l", able_bodied=True)
    assert list(st.symmetry.columns)[:2] == ["right", "left"] and "X_right - X_left" in st.settings["symmetry_index"]
    amp = spatiotemporal(evs, feet, T, prosthesis_side="r")
    assert list(amp.symmetry.columns)[:2] == ["intact", "prosthesis"]


def test_belt_speed_setting():
    assert AnalysisSettings().treadmill_speed_m_s is None
    assert AnalysisSettings(treadmill_speed_m_s=1.2).treadmill_speed_m_s == 1.2
    with pytest.raises(Exception, match="treadmill_speed_m_s"):
        AnalysisSettings(treadmill_speed_m_s=-1.0)
