"""Every column of the result tables and the numeric ``summary.json`` keys, pinned by an independent value, in
fast tests that need no data from outside the repository (docs/VALIDATION.md §What pins each output).

The trial is the model-consistent synthetic walk of the default amputee (``mocap_id.synthetic``: a periodic
gait of known period, speed and stance fraction, events written into the file, two of the steps on plates). The
independent values are

* the simulated truth (positions, event times, the gait design's period, speed and stance fraction);
* a second implementation written here (the window method's differences; normalization to the gait cycle);
* a second engine: Pinocchio's recursive Newton–Euler algorithm, fed the ground loads of the
  ``ground_reactions`` table (and, off the plates, the solved loads' COP height, which the table does not hold),
  gives the joint torques and the floating base's unexplained wrench (``residuals``) without the planar recursion
  the analysis uses.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from mocap_id.app.pipeline import analyze_trial
from mocap_id.io.definitions import load_models
from mocap_id.io.settings import AnalysisSettings
from mocap_id.synthetic.trials import synthetic_trial

ACT = ("hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r")
# Rounding of forces up to ~1 kN through a 12-body recursion in two engines: 1e-12 relative, seen ~2e-12 N·m;
# 1e-9 N·m (docs/FORMATS.md §Tolerances row 1) leaves a margin of 500 and no room for any modelling error.
ENGINE_TOL = 1e-9


@pytest.fixture(scope="module")
def walk():
    st = synthetic_trial(load_models())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyze_trial(st.trial, None, None, AnalysisSettings(marker_map=st.marker_map))
    return st, res, res.tables(), res.summary()


def _applied_loads(res, T, s: str):
    """Foot ``s``'s load as the analysis applied it — the filtered plate load, or the load it solved off the plates
    where it solved one (a filtered plate load can reach into the frame before a strike) — after checking that the
    ``ground_reactions`` table states exactly these forces (and the solved loads' COP x)."""
    g, c, p = T["ground_reactions"], res.full.contact[s], res.grf[s]
    solved = np.isfinite(c.force[:, 0])
    assert np.array_equal(g[f"{s}_contact_Fx_N"].notna().to_numpy(), solved)
    assert np.array_equal(g[[f"{s}_Fx_N", f"{s}_Fy_N"]].to_numpy(), p.force)
    assert np.array_equal(g[[f"{s}_contact_Fx_N", f"{s}_contact_Fy_N"]].to_numpy()[solved], c.force[solved])
    assert np.array_equal(g[f"{s}_contact_cop_x_m"].to_numpy()[solved], c.point[solved, 0])
    F = np.where(solved[:, None], c.force, p.force)
    P = np.nan_to_num(np.where(solved[:, None], c.point, p.point))
    M = np.where(solved, c.moment, p.moment)
    return F, P, M


def _rnea_with_applied_loads(st, res, T):
    """Pinocchio's inverse dynamics (n, 12) of the kinematics table with the ground loads of the
    ``ground_reactions`` table as the analysis applied them."""
    rm = st.models.full
    data = rm.data()
    K = T["kinematics"]
    q, v, a = (K[[f"{n}{suf}" for n in rm.names]].to_numpy() for suf in ("", "_vel", "_acc"))
    loads = {s: _applied_loads(res, T, s) for s in ("l", "r")}
    tau = np.empty(q.shape)
    for k in range(q.shape[0]):
        pin.forwardKinematics(rm.model, data, q[k])
        fext = pin.StdVec_Force()
        for _ in range(rm.model.njoints):
            fext.append(pin.Force.Zero())
        for s, (F, P, M) in loads.items():
            j = rm.joint_id[f"ankle_{s}"]  # the foot body's joint
            f_world = pin.Force(np.array([F[k, 0], F[k, 1], 0.0]),  # at the world origin
                                np.array([0.0, 0.0, P[k, 0] * F[k, 1] - P[k, 1] * F[k, 0] + M[k]]))
            fext[j] = data.oMi[j].actInv(f_world)
        tau[k] = pin.rnea(rm.model, data, q[k], v[k], a[k], fext)
    return tau


def test_kinematics_table_is_the_simulated_motion_and_its_window_derivatives(walk):
    """``<coord>`` columns: the simulated coordinates (the in-memory trial has no storage rounding: 1e-9 is
    float64 rounding of ~3 m through the marker map with a margin of ~1e5). ``_vel``: central differences of those
    columns; ``_acc``: the mean of the second differences over the window the summary reports (paper Sec. V),
    re-implemented here. 1e-7 m/s²: rounding of 1e-15 m over h² = 1e-4 s² times the stencil's weight 4."""
    st, res, T, summ = walk
    K = T["kinematics"]
    t = K.index.to_numpy()
    h = float(np.median(np.diff(t)))
    n_avg = summ["derivatives"]["window_samples"]
    assert n_avg % 2 == 1
    for i, n in enumerate(st.names):
        q = K[n].to_numpy()
        assert np.max(np.abs(q - st.q[:, i])) <= 1e-9, n
        v = (q[2:] - q[:-2]) / (t[2:] - t[:-2])
        assert np.max(np.abs(K[f"{n}_vel"].to_numpy()[1:-1] - v)) <= 1e-7, n
        d2 = (q[2:] - 2 * q[1:-1] + q[:-2]) / h ** 2  # frames 1 .. n-2
        m = n_avg // 2
        acc = np.array([d2[k - 1 - m:k + m].mean() for k in range(1 + m, q.size - 1 - m)])
        assert np.max(np.abs(K[f"{n}_acc"].to_numpy()[1 + m:q.size - 1 - m] - acc)) <= 1e-7, n
    # and the velocities are the motion's: the truth within the central difference's error, max |q'''| h² / 6
    # (the jerk taken from the simulated accelerations; 1.5 for the jerk's own finite-difference error)
    jerk = np.abs(np.gradient(st.a, t, axis=0)).max(axis=0)
    err = np.abs(K[[f"{n}_vel" for n in st.names]].to_numpy() - st.v)[1:-1].max(axis=0)
    assert np.all(err <= 1.5 * jerk * h ** 2 / 6 + 1e-9)


def test_torques_and_residuals_are_pinocchios_inverse_dynamics_with_the_tables_ground_loads(walk):
    """``torques`` (each actuated column by name) and ``residuals`` (the floating base's rows) equal Pinocchio's
    RNEA of the kinematics table with the loads of the ``ground_reactions`` table: a second engine, and the
    tables' labels, signs and points of application agree with one another. ``summary.json``
    ``residuals_max_abs`` / ``_median_abs`` / ``_max_at_s`` are those of the same RNEA rows."""
    st, res, T, summ = walk
    tau = _rnea_with_applied_loads(st, res, T)
    names = list(st.models.full.names)
    for j in ACT:
        got = T["torques"][j].to_numpy()
        ok = np.isfinite(got)
        assert ok.mean() > 0.8  # most frames are valid in this model-consistent walk
        assert np.max(np.abs(got[ok] - tau[ok, names.index(j)])) <= ENGINE_TOL, j
    R = T["residuals"][["Fx_N", "Fy_N", "Mz_Nm"]].to_numpy()
    base = np.abs(tau[:, :3])
    assert np.max(np.abs(R - tau[:, :3])) <= ENGINE_TOL
    assert base.max() > 1.0  # N: the residual is not trivially zero here (the estimate's frames leave some)
    for i, key in enumerate(("Fx_N", "Fy_N", "Mz_Nm")):
        assert summ["residuals_max_abs"][key] == pytest.approx(base[:, i].max(), abs=ENGINE_TOL)
        assert summ["residuals_median_abs"][key] == pytest.approx(np.median(base[:, i]), abs=ENGINE_TOL)
        assert summ["residuals_max_at_s"][key] == T["residuals"].index[int(np.argmax(np.abs(R[:, i])))]


def test_powers_are_torque_times_the_joints_angular_velocity(walk):
    """``powers``: P = τ θ̇ (W, + generation), θ̇ from central differences of the angle column (not the
    analysis's velocity); NaN exactly where the torque is. 1e-6 W: 1e-7 rad/s of rounding times ~200 N·m."""
    st, res, T, _ = walk
    K = T["kinematics"]
    t = K.index.to_numpy()
    for j in ACT:
        q = K[j].to_numpy()
        w = (q[2:] - q[:-2]) / (t[2:] - t[:-2])
        P, tau = T["powers"][j].to_numpy()[1:-1], T["torques"][j].to_numpy()[1:-1]
        assert np.array_equal(np.isnan(P), np.isnan(tau))
        ok = np.isfinite(P)
        assert np.max(np.abs(P[ok] - tau[ok] * w[ok])) <= 1e-6, j


def test_subsystem_torques_and_equivalence_are_the_papers_identity(walk):
    """``subsystem_torques`` = the full system's torques of the same joints (paper, equivalence of the full and
    the separable subsystem's ID); ``equivalence`` = their difference, and its ``summary.json`` maximum, at
    rounding (docs/FORMATS.md §Tolerances row 1). ``subsystem_torques_load_cell`` (the measured F_f) is close but
    not equal: the load cell is the true F_f filtered (see test_synthetic_roundtrip for its bound)."""
    st, res, T, summ = walk
    for j in ("knee_r", "ankle_r"):
        full, sub = T["torques"][j].to_numpy(), T["subsystem_torques"][j].to_numpy()
        ok = np.isfinite(full)
        assert np.array_equal(ok, np.isfinite(sub))
        assert np.max(np.abs(full[ok] - sub[ok])) <= 1e-9
        eq = T["equivalence"][j].to_numpy()
        assert np.max(np.abs(eq[ok] - (full[ok] - sub[ok]))) == 0.0
        assert summ["equivalence_max_abs_Nm"][j] == pytest.approx(np.max(np.abs(eq[ok])), abs=1e-15)
        assert "subsystem_torques_load_cell" in T  # its values: test_synthetic_roundtrip, against a bound


def test_ground_reaction_cop_carries_no_sagittal_moment_on_the_floor(walk):
    """``s_cop_x_m``, ``s_cop_y_m``: the plate load's point of application on the floor, i.e. where its moment
    vanishes (M + (P − C) × F = 0 with C on the floor), NaN below ``cop_threshold_N``. (The forces themselves are
    pinned through the RNEA test above: any error in them shows in the base rows, ``residuals``.)"""
    st, res, T, summ = walk
    g = T["ground_reactions"]
    thr = summ["ground_reactions"]["cop_threshold_N"]  # the COP's level (the plates' own thresholds detect contact)
    for s in ("l", "r"):
        w = res.grf[s]
        Fy = g[f"{s}_Fy_N"].to_numpy()
        cop = g[[f"{s}_cop_x_m", f"{s}_cop_y_m"]].to_numpy()
        above = Fy > thr
        assert above.sum() > 20 and np.all(np.isnan(cop[~above]))
        assert np.all(np.isfinite(cop[above]))
        F = g[[f"{s}_Fx_N", f"{s}_Fy_N"]].to_numpy()[above]
        d = w.point[above] - cop[above]
        moment_about_cop = w.moment[above] + d[:, 0] * F[:, 1] - d[:, 1] * F[:, 0]
        assert np.max(np.abs(moment_about_cop)) <= 1e-9 * np.max(np.abs(F))  # N·m: rounding
        assert np.ptp(cop[above, 1]) < 1e-9  # m: one flat floor


def test_domains_support_and_events_are_the_simulated_ones(walk):
    """``domains``: the label from the simulated stance of both feet, ``paper_domain`` from the prosthesis
    foot's; ``support_s`` swing exactly where foot s is not in stance; ``events``: every simulated strike and off
    inside the record, at its time (written to the file as such: 1e-9 s)."""
    st, res, T, _ = walk
    D = T["domains"]
    sl, sr = st.stance["l"], st.stance["r"]
    expect = np.where(sl & sr, "double support", np.where(sr, "prosthesis stance",
                                                          np.where(sl, "prosthesis swing", "flight")))
    assert np.array_equal(D["domain"].to_numpy().astype(str), expect)
    assert np.array_equal(D["paper_domain"].to_numpy().astype(str) == "prosthesis stance", sr)
    for s in ("l", "r"):
        assert np.array_equal(D[f"support_{s}"].to_numpy().astype(str) == "swing", ~st.stance[s])
    E = T["events"]
    t0, t1 = st.time[0], st.time[-1]
    truth = sorted([(f.strike_s, f.side, "strike") for f in st.footfalls if t0 <= f.strike_s <= t1]
                   + [(f.off_s, f.side, "off") for f in st.footfalls if t0 <= f.off_s <= t1])
    got = sorted(zip(E["time_s"], E["side"], E["kind"]))
    assert [g[1:] for g in got] == [x[1:] for x in truth]
    assert np.max(np.abs(np.array([g[0] for g in got]) - [x[0] for x in truth])) <= 1e-9


def test_spatiotemporal_table_is_the_gait_design(walk):
    """The synthetic gait has a known period T, speed V and stance fraction β, and its sides are half a period
    apart: stride time T, step time T/2, stance βT, swing (1−β)T, stance % 100β, double support % 2(β − ½)·100,
    cadence 2·60/T steps/min, stride length VT, left + right step length VT, both speeds V. Bounds: times are the file's
    event times (1e-9 s); lengths from the heel markers of a periodic motion (1e-6 m)."""
    st, res, T, _ = walk
    d = st.design
    P, V, beta = d.period_s, d.speed_m_s, d.stance_fraction
    S = T["spatiotemporal"]
    assert len(S) >= 4 and set(S["side"]) == {"l", "r"}
    expect = {"stride_time_s": P, "step_time_s": P / 2, "stance_time_s": beta * P, "swing_time_s": (1 - beta) * P,
              "stance_pct": 100 * beta, "swing_pct": 100 * (1 - beta), "double_support_pct": 200 * (beta - 0.5),
              "cadence_steps_min": 120.0 / P}
    for col, val in expect.items():
        assert np.max(np.abs(S[col].to_numpy() - val)) <= 1e-6 * max(1.0, val), col
    for col, val in {"stride_length_m": V * P, "speed_m_s": V, "speed_pelvis_m_s": V}.items():
        assert np.max(np.abs(S[col].to_numpy() - val)) <= 1e-6, col
    # the two feet differ (prosthesis and intact heel markers), but a left and a right step make one stride
    step = {s: S.loc[S["side"] == s, "step_length_m"].to_numpy() for s in ("l", "r")}
    assert np.ptp(step["l"]) < 1e-6 and np.ptp(step["r"]) < 1e-6
    assert step["l"][0] + step["r"][0] == pytest.approx(V * P, abs=1e-6)
    assert np.allclose(S["next_strike_s"] - S["strike_s"], P, atol=1e-9)
    # the summary: mean and SD over the strides of each side, n strides; the symmetry of a symmetric design: 0 %
    M = T["spatiotemporal_summary"].set_index(["parameter", "side"])
    for (param, side), row in M.iterrows():
        vals = S.loc[S["side"] == side, param].to_numpy(dtype=float) if param in S else None
        if vals is None or side not in ("l", "r"):
            continue
        assert row["n"] == vals.size and row["mean"] == pytest.approx(vals.mean(), abs=1e-9)
        assert row["sd"] == pytest.approx(vals.std(ddof=1), abs=1e-9)
    # symmetry (Robinson et al. 1987): SI = 2 (X_intact − X_prosthesis) / (X_intact + X_prosthesis) × 100 %,
    # ratio = X_prosthesis / X_intact, from the per-stride means; the prosthesis is the right side here
    Y = T["symmetry"].set_index("parameter")
    checked = 0
    for param, row in Y.iterrows():
        if param not in S:
            continue
        xi, xp = (S.loc[S["side"] == s, param].to_numpy(dtype=float).mean() for s in ("l", "r"))
        assert row["intact"] == pytest.approx(xi, abs=1e-9) and row["prosthesis"] == pytest.approx(xp, abs=1e-9)
        assert row["si_pct"] == pytest.approx(200 * (xi - xp) / (xi + xp), abs=1e-9)
        assert row["ratio"] == pytest.approx(xp / xi, abs=1e-12)
        checked += 1
    assert checked >= 8


def test_gait_cycle_tables_are_the_strides_normalized_here(walk):
    """``cycles_<side>``: each complete stride's joint angle (the simulated truth), torque and power (the
    tables, pinned above) resampled linearly at 0–100 % of strike → next strike, mean and SD over strides,
    re-implemented here; a periodic gait's angle SD is ~0. ``n_strides``: the simulated complete strides inside
    the record. 1e-9: float64 interpolation of the same samples."""
    st, res, T, _ = walk
    t = st.time
    for s in ("l", "r"):
        strikes = sorted(f.strike_s for f in st.footfalls if f.side == s)
        strides = [(a, b) for a, b in zip(strikes, strikes[1:]) if t[0] <= a and b <= t[-1]]
        C = T[f"cycles_{s}"]
        pct = C.index.to_numpy()
        assert len(strides) >= 2 and np.all(C["n_strides"] == len(strides))
        for j in (f"hip_{s}", f"knee_{s}", f"ankle_{s}"):
            i = st.names.index(j)
            cols = {"angle": st.q[:, i], "torque": T["torques"][j].to_numpy(),
                    "power": T["powers"][j].to_numpy()}
            for kind, x in cols.items():
                if kind != "angle" and np.all(C["n_strides_kinetics"] < len(strides)):
                    continue  # kinetics average only strides valid throughout (checked where all are)
                y = np.array([np.interp(a + pct / 100 * (b - a), t, x) for a, b in strides])
                assert np.nanmax(np.abs(C[f"{j}_{kind}_mean"].to_numpy() - y.mean(axis=0))) <= 1e-9, (j, kind)
                assert np.nanmax(np.abs(C[f"{j}_{kind}_sd"].to_numpy() - y.std(axis=0, ddof=1))) <= 1e-9
            assert np.nanmax(C[f"{j}_angle_sd"]) < 1e-3  # rad: a periodic motion repeats


def test_peak_torques_in_summary_are_the_torque_tables_extremes_per_kg_of_the_subject(walk):
    """``peak_torques``: max/min of each torque column over its valid frames, divided by the subject's 65.8 kg
    (the paper's subject, Sec. V), at the frame's time; ``from_estimated`` where that frame's foot load was
    estimated (the ``support_s`` column)."""
    st, res, T, summ = walk
    for j in ACT:
        x = T["torques"][j].to_numpy()
        p = summ["peak_torques"][j]
        kmax, kmin = int(np.nanargmax(x)), int(np.nanargmin(x))
        assert p["max_Nm"] == np.nanmax(x) and p["min_Nm"] == np.nanmin(x)
        assert p["max_Nm_per_kg"] == pytest.approx(np.nanmax(x) / 65.8, rel=1e-12)
        assert p["min_Nm_per_kg"] == pytest.approx(np.nanmin(x) / 65.8, rel=1e-12)
        assert p["max_at_s"] == T["torques"].index[kmax] and p["min_at_s"] == T["torques"].index[kmin]
        sup = T["domains"][f"support_{j[-1]}"].to_numpy().astype(str)
        assert p["max_from_estimated"] == (sup[kmax] == "estimated")
        assert p["min_from_estimated"] == (sup[kmin] == "estimated")


def test_summary_counts_lengths_and_load_cell_maxima_are_recounted_from_the_truth_and_tables(walk):
    """``analyzed_frames`` (the simulated record), ``segment_lengths_m`` (the simulated model's own lengths,
    measured back from its markers: 1e-6 m, the Harrington hip centre's median over the trial), ``subsystem_joints``,
    ``support`` and ``frame_status`` counts (recounted from the simulated stance and the tables: every frame once),
    ``load_cell_torque_diff_*`` (max, median and where, of |ū(measured F_f) − u_s| over the valid frames)."""
    st, res, T, summ = walk
    n = st.time.size
    fr = summ["analyzed_frames"]
    assert (fr["first"], fr["count"], fr["of"]) == (0, n, n)
    assert (fr["t0_s"], fr["t1_s"]) == (pytest.approx(st.time[0], abs=1e-12), pytest.approx(st.time[-1], abs=1e-12))
    truth = st.models.full.spec.metadata["lengths_m"]
    for seg, L in summ["segment_lengths_m"].items():
        if seg in truth:
            assert L == pytest.approx(truth[seg], abs=1e-6), seg
    assert {"thigh", "shank"} <= set(summ["segment_lengths_m"]) & set(truth)
    assert summ["subsystem_joints"] == ["knee_r", "ankle_r"]
    t0, t1 = st.time[0], st.time[-1]
    n_events = sum(int(t0 <= f.strike_s <= t1) + int(t0 <= f.off_s <= t1) for f in st.footfalls)
    assert summ["events"] == {"sources": ["file"], "count": n_events}
    D, FS = T["domains"], T["frame_status"]
    for s in ("l", "r"):
        sup = D[f"support_{s}"].to_numpy().astype(str)
        assert summ["support"][s]["swing"] == int((~st.stance[s]).sum())
        for kind, count in summ["support"][s].items():
            assert count == int((sup == kind).sum()), (s, kind)
        counts = summ["frame_status"][s]
        bad = FS[f"status_{s}"].to_numpy().astype(str) == "invalid"
        assert sum(counts.values()) == n and counts["invalid"] == int(bad.sum())
        for kind in ("plate", "estimated", "swing"):
            assert counts[kind] == int(((sup == kind) & ~bad).sum()), (s, kind)
    for j in ("knee_r", "ankle_r"):
        d = np.abs(T["subsystem_torques_load_cell"][j].to_numpy() - T["torques"][j].to_numpy())
        ok = np.isfinite(d)
        assert summ["load_cell_torque_diff_max_abs_Nm"][j] == pytest.approx(d[ok].max(), abs=1e-12)
        assert summ["load_cell_torque_diff_median_abs_Nm"][j] == pytest.approx(np.median(d[ok]), abs=1e-12)
        assert summ["load_cell_torque_diff_max_at_s"][j] == T["torques"].index[np.flatnonzero(ok)[np.argmax(d[ok])]]


def test_frame_status_follows_the_published_residual_bound_on_pinocchios_residual(walk):
    """``frame_status``: a side is invalid only where its foot's load was computed off the plates, and there
    exactly when that frame's base residual (Pinocchio's, as above) exceeds 5 % of body weight of force or 1 % of
    body weight × COM height (0.55 × 1.73 m) of moment (Hicks et al. 2015, doi:10.1115/1.4029304), or the solved
    COP lies beyond the foot's heel/toe landmarks by more than 2 cm; its torques are NaN exactly there and
    ``why_s`` says which bound with the numbers. ``status`` is valid where both sides are."""
    st, res, T, summ = walk
    tau = _rnea_with_applied_loads(st, res, T)
    W = st.models.full.spec.total_mass * st.models.full.spec.gravity
    over = (np.hypot(tau[:, 0], tau[:, 1]) > 0.05 * W) | (np.abs(tau[:, 2]) > 0.01 * W * 0.55 * 1.73)
    FS, D = T["frame_status"], T["domains"]
    seen_invalid = 0
    for s in ("l", "r"):
        est = D[f"support_{s}"].to_numpy().astype(str) == "estimated"
        bad = FS[f"status_{s}"].to_numpy().astype(str) == "invalid"
        heel = st.landmarks.get(f"heel_{s}", st.landmarks.get(f"pheel_{s}"))
        toe = st.landmarks.get(f"toe_{s}", st.landmarks.get(f"ptoe_{s}"))
        cop = T["ground_reactions"][f"{s}_contact_cop_x_m"].to_numpy()
        with np.errstate(invalid="ignore"):
            outside = est & ((cop < np.minimum(heel[:, 0], toe[:, 0]) - 0.02)
                             | (cop > np.maximum(heel[:, 0], toe[:, 0]) + 0.02))
        assert np.array_equal(bad, est & (over | outside)), s
        why = FS[f"why_{s}"].to_numpy().astype(str)
        assert all(w == "" for w in why[~bad]) and all(("residual" in w) or ("outside" in w) for w in why[bad])
        for j in (f"hip_{s}", f"knee_{s}", f"ankle_{s}"):
            assert np.array_equal(T["torques"][j].isna().to_numpy(), bad), j
        seen_invalid += bad.sum()
    assert seen_invalid > 0  # the walk's double-support estimates exceed the bound in some frames
    both = (FS["status_l"] == "valid") & (FS["status_r"] == "valid")
    assert np.array_equal((FS["status"] == "valid").to_numpy(), both.to_numpy())
