"""Simulate → write C3D → read → analyze recovers the *simulated* controller torques (issue 4 item 6; docs/ARCHITECTURE.md §Habits).

Run 1 (full-system law) of the shipped optimized gait, 4 steps, default subject + AMPRO3, made into a trial by
:func:`mocap_id.synthetic.from_simulation.trial_from_simulation` (markers on the model's landmarks and the socket/prosthesis,
plates under one intact and one prosthesis footfall, load cell, thigh IMU, events at the impacts), written with
``write_c3d`` and analyzed with the default settings (the paper's window method) and the marker map the
markers were placed for.

How the tolerances are derived
------------------------------
* **Consistency of the generator** (docs/FORMATS.md §Tolerances row 1 sizes): the load-cell signal is the
  simulation's socket constraint rows; full-system inverse dynamics of the run's own (q, v, θ̈) with the
  stance foot constrained must give the same F_f and u up to rounding of a 12×12 solve on ~10³ N loads:
  ≤ 1e-9 relative.
* **Torques (a)**: the window method (central differences, accelerations and ground reactions averaged over
  0.05 s) low-passes the torques; an impact's velocity jump cannot be represented by sampled data, so frames
  within ±50 ms of an impact (the 5-frame average plus the ±1-frame difference stencils, ±35 ms, with margin)
  and the first and last EDGE frames (truncated windows) are left out. Elsewhere the error is the filter's
  attenuation of the torque's high-frequency content; the bound is the issue's: RMS ≤ 2 % of the peak |torque|
  of each prosthesis joint (measured: ~0.4 % knee, ~0.6 % ankle).
* **Load cell (b)**: stored as 32-bit floats (analog scale 1, offset 0): |δ| ≤ 2^-24 |x| ≤ 6e-8 max|x|;
  LOADCELL_RTOL = 1.2e-7 of each channel's largest magnitude (one float32 ulp of it).
* **Equivalence (c)**: docs/FORMATS.md §Tolerances row 1, ≤ 1e-9 N·m.
"""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from mocap_id import sample
from mocap_id.app.pipeline import analyze_file
from mocap_id.dynamics.inverse import full_system_id
from mocap_id.io.c3d import read_c3d, write_c3d
from mocap_id.io.definitions import load_models
from mocap_id.io.gait_file import read_gait
from mocap_id.io.settings import AnalysisSettings
from mocap_id.simulate.runs import run
from mocap_id.synthetic.from_simulation import (
    IMU,
    LOAD_CELL,
    SAMPLE_SUBJECT,
    SAMPLE_TRIAL,
    trial_from_simulation,
)

STEPS = 4
IMPACT_WINDOW_S = 0.05  # frames this close to an impact are left out of (a) (module docstring)
EDGE = 3  # frames at each end with truncated windows / one-sided stencils
RMS_OF_PEAK = 0.02  # the bound for (a)
LOADCELL_RTOL = 1.2e-7  # float32 storage, relative to the channel's largest magnitude
EQUIV_TOL = 1e-9  # N·m, docs/FORMATS.md §Tolerances row 1
GEN_RTOL = 1e-9  # generator self-consistency, relative


@pytest.fixture(scope="module")
def rt(tmp_path_factory):
    models = load_models()
    gait = read_gait(sample.path("gait_optimized.toml"))
    result = run(models, gait, "full", steps=STEPS)
    assert result.sim.ok, result.sim.message
    trial, truth = trial_from_simulation(models, result, gait=gait)
    path = write_c3d(tmp_path_factory.mktemp("sim") / "amputee_sim.c3d", trial)
    settings = AnalysisSettings(marker_map=truth.marker_map)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no complete right stride": 4 steps hold one right stride at most
        res = analyze_file(path, None, None, settings)
    back = read_c3d(path)
    return SimpleNamespace(models=models, gait=gait, result=result, trial=trial, truth=truth, path=path, res=res,
                           back=back)


def _frames(rt):
    """Indices into the truth of the analyzed frames, and the mask of frames used for (a)."""
    t = rt.res.time
    idx = np.searchsorted(rt.truth.time, t - 1e-9)
    np.testing.assert_allclose(rt.truth.time[idx], t, atol=1e-9)
    imp = np.asarray(rt.truth.impacts_s)
    far = np.min(np.abs(t[:, None] - imp[None, :]), axis=1) > IMPACT_WINDOW_S
    far[:EDGE] = far[-EDGE:] = False
    return idx, far


def test_generator_is_consistent_with_the_run(rt):
    """The load cell and the torques are the run's own: inverse dynamics of the run's (q, v, θ̈) with the stance
    foot constrained gives the simulated u and F_f (the socket rows of the KKT solve are F_f in socket axes)."""
    tr = rt.truth
    fid = full_system_id(rt.models.full, tr.q, tr.v, tr.a, contact={s: tr.stance_side == s for s in ("l", "r")})
    assert np.abs(fid.u - tr.u).max() <= GEN_RTOL * np.abs(tr.u).max()
    assert np.abs(fid.F_f_socket - tr.F_f_socket).max() <= GEN_RTOL * np.abs(tr.F_f_socket).max()
    assert np.abs(fid.F_f_world - tr.F_f_world).max() <= GEN_RTOL * np.abs(tr.F_f_world).max()
    assert np.abs(fid.residual).max() <= GEN_RTOL * rt.models.full.spec.total_mass * 9.81
    # re-evaluating the controller and the KKT solve at the run's own output samples gives what it recorded
    from mocap_id.simulate.runs import FullSystemController
    from mocap_id.synthetic.from_simulation import _sample_run

    s = rt.result.sim.steps[1]
    inner = s.t[1:-1]  # strictly inside the step (the ends belong to the neighbouring steps' clocks)
    S = _sample_run(rt.models, rt.result.sim, FullSystemController(rt.models, rt.gait), inner)
    np.testing.assert_allclose(S["u"], s.u[1:-1], rtol=0, atol=1e-9 * np.abs(s.u).max())
    np.testing.assert_allclose(S["F"], s.F[1:-1], rtol=0, atol=1e-9 * np.abs(s.F).max())


def test_trial_layout(rt):
    tr, trial = rt.truth, rt.trial
    assert len(trial.force_plates) == 2
    sides = {f.side for f in tr.footfalls if f.plate is not None}
    assert sides == {"l", "r"}  # one intact, one prosthesis footfall
    assert all(f.complete for f in tr.footfalls if f.plate is not None)
    assert set(LOAD_CELL + IMU) <= set(trial.analogs)
    # events: strike of one foot and off of the other at every impact (0 % double support)
    for te in tr.impacts_s:
        kinds = sorted((e.label, e.context) for e in trial.events if abs(e.time - te) < 1e-12)
        assert len(kinds) == 2 and {k[0] for k in kinds} == {"Foot Strike", "Foot Off"}
        assert {k[1] for k in kinds} == {"Left", "Right"}
    assert "double support" not in set(rt.res.domains.label)


def test_prosthesis_torques_recovered(rt):
    """(a) full-system and subsystem prosthesis torques within RMS 2 % of the peak away from impacts."""
    idx, far = _frames(rt)
    assert far.sum() > 200
    sub_names = list(rt.res.sub.names)
    for j in rt.truth.prosthesis_joints:
        true = rt.truth.torque(j)
        peak = np.abs(true).max()
        for label, got in (("full", rt.res.full.torque(j)), ("sub", rt.res.sub.u_bar[:, sub_names.index(j)])):
            rms = np.sqrt(np.mean((got - true[idx])[far] ** 2))
            assert rms <= RMS_OF_PEAK * peak, f"{j} ({label}): RMS {rms:.3g} N·m = {100 * rms / peak:.2f} % of peak"


def test_load_cell_and_imu_read_back(rt):
    """(b) the docs/FORMATS.md §Sensor channels read back equal the simulated signals to float32 precision."""
    tr, back = rt.truth, rt.back
    np.testing.assert_allclose(back.analog_time, tr.analog_time, atol=1e-9)
    for k, ch in enumerate(LOAD_CELL):
        x = tr.analog_F_f_socket[:, k]
        assert np.abs(np.asarray(back.analogs[ch]) - x).max() <= LOADCELL_RTOL * np.abs(x).max(), ch
    for ch in IMU:
        x = np.asarray(rt.trial.analogs[ch])
        assert np.abs(np.asarray(back.analogs[ch]) - x).max() <= LOADCELL_RTOL * np.abs(x).max(), ch
    # the IMU at rest would read +g along the pylon: here the mean specific force along the pylon is ~g
    assert 8.0 < float(np.mean(back.analogs["THIGH_ACC_Y"])) < 11.5


def test_plates_read_back(rt):
    """Each plate reads the stance foot's constraint force (float32) with its COP on the plate."""
    tr, back = rt.truth, rt.back
    R = tr.lab_rotation
    for p_in, p in zip(rt.trial.force_plates, back.force_plates):
        F = np.asarray(p.force)
        scale = np.abs(p_in.force).max()
        assert np.abs(F - p_in.force).max() <= 1e-6 * scale
        foot = next(f for f in tr.footfalls if f.plate == p_in.name)
        on = (tr.analog_time > foot.strike_s + 0.01) & (tr.analog_time < foot.off_s - 0.01)
        Fw = F[on] @ R  # back to world axes
        np.testing.assert_allclose(Fw[:, :2], tr.analog_contact[on, :2], atol=1e-6 * scale)


def test_equivalence(rt):
    """(c) docs/FORMATS.md §Tolerances row 1."""
    assert max(rt.res.equivalence_max_abs_Nm.values()) <= EQUIV_TOL


def test_embedded_sample_is_this_trial(rt):
    """data/sample/amputee_sim.c3d is what ``mocap-id sample --regenerate`` writes today (same run, same clock),
    small, with its subject file equal to the default subject."""
    from mocap_id.io.definitions import load_subject

    p = sample.path(SAMPLE_TRIAL)
    assert p.stat().st_size < 1_000_000
    emb = read_c3d(p)
    assert emb.n_frames == rt.trial.n_frames
    for lab, x in rt.trial.markers.items():
        # float32 mm storage of |x| <= 3 m: 1.8e-7 m; a few ulps of slack for rounding-level differences of the run
        assert np.nanmax(np.abs(np.asarray(emb.markers[lab]) - x)) <= 1e-6, lab
    for ch in LOAD_CELL:
        x = np.asarray(rt.trial.analogs[ch])
        assert np.abs(np.asarray(emb.analogs[ch]) - x).max() <= 1e-6 * np.abs(x).max(), ch
    subj, default = load_subject(sample.path(SAMPLE_SUBJECT)), load_subject(None)
    for k in ("height_m", "mass_kg", "sex", "side", "residual_fraction"):
        assert getattr(subj, k) == getattr(default, k), k


def test_cli_regenerate_writes_the_sample(tmp_path):
    """``mocap-id sample --regenerate --out DIR`` writes the trial and subject file (equal to the committed ones
    up to float32 storage); ``--out`` alone is a usage error (exit 2); the listing is unchanged."""
    import subprocess
    import sys
    from pathlib import Path

    exe = str(Path(sys.executable).parent / "mocap-id")
    r = subprocess.run([exe, "sample", "--regenerate", "--out", str(tmp_path)], check=False, capture_output=True,
                       text=True, encoding="utf-8", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "amputee_sim.c3d" in r.stdout and "Gait.c3d" in r.stdout
    new, emb = read_c3d(tmp_path / SAMPLE_TRIAL), read_c3d(sample.path(SAMPLE_TRIAL))
    for lab in emb.markers:
        assert np.nanmax(np.abs(np.asarray(new.markers[lab]) - np.asarray(emb.markers[lab]))) <= 1e-6, lab
    assert ((tmp_path / SAMPLE_SUBJECT).read_text(encoding="utf-8")
            == sample.path(SAMPLE_SUBJECT).read_text(encoding="utf-8"))
    r = subprocess.run([exe, "sample", "--out", str(tmp_path)], check=False, capture_output=True,
                       text=True, encoding="utf-8", timeout=60)
    assert r.returncode == 2


def test_tables_skip_strides_outside_the_frames(rt):
    """The run starts at an impact just before frame 0, so the first right stride begins before the trial: the
    gait-cycle tables leave it out (and the right side, which has no other) instead of failing."""
    tables = rt.res.tables()
    assert "cycles_l" in tables and "cycles_r" not in tables
    assert int(tables["cycles_l"]["n_strides"].iloc[0]) == 1
