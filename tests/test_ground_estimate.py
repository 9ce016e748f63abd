"""Ground reactions off the plates estimated within physics, validity on every frame, partial contacts (issue 12
items 1-3; docs/FORMATS.md §Frame status, §Settings).

Known answers: the synthetic human-prosthesis trial with one plate's data removed (the estimate must give back
what the plate measured where the physics allows it), the model's own consistent motion (the estimate equals
the paper's contact-constraint solve where that solve is physical), and impossible demands (a foot asked to pull
or to push sideways beyond friction gets the physical part, and the rest stays in the base residual)."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mocap_id.app.pipeline import _feet_from_q, analyze_trial
from mocap_id.app.result import cop_of
from mocap_id.app.validity import COM_HEIGHT_FRACTION
from mocap_id.dynamics.ground_estimate import FRICTION_COEFFICIENT
from mocap_id.dynamics.inverse import full_system_id
from mocap_id.io.definitions import load_models
from mocap_id.io.settings import AnalysisSettings
from mocap_id.kinematics.plates import loaded_intervals
from mocap_id.synthetic.trials import synthetic_trial

_CLI = Path(sys.executable).parent / "mocap-id"


def _quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **kw)


# ---------------------------------------------------------------------------------------------------------------
# the real trial: Gait.c3d through the command line (the "must show")


@pytest.fixture(scope="module")
def gait_cli(tmp_path_factory):
    from mocap_id import sample

    out = tmp_path_factory.mktemp("gait")
    r = subprocess.run([str(_CLI), "analyze", str(sample.path("Gait.c3d")), "--subject",
                        str(sample.path("gait_subject.toml")), "--out", str(out), "--format", "csv"],
                       capture_output=True, text=True, encoding="utf-8", timeout=300)
    summary = json.loads(next(out.rglob("summary.json")).read_text(encoding="utf-8"))
    return r, summary, next(out.rglob("summary.json")).parent


def test_gait_c3d_summary_has_valid_physical_kinetics(gait_cli):
    r, s, _ = gait_cli
    assert r.returncode == 0, r.stderr
    for side in ("l", "r"):
        v = s["contact_validity"][side]
        assert v["cop_outside_foot"] == 0 and v["negative_normal_force"] == 0  # over the valid frames
        fs = s["frame_status"][side]
        assert set(fs) == {"plate", "estimated", "swing", "invalid"}
        assert fs["estimated"] > 0  # the off-plate stances are estimated, not only discarded
        assert sum(fs.values()) == s["analyzed_frames"]["count"]  # every frame counted once
        # able-bodied ankle plantarflexor 1.2-1.6 N·m/kg in walking: the band [-1.9, -1.0]; the old
        # contact-constraint peaks were -2.70 / -2.79 and hip -2.25 / +2.45
        assert -1.9 <= s["peak_torques"][f"ankle_{side}"]["min_Nm_per_kg"] <= -1.0
        hip = s["peak_torques"][f"hip_{side}"]
        assert -2.0 <= hip["min_Nm_per_kg"] and hip["max_Nm_per_kg"] <= 2.0
        assert {"max_Nm", "min_Nm", "max_Nm_per_kg", "min_Nm_per_kg", "from_estimated"} <= set(hip)
        assert set(s["support"][side]) == {"plate", "estimated", "swing"}
        assert s["support"][side]["estimated"] == v["frames"]
    eq = s["equivalence_max_abs_Nm"]
    assert set(eq) == {"knee_r", "ankle_r"}
    assert all(np.isfinite(x) and x <= 1e-9 for x in eq.values())  # docs/FORMATS.md §Tolerances row 1
    # spikes are told apart from steady errors: median and time of the maximum beside it
    assert set(s["residuals_median_abs"]) == set(s["residuals_max_abs"]) == set(s["residuals_max_at_s"])
    assert s["ground_reactions_off_plates"]["method"] == "estimate"


def test_gait_c3d_invalid_frames_are_nan_named_once_on_stderr_and_in_the_status_table(gait_cli):
    import pandas as pd

    r, s, folder = gait_cli
    lines = [ln for ln in r.stderr.splitlines() if "torques not reported" in ln]
    assert len(lines) == 1 and "frame_status.csv" in lines[0]
    fs = pd.read_csv(folder / "tables" / "frame_status.csv", index_col=0)
    tq = pd.read_csv(folder / "tables" / "torques.csv", index_col=0)
    assert set(fs.columns) >= {"load_l", "load_r", "status_l", "status_r", "why_l", "why_r", "status"}
    for side in ("l", "r"):
        bad = (fs[f"status_{side}"] == "invalid").to_numpy()
        assert bad.sum() == s["frame_status"][side]["invalid"] > 0
        assert tq.loc[bad, [f"hip_{side}", f"knee_{side}", f"ankle_{side}"]].isna().all().all()
        assert tq.loc[~bad, f"ankle_{side}"].notna().all()
        assert (fs.loc[bad, f"why_{side}"].astype(str).str.len() > 10).all()  # every invalid frame says why
        assert set(fs[f"load_{side}"]) == {"plate", "estimated", "swing"}


# ---------------------------------------------------------------------------------------------------------------
# known answer: the synthetic trial with one plate's data removed


@pytest.fixture(scope="module")
def one_plate_removed():
    st = synthetic_trial(load_models())
    # the defaults: ground_reactions_off_plates = "estimate", the window fitted to the trial (0.02 s here)
    settings = AnalysisSettings(marker_map=st.marker_map)
    ref = _quiet(analyze_trial, st.trial, None, None, settings)
    cut_trial = replace(st.trial, force_plates=tuple(p for p in st.trial.force_plates if p.name != "FP1"))
    cut = _quiet(analyze_trial, cut_trial, None, None, settings)
    foot = next(f for f in st.footfalls if f.plate == "FP1")
    return st, ref, cut, foot


def test_estimate_recovers_the_removed_plate_in_single_support(one_plate_removed):
    """Single support on the removed plate (right foot, 2.006-2.714 s): where the plate's wrench is physically
    possible for the model's foot (COP on its heel-toe sole, inside the friction cone), the estimate explains the
    base rows exactly, so it differs from the plate only by what the *plate* analysis leaves in the base residual
    (the kinematics' filtering does not commute with the dynamics) — bound: that residual + 0.05 N (the
    objective's minimum-effort bias, ~1e-3 N). Where the synthetic truth's COP lies beyond the model's sole (its
    base fit allows up to 5 cm; here up to 2.4 cm), the estimate keeps the COP on the sole: the force differs by
    <= 10 N (seen 7.5 N) and frames whose left-over moment exceeds the bound are invalid, never silently
    wrong."""
    st, ref, cut, foot = one_plate_removed
    t = ref.time
    side = foot.side
    other = "l" if side == "r" else "r"
    single = (t >= foot.strike_s) & (t < foot.off_s) & ~st.stance[other] & (ref.support[side] == "plate")
    assert single.sum() > 40 and set(cut.support[side][single]) == {"estimated"}
    plate = ref.grf[side].force
    est = cut.full.contact[side].force
    err = np.abs(est - plate)
    fk = _feet_from_q(load_models(), ref.q, ("l", "r"))
    cop = cop_of(ref.grf[side], 20.0)[:, 0]
    on_sole = (cop >= fk[f"heel_{side}"][:, 0]) & (cop <= fk[f"toe_{side}"][:, 0])
    in_cone = np.abs(plate[:, 0]) <= FRICTION_COEFFICIENT * plate[:, 1]
    physical = single & on_sole & in_cone
    assert physical.sum() > 30
    assert np.all(err[physical] <= np.abs(ref.full.residual[physical, :2]) + 0.05)
    W = load_models().full.spec.total_mass * 9.81
    assert err[physical].max() < 0.01 * W  # seen 4.4 N of 645 N
    off = single & ~on_sole
    assert off.any() and err[off].max() <= 10.0
    # torques of valid single-support frames: as with the plate, within what the force difference moves them
    ok = single & cut.valid(side)
    du = np.abs(cut.torque(f"ankle_{side}") - ref.torque(f"ankle_{side}"))[ok]
    assert du.max() < 15.0  # N·m; seen 14.1 at the frames where the true COP leaves the model's sole
    assert (~cut.valid(side))[single].sum() <= 5  # seen 3: the moment the clamped COP cannot give


def test_estimate_in_double_support(one_plate_removed):
    """Double support: with the other foot on its plate the unmeasured foot is determined (errors 1-4 N, within
    the plate analysis' own residual + 1 N, where the plate's COP is on the model's sole; where it is beyond it, a
    bound derived from the estimate's objective, below); with both feet off the plates the split is the documented rule
    (smooth-transition vertical share + minimum joint-moment effort), not the synthetic truth's (which splits
    every component by one share): reported, not claimed — seen up to 188 N (Fx) / 123 N (Fy) there, where the
    contact-constraint solve's weighted minimum norm, which assumes a share-proportional split like the truth,
    is within 8 / 55 N. On the real Gait.c3d the rule gives the physiological braking / propulsion pattern and
    hip moments within ±1 N·m/kg where the proportional split gave ±2.4."""
    st, ref, cut, foot = one_plate_removed
    t, side = ref.time, foot.side
    other = "l" if side == "r" else "r"
    ds = (t >= foot.strike_s) & (t < foot.off_s) & st.stance[other]
    other_on_plate = ds & (cut.support[other] == "plate") & (ref.support[side] == "plate")
    both = ds & (cut.support[other] == "estimated")
    assert other_on_plate.sum() >= 8 and both.sum() >= 8
    err = np.abs(cut.full.contact[side].force - ref.grf[side].force)
    res = ref.full.residual
    # How far the plate's COP lies beyond the model's sole (heel-toe of the model's foot), m. The estimate keeps
    # its COP on the sole; the synthetic truth's does not always (its base fit allows 5 cm; late in this stance
    # it is up to 2.7 cm beyond the toe). The fitted 0.02 s window keeps that excursion; the paper's 0.05 s
    # window averaged it back to within 3 mm of the toe — which is why this test once needed window_s = 0.05.
    fk = _feet_from_q(load_models(), ref.q, ("l", "r"))
    cop = cop_of(ref.grf[side], 20.0)[:, 0]
    lo = np.minimum(fk[f"heel_{side}"][:, 0], fk[f"toe_{side}"][:, 0])
    hi = np.maximum(fk[f"heel_{side}"][:, 0], fk[f"toe_{side}"][:, 0])
    beyond = np.nan_to_num(np.maximum(lo - cop, cop - hi).clip(min=0.0))
    on_sole = other_on_plate & (beyond == 0.0)
    off_sole = other_on_plate & (beyond > 0.0)
    assert on_sole.sum() >= 8 and off_sole.any()
    # on the sole the estimate explains the base rows exactly, so per component it differs from the plate by the
    # plate analysis' own residual (+ 1 N for the minimum-effort bias, ~1e-3 N, with margin)
    assert np.all(err[on_sole] <= np.abs(res[on_sole, :2]) + 1.0)
    # beyond it, derived: the estimate minimizes |r_F|^2 + |r_M / 1 m|^2 (forces and moments in body weight and
    # body weight x 1 m). The plate's force moved to the sole is feasible and leaves (r_F, |r_M| + Fy d), so the
    # optimum has |r_F,opt| <= |r_F| + |r_M| / 1 m + Fy d / 1 m, and |F_est - F_plate| = |r_F,opt - r_F| is at
    # most that plus |r_F|; + 1 N as above. Seen: 9.9 N against a bound of 29 N at the worst frame.
    Fy = ref.grf[side].force[:, 1]
    nF = np.linalg.norm(res[:, :2], axis=1)
    bound = 2 * nF + np.abs(res[:, 2]) + Fy * beyond + 1.0
    assert np.all(np.linalg.norm(err, axis=1)[off_sole] <= bound[off_sole])
    # and where the moment left over exceeds the validity bound, the frame says so (never silently wrong)
    spec = load_models().full.spec
    moment_bound = 0.01 * spec.total_mass * spec.gravity * COM_HEIGHT_FRACTION * cut.metadata["subject"]["height_m"]
    left = np.abs(cut.full.residual[:, 2])
    assert (left[off_sole & cut.valid(side)] <= moment_bound).all()
    assert (~cut.valid(side))[off_sole].any()  # here the worst frames are flagged
    # both off the plates: the estimate explains the dynamics (zero residual), pushes, and hands the vertical
    # load over from the trailing to the leading foot
    assert np.abs(cut.full.residual[both]).max() < 0.05
    fy = cut.full.contact[side].force[both, 1]
    assert (fy >= 0).all() and fy[-1] > fy[0]
    assert err[both].max() < 250.0  # N: the rule's difference from this synthetic truth (seen 188 N)


def test_estimate_equals_the_constraint_solve_where_that_is_physical():
    """On the model's own consistent motion (base rows explained exactly by the true contact wrench, which pushes
    and keeps its COP under the foot), single support: the estimate and the paper's constraint solve agree
    within 0.05 N (the minimum-effort term's bias, ~1e-3 N, with margin) wherever the true COP is on the
    model's sole and inside the cone."""
    st = synthetic_trial(load_models())
    m = st.models
    single = st.stance["l"] ^ st.stance["r"]
    contact = {s: st.stance[s] & single for s in ("l", "r")}
    cc = full_system_id(m.full, st.q, st.v, st.a, contact=contact)
    es = full_system_id(m.full, st.q, st.v, st.a, contact=contact, off_plates="estimate")
    fk = _feet_from_q(m, st.q, ("l", "r"))
    for s in ("l", "r"):
        on = contact[s]
        F = cc.contact[s].force
        cop = cc.contact[s].point[:, 0]
        ok = on & (cop > fk[f"heel_{s}"][:, 0]) & (cop < fk[f"toe_{s}"][:, 0]) & (
            np.abs(F[:, 0]) < FRICTION_COEFFICIENT * F[:, 1])
        assert ok.sum() > 50
        np.testing.assert_allclose(es.contact[s].force[ok], F[ok], atol=0.05)
        np.testing.assert_allclose(es.u[ok], cc.u[ok], atol=0.05)
    assert "estimated" in es.method["ground_reactions_off_plates"]


def test_impossible_demands_get_the_physical_part_and_leave_the_rest_in_the_residual():
    """A foot asked to pull (the body accelerating down faster than gravity) gets zero normal force; a foot asked
    for more horizontal force than friction allows gets at most μ Fy: what is missing stays in the base
    residual, where the validity check finds it."""
    st = synthetic_trial(load_models())
    m = st.models
    single = st.stance["l"] & ~st.stance["r"]
    k = np.flatnonzero(single)[10:15]
    q, v, a = st.q[k], st.v[k], st.a[k].copy()
    iy, ix = m.full.names.index("base_y"), m.full.names.index("base_x")
    contact = {"l": np.ones(k.size, bool)}
    down = a.copy()
    down[:, iy] -= 30.0  # m/s²: 3 g downwards
    r = full_system_id(m.full, q, v, down, contact=contact, off_plates="estimate")
    assert np.all(r.contact["l"].force[:, 1] >= 0)
    assert np.all(r.contact["l"].force[:, 1] < 1.0)  # N: nothing to push with
    assert np.all(r.residual[:, 1] < -100.0)  # the demanded pull is left unexplained
    side = a.copy()
    side[:, ix] += 20.0  # m/s² forward: ~2 g of horizontal force demanded
    r = full_system_id(m.full, q, v, side, contact=contact, off_plates="estimate")
    F = r.contact["l"].force
    assert np.all(np.abs(F[:, 0]) <= FRICTION_COEFFICIENT * F[:, 1] + 1e-6)
    assert np.all(np.abs(r.residual[:, 0]) > 100.0)


def test_settings_key_is_checked():
    from mocap_id.errors import ValidationError

    assert AnalysisSettings().ground_reactions_off_plates == "estimate"
    with pytest.raises(ValidationError, match="ground_reactions_off_plates must be one of"):
        AnalysisSettings(ground_reactions_off_plates="rigid")


# ---------------------------------------------------------------------------------------------------------------
# partial contacts at the record's ends (issue 12 item 3)


def test_a_contact_cut_by_the_end_of_the_record_is_kept():
    """A plate loaded for the last 0.03 s of the record (below the 0.05 s minimum duration) is a partial
    contact, kept and marked truncated; the same short run in the middle of the record is still noise."""
    t = np.arange(1000) * 1e-3
    f = np.zeros(t.size)
    f[-30:] = 400.0
    iv = loaded_intervals(t, f)
    assert len(iv) == 1 and iv[0].truncated_end and iv[0].duration == pytest.approx(0.0295, abs=1e-3)
    g = np.zeros(t.size)
    g[:25] = 400.0
    assert loaded_intervals(t, g)[0].truncated_start
    h = np.zeros(t.size)
    h[500:530] = 400.0
    assert loaded_intervals(t, h) == ()  # interior: shorter than min_duration_s, dropped as noise
    one = np.zeros(t.size)
    one[-1] = 400.0
    assert loaded_intervals(t, one) == ()  # a single sample at the end is not a contact


# ---------------------------------------------------------------------------------------------------------------
# the shipped synthetic sample keeps the default


def test_shipped_sample_default_estimate_equals_the_constraint_solve_and_reports_spikes_with_medians():
    """amputee_sim.c3d (simulated, rigid contacts) has off-plate stances only in single support or beside a plate:
    there the constraint solve's wrench is physical, so the default estimate gives the same torques (within
    1e-3 N·m: the minimum-effort bias, seen 1.4e-4) and no frame is invalid — the sample needs no special setting.
    Its impact spikes (base residual ~463 N, load-cell mismatch 23-29 N·m, in 2-3 frames) come with their medians
    (~1e-3 N, ~0.03 N·m) and times."""
    import mocap_id.sample as S
    from mocap_id.app.pipeline import analyze_file

    path, subj = S.path("amputee_sim.c3d"), S.path("amputee_sim_subject.toml")
    est = _quiet(analyze_file, path, subj)
    cc = _quiet(analyze_file, path, subj, None, AnalysisSettings(ground_reactions_off_plates="contact_constraints"))
    s = est.summary()
    for side in ("l", "r"):
        assert s["frame_status"][side]["invalid"] == 0 and s["frame_status"][side]["estimated"] > 50
    assert np.abs(est.full.u - cc.full.u).max() < 1e-3
    t0, t1 = est.time[0], est.time[-1]
    for k in ("Fx_N", "Fy_N", "Mz_Nm"):
        assert s["residuals_median_abs"][k] < 0.01 * s["residuals_max_abs"][k]
        assert t0 <= s["residuals_max_at_s"][k] <= t1
    assert s["residuals_max_abs"]["Fy_N"] > 100.0  # the impact spike is still shown, not hidden
    for j in ("knee_r", "ankle_r"):
        assert s["load_cell_torque_diff_median_abs_Nm"][j] < 0.05 * s["load_cell_torque_diff_max_abs_Nm"][j]
        assert t0 <= s["load_cell_torque_diff_max_at_s"][j] <= t1


def test_assign_plates_keeps_a_contact_the_recording_ends_in():
    """Issue 12 item 3 through the assignment: a plate under the left foot loaded for the last 0.03 s of the
    record becomes a truncated contact of that foot with its load at the marker rate, not noise."""
    from mocap_id.kinematics.plates import FootLandmarks, PlateSignal, assign_plates

    t = np.arange(100) / 100.0  # markers, 100 Hz
    ta = np.arange(1000) / 1000.0  # plate, 1 kHz
    feet = {"l": FootLandmarks(heel=np.tile([0.0, 0.0], (100, 1)), toe=np.tile([0.25, 0.0], (100, 1))),
            "r": FootLandmarks(heel=np.tile([1.0, 0.0], (100, 1)), toe=np.tile([1.25, 0.0], (100, 1)))}
    F = np.zeros((1000, 2))
    F[-30:, 1] = 500.0
    cop = np.where((F[:, 1] > 0)[:, None], [0.05, 0.0], np.nan)
    fl = assign_plates([PlateSignal("FP1", ta, F, cop, np.zeros(1000))], feet, t)
    (c,) = fl.contacts["l"]
    assert c.truncated_end and not c.truncated_start and fl.contacts["r"] == ()
    assert fl.loaded("l")[-3:].all() and not fl.loaded("l")[:-4].any()
