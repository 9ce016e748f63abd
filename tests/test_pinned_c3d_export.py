"""The C3D written back (``--format c3d``, docs/FORMATS.md §C3D export), pinned without data from outside the
repository: the synthetic walk of the default amputee is written to a C3D, analyzed from the file, and the copy's
Plug-in-Gait-named points are read back with ezc3d (an independent reader) and checked against the simulated
truth (angles) and the paper's subject mass (65.8 kg, Sec. V) in Nexus's units and signs. The result tables these
points are converted from are pinned by tests/test_pinned_tables.py.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mocap_id.app.pipeline import analyze_file
from mocap_id.io.c3d import write_c3d
from mocap_id.io.definitions import load_models
from mocap_id.io.results import write_results
from mocap_id.io.settings import AnalysisSettings
from mocap_id.synthetic.trials import synthetic_trial

ezc3d = pytest.importorskip("ezc3d")

JOINTS = {"hip_l": "LHip", "knee_l": "LKnee", "ankle_l": "LAnkle", "hip_r": "RHip", "knee_r": "RKnee",
          "ankle_r": "RAnkle"}
MASS_KG = 65.8  # the paper's subject (Sec. V), the default one
# The input C3D stores markers as float32 mm (angle error <= 1e-5 rad, tests/test_synthetic_roundtrip.py) and the
# copy stores the results as float32 again (relative 6e-8): 1e-5 rad = 5.7e-4 deg plus the float32 of ~60 deg.
ANGLE_TOL_DEG = 6e-4 + 60 * 2.0 ** -23


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    st = synthetic_trial(load_models())
    d = tmp_path_factory.mktemp("syn")
    path = write_c3d(d / "walk.c3d", st.trial)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyze_file(path, None, None, AnalysisSettings(marker_map=st.marker_map))
    out = write_results(res, d / "out", formats=["csv", "c3d"])
    return st, res, ezc3d.c3d(str(out / "walk.c3d"))


def _point(c, label):
    labels = list(c["parameters"]["POINT"]["LABELS"]["value"])
    i = labels.index(label)
    return c["data"]["points"][:3, i, :].T, c["data"]["meta_points"]["residuals"][0, i, :]


def test_exported_points_are_the_truth_in_nexus_units_and_signs(exported):
    st, res, c = exported
    T = res.tables()
    fr = res.metadata["analyzed_frames"]
    sl = slice(fr["first"], fr["first"] + fr["count"])
    assert float(c["parameters"]["MOCAP_ID"]["BODY_MASS_KG"]["value"][0]) == pytest.approx(MASS_KG)
    for j, stem in JOINTS.items():
        ang, r = _point(c, f"{stem}Angles")
        truth = np.degrees(st.q[:, st.names.index(j)])
        assert np.max(np.abs(ang[sl, 0] - truth)) <= ANGLE_TOL_DEG, j  # deg, + flexion / dorsiflexion as ours
        assert np.all(ang[sl, 1:] == 0) and np.all(r[sl] == 0)
        mom, mr = _point(c, f"{stem}Moment")
        tau = T["torques"][j].to_numpy()
        ok = np.isfinite(tau)
        # Nexus: N·mm per kg, + extensor / plantarflexor (ours negated); float32: 1e-6 relative
        np.testing.assert_allclose(mom[sl][ok, 0], -tau[ok] * 1000.0 / MASS_KG, rtol=1e-6, atol=1e-3)
        assert np.all(mr[sl][~ok] == -1) and np.all(mr[sl][ok] == 0)
        pw, _ = _point(c, f"{stem}Power")
        P = T["powers"][j].to_numpy()
        np.testing.assert_allclose(pw[sl][ok, 0], P[ok] / MASS_KG, rtol=1e-6, atol=1e-6)  # W/kg, + generation
        np.testing.assert_allclose(pw[sl][ok, 2], P[ok] / MASS_KG, rtol=1e-6, atol=1e-6)  # Nexus's total in Z
    for j in ("knee_r", "ankle_r"):
        sub, _ = _point(c, f"{JOINTS[j]}MomentSubsystem")
        u = T["subsystem_torques"][j].to_numpy()
        ok = np.isfinite(u)
        np.testing.assert_allclose(sub[sl][ok, 0], -u[ok] * 1000.0 / MASS_KG, rtol=1e-6, atol=1e-3)
    # a sign error in the export would flip the ankle's push-off: Nexus's ankle moment is plantarflexor-positive,
    # i.e. large and positive in late stance of the intact side (its maximum over the trial is > 1 N·m/kg)
    mom, _ = _point(c, "LAnkleMoment")
    assert np.nanmax(mom[sl, 0]) > 1000.0
