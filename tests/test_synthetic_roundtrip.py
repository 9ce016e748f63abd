"""Simulate → write C3D → read → analyze recovers the truth (docs/ARCHITECTURE.md §Habits), for the default amputee (right
transfemoral, AMPRO3-informed) and an able-bodied subject with a virtual socket at mid-thigh.

How the tolerances are derived
------------------------------
* **Storage**: C3D keeps marker coordinates as 32-bit floats in mm. Round to nearest: |δx| <= 2^-24 |x|, so with
  the walk centred on the lab origin (|x| <= 3 m) a coordinate is off by <= EPS = 1.8e-7 m.
* **Angles** (marker map inverted exactly, only storage left): a segment angle from two markers a distance ℓ
  apart is off by <= 2 sqrt(2) EPS / ℓ, a Harrington hip centre by <= ~4 EPS (mean of the ASIS, the PSIS → ASIS
  axis 0.16 m long times the 0.1 m regression offset, medians of the pelvis width and depth). The worst joint is
  the residual hip (socket axis 0.1 m: 28 EPS, minus the HAT pitch over 0.5 m: 11 EPS): ~40 EPS = 7e-6 rad;
  ANGLE_TOL = 1e-5 rad.
* **Derivatives and torques** (the method's own error, computed, not guessed): every coordinate is a sum of
  harmonics with known amplitudes, so what the chosen differentiation does to it is known in closed form.
  Window method (the paper's, default): a centred difference scales harmonic ω by sin(ωh)/(ωh) (velocity),
  the second difference by (sin(ωh/2)/(ωh/2))², the N-sample average by sin(Nωh/2)/(N sin(ωh/2));
  Butterworth: |H(e^{iωh})|² of the forward-backward pass, then the same differences. The ground reactions are
  processed as documented (20 N loaded intervals, centred block averages, the same smoothing). Full-system
  inverse dynamics of those exact, processed signals is the *prediction*; prediction − truth is the method's
  error (large in double support without plates: the 50/50 minimum-norm split replaces the true load share).
  The file's result must equal the prediction up to storage: the rounding of the positions (observed, <=
  ANGLE_TOL) propagated worst-case — velocity <= δq/h, acceleration <= 4 δq/h² (stencil weight sums), times
  the per-frame sensitivities of the torques (exact: the torques are affine in the accelerations).
* **Identities**: docs/FORMATS.md §Tolerances row 1 (equivalence <= 1e-9 N·m).
"""

from __future__ import annotations

import math
import shutil
import struct
import warnings
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import signal

from mocap_id.app.pipeline import analyze_file, analyze_prosthesis, read_trial, transition_share
from mocap_id.dynamics.inverse import (
    PlanarWrench,
    SocketKinematics,
    full_system_id,
    socket_kinematics,
    subsystem_id,
)
from mocap_id.errors import DataQualityError, InputFileError
from mocap_id.io.c3d import read_c3d, write_c3d
from mocap_id.io.definitions import load_models
from mocap_id.io.maps import load_marker_map
from mocap_id.io.settings import AnalysisSettings
from mocap_id.kinematics.frame import SagittalFrame
from mocap_id.kinematics.markers import landmarks as map_landmarks
from mocap_id.model.subject import VirtualSocket, able_bodied_subject
from mocap_id.synthetic.trials import synthetic_trial

MAX_COORD_M = 3.0  # the walk is centred on the lab origin: every marker coordinate is within ±3 m
EPS = 2.0 ** -24 * MAX_COORD_M  # m, float32 rounding of such a coordinate (1.8e-7 m; module docstring)
ANGLE_TOL = 1e-5  # rad (~40 EPS = 7e-6 rad per joint angle, see the module docstring)
EQUIV_TOL = 1e-9  # N·m, docs/FORMATS.md §Tolerances row 1
EDGE = 3  # frames at each end where the window method uses truncated windows / one-sided stencils


def _quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kw)


# ---------------------------------------------------------------------------------------------------------------
# fixtures


@pytest.fixture(scope="module")
def amp(tmp_path_factory):
    """Default amputee, window method (the paper's), two plates, load cell, Z-up lab walking along +X."""
    st = synthetic_trial(load_models())
    path = write_c3d(tmp_path_factory.mktemp("amp") / "amputee.c3d", st.trial)
    # the paper's contact-constraint solve off the plates: right for a model-consistent (simulated) trial, and
    # the method these predictions reproduce; the default estimate is tested in test_ground_estimate.py
    settings = AnalysisSettings(marker_map=st.marker_map, ground_reactions_off_plates="contact_constraints")
    res = _quiet(analyze_file, path, None, None, settings)
    return SimpleNamespace(st=st, path=path, settings=settings, res=res, subject=None)


@pytest.fixture(scope="module")
def able(tmp_path_factory):
    """Able-bodied, virtual socket right mid-thigh, Butterworth, Y-up lab walking along -X."""
    subject = able_bodied_subject(1.75, 70.0, socket=VirtualSocket("right", "thigh", 0.5))
    st = synthetic_trial(load_models(subject), lab_forward="-x", lab_vertical="+y", seed=3)
    path = write_c3d(tmp_path_factory.mktemp("able") / "able.c3d", st.trial)
    settings = AnalysisSettings(derivative="butterworth", ground_reactions_off_plates="contact_constraints")
    res = _quiet(analyze_file, path, subject, None, settings)
    return SimpleNamespace(st=st, path=path, settings=settings, res=res, subject=subject)


# ---------------------------------------------------------------------------------------------------------------
# the method applied to the exact signals (the prediction)


def _window_gain(h: float, n_avg: int):
    def gain(w):
        x = w * h / 2
        second = (np.sin(x) / x) ** 2
        return np.ones_like(w), np.sin(w * h) / (w * h), second * np.sin(n_avg * x) / (n_avg * np.sin(x))
    return gain


def _butterworth(meta: dict):
    sos = signal.butter(meta["order"], meta["cutoff_per_pass_hz"], output="sos", fs=meta["sample_rate_hz"])
    h = 1.0 / meta["sample_rate_hz"]

    def gain(w):
        g = np.abs(signal.sosfreqz(sos, worN=w * h)[1]) ** 2  # forward and backward: |H|², zero phase
        x = w * h / 2
        return g, g * np.sin(w * h) / (w * h), g * (np.sin(x) / x) ** 2

    def smooth(x):
        return signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=meta["pad_samples"])
    return gain, smooth


def _moving_mean(x: np.ndarray, n_avg: int) -> np.ndarray:
    """Centred n-sample mean, truncated at the ends (the window method's smoothing of ground reactions)."""
    m = n_avg // 2
    return np.array([x[max(0, k - m):k + m + 1].mean(axis=0) for k in range(x.shape[0])])


def _method(res):
    meta = res.metadata["derivatives"]
    h = 1.0 / meta["sample_rate_hz"]
    if meta["method"] == "window":
        n_avg = meta["window_samples"]
        return _window_gain(h, n_avg), (lambda x: _moving_mean(x, n_avg)), EDGE
    gain, smooth = _butterworth(meta)
    return gain, smooth, meta["pad_samples"]


def _block_mean(st, x: np.ndarray) -> np.ndarray:
    """Analog samples (m, k) → centred marker-frame bins [t_k - h/2, t_k + h/2) → means (n, k)."""
    n, m = st.time.size, st.analog_time.size
    per = m // n
    k = np.floor(np.arange(m) / per + 0.5 + 1e-9).astype(int)
    inside = k < n
    cnt = np.bincount(k[inside], minlength=n)
    return np.column_stack([np.bincount(k[inside], weights=x[inside, j], minlength=n) / cnt
                            for j in range(x.shape[1])])


def _plate_loads(st, smooth, thresholds: dict[str, float]) -> dict[str, np.ndarray]:
    """Per foot (n, 3): (Fx, Fy, M about the world origin) its plates measure, as the pipeline documents it:
    samples above each plate's threshold (the pipeline's, recorded per plate: fitted to the plate's noise,
    here the floor since the synthetic plates are noise-free), block-averaged, smoothed like the kinematics."""
    t = st.analog_time
    out = {}
    for s in ("l", "r"):
        acc = np.zeros((t.size, 3))
        w = st.analog_contact[s]
        for f in st.footfalls:
            if f.side != s or f.plate is None:
                continue
            on = (t >= f.strike_s) & (t < f.off_s)
            F = np.nan_to_num(w.force) * on[:, None]
            P = np.nan_to_num(w.point)
            # the C3D reader gives no COP below its 20 N (a real plate's COP of a few N is noise); inside a
            # loaded interval the pipeline holds the nearest COP above it (plates._fill_cop), so the same here
            cop_ok = on & (F[:, 1] >= 20.0)
            if cop_ok.any():
                idx = np.flatnonzero(on)
                for j in range(2):
                    P[idx, j] = np.interp(idx, np.flatnonzero(cop_ok), P[cop_ok, j])
            Mo = (np.nan_to_num(w.moment) + P[:, 0] * F[:, 1] - P[:, 1] * F[:, 0]) * on
            acc += np.column_stack([F, Mo]) * (F[:, 1] > thresholds[f.plate])[:, None]
        out[s] = smooth(_block_mean(st, acc))
    return out


def _wrench(W: np.ndarray) -> PlanarWrench:
    return PlanarWrench(W[:, :2].copy(), np.zeros((W.shape[0], 2)), W[:, 2].copy())


def _predict(ctx, plates: bool = True):
    """Full-system torques of the exact signals processed by the method, with the pipeline's contact frames
    (``plates=False``: the file was analyzed without its plates)."""
    st, res = ctx.st, ctx.res
    gain, smooth, edge = _method(res)
    q, v, a = st.design.evaluate(st.time, gain=gain)
    if plates:
        measured = _plate_loads(st, smooth, res.metadata["ground_reactions"]["threshold_N"])
    else:
        measured = {s: np.zeros((st.time.size, 3)) for s in ("l", "r")}
    loads = {s: _wrench(np.where(res.contact[s][:, None], 0.0, measured[s])) for s in ("l", "r")}
    contact = {s: np.asarray(res.contact[s]) for s in ("l", "r")}
    # double support without plates: the pipeline's documented split (smooth transition, from its events)
    share = transition_share(res.time, res.events, res.domains, ("l", "r"))

    def torques(q_, v_, a_):
        return full_system_id(st.models.full, q_, v_, a_, loads=loads, contact=contact, share=share).u

    return SimpleNamespace(q=q, v=v, a=a, u=torques(q, v, a), torques=torques,
                           inner=slice(edge, st.time.size - edge), smooth=smooth)


def _rounding_bound(f, q, v, a, dq, h):
    """Worst-case |Δf| (n, m) from position errors <= dq per coordinate: Δv <= dq / h, Δa <= 4 dq / h²
    (stencil weight sums; an average does not increase a bound), each through f's per-frame sensitivity."""
    f0 = f(q, v, a)
    bound = np.zeros_like(f0)
    for j in np.flatnonzero(dq > 0):
        e = np.zeros(q.shape[1])
        e[j] = 1.0
        bound += np.abs(f(q, v, a + e) - f0) * (4.0 * dq[j] / h ** 2)  # exact: affine in a
        dv = 1e-4
        bound += np.abs(f(q, v + dv * e, a) - f(q, v - dv * e, a)) / (2 * dv) * (dq[j] / h)
        dx = 1e-6
        bound += np.abs(f(q + dx * e, v, a) - f(q - dx * e, v, a)) / (2 * dx) * dq[j]
    return bound


def _determined(res) -> np.ndarray:
    """Frames where the ground reactions are fully determined (not both feet contact-constrained)."""
    both = (res.support["l"] == "contact constraint") & (res.support["r"] == "contact constraint")
    return ~both


# ---------------------------------------------------------------------------------------------------------------
# the synthetic data themselves


def test_synthetic_truth_is_consistent_and_gait_like(amp):
    st = amp.st
    W = st.models.full.spec.total_mass * st.models.full.spec.gravity
    # exactly consistent: the contact wrenches explain the motion (base residual at rounding, ~1e-12 N)
    assert np.abs(st.tau[:, :3]).max() < 1e-9 * W
    # the truth obeys Theorem 1/2 (docs/FORMATS.md §Tolerances row 1)
    idx = st.models.full.indices(st.subsystem_joints)
    stance = st.stance[st.models.side]
    sub = subsystem_id(st.models.sub, socket_kinematics(st.models.full, st.q, st.v, st.a), st.q[:, idx],
                       st.v[:, idx], st.a[:, idx], F_f_world=st.F_f_world, stance=stance)
    assert np.abs(sub.u_bar - st.u[:, [st.actuated.index(j) for j in st.subsystem_joints]]).max() < EQUIV_TOL
    # double support hands the load over smoothly: shares sum to 1, a foot's load starts at zero
    both = st.stance["l"] & st.stance["r"]
    np.testing.assert_allclose((st.share["l"] + st.share["r"])[both], 1.0, atol=1e-12)
    assert both.any() and (st.stance["l"] ^ st.stance["r"]).any()
    for f in st.footfalls:  # 1 ms after a strike the quintic share is ~6e-6: the load is a few mN
        k = np.searchsorted(st.analog_time, f.strike_s + 1e-9)
        if 0 < k < st.analog_time.size:
            assert abs(st.analog_contact[f.side].force[k, 1]) < 0.1
    # the analytic derivatives are the derivatives: central differences of q differ from v by at most
    # h²/6 |q'''| <= h²/6 Σ_k |c_k| (kω)³ (Taylor remainder, per coordinate)
    h = st.time[1] - st.time[0]
    d = st.design
    w = d.omega * np.arange(1, d.harmonics + 1)
    third = (np.hypot(d.cos, d.sin) * w ** 3).sum(axis=1)
    v_fd = (st.q[2:] - st.q[:-2]) / (2 * h)
    assert np.all(np.abs(v_fd - st.v[1:-1]) <= h ** 2 / 6 * third + 1e-9)
    # plausible joint ranges (deg): hip about ±25, knee 0..60, ankle about ±15
    deg = np.degrees(st.q)
    for j, lo, hi in (("hip", -30, 30), ("knee", 0, 65), ("ankle", -20, 20)):
        for s in ("l", "r"):
            col = deg[:, st.names.index(f"{j}_{s}")]
            assert lo <= col.min() and col.max() <= hi, (j, s, col.min(), col.max())
    # the fitted base keeps the COP under the stance foot (within 5 cm) and every loaded foot pressed down
    q_ = st.design.quality
    assert q_["cop_beyond_sole_m"] < 0.05 and q_["min_vertical_force_N"] > 0.3 * W
    # the plates measure exactly the truth under their footfall and nothing else
    for plate in st.trial.force_plates:
        foot = next(f for f in st.footfalls if f.plate == plate.name)
        on = (st.analog_time >= foot.strike_s) & (st.analog_time < foot.off_s)
        F_world = plate.force @ st.lab_rotation
        # (samples with less than 1 mN vertical load, at the strike itself, are written as unloaded)
        np.testing.assert_allclose(F_world[on, :2], st.analog_contact[foot.side].force[on], rtol=0, atol=1e-3)
        assert np.all(F_world[~on] == 0.0)


def test_markers_reproduce_the_landmarks_through_the_map(amp):
    st = amp.st
    mmap = load_marker_map(st.marker_map)
    frame = SagittalFrame.world()
    world = {k: x @ st.lab_rotation for k, x in st.trial.markers.items()}  # lab → world
    names = [k for k in st.landmarks if k in mmap.landmarks]
    L = map_landmarks(world, mmap, names=names, frame=frame)
    assert {"hip_l", "hip_r", "shoulder", "socket_r", "socket_axis_r", "pknee_r", "ptoe_r"} <= set(names)
    for k in names:  # exact in float64: only rounding (~1e-15 m)
        np.testing.assert_allclose(L[k][:, :2], st.landmarks[k][:, :2], atol=1e-12, err_msg=k)


# ---------------------------------------------------------------------------------------------------------------
# round trip through the C3D file


def test_frame_events_and_plates_are_read_back(amp, able):
    for ctx in (amp, able):
        st, res = ctx.st, ctx.res
        R = np.array(res.metadata["sagittal_frame"]["R_lab_to_world"], float)
        np.testing.assert_array_equal(R, st.lab_rotation.T)  # detected lab axes = the ones simulated
        assert res.time.size == st.time.size
        on_plate = [f for f in st.footfalls if f.plate]
        assign = res.metadata["ground_reactions"]["assignment"]
        assert sorted((a["plate"], a["side"]) for a in assign) == sorted((f.plate, f.side) for f in on_plate)
        # the events in the file decide stance: the pipeline's states are the simulated ones
        for s in ("l", "r"):
            np.testing.assert_array_equal(np.asarray(res.domains.state[s]) == "stance", st.stance[s])


def test_joint_angles_are_recovered_to_storage_rounding(amp):
    st, res = amp.st, amp.res
    assert max(np.abs(x).max() for x in st.trial.markers.values()) <= MAX_COORD_M  # what EPS assumes
    ang = [i for i, n in enumerate(st.names) if not n.endswith(("_x", "_y"))]
    pos = [st.names.index("base_x"), st.names.index("base_y")]
    assert np.abs(res.q[:, ang] - st.q[:, ang]).max() <= ANGLE_TOL  # window method: q is the data itself
    assert np.abs(res.q[:, pos] - st.q[:, pos]).max() <= 8 * EPS  # Harrington hip: <= ~4 EPS, 2x margin
    # and not by accident: the error is rounding, not zero
    assert np.abs(res.q[:, ang] - st.q[:, ang]).max() > 0.0


def test_derivatives_are_the_window_method_of_the_analytic_motion(amp):
    st, res = amp.st, amp.res
    pr = _predict(amp)
    h = 1.0 / res.metadata["derivatives"]["sample_rate_hz"]
    dq = np.abs(res.q - st.q).max(axis=0)
    i = pr.inner
    assert np.all(np.abs(res.v - pr.v)[i] <= dq / h + 1e-12)
    assert np.all(np.abs(res.a - pr.a)[i] <= 4 * dq / h ** 2 + 1e-12)
    # the method itself is far from exact at 100 Hz: this much of the analytic acceleration is averaged away
    assert np.abs(pr.a - st.a)[i].max() > 10 * (4 * dq.max() / h ** 2)


@pytest.mark.parametrize("case", ["amp", "able"])
def test_torques_are_the_method_applied_to_the_truth(case, request):
    """u(file) = prediction ± storage bound, every interior frame; prediction − truth = the method's error."""
    ctx = request.getfixturevalue(case)
    st, res = ctx.st, ctx.res
    pr = _predict(ctx)
    h = 1.0 / res.metadata["derivatives"]["sample_rate_hz"]
    q_ref = pr.q  # for Butterworth the positions are filtered too
    dq = np.abs(res.q - q_ref)[pr.inner].max(axis=0)
    assert dq.max() <= ANGLE_TOL
    bound = _rounding_bound(pr.torques, pr.q, pr.v, pr.a, dq, h)
    i = pr.inner
    err = np.abs(res.full.u - pr.u)[i]
    assert np.all(err <= bound[i]), f"max excess {np.max(err - bound[i]):.3g} N·m"
    # storage is a small part of it; the method's error is what remains against the truth
    method_err = np.abs(pr.u - st.u)[i]
    det = _determined(res)[i]
    assert np.all(np.abs(res.full.u - st.u)[i] <= method_err + bound[i])
    assert bound[i].max() < 1.0 < method_err[det].max()  # N·m: storage <1 N·m; the method: several N·m
    # in double support without plates the split is the stated weighted minimum norm (smooth-transition shares)
    assert res.metadata["inverse_dynamics"]["double_support_distribution"].startswith("weighted minimum norm")
    W = st.models.full.spec.total_mass * st.models.full.spec.gravity
    both = ~_determined(res)
    assert both.any() and np.abs(res.full.residual[both]).max() < 1e-9 * W  # solved: zero residual


def test_equivalence_is_exact(amp, able):
    for ctx in (amp, able):
        eq = ctx.res.equivalence_max_abs_Nm
        assert set(eq) == set(ctx.st.subsystem_joints)
        assert max(eq.values()) <= EQUIV_TOL


def _load_cell_measured(ctx, smooth) -> np.ndarray:
    """The load cell (socket axes) as the pipeline documents it: block averages, then the kinematics' filter."""
    return smooth(_block_mean(ctx.st, ctx.st.analog_F_f_socket))


def _bin_edge_ambiguity(st, x: np.ndarray, n_avg: int) -> np.ndarray:
    """Bound (n, k) on how much the window-smoothed block means of ``x`` change if the analog sample on each bin
    edge falls into either neighbouring bin (the load cell is binned by a floating-point comparison with the edge
    time, see test_load_cell_and_plates_share_their_bins): losing the first sample or gaining the next changes a
    mean M of c samples by <= |x_i − M| / (c − 1) each. The moving mean of non-negative bounds bounds the
    moving mean of the errors."""
    n, m = st.time.size, st.analog_time.size
    per = m // n
    M = _block_mean(st, x)
    amb = np.zeros_like(M)
    for k in range(n):
        lo, hi = max(0, k * per - per // 2), min(m, k * per + per // 2)
        c = hi - lo
        for i in (lo, hi):
            if 0 <= i < m:
                amb[k] += np.abs(x[i] - M[k]) / max(c - 1, 1)
    return _moving_mean(amb, n_avg)


def _affine_bound(f, F: np.ndarray, dF: np.ndarray) -> np.ndarray:
    """|Δf| <= Σ_j |∂f/∂F_j| dF_j per frame, for f affine in F (n, k)."""
    f0 = f(F)
    out = np.zeros_like(f0)
    for j in range(F.shape[1]):
        e = np.zeros(F.shape[1])
        e[j] = 1.0
        out += np.abs(f(F + e) - f0) * dF[:, j:j + 1]
    return out


def _to_world(F_socket: np.ndarray, phi: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.column_stack([c * F_socket[:, 0] - s * F_socket[:, 1], s * F_socket[:, 0] + c * F_socket[:, 1],
                            F_socket[:, 2]])


def test_load_cell_subsystem_is_close_to_the_truth_but_not_exact(amp):
    """The subsystem fed the *measured* F_f: equal to the full system where F_f cannot matter (clean swing),
    different elsewhere because the load cell is the true F_f filtered, while the full system's F_f is computed
    from filtered kinematics and loads (filtering does not commute with the nonlinear dynamics), block-averaged
    at another point of the chain, and — in double support without plates — from the 50/50 split."""
    st, res = amp.st, amp.res
    pr = _predict(amp)
    models, side = st.models, st.models.side
    idx = models.full.indices(st.subsystem_joints)
    stance = st.stance[side]
    F_meas = _load_cell_measured(amp, pr.smooth)

    def lc_path(q, v, a, F=F_meas):
        sock = socket_kinematics(models.full, q, v, a)
        return subsystem_id(models.sub, sock, q[:, idx], v[:, idx], a[:, idx],
                            F_f_world=_to_world(F, sock.pose[:, 2]), stance=stance).u_bar

    meta = res.metadata["derivatives"]
    assert meta["method"] == "window"
    h = 1.0 / meta["sample_rate_hz"]
    dq = np.abs(res.q - st.q).max(axis=0)
    i = pr.inner
    pred = lc_path(pr.q, pr.v, pr.a)
    # storage (markers; the load cell's own float32: 2^-24 |F|, negligible) + the bin-edge samples
    dF = _bin_edge_ambiguity(st, st.analog_F_f_socket, meta["window_samples"])
    dF += 2.0 ** -24 * np.abs(st.analog_F_f_socket).max()
    bound = _rounding_bound(lc_path, pr.q, pr.v, pr.a, dq, h)
    bound += _affine_bound(lambda F: lc_path(pr.q, pr.v, pr.a, F), F_meas, dF)
    lc = res.sub_load_cell.u_bar
    assert np.all(np.abs(lc - pred)[i] <= bound[i])

    full_s = res.full.tau[:, idx]
    true_s = st.tau[:, idx]
    diff = res.load_cell_torque_diff_max_abs_Nm
    assert set(diff) == set(st.subsystem_joints)
    assert min(diff.values()) > 1.0  # N·m: not zero, and not by rounding
    # clean swing (no filtered plate load spilling onto the prosthesis foot): F_f does not enter ū at all
    spill = np.abs(res.grf[side].force).sum(axis=1) > 1e-6  # N (the smoothing leaves ~1e-13 N of rounding)
    clean_swing = ~stance & ~spill
    assert clean_swing.sum() > 50
    assert np.abs(lc - full_s)[clean_swing].max() <= EQUIV_TOL
    # Where the full system must assume the double-support split (no plate under either foot), the smooth
    # transition share (Ren et al. 2008) is much closer to the truth than an equal split, and the load cell —
    # which measures the split but carries its own filtering error — lands in the same range.
    guessed = ~_determined(res)
    guessed[:pr.inner.start] = guessed[pr.inner.stop:] = False
    assert guessed.sum() > 5
    equal = full_system_id(st.models.full, res.q, res.v, res.a, contact={s: res.contact[s] for s in ("l", "r")},
                           loads={s: _without_frames(res.grf[s], res.contact[s]) for s in ("l", "r")})
    err_transition = np.abs(full_s - true_s)[guessed].max()
    err_equal = np.abs(equal.tau[:, idx] - true_s)[guessed].max()
    assert err_transition < 0.5 * err_equal  # seen: 35 vs 141-170 N·m
    assert np.abs(lc - true_s)[guessed].max() < 2.0 * err_transition  # seen: 37.5 vs 34.6 N·m


def _without_frames(w: PlanarWrench, frames: np.ndarray) -> PlanarWrench:
    keep = ~np.asarray(frames, bool)
    return PlanarWrench(w.force * keep[:, None], np.where(keep[:, None], w.point, np.nan), w.moment * keep)


def _window_derivatives(x: np.ndarray, h: float, n_avg: int) -> tuple[np.ndarray, np.ndarray]:
    """The window method on samples, interior frames only (NaN within EDGE of the ends): central differences,
    second differences averaged over n_avg samples."""
    v = np.full_like(x, np.nan)
    a = np.full_like(x, np.nan)
    v[1:-1] = (x[2:] - x[:-2]) / (2 * h)
    d2 = (x[2:] - 2 * x[1:-1] + x[:-2]) / h ** 2  # frames 1 .. n-2
    m = n_avg // 2
    for k in range(1 + m, x.shape[0] - 1 - m):
        a[k] = d2[k - 1 - m:k - 1 + m + 1].mean(axis=0)
    return v, a


@pytest.mark.parametrize("source", ["plate", "load cell"])
def test_prosthesis_only_analysis(amp, source, tmp_path):
    """analyze_prosthesis: socket pose from the markers (differentiated itself), no human model; ū from the
    prosthesis-foot plate GRF, or from the load cell (plates removed from the file)."""
    st = amp.st
    if source == "plate":
        path = amp.path
    else:
        path = write_c3d(tmp_path / "no_plates.c3d", replace(st.trial, force_plates=()))
    pres = _quiet(analyze_prosthesis, read_trial(path), None, None, amp.settings)
    assert ("plate" if source == "plate" else "load cell") in set(pres.frame_source)
    res = amp.res
    meta = res.metadata["derivatives"]
    h, n_avg = 1.0 / meta["sample_rate_hz"], meta["window_samples"]
    models, side = st.models, st.models.side
    idx = models.full.indices(st.subsystem_joints)
    stance = st.stance[side]
    # prediction: the window method on the exact socket pose samples and joint angles
    pose = socket_kinematics(models.full, st.q, st.v, st.a).pose
    x = np.hstack([pose, st.q[:, idx]])
    xv, xa = _window_derivatives(x, h, n_avg)
    i = slice(EDGE, st.time.size - EDGE)
    plate_load = _wrench(_plate_loads(st, lambda y: _moving_mean(y, n_avg),
                                         res.metadata["ground_reactions"]["threshold_N"])[side])
    F_meas = _load_cell_measured(amp, lambda y: _moving_mean(y, n_avg))

    def path_fn(q, v, a, F=F_meas):
        sock = SocketKinematics(q[:, :3], v[:, :3], a[:, :3])
        if source == "plate":
            return subsystem_id(models.sub, sock, q[:, 3:], v[:, 3:], a[:, 3:], grf=plate_load).u_bar
        return subsystem_id(models.sub, sock, q[:, 3:], v[:, 3:], a[:, 3:],
                            F_f_world=_to_world(F, q[:, 2]), stance=stance).u_bar

    xv[~np.isfinite(xv)] = 0.0
    xa[~np.isfinite(xa)] = 0.0
    dq = np.abs(pres.q - x).max(axis=0)
    assert dq.max() <= ANGLE_TOL
    pred = path_fn(x, xv, xa)
    bound = _rounding_bound(path_fn, x, xv, xa, dq, h)
    if source == "load cell":  # the load cell's bin-edge samples (see the load-cell test)
        dF = _bin_edge_ambiguity(st, st.analog_F_f_socket, n_avg) + 2.0 ** -24 * np.abs(st.analog_F_f_socket).max()
        bound += _affine_bound(lambda F: path_fn(x, xv, xa, F), F_meas, dF)
    sel = np.zeros(st.time.size, bool)
    sel[i] = True
    if source == "plate":  # the prediction uses the plate; off-plate stance frames take the load cell instead
        sel &= np.asarray(pres.frame_source) != "load cell"
    assert np.all(np.abs(pres.sub.u_bar - pred)[sel] <= bound[sel])
    true_s = st.tau[:, idx]
    if source == "plate":
        # where the plate measures the prosthesis foot, ū = the full system's (same GRF) up to the socket
        # kinematics being differentiated from the pose instead of chained from q (an O(h²) difference)
        on = (res.support[side] == "plate")
        on[:EDGE] = on[-EDGE:] = False
        assert on.sum() > 40
        assert np.abs(pres.sub.u_bar - res.full.tau[:, idx])[on].max() < 0.1  # N·m; seen 0.01
    else:
        # no human model, no plate: the load cell gives ū within the method's error of the full analysis
        full_err = np.abs(res.full.tau[:, idx] - true_s)[i][_determined(res)[i]].max()
        assert np.abs(pres.sub.u_bar - true_s)[i].max() <= 1.1 * full_err


def test_prosthesis_only_grf_path_is_not_silently_wrong_off_plate(amp):
    """With a plate under only some prosthesis footfalls, an off-plate stance takes the load cell when there is
    one (as close to the truth as the full analysis' own load-cell result there), and is NaN — flagged, counted
    and warned about — when there is none; it is never treated as an unloaded foot."""
    st = amp.st
    side = st.models.side
    idx = st.models.full.indices(st.subsystem_joints)
    off_plate_stance = st.stance[side] & (amp.res.support[side] == "contact constraint")
    assert off_plate_stance.sum() > 20
    true_s = st.tau[off_plate_stance][:, idx]
    pres = _quiet(analyze_prosthesis, read_trial(amp.path), None, None, amp.settings)
    assert set(np.asarray(pres.frame_source)[off_plate_stance]) == {"load cell"}
    lc_err = np.abs(amp.res.sub_load_cell.u_bar[off_plate_stance] - true_s)
    # + 2 N·m: the socket kinematics here come from the socket markers, there from the model's chain
    assert np.all(np.abs(pres.sub.u_bar[off_plate_stance] - true_s) <= lc_err + 2.0)
    no_cell = replace(read_trial(amp.path), analogs={k: v for k, v in read_trial(amp.path).analogs.items()
                                                     if not k.startswith("SOCKET_")})
    with pytest.warns(UserWarning, match="neither a plate nor a load cell"):
        bare = analyze_prosthesis(no_cell, None, None, amp.settings)
    flagged = np.asarray(bare.frame_source) == "no sensor"
    assert flagged[off_plate_stance].mean() > 0.8 and np.isnan(bare.sub.u_bar[flagged]).all()
    assert bare.metadata["subsystem_source"]["no sensor"] == int(flagged.sum())


# ---------------------------------------------------------------------------------------------------------------
# robustness at the pipeline level


def _with_markers(trial, **changes):
    markers = dict(trial.markers)
    for lab, fn in changes.items():
        markers[lab] = fn(np.array(markers[lab]))
    return replace(trial, markers=markers)


def test_an_all_nan_marker_is_named(amp, tmp_path):
    def nan(x):
        x[:] = np.nan
        return x
    path = write_c3d(tmp_path / "nan.c3d", _with_markers(amp.st.trial, RPKN=nan))
    with pytest.raises(DataQualityError, match="RPKN"):
        _quiet(analyze_file, path, None, None, amp.settings)


def test_a_long_gap_is_refused_with_marker_and_frames(amp, tmp_path):
    def gap(x):
        x[150:171] = np.nan  # 21 frames > max_gap 10
        return x
    path = write_c3d(tmp_path / "gap.c3d", _with_markers(amp.st.trial, LKNE=gap))
    with pytest.raises(DataQualityError, match=r"LKNE missing in frames 150.170.*gap 21 frames.*max_gap 10"):
        _quiet(analyze_file, path, None, None, amp.settings)


def _c3d_parameters(buf: bytes):
    """Yield (group, name, record offset, data offset, type) of every parameter of an Intel C3D file (a
    minimal walker over the parameter section: enough to patch one value in place)."""
    i = (buf[0] - 1) * 512
    assert buf[i + 3] == 84, "Intel processor type expected (files written by write_c3d on x86)"
    i += 4
    groups = {}
    while True:
        nchar = abs(struct.unpack_from("<b", buf, i)[0])
        if nchar == 0:
            return
        gid = struct.unpack_from("<b", buf, i + 1)[0]
        label = buf[i + 2:i + 2 + nchar].decode("ascii").upper()
        j = i + 2 + nchar
        nxt = struct.unpack_from("<h", buf, j)[0]
        if gid < 0:
            groups[-gid] = label
            yield label, None, i, None, None
        else:
            ptype, ndim = struct.unpack_from("<bB", buf, j + 2)
            yield groups.get(gid), label, i, j + 4 + ndim, ptype
        if nxt == 0:
            return
        i = j + nxt


def _patch_analog_rate(path, rate: float) -> None:
    buf = bytearray(path.read_bytes())
    for group, name, _, data, ptype in _c3d_parameters(bytes(buf)):
        if group == "ANALOG" and name == "RATE":
            assert ptype == 4
            struct.pack_into("<f", buf, data, rate)
            path.write_bytes(bytes(buf))
            return
    raise AssertionError("no ANALOG:RATE")


def test_analog_rate_not_a_multiple_but_layout_consistent_is_analyzed(amp, tmp_path):
    """ANALOG:RATE 1050 Hz at 100 Hz frames (10.5 samples per frame, impossible in C3D) while the file holds 10
    samples per frame: decided — analyze with the layout's 1000 Hz and say so; the data are unchanged, so are
    the torques."""
    path = tmp_path / "rate1050.c3d"
    shutil.copy(amp.path, path)
    _patch_analog_rate(path, 1050.0)
    res = _quiet(analyze_file, path, None, None, amp.settings)
    assert res.metadata["file"]["analog_rate_Hz"] == 1000.0
    assert any("ANALOG:RATE 1050" in w for w in res.metadata["file"]["warnings"])
    np.testing.assert_array_equal(res.full.u, amp.res.full.u)


def test_analog_rate_contradicting_the_layout_is_refused_clearly(amp, tmp_path):
    path = tmp_path / "rate999.c3d"
    shutil.copy(amp.path, path)
    _patch_analog_rate(path, 999.0)
    with pytest.raises(InputFileError, match="ANALOG:RATE"):
        _quiet(analyze_file, path, None, None, amp.settings)


def test_a_file_without_force_platform_is_analyzed_with_contact_constraints(amp, tmp_path):
    """No FORCE_PLATFORM group at all (the plate channels stay as plain analogs): every stance is solved with
    contact constraints, the base residual vanishes, and the metadata say how."""
    path = tmp_path / "no_fp.c3d"
    shutil.copy(amp.path, path)
    buf = bytearray(path.read_bytes())
    rec = next(i for g, n, i, _, _ in _c3d_parameters(bytes(buf)) if g == "FORCE_PLATFORM" and n is None)
    buf[rec + 2:rec + 2 + len("FORCE_PLATFORM")] = b"NOT_A_PLATFORM"  # rename the group: no FORCE_PLATFORM left
    path.write_bytes(bytes(buf))
    trial = _quiet(read_c3d, path)
    assert trial.force_plates == () and "FX1" in trial.analogs
    res = _quiet(analyze_file, path, None, None, amp.settings)
    st = amp.st
    W = st.models.full.spec.total_mass * st.models.full.spec.gravity
    assert np.abs(res.full.residual).max() < 1e-9 * W  # rounding only
    md = res.metadata
    assert md["ground_reactions"]["plates"] == [] and md["ground_reactions"]["assignment"] == []
    for s in ("l", "r"):
        assert md["support"][s]["plate"] == 0
        assert md["support"][s]["contact constraint"] == int(st.stance[s].sum())
    assert md["inverse_dynamics"]["contact_feet"] == "l,r"
    assert "minimum norm" in md["inverse_dynamics"]["double_support_distribution"]
    # single support is still exactly determined: the torques are the window method's on the truth
    pr = _predict(SimpleNamespace(st=st, res=res), plates=False)
    single = (st.stance["l"] ^ st.stance["r"])
    single[:EDGE] = single[-EDGE:] = False
    h = 1.0 / md["derivatives"]["sample_rate_hz"]
    dq = np.abs(res.q - st.q).max(axis=0)
    bound = _rounding_bound(pr.torques, pr.q, pr.v, pr.a, dq, h)
    assert np.all(np.abs(res.full.u - pr.u)[single] <= bound[single])


def test_synthetic_trial_refuses_what_c3d_cannot_hold():
    from mocap_id.errors import ValidationError

    with pytest.raises(ValidationError, match="whole multiple"):
        synthetic_trial(analog_rate_hz=1234.5)
    with pytest.raises(ValidationError, match="lab_forward"):
        synthetic_trial(lab_forward="+q")
    assert math.isclose(synthetic_trial(load_cell=False, plates=0).trial.analog_time.size, 0)


def test_load_cell_and_plates_share_their_bins(amp):
    from mocap_id.app.pipeline import _load_cell

    st = amp.st
    n, m = st.time.size, st.analog_time.size
    per = m // n
    ramp = np.arange(m, dtype=float)  # the analog sample index: a bin's mean says which samples it holds
    trial = replace(st.trial, analogs={**st.trial.analogs, "SOCKET_FX": ramp})
    lc, _ = _load_cell(trial, slice(0, n), st.time, {"method": "window", "window_s": 0.05})
    # centred bins [per k - per/2, per k + per/2): mean per k - 1/2; the window average keeps a ramp exactly
    k = np.arange(n)
    np.testing.assert_allclose(lc[EDGE:-EDGE, 0], (per * k - 0.5)[EDGE:-EDGE], rtol=0, atol=1e-9)
