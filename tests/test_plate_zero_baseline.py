"""Issue 12 item 4: a plate's declared unloaded frames (FORCE_PLATFORM:ZERO) remove its baseline, as Visual3D
does: the mean wrench over them is subtracted and the COP and free moment recomputed on the plate surface."""

import warnings

import numpy as np
import pytest

from mocap_id.io.c3d.reader import _remove_zero_baseline

CORNERS = np.array([[0.0, 0.0, 0.0], [0.6, 0.0, 0.0], [0.6, 0.4, 0.0], [0.0, 0.4, 0.0]]) + [1.0, 2.0, 0.0]
UP = np.array([0.0, 0.0, 1.0])


def test_offsets_are_removed_and_the_true_cop_comes_back():
    n = 200
    rng = np.random.default_rng(3)
    true_f = np.zeros((n, 3))
    true_f[50:] = np.column_stack([rng.normal(50, 5, 150), rng.normal(-20, 5, 150), rng.uniform(300, 800, 150)])
    true_cop = np.zeros((n, 3))
    true_cop[:, :2] = [1.3, 2.2]
    true_cop[50:, 0] += np.linspace(0, 0.2, 150)
    true_tz = np.zeros((n, 3))
    true_tz[50:, 2] = rng.normal(0, 2, 150)
    m_true = np.cross(true_cop, true_f) + true_tz
    off_f, off_m = np.array([1.2, -1.3, -15.6]), np.array([1.9, -0.4, -1.4])  # Gait.c3d FP2's order of size
    f, m = true_f + off_f, m_true + off_m
    # the file's COP/free moment of the offset wrench (on the surface z = 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        cop = np.column_stack([-m[:, 1] / f[:, 2], m[:, 0] / f[:, 2], np.zeros(n)])
    tz = np.zeros((n, 3))
    tz[:, 2] = m[:, 2] - (cop[:, 0] * f[:, 1] - cop[:, 1] * f[:, 0])
    f2, cop2, tz2, removed = _remove_zero_baseline(f, cop, tz, CORNERS, UP, slice(0, 50))
    # the first 50 samples are unloaded: the mean there is exactly the offset (to rounding: 1e-9 N, N·m)
    np.testing.assert_allclose(removed["force_N"], off_f, atol=1e-9)
    np.testing.assert_allclose(removed["moment_about_origin_Nm"], off_m, atol=1e-9)
    np.testing.assert_allclose(f2, true_f, atol=1e-9)
    # COP and free moment of the loaded samples are the true ones: 1e-9 m, N·m (forces of 300-800 N)
    np.testing.assert_allclose(cop2[50:], true_cop[50:], atol=1e-9)
    np.testing.assert_allclose(tz2[50:], true_tz[50:], atol=1e-9)


def test_gait_c3d_fp2_baseline_is_removed():
    from mocap_id import sample
    from mocap_id.io.c3d.reader import read_c3d

    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        trial = read_c3d(sample.path("Gait.c3d"))
    assert not [w for w in got if "FORCE_PLATFORM:ZERO" in str(w.message)]  # removed, so no warning
    md = trial.metadata["plates"][1]
    assert md["baseline_vertical_N"] == pytest.approx(-15.6, abs=0.05)  # what it read before removal
    assert md["zero_baseline"]["force_N"][2] == pytest.approx(-16.0, abs=0.1)  # the mean over frames 1-10
    # the unloaded plate now reads about 0 N over the ZERO frames (noise: within 2 N)
    fp2 = trial.force_plates[1]
    assert abs(float(np.median(fp2.force[:10] @ [0, 0, 1]))) < 2.0
