"""The plate threshold fitted to each plate's unloaded noise (kinematics.plates.noise_threshold, issue 12 item 4):
a quiet high-rate plate keeps the milliseconds of a contact a fixed 20 N cuts, a noisy one is clipped and said,
the explicit setting still wins, and a contact cut by the recording's end is kept and noted."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mocap_id.errors import ValidationError
from mocap_id.kinematics.defaults import PLATE_NOISE_DEFAULTS
from mocap_id.kinematics.plates import (
    FootLandmarks,
    PlateSignal,
    assign_plates,
    loaded_intervals,
    noise_threshold,
)

RATE = 10_000.0  # Hz: the analog rate at which a fixed 20 N costs tens of samples at each end of a contact


def contact(t: np.ndarray, t0: float, t1: float, peak: float = 800.0) -> np.ndarray:
    """Half-sine vertical load on [t0, t1], N: rises from exactly 0 at t0 (slope peak·π/(t1 − t0))."""
    s = (t - t0) / (t1 - t0)
    return np.where((s > 0) & (s < 1), peak * np.sin(np.pi * np.clip(s, 0, 1)), 0.0)


def noisy(t: np.ndarray, sd: float, offset: float = 0.0, seed: int = 1) -> np.ndarray:
    return offset + np.random.default_rng(seed).normal(0.0, sd, t.size)


def test_threshold_is_baseline_plus_k_robust_sd_of_the_unloaded_samples():
    t = np.arange(int(2.0 * RATE)) / RATE
    fy = contact(t, 0.6, 1.3) + noisy(t, 0.8, offset=0.3)
    d = noise_threshold(t, fy)
    k = PLATE_NOISE_DEFAULTS["k"]
    # ~1.2e4 unloaded samples: the MAD estimate of the SD has a relative standard error ~0.8 %; 5 % is six of it
    assert d["noise_N"] == pytest.approx(0.8, rel=0.05)
    assert d["baseline_N"] == pytest.approx(0.3, abs=0.05)  # SE of the median ~0.01 N
    assert d["threshold_N"] == pytest.approx(d["baseline_N"] + k * d["noise_N"], rel=1e-12)
    assert d["source"] == "noise" and d["note"] == ""
    # not counted: the samples above the ceiling and those within margin_s of them (the ramps), i.e. the
    # half-sine minus its two sub-ceiling ends plus two margins; ± 10 samples: the margin rounds up to whole
    # samples (1 each side) and the 0.8 N noise moves each ceiling crossing (slope ~3.6 N/ms) by a few samples
    ramp = 0.7 * np.arcsin(PLATE_NOISE_DEFAULTS["ceiling_N"] / 800.0) / np.pi
    excluded = (0.7 - 2 * ramp + 2 * PLATE_NOISE_DEFAULTS["margin_s"]) * RATE
    assert d["unloaded_samples"] == pytest.approx(t.size - excluded, abs=10)


def test_fitted_threshold_keeps_the_contact_ends_a_fixed_20_N_cuts():
    t = np.arange(int(1.5 * RATE)) / RATE
    t0, t1, peak = 0.4, 0.65, 800.0
    fy = contact(t, t0, t1, peak) + noisy(t, 0.2)
    thr = noise_threshold(t, fy)["threshold_N"]
    (fit,) = loaded_intervals(t, fy, threshold_N=thr)
    (fix,) = loaded_intervals(t, fy, threshold_N=20.0)
    slope = peak * np.pi / (t1 - t0)  # N/s at both ends of the half-sine
    lost_fixed = (fix.start - t0) * RATE, (t1 - fix.end) * RATE
    lost_fit = (fit.start - t0) * RATE, (t1 - fit.end) * RATE
    # 20 N costs 20/slope s at each end (the sine is linear there to < 0.1 %): ~20 samples at 10 kHz
    assert lost_fixed == pytest.approx((20 / slope * RATE,) * 2, abs=1.0)
    # the fitted level (5 x 0.2 N noise, raised to the 2 N floor) costs thr/slope, ~2 samples, ± the noise's
    # jitter of the crossing (0.2 N / slope: a fifth of a sample); a tenth of what 20 N costs, with that jitter
    assert thr == PLATE_NOISE_DEFAULTS["floor_N"]
    assert max(lost_fit) < thr / slope * RATE + 1.0
    assert max(lost_fit) < 0.15 * min(lost_fixed)


def test_noise_free_plate_gets_the_floor_and_a_noisy_one_the_ceiling_with_a_note():
    t = np.arange(int(1.0 * RATE)) / RATE
    quiet_ = noise_threshold(t, contact(t, 0.3, 0.6))
    assert quiet_["threshold_N"] == PLATE_NOISE_DEFAULTS["floor_N"] and quiet_["source"] == "floor"
    loud = noise_threshold(t, contact(t, 0.3, 0.6) + noisy(t, 15.0))
    assert loud["threshold_N"] == PLATE_NOISE_DEFAULTS["ceiling_N"] and loud["source"] == "ceiling"
    # 15 N noise reaches the 50 N ceiling now and then (3.3 SD): those samples and their margins are left out
    # of the unloaded ones, which trims the tails and lowers the estimate by a few %
    assert loud["noise_N"] == pytest.approx(15.0, rel=0.1)
    assert "clipped to the ceiling" in loud["note"] and f"{loud['noise_N']:.2f} N" in loud["note"]


def test_plate_loaded_throughout_falls_back_to_the_fixed_threshold():
    t = np.arange(2000) / 1000.0
    d = noise_threshold(t, 600.0 + noisy(t, 1.0))
    assert d["source"] == "fallback" and d["threshold_N"] == 20.0 and "fixed" in d["note"]


def test_bad_options_are_refused():
    t = np.arange(100) / 1000.0
    with pytest.raises(ValidationError, match="floor_N"):
        noise_threshold(t, np.zeros(100), floor_N=60.0, ceiling_N=50.0)
    with pytest.raises(ValidationError, match="threshold_N"):
        assign_plates([], {"l": _foot(np.arange(5) / 100.0)}, np.arange(5) / 100.0, threshold_N="auto")


def _foot(time: np.ndarray) -> FootLandmarks:
    n = time.size
    return FootLandmarks(heel=np.tile([0.0, 0.0], (n, 1)), toe=np.tile([0.22, 0.0], (n, 1)))


def _plate(name: str, t: np.ndarray, fy: np.ndarray) -> PlateSignal:
    cop = np.where((fy > 0)[:, None], np.array([0.1, 0.0]), np.nan)
    return PlateSignal(name, t, np.column_stack([np.zeros_like(fy), fy]), cop, np.zeros_like(fy))


def test_assign_plates_records_each_plates_threshold_and_the_setting_wins():
    t = np.arange(int(1.0 * RATE)) / RATE
    marker_t = np.arange(0, 1.0, 0.01)
    a = _plate("A", t, contact(t, 0.2, 0.5) + noisy(t, 0.6, seed=2))
    b = _plate("B", t, noisy(t, 3.0, seed=3))  # never loaded, noisier
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted = assign_plates([a, b], {"l": _foot(marker_t)}, marker_t, threshold_N="fitted")
        fixed = assign_plates([a, b], {"l": _foot(marker_t)}, marker_t, threshold_N=20.0)
    thr = fitted.settings["plate_thresholds_N"]
    # k = 5 noise SDs; 10 %: the MAD estimate from ~5e3 samples is within ~3 % (A) and the never-loaded B's
    assert thr["A"] == pytest.approx(5 * 0.6, rel=0.1) and thr["B"] == pytest.approx(5 * 3.0, rel=0.1)
    assert fitted.settings["plate_noise"]["B"]["noise_N"] == pytest.approx(3.0, rel=0.05)
    assert fixed.settings["plate_thresholds_N"] == {"A": 20.0, "B": 20.0} and fixed.settings["plate_noise"] == {}
    (c_fit,), (c_fix,) = fitted.contacts["l"], fixed.contacts["l"]
    assert c_fit.start < c_fix.start and c_fit.end > c_fix.end


def test_a_contact_cut_by_the_recording_end_is_kept_and_said():
    """A plate loaded only in the last 0.05 s (shorter than min_duration_s) is the start of a contact the
    recording ended in: kept as a partial contact, on the foot above it, and noted."""
    t = np.arange(int(1.0 * RATE)) / RATE
    fy = contact(t, t[-1] - 0.05, t[-1] + 0.2) + noisy(t, 0.3)
    marker_t = np.arange(0, 1.0, 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing about it is dropped with a warning
        loads = assign_plates([_plate("A", t, fy)], {"l": _foot(marker_t)}, marker_t, threshold_N="fitted")
    (c,) = loads.contacts["l"]
    assert c.truncated_end and not c.truncated_start
    assert c.start == pytest.approx(t[-1] - 0.05, abs=5e-4)  # within a few samples of the true strike
    assert loads.loaded("l")[-4:].all()  # the last marker frames carry the plate's load
    assert any("cut by the recording's end" in note for note in loads.settings["notes"])


def test_gait_sample_records_each_plates_fitted_threshold_and_a_number_overrides_it():
    import mocap_id.sample as sample
    from mocap_id.app.pipeline import analyze_file
    from mocap_id.io.settings import AnalysisSettings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the sample's label and off-plate warnings are tested elsewhere
        fit = analyze_file(sample.path("Gait.c3d"), sample.path("gait_subject.toml"))
        fix = analyze_file(sample.path("Gait.c3d"), sample.path("gait_subject.toml"),
                           settings=AnalysisSettings(plate_threshold_N=20.0))
    g_fit, g_fix = fit.metadata["ground_reactions"], fix.metadata["ground_reactions"]
    assert g_fit["threshold_setting"] == "fitted" and set(g_fit["threshold_N"]) == {"FP1", "FP2"}
    for p, thr in g_fit["threshold_N"].items():
        assert thr == g_fit["plate_noise"][p]["threshold_N"] < 20.0
        assert g_fit["plate_noise"][p]["unloaded_samples"] > 1000  # each plate carries one ~0.6 s stance of the ~2 s record: most of it is unloaded
    assert g_fix["threshold_N"] == {"FP1": 20.0, "FP2": 20.0} and g_fix["plate_noise"] == {}
    # the lower level reaches further into each contact's ends
    for a, b in zip(g_fit["assignment"], g_fix["assignment"]):
        assert a["plate"] == b["plate"] and a["side"] == b["side"]
        assert a["start_s"] < b["start_s"] and a["end_s"] > b["end_s"]
