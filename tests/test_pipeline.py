"""analyze_trial end to end: a real able-bodied trial (Gait.c3d) and the leg2d known answer (Winter's method)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mocap_id.app.pipeline import analyze_file, analyze_prosthesis, analyze_trial, read_trial
from mocap_id.errors import DataQualityError, MissingFieldError, MocapIdError
from mocap_id.io.settings import AnalysisSettings
from mocap_id.io.trial import Trial
from mocap_id.model.subject import VirtualSocket, able_bodied_subject


@pytest.fixture(scope="module")
def gait():
    import mocap_id.sample as S

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the file's own warnings (duplicate labels, plate baseline) are tested in test_c3d
        return analyze_file(S.path("Gait.c3d"), S.path("gait_subject.toml"))


def test_gait_c3d_equivalence_is_exact(gait):
    """docs/FORMATS.md §Tolerances row 1: full system vs subsystem fed the full system's F_f, ≤ 1e-9 N·m (seen
    ~5e-14)."""
    assert set(gait.equivalence_max_abs_Nm) == {"knee_r", "ankle_r"}
    assert max(gait.equivalence_max_abs_Nm.values()) <= 1e-9


def test_gait_c3d_detected_frame_strides_and_support(gait):
    md = gait.metadata
    assert md["sagittal_frame"]["vertical_axis"] == "+z" and md["sagittal_frame"]["forward_axis"] == "-x"
    assert len(gait.strides["l"]) + len(gait.strides["r"]) >= 1
    # each foot carried a plate in some frames and had its load estimated in others (default "estimate")
    for s in ("l", "r"):
        assert md["support"][s]["plate"] > 30 and md["support"][s]["estimated"] > 0
    # where the estimate is reported valid it explains the dynamics within its bound (5 % of body weight,
    # mocap_id.dynamics.ground_estimate.RESIDUAL_FORCE_FRACTION); the plate frames keep the data's own residual
    weight = md["subject"]["mass_kg"] * 9.81
    for s in ("l", "r"):
        est_ok = (gait.support[s] == "estimated") & gait.valid(s)
        assert est_ok.any()
        assert np.hypot(*gait.full.residual[est_ok, :2].T).max() <= 0.05 * weight


@pytest.mark.parametrize("side, plate", [("l", "FP1"), ("r", "FP2")])
def test_gait_c3d_ankle_moment_to_vertical_force_ratio_is_plausible(gait, side, plate):
    """No body mass is recorded, so plausibility is judged without one (issue 3): peak ankle plantarflexor
    moment ÷ peak vertical ground reaction of that foot, while on its plate, between 0.09 and 0.18 m (typical
    walking ≈ 0.14 m: the COP under the forefoot at push-off)."""
    on = gait.support[side] == "plate"
    plantar = -gait.torque(f"ankle_{side}")[on].min()  # plantarflexor moments are negative (docs/NOTATION.md §Conventions)
    fy = gait.grf[side].force[on, 1].max()
    ratio = plantar / fy
    assert 0.09 <= ratio <= 0.18, (plantar, fy)


def test_gait_c3d_tables_and_summary(gait):
    t = gait.tables()
    for k in ("kinematics", "torques", "subsystem_torques", "equivalence", "socket_wrench", "residuals",
              "ground_reactions", "powers", "domains", "events"):
        assert k in t and len(t[k]) > 0, k
    assert list(t["torques"].columns) == ["hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r"]
    s = gait.summary()
    import json

    json.dumps(s, allow_nan=False)  # strictly JSON
    assert s["equivalence_max_abs_Nm"]["knee_r"] <= 1e-9
    assert s["subject"]["mass_kg"] == 64.0 and s["sagittal_plane_only"] is True
    assert "Erdmann" in " ".join(s["notes"])


def test_prosthesis_only_analysis_agrees_with_the_full_system_on_plate_frames(gait):
    """The subsystem alone, driven by the socket pose from markers and the measured GRF (no model above the
    socket), gives the torques of the distal right leg close to the full system's on the frames its foot is on a
    plate; with a virtual socket the subsystem's own segments are human, so a heavier subject changes them a
    little (inertia only)."""
    import mocap_id.sample as S

    tr = read_trial(S.path("Gait.c3d"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = analyze_prosthesis(tr, S.path("gait_subject.toml"))
        heavy = able_bodied_subject(1.67, 90.0, socket=VirtualSocket("right", "thigh", 0.5))
        b = analyze_prosthesis(tr, heavy)
    on = gait.support["r"] == "plate"
    # the subsystem's own segments (distal thigh, shank, foot) scale with body mass, so compare on the plate
    # frames where the measured GRF dominates: the difference is inertia only, a few N·m, not the ~100 N·m load
    assert "plate" in set(a.frame_source) and "swing" in set(a.frame_source)
    assert np.abs(a.torque("ankle_r")[on] - gait.torque("ankle_r")[on]).max() < 2.0  # N·m: socket pose from
    # markers vs the rigid model's forward kinematics (different differentiation paths)
    assert np.abs(b.torque("ankle_r")[on] - a.torque("ankle_r")[on]).max() < 5.0


def test_trial_without_points_is_refused():
    tr = Trial(source="rot.c3d", time=np.arange(10) / 100.0)
    with pytest.raises(MissingFieldError, match="no marker"):
        analyze_trial(tr)


def test_too_few_frames_is_refused():
    tr = Trial(source="short.c3d", time=np.arange(3) / 100.0, markers={"RKNE": np.zeros((3, 3))})
    with pytest.raises(DataQualityError, match="3 frame"):
        analyze_trial(tr)


def test_bad_settings():
    with pytest.raises(MocapIdError, match="derivative must be one of"):
        AnalysisSettings(derivative="spline")
    with pytest.raises(MocapIdError, match="window_s must be a positive"):
        AnalysisSettings(window_s=-0.05)


# --------------------------------------------------------------------------------------------------------------
# Known answer: leg2d (Winter 2005 method), csu-hmc/GaitAnalysisToolKit, Apache-2.0


@pytest.fixture(scope="module")
def leg2d(shared_data):
    import scipy.io as sio

    from mocap_id.io.delimited import read_delimited

    d = shared_data / "leg2d-winter-method"
    trial = read_delimited(d / "rawdata.txt", "leg2d")
    ref = sio.loadmat(d / "refresults.mat")["refresults"]
    # leg2d's segment table is Winter's Table 4.1 (thigh 0.100/0.433/0.323, shank 0.0465/0.433/0.302, foot
    # 0.0145/0.500/0.475): the winter2009 preset; lengths from the markers; the socket at the hip, so the
    # subsystem is the whole leg and no human parameter above the hip enters.
    subj = able_bodied_subject(1.75, 67.2, sex="average", socket=VirtualSocket("right", "hip"),
                               tables={"preset": "winter2009"})
    st = AnalysisSettings(derivative="butterworth", cutoff_hz=6.0, marker_map="leg2d", event_precedence=("plate",))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = analyze_prosthesis(trial, subj, settings=st, legs=("r",))
    return r, ref


# Compared on frames 30-270: the reference filter starts both passes from a zero state, a transient that is
# still ~4 % of the signal 10 frames in and < 0.1 % after 30 (0.3 s of a 7.5 Hz, ζ = 0.707 section).
INNER = slice(30, 271)


def test_leg2d_joint_angles_match(leg2d):
    """Angles: ours (docs/NOTATION.md §Conventions: hip and knee flexion +, ankle dorsiflexion + from the
    level-sole foot) vs leg2d (hip, knee flexion +; ankle plantarflexion + from the heel-MT5 line, so ankle =
    −leg2d − π/2). Bounds 0.8° / 2.2° / 3.0° (seen 0.57° / 1.82° / 2.69°): the reference's filter is not
    the 6 Hz it states in the interior — it integrates a non-prewarped continuous Butterworth (our
    prewarped 4 Hz filter matches its angles to 0.06° / 0.2° / 0.3°) — so the distal angles, built on more
    differentiated markers, differ most."""
    r, ref = leg2d
    ours = np.column_stack([r.q[:, 3], r.q[:, 4], -r.q[:, 5] - np.pi / 2])
    err = np.degrees(np.abs(ours[INNER] - ref[INNER, :3]).max(axis=0))
    assert (err <= [0.8, 2.2, 3.0]).all(), err


def test_leg2d_joint_moments_match(leg2d):
    """Moments (N·m/kg; ankle sign flipped as for the angle). Bounds (max / RMS): hip 0.25 / 0.08, knee 0.12 /
    0.05, ankle 0.10 / 0.03 (seen 0.185 / 0.064, 0.088 / 0.038, 0.073 / 0.022; ranges 0.57, 0.84, 1.86). The
    errors grow up the chain because each joint adds a segment whose accelerations come from a different
    differentiation (the reference: backward differences of its filter state, per-frame marker segment
    lengths; ours: central differences of a rigid chain). A sign, frame or unit error would be O(1) N·m/kg."""
    r, ref = leg2d
    ours = r.sub.u_bar / 67.2 * np.array([1.0, 1.0, -1.0])
    e = ours[INNER] - ref[INNER, 6:9]
    mx, rms = np.abs(e).max(axis=0), np.sqrt((e ** 2).mean(axis=0))
    assert (mx <= [0.25, 0.12, 0.10]).all(), mx
    assert (rms <= [0.08, 0.05, 0.03]).all(), rms


def test_leg2d_swing_hip_force_obeys_newton_on_the_markers(leg2d, shared_data):
    """The reference's joint-force columns are not usable as a known answer: in swing its hip force is
    0.3-0.6 N/kg where the leg's weight alone is 1.58 N/kg (checked: no permutation of its columns satisfies
    Newton's law on these markers). Ours is checked against Newton applied directly to the filtered markers
    (whole leg: F_hip = Σ m_i (a_i + g) − GRF), an estimate independent of our model. Seen: ≤ 0.28 N/kg; bound
    0.35 N/kg — the 1 % HAT sliver at the hip socket (0.067 N/kg) plus two differentiation paths (ours: joint
    angles filtered, differentiated and composed through a rigid chain; the estimate: marker positions; filtering
    does not commute with the nonlinear forward kinematics). The reference is 0.8-1.3 N/kg off the same
    estimate."""
    from scipy.signal import butter, filtfilt

    r, _ = leg2d
    raw = np.genfromtxt(shared_data / "leg2d-winter-method" / "rawdata.txt", comments="%")
    t, X = raw[:, 0], raw[:, 1:13].copy()
    for j in range(12):
        bad = np.isnan(X[:, j])
        X[bad, j] = np.interp(t[bad], t[~bad], X[~bad, j])
    b, a = butter(2, 6 / 0.802 / 50)
    Xf = filtfilt(b, a, X, axis=0)
    P = [Xf[:, 2 * i:2 * i + 2] for i in range(6)]
    gtr, kne, ank, hee, mt5 = P[1], P[2], P[3], P[4], P[5]
    com = (0.100 * (gtr + 0.433 * (kne - gtr)) + 0.0465 * (kne + 0.433 * (ank - kne))
           + 0.0145 * (hee + 0.5 * (mt5 - hee)))
    acc = np.gradient(np.gradient(com, t, axis=0), t, axis=0)
    newton = acc + 0.161 * np.array([0.0, 9.81]) - raw[:, 13:15] / 67.2
    swing = np.abs(raw[:, 14]) < 5.0
    m = swing.copy()
    m[:30] = m[271:] = False
    ours = r.sub.F_f_world[:, :2] / 67.2
    assert np.abs(ours[m] - newton[m]).max() < 0.35


def test_amputee_subject_with_a_map_lacking_socket_markers_says_what_to_do():
    import mocap_id.sample as S

    tr = read_trial(S.path("Gait.c3d"))
    with pytest.raises(MissingFieldError, match=r"socket and prosthesis landmarks.*side = \"none\".*--markers"):
        analyze_trial(tr, settings=AnalysisSettings(marker_map="plugin_gait"))  # a map without socket landmarks
    # the default map for an amputee has them; an able-bodied trial then lacks the markers, and the error says
    # which and what to do
    with pytest.raises(MissingFieldError, match=r"RSKT.*--markers.*amputee.*side = \"none\""):
        analyze_trial(tr)  # default subject: the paper's right transfemoral amputee


def test_missing_markers_are_listed_once_with_the_available_ones():
    tr = Trial(source="other.c3d", time=np.arange(20) / 100.0,
               markers={"r asis": np.ones((20, 3)), "l asis": np.ones((20, 3))})
    subj = able_bodied_subject(1.7, 70.0)
    with pytest.raises(MissingFieldError) as info:
        analyze_trial(tr, subj)
    msg = str(info.value)
    # no shipped map has these labels: the closest maps are named once each, with what they lack (deduplicated)
    assert "no shipped marker map matches" in msg and msg.count("plugin_gait lacks") == 1
    assert msg.count("RPSI") == msg.count("plugin_gait lacks") + msg.count("opensim_run lacks")
    assert "markers: r asis, l asis" in msg and "--markers" in msg


def test_gait_cycles_are_normalized_per_side(gait):
    t = gait.tables()
    sides = [s for s, st in gait.strides.items() if st]
    assert sides, "Gait.c3d has at least one complete stride"
    for s in sides:
        df = t[f"cycles_{s}"]
        assert list(df.index) == list(range(101))  # 0..100 % of the cycle
        assert df["n_strides"].iloc[0] == len([x for x in gait.strides[s]])  # every stride within the trial
        # the knee angle over a cycle has its swing peak well above its stance value (walking, not standing)
        knee = df[f"knee_{s}_angle_mean"].to_numpy()
        assert np.degrees(knee.max() - knee.min()) > 30
        # the cycle starts at foot strike: the mean at 0 % equals the stride's own value at its strike
        st = gait.strides[s][0]
        k0 = np.interp(st.strike, gait.time, gait.q[:, gait.names.index(f"knee_{s}")])
        if df["n_strides"].iloc[0] == 1:
            assert knee[0] == pytest.approx(k0, abs=1e-9)


def test_transition_share_hands_the_load_from_the_trailing_to_the_leading_foot():
    """Smooth transition assumption (Ren et al. 2008): over double support the trailing foot's share falls from
    1 to 0 along a cosine ramp; shares sum to 1; elsewhere 0.5 (unused in single support)."""
    from types import SimpleNamespace

    from mocap_id.app.pipeline import transition_share
    from mocap_id.kinematics.events import GaitEvent, GaitEvents

    t = np.arange(0, 1.0, 0.01)
    # right strikes at 0.40, left lifts off at 0.60: double support 0.40-0.60, left trailing
    ev = GaitEvents(events=(GaitEvent(0.40, "r", "strike", "plate", ""), GaitEvent(0.60, "l", "off", "plate", "")),
                    unknown=(), dropped=(), precedence=("plate",))
    label = np.where((t >= 0.40) & (t < 0.60), "double support", "prosthesis swing")
    sh = transition_share(t, ev, SimpleNamespace(label=label), ("l", "r"))
    ds = label == "double support"
    np.testing.assert_allclose(sh["l"][ds] + sh["r"][ds], 1.0, atol=2e-6)
    assert sh["l"][ds][0] > 0.99 and sh["l"][ds][-1] < 0.03  # the trailing (left) foot lets go
    assert np.all(np.diff(sh["l"][ds]) <= 0)  # monotone hand-over
    k = np.argmin(np.abs(t - 0.50))
    assert sh["l"][k] == pytest.approx(0.5, abs=1e-9)  # half-way: cos(π/2)
    assert np.all(sh["l"][~ds] == 0.5) and np.all(sh["r"][~ds] == 0.5)


def test_contact_solved_wrenches_are_checked_for_validity(gait):
    """Off the plates the default estimate pushes, stays inside the friction cone and keeps its COP on the sole;
    the frames it cannot explain are invalid, and contact_validity counts only valid frames (issue 12)."""
    v = gait.summary()["contact_validity"]
    for s in ("l", "r"):
        assert v[s]["frames"] == int(gait.contact[s].sum()) > 0
        assert v[s]["negative_normal_force"] == 0 and v[s]["cop_outside_foot"] == 0
        assert v[s]["negative_normal_force_all_solved"] == 0  # the estimate never pulls
        on = gait.contact[s]
        F = gait.full.contact[s].force[on]
        assert (F[:, 1] >= 0).all() and (np.abs(F[:, 0]) <= 0.6 * F[:, 1] + 1e-9).all()  # μ = 0.6 cone


def test_contact_constraints_setting_keeps_the_papers_solve_and_flags_what_is_not_physical():
    """ground_reactions_off_plates = "contact_constraints": the two-sided solve zeroes the base residual in
    single support; frames where it pulls or leaves the foot are counted and invalid (NaN torques)."""
    import mocap_id.sample as S

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = analyze_file(S.path("Gait.c3d"), S.path("gait_subject.toml"),
                         settings=AnalysisSettings(ground_reactions_off_plates="contact_constraints"))
    v = r.summary()["contact_validity"]
    flagged = sum(v[s]["cop_outside_foot_all_solved"] + v[s]["negative_normal_force_all_solved"] for s in "lr")
    assert flagged > 10  # the 16 + 19 COP-outside frames and a pulling foot
    for s in ("l", "r"):
        assert r.support[s].tolist().count("contact constraint") == v[s]["frames"] > 0
        assert v[s]["cop_outside_foot"] == 0 and v[s]["negative_normal_force"] == 0  # counted over valid frames
        fy = r.full.contact[s].force[r.contact[s], 1]
        assert v[s]["negative_normal_force_all_solved"] == int((fy < 0).sum())
        bad = ~r.valid(s)
        assert bad.any() and np.isnan(r.torque(f"ankle_{s}")[bad]).all()
    only = (r.contact["l"] | r.contact["r"]) & ~((r.support["l"] == "plate") | (r.support["r"] == "plate"))
    assert np.abs(r.full.residual[only]).max() < 1e-6  # N, N·m: the solve leaves nothing (rounding)
