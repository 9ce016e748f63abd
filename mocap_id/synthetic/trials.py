"""Synthetic walking trials that are exactly consistent with a model: simulate → write C3D → analyze → compare
(docs/ARCHITECTURE.md §Habits).

:func:`synthetic_trial` prescribes the motion kinematically and makes every measurement from it:

1. **Motion** (:class:`GaitDesign`): each coordinate is a constant, a linear term (``base_x`` only: the walking
   speed) and a sum of ``K`` harmonics of the stride frequency ``ω = 2π / T``, so ``q(t)``, ``v(t)`` and ``a(t)``
   are analytic. The joints follow periodic templates (hip about -14..25°, knee about 3..60°, ankle about
   ±15°, built from a few key points per stride and truncated to 6 harmonics); the left leg lags the right by
   half a stride. The base (hip x, y, HAT pitch) and a small per-leg ankle correction are fitted once per model
   (nonlinear least squares, cached) so that the stance foot stays nearly still on the floor and the centre of
   pressure stays under it — only so that force plates can be assigned to feet as in a lab. The feet do not
   touch the floor exactly; nothing below depends on it.
2. **Contact**: each foot is in stance for ``stance_fraction`` of the stride from its strike, so double support
   lasts ``stance_fraction - 0.5`` of a stride twice per stride. The ground reactions are solved from the motion
   with flat-contact constraints (:func:`mocap_id.dynamics.inverse.full_system_id` with ``contact`` and
   ``share``): single support is exactly determined; in double support the load passes from the trailing to the
   leading foot with a C² (quintic smoothstep) share, so a foot's load starts and ends at zero. The base
   residual is zero to rounding: the data are exactly consistent with the model.
3. **Markers** (lab frame, m; ``write_c3d`` stores mm): the model's landmarks by Pinocchio forward kinematics
   (:func:`mocap_id.kinematics.coordinates.landmarks_from_coordinates`); for each landmark the marker map
   defines directly (a marker, or the mean of markers) the markers sit on it, lateral ones off the sagittal
   plane; the hip joint centres, defined by a regression (Harrington 2007 in Plug-in Gait), come from a rigid
   pelvis cluster (ASIS 0.25 m apart, PSIS 0.16 m behind them) whose regression output is evaluated once with
   the map itself and then placed so that it lands on the model's hip in every frame (the regression is
   invariant to the cluster's translation and rotation about the lab's lateral axis).
4. **Force plates** (type 2 when written) under chosen complete footfalls, sampled at the analog rate with the
   motion evaluated analytically there and the contacts solved there: the force on the body, the COP on the
   plate surface, zero free moment. Footfalls without a plate are "off-plate" (the pipeline then uses contact
   constraints).
5. **Load cell** (docs/FORMATS.md §Sensor channels): ``SOCKET_FX``, ``SOCKET_FY``, ``SOCKET_MZ`` = the full
   system's socket wrench F_f in socket axes at the analog rate, N and N·m.
6. **Events**: "Foot Strike" / "Foot Off" with contexts "Left" / "Right" at the exact times (placed at least a
   tenth of a frame away from every frame, so no storage rounding moves a frame across an event).

Everything is computed in numpy with the project's models; this module writes no file (callers use
:func:`mocap_id.io.c3d.write_c3d`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from itertools import pairwise
from typing import Any

import numpy as np

from mocap_id.dynamics.inverse import FullSystemID, PlanarWrench, full_system_id
from mocap_id.dynamics.planar import forward_kinematics
from mocap_id.errors import ValidationError
from mocap_id.io.trial import Event, ForcePlate, Trial
from mocap_id.model.build import RigidModel, SystemModels

__all__ = ["Footfall", "GaitDesign", "SyntheticTrial", "design_gait", "synthetic_trial"]

SIDES = ("l", "r")
_SIDE_WORD = {"l": "Left", "r": "Right"}
_PHASE0 = {"r": 0.0, "l": 0.5}  # stride fraction at which each foot strikes (gait time τ = 0: right strike)

#: Joint templates: (percent of the stride from the foot's own strike, degrees), docs/NOTATION.md signs (hip
#: flexion, knee flexion, ankle dorsiflexion +). A periodic cubic spline through the keys, truncated to
#: ``_JOINT_HARMONICS`` harmonics. Shapes only resemble gait; they are not measured data.
_TEMPLATES = {
    "hip": ((0, 22.0), (20, 10.0), (50, -14.0), (62, -10.0), (85, 25.0)),
    "knee": ((0, 5.0), (15, 15.0), (40, 5.0), (60, 38.0), (72, 60.0), (85, 35.0), (97, 3.0)),
    "ankle": ((0, 0.0), (8, -6.0), (45, 12.0), (62, -15.0), (75, -3.0), (90, 0.0)),
}
_JOINT_HARMONICS = 6
_BASE_HARMONICS = 4  # fitted harmonics of base_x, base_y, base_rz
_ANKLE_HARMONICS = 2  # fitted correction of each ankle
_DESIGN_SAMPLES = 60  # per stride, for the fit

#: Pelvis cluster in pelvis axes (x along PSIS → ASIS, y up, z right), m: ASIS 0.25 m apart, PSIS 0.09 m apart and
#: 0.16 m behind the ASIS line. Anterior tilt of the PSIS → ASIS line below the HAT's x axis, rad.
_PELVIS_LOCAL = {"RASI": (0.0, 0.0, 0.125), "LASI": (0.0, 0.0, -0.125), "RPSI": (-0.16, 0.0, 0.045),
                 "LPSI": (-0.16, 0.0, -0.045), "SACR": (-0.17, 0.0, 0.0), "VSAC": (-0.17, 0.0, 0.0)}
_PELVIS_TILT_RAD = 0.15
_LATERAL_M = 0.12  # lateral (world z) offset of the leg, socket and prosthesis markers
_SHOULDER_HALF_WIDTH_M = 0.18
_PLATE_SIZE_M = (0.5, 0.45)  # along the walkway (x) and across it (z)
_UNLOADED_N = 1e-3  # a plate sample with less vertical force than this is written as unloaded (COP NaN)


# ------------------------------------------------------------------------------------------------------------
# motion


def _smoothstep(s: np.ndarray) -> np.ndarray:
    """C² ramp 0 → 1 on [0, 1] (quintic: 10 s³ − 15 s⁴ + 6 s⁵), constant outside."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


def _template(keys: Sequence[tuple[float, float]], harmonics: int) -> tuple[float, np.ndarray, np.ndarray]:
    """(a0, a_k, b_k) in rad of the periodic cubic spline through ``keys`` (percent, deg), phase 2π s."""
    from scipy.interpolate import CubicSpline

    p = np.array([k[0] for k in keys] + [keys[0][0] + 100.0]) / 100.0
    y = np.radians(np.array([k[1] for k in keys] + [keys[0][1]]))
    s = np.arange(1024) / 1024.0
    c = np.fft.rfft(CubicSpline(p, y, bc_type="periodic")(s)) / s.size
    return float(c[0].real), 2.0 * c[1:harmonics + 1].real, -2.0 * c[1:harmonics + 1].imag


@dataclass(frozen=True)
class GaitDesign:
    """A periodic walking motion with analytic derivatives, in gait time ``τ = t + t0_s``.

    ``q_i(t) = offset_i + linear_i τ + Σ_k [cos_ik cos(k ω τ) + sin_ik sin(k ω τ)]``, ``ω = 2π / period_s``,
    k = 1..K. The right foot strikes at ``τ = j T`` and the left at ``τ = (j + 1/2) T``; each foot is in stance
    for ``stance_fraction`` of the stride after its strike.

    Attributes
    ----------
    names : tuple of str
        Coordinate names (model order).
    period_s : float
        Stride time T, s.
    speed_m_s : float
        Mean walking speed, m/s (``linear`` of ``base_x``).
    stance_fraction : float
        Stance share of the stride (0.5 < f < 0.75); double support lasts ``f − 0.5`` of a stride, twice.
    t0_s : float
        Gait time at trial time 0, s.
    offset, linear : ndarray, shape (nq,)
        m or rad; m/s or rad/s.
    cos, sin : ndarray, shape (nq, K)
        Harmonic amplitudes, m or rad.
    quality : Mapping[str, float]
        Fit diagnostics over one stride: ``cop_beyond_sole_m`` (largest distance of a loaded foot's COP beyond
        its heel or toe), ``slip_m`` (largest stance-foot sole travel), ``sole_height_m`` (largest |height| of a
        loaded stance sole), ``min_vertical_force_N`` (of a stance foot carrying at least half the load).
    """

    names: tuple[str, ...]
    period_s: float
    speed_m_s: float
    stance_fraction: float
    t0_s: float
    offset: np.ndarray
    linear: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    quality: Mapping[str, float] = field(default_factory=dict)

    @property
    def omega(self) -> float:
        """Stride angular frequency ω = 2π / T, rad/s."""
        return 2.0 * math.pi / self.period_s

    @property
    def harmonics(self) -> int:
        """Number of harmonics K."""
        return int(self.cos.shape[1])

    def evaluate(self, t: Any, *, gain: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, v, a at trial times ``t``.

        Parameters
        ----------
        t : array_like, shape (n,)
            Trial time, s.
        gain : callable, optional
            ``gain(w) -> (g_q, g_v, g_a)``: for the harmonic angular frequencies ``w`` (K,), rad/s, the factors
            (K,) by which a linear time-invariant operation (a filter, a difference quotient) scales each
            harmonic's position, velocity and acceleration. The constant and linear terms pass unchanged (exact
            for zero-phase filters of unit DC gain and for centred differences). Default: exact derivatives.

        Returns
        -------
        q, v, a : ndarray, shape (n, nq)
            m and rad, m/s and rad/s, m/s² and rad/s².
        """
        tau = np.asarray(t, dtype=float) + self.t0_s
        w = self.omega * np.arange(1, self.harmonics + 1)
        ph = np.outer(tau, w)
        C, S = np.cos(ph), np.sin(ph)
        gq = gv = ga = np.ones(w.size)
        if gain is not None:
            gq, gv, ga = (np.broadcast_to(np.asarray(g, float), w.shape) for g in gain(w))
        q = self.offset + np.outer(tau, self.linear) + (C * gq) @ self.cos.T + (S * gq) @ self.sin.T
        v = self.linear + (-S * (w * gv)) @ self.cos.T + (C * (w * gv)) @ self.sin.T
        a = (-C * (w * w * ga)) @ self.cos.T + (-S * (w * w * ga)) @ self.sin.T
        return q, v, a

    def phase(self, t: Any, side: str) -> np.ndarray:
        """Stride fraction in [0, 1) since the last strike of foot ``side`` at trial times ``t``."""
        tau = np.asarray(t, dtype=float) + self.t0_s
        return np.mod(tau / self.period_s - _PHASE0[side], 1.0)

    def stance(self, t: Any) -> dict[str, np.ndarray]:
        """Per foot, whether it is in stance (``[strike, off)``) at trial times ``t``."""
        return {s: self.phase(t, s) < self.stance_fraction for s in SIDES}

    def share(self, t: Any) -> dict[str, np.ndarray]:
        """Per foot, its share of the load in (0, 1]: 1 in single support; in double support the leading foot
        takes over with a quintic smoothstep (0 at its strike, 1 at the trailing foot's off); 0 in swing."""
        d = self.stance_fraction - 0.5
        out = {}
        for s in SIDES:
            p = self.phase(t, s)
            rise = _smoothstep(p / d)
            fall = 1.0 - _smoothstep((p - (self.stance_fraction - d)) / d)
            out[s] = np.where(p < d, rise, np.where(p < self.stance_fraction - d, 1.0,
                                                    np.where(p < self.stance_fraction, fall, 0.0)))
        return out

    def event_times(self, t_start: float, t_end: float) -> list[tuple[float, str, str]]:
        """(time, side, "strike" | "off") of every event in ``[t_start, t_end]``, trial time, sorted."""
        T = self.period_s
        out = []
        for s in SIDES:
            for kind, frac in (("strike", _PHASE0[s]), ("off", _PHASE0[s] + self.stance_fraction)):
                j0 = math.floor((t_start + self.t0_s) / T - frac) - 1
                j1 = math.ceil((t_end + self.t0_s) / T - frac) + 1
                for j in range(j0, j1 + 1):
                    te = (j + frac) * T - self.t0_s
                    if t_start <= te <= t_end:
                        out.append((te, s, kind))
        return sorted(out)

    def with_t0(self, t0_s: float) -> GaitDesign:
        """The same design with gait-time offset ``t0_s``, s."""
        return replace(self, t0_s=float(t0_s))


def _spec_key(full: RigidModel) -> tuple:
    spec = full.spec
    return (spec.joints, spec.frames, spec.gravity)


def design_gait(full: RigidModel, *, speed_m_s: float = 1.1, stance_fraction: float = 0.6,
                frame_rate_hz: float | None = None) -> GaitDesign:
    """The periodic walking motion of :func:`synthetic_trial` for a full-system model (cached per model and
    arguments; see the module docstring).

    The stride time follows from the speed: the joint templates move the stance foot backward relative to the
    hip by a fixed distance during stance, and the base covers it at ``speed_m_s`` (no slip on average). With
    ``frame_rate_hz`` the stride is rounded to an even number of frames (half a stride is then a whole number
    of frames, so all events sit at two fractional frame positions that can be kept away from the frames) and
    the speed adjusted to it (by < 1 % at 100 Hz): :attr:`GaitDesign.speed_m_s` is the speed used.

    Parameters
    ----------
    full : RigidModel
        Full-system model (``SystemModels.full``): human–prosthesis or able-bodied with a virtual socket.
    speed_m_s : float
        Mean walking speed, m/s, in (0.3, 2.5).
    stance_fraction : float
        In (0.52, 0.72).
    frame_rate_hz : float, optional
        Marker rate the stride is rounded to, Hz.

    Returns
    -------
    GaitDesign
        With ``t0_s = 0`` (use :meth:`GaitDesign.with_t0`).
    """
    if not (isinstance(speed_m_s, (int, float)) and 0.3 < speed_m_s < 2.5):
        raise ValidationError(f"synthetic gait: speed_m_s must be in (0.3, 2.5) m/s, got {speed_m_s!r}")
    if not (isinstance(stance_fraction, (int, float)) and 0.52 < stance_fraction < 0.72):
        raise ValidationError(f"synthetic gait: stance_fraction must be in (0.52, 0.72), got {stance_fraction!r}")
    names = full.names
    for n in ("base_x", "base_y", "base_rz", "hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r"):
        if n not in names:
            raise ValidationError(f"synthetic gait: model '{full.spec.name}' has no coordinate {n}; a full-system "
                                  "model (SystemModels.full) is needed")
    rate = None if frame_rate_hz is None else float(frame_rate_hz)
    key = (_spec_key(full), float(speed_m_s), float(stance_fraction), rate)
    if key not in _DESIGNS:
        if len(_DESIGNS) >= 16:
            _DESIGNS.pop(next(iter(_DESIGNS)))
        _DESIGNS[key] = _design(full, float(speed_m_s), float(stance_fraction), rate)
    return _DESIGNS[key]


_DESIGNS: dict[tuple, GaitDesign] = {}  # design_gait's cache: model geometry and inertia, speed, stance fraction


class _Fit:
    """The base / ankle fit of :func:`design_gait`: parameters → residuals, vectorized over parameter sets."""

    def __init__(self, full: RigidModel, speed: float, sf: float, rate: float | None):
        self.full, self.speed, self.sf = full, speed, sf
        self.names = full.names
        nq = len(self.names)
        K = _JOINT_HARMONICS
        self.offset, self.linear = np.zeros(nq), np.zeros(nq)
        self.cos, self.sin = np.zeros((nq, K)), np.zeros((nq, K))
        for s in SIDES:
            shift = 2.0 * math.pi * _PHASE0[s]  # foot s's template phase: ω τ − shift
            k = np.arange(1, K + 1)
            c, sn = np.cos(k * shift), np.sin(k * shift)
            for joint, keys in _TEMPLATES.items():
                a0, ak, bk = _template(keys, K)
                i = self.names.index(f"{joint}_{s}")
                # a cos(kωτ − kφ) + b sin(kωτ − kφ) in terms of cos(kωτ), sin(kωτ)
                self.offset[i] = a0
                self.cos[i] = ak * c - bk * sn
                self.sin[i] = ak * sn + bk * c
        travel = self._travel()
        self.period = travel / (speed * sf)
        if rate is not None:
            self.period = max(2.0, 2.0 * round(self.period * rate / 2.0)) / rate
            self.speed = speed = travel / (sf * self.period)
        self.tau = np.arange(_DESIGN_SAMPLES) * self.period / _DESIGN_SAMPLES
        self.linear[self.names.index("base_x")] = speed
        probe = self.design(self.initial())
        self.stance = probe.stance(self.tau)
        self.share = probe.share(self.tau)

    # parameters: x (cos K, sin K) | y (a0, cos K, sin K) | rz (a0, cos K, sin K) | ankle_l, ankle_r (cos, sin)
    def layout(self) -> list[tuple[str, bool, int]]:
        KB, KA = _BASE_HARMONICS, _ANKLE_HARMONICS
        return [("base_x", False, KB), ("base_y", True, KB), ("base_rz", True, KB), ("ankle_l", False, KA),
                ("ankle_r", False, KA)]

    def n_params(self) -> int:
        return sum(int(c) + 2 * k for _, c, k in self.layout())

    def initial(self) -> np.ndarray:
        p = np.zeros(self.n_params())
        p[2 * _BASE_HARMONICS] = self._leg_height()
        return p

    def design(self, p: np.ndarray) -> GaitDesign:
        off, cos, sin = self.offset.copy(), self.cos.copy(), self.sin.copy()
        i = 0
        for name, const, k in self.layout():
            j = self.names.index(name)
            if const:
                off[j] += p[i]
                i += 1
            cos[j, :k] += p[i:i + k]
            sin[j, :k] += p[i + k:i + 2 * k]
            i += 2 * k
        return GaitDesign(self.names, self.period, self.speed, self.sf, 0.0, off, self.linear.copy(), cos, sin)

    def _states(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, v, a of several parameter sets (m, n_par) at the fit samples, stacked (m · n, nq)."""
        qs, vs, as_ = [], [], []
        for p in P:
            q, v, a = self.design(p).evaluate(self.tau)
            qs.append(q)
            vs.append(v)
            as_.append(a)
        return np.vstack(qs), np.vstack(vs), np.vstack(as_)

    def _travel(self) -> float:
        """How far back (m) the templates move the stance foot relative to the hip from strike to off."""
        g = GaitDesign(self.names, 1.0, 0.0, self.sf, 0.0, self.offset, self.linear, self.cos, self.sin)
        travel = []
        for s in SIDES:
            tau = np.array([_PHASE0[s], _PHASE0[s] + self.sf])
            q, v, a = g.evaluate(tau)
            kin = forward_kinematics(self.full.tree, q, v * 0, a * 0)
            sole = kin.point(*self.full.tree.frames[f"foot_{s}_sole"])
            travel.append(sole[0, 0] - sole[1, 0])
        return float(np.mean(travel))

    def _leg_height(self) -> float:
        g = self.design(np.zeros(self.n_params()))
        q, v, a = g.evaluate(self.tau)
        q[:, self.names.index("base_y")] = 0.0
        kin = forward_kinematics(self.full.tree, q, v * 0, a * 0)
        st = g.stance(self.tau)
        ys = [kin.point(*self.full.tree.frames[f"foot_{s}_sole"])[st[s], 1] for s in SIDES]
        return float(-np.mean(np.concatenate(ys)))

    def evaluate(self, P: np.ndarray) -> dict[str, Any]:
        """Contact solution and foot geometry of parameter sets P (m, n_par), frames stacked."""
        m = P.shape[0]
        q, v, a = self._states(P)
        stance = {s: np.tile(self.stance[s], m) for s in SIDES}
        share = {s: np.tile(np.clip(self.share[s], 1e-9, 1.0), m) for s in SIDES}
        fid = full_system_id(self.full, q, v, a, contact=stance, share=share)
        kin = forward_kinematics(self.full.tree, q, v, a)
        feet = {}
        for s in SIDES:
            fr = self.full.tree.frames
            heel, toe = kin.point(*fr[f"foot_{s}_heel"]), kin.point(*fr[f"foot_{s}_toe"])
            pose, vel, _ = kin.frame_state(*fr[f"foot_{s}_sole"])
            feet[s] = {"heel": heel, "toe": toe, "sole": pose[:, :2], "sole_v": vel[:, :2],
                       "w": fid.contact[s], "stance": stance[s], "share": np.tile(self.share[s], m)}
        return {"m": m, "feet": feet, "fid": fid}

    def residuals(self, P: np.ndarray) -> np.ndarray:
        P = np.atleast_2d(P)
        ev = self.evaluate(P)
        m, n = ev["m"], self.tau.size
        W = self.full.spec.total_mass * self.full.spec.gravity
        rows = []
        for s in SIDES:
            f = ev["feet"][s]
            st, share = f["stance"], f["share"]
            Fy = np.nan_to_num(f["w"].force[:, 1])
            cop = np.nan_to_num(f["w"].point[:, 0])
            lo = np.minimum(f["heel"][:, 0], f["toe"][:, 0]) - 0.03
            hi = np.maximum(f["heel"][:, 0], f["toe"][:, 0]) + 0.03
            beyond = np.maximum(lo - cop, 0.0) + np.maximum(cop - hi, 0.0)
            rows.append(3.0 * beyond * np.where(st, np.clip(Fy / W, 0.0, 1.0), 0.0))
            rows.append(5.0 * np.where(st, np.minimum(Fy, 0.0) / W, 0.0))
            rows.append(0.05 * np.where(st, share, 0.0)[:, None] * f["sole_v"])
            rows.append(0.5 * np.where(st, share, 0.0) * f["sole"][:, 1])
        R = np.column_stack([r.reshape(m * n, -1) for r in rows]).reshape(m, -1)
        reg = []
        i = 0
        for name, const, k in self.layout():
            wgt = 1.0 if name == "base_rz" else 0.3
            if const:
                reg.append(np.zeros((m, 1)) if name == "base_y" else wgt * P[:, i:i + 1])
                i += 1
            reg.append(wgt * P[:, i:i + 2 * k])
            i += 2 * k
        return np.hstack([R] + reg)

    def jacobian(self, p: np.ndarray) -> np.ndarray:
        h = 1e-6
        P = np.vstack([p, p + h * np.eye(p.size)])
        R = self.residuals(P)
        return ((R[1:] - R[0]) / h).T

    def quality(self, p: np.ndarray) -> dict[str, float]:
        ev = self.evaluate(p[None, :])
        W = self.full.spec.total_mass * self.full.spec.gravity
        beyond, slip, height, fmin = 0.0, 0.0, 0.0, math.inf
        for s in SIDES:
            f = ev["feet"][s]
            st = f["stance"]
            Fy = np.nan_to_num(f["w"].force[:, 1])
            cop = np.nan_to_num(f["w"].point[:, 0])
            loaded = st & (Fy > 0.1 * W)
            lo = np.minimum(f["heel"][:, 0], f["toe"][:, 0])
            hi = np.maximum(f["heel"][:, 0], f["toe"][:, 0])
            if loaded.any():
                beyond = max(beyond, float(np.max((np.maximum(lo - cop, 0) + np.maximum(cop - hi, 0))[loaded])))
            # travel of the sole over one whole stance (evaluated on its own, unwrapped time grid)
            g = self.design(p)
            tau = (_PHASE0[s] + np.linspace(0.0, self.sf, 61)) * self.period
            q, v, a = g.evaluate(tau)
            kin = forward_kinematics(self.full.tree, q, v, a)
            slip = max(slip, float(np.ptp(kin.point(*self.full.tree.frames[f"foot_{s}_sole"])[:, 0])))
            heavy = st & (f["share"] >= 0.5)
            height = max(height, float(np.max(np.abs(f["sole"][heavy, 1]))))
            fmin = min(fmin, float(np.min(Fy[heavy])))
        return {"cop_beyond_sole_m": beyond, "slip_m": slip, "sole_height_m": height, "min_vertical_force_N": fmin}


def _design(full: RigidModel, speed: float, sf: float, rate: float | None) -> GaitDesign:
    from scipy.optimize import least_squares

    fit = _Fit(full, speed, sf, rate)
    sol = least_squares(lambda p: fit.residuals(p)[0], fit.initial(), jac=fit.jacobian, x_scale=0.02,
                        max_nfev=200, xtol=1e-10, ftol=1e-10)
    return replace(fit.design(sol.x), quality=fit.quality(sol.x))


# ------------------------------------------------------------------------------------------------------------
# the trial


@dataclass(frozen=True)
class Footfall:
    """One stance of one foot.

    Attributes
    ----------
    side : {"l", "r"}
    strike_s, off_s : float
        Trial time of the foot strike and foot off, s (either may lie outside the trial).
    complete : bool
        Both events inside the trial.
    plate : str or None
        Name of the force plate under this footfall, None if off-plate.
    """

    side: str
    strike_s: float
    off_s: float
    complete: bool
    plate: str | None = None


@dataclass(frozen=True)
class SyntheticTrial:
    """A synthetic trial and its ground truth (SI units; docs/NOTATION.md names and signs; marker-rate arrays
    are time-first over ``time``).

    Attributes
    ----------
    trial : Trial
        What a reader would return: markers (lab frame, m), plates, load-cell analogs, events.
    models : SystemModels
        The models the motion and the loads were computed with.
    design : GaitDesign
        The motion (analytic q, v, a at any time).
    time : ndarray, shape (n,)
        s.
    names : tuple of str
        Full-system coordinate names.
    q, v, a : ndarray, shape (n, nq)
        Exact coordinates and derivatives.
    tau : ndarray, shape (n, nq)
        Generalized forces of the full system with the solved contacts: joint rows = net joint moments (N·m),
        socket rows = F_f in socket axes, base rows = residual (zero to rounding).
    actuated : tuple of str
    u : ndarray, shape (n, m)
        Joint torques (N·m), columns ``actuated``.
    F_f_socket, F_f_world : ndarray, shape (n, 3)
        Socket wrench by the residual limb (or the proximal part) on the prosthesis (the distal part): N, N·m.
    contact : Mapping[str, PlanarWrench]
        Per foot, the ground reaction on it (world axes, COP on the sole line, zero free moment; NaN point
        outside stance).
    stance, share : Mapping[str, ndarray of shape (n,)]
        Per foot: in stance; its load share (1 single support, smooth in double support, 0 swing).
    landmarks : Mapping[str, ndarray of shape (n, 3)]
        Model landmarks, world axes, m.
    footfalls : tuple of Footfall
    marker_map : str
        Shipped marker map the markers were placed for (pass it as ``AnalysisSettings(marker_map=...)``).
    lab_rotation : ndarray, shape (3, 3)
        Lab = ``lab_rotation @ world`` (a signed permutation): columns are the lab directions of world x
        (forward), y (up) and z (right).
    analog_time : ndarray, shape (m,)
        s.
    analog_contact : Mapping[str, PlanarWrench]
        ``contact`` at the analog rate (what the plates saw where a plate was under the foot).
    analog_F_f_socket : ndarray, shape (m, 3)
        The load cell's true signal.
    """

    trial: Trial
    models: SystemModels
    design: GaitDesign
    time: np.ndarray
    names: tuple[str, ...]
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    actuated: tuple[str, ...]
    u: np.ndarray
    F_f_socket: np.ndarray
    F_f_world: np.ndarray
    contact: Mapping[str, PlanarWrench]
    stance: Mapping[str, np.ndarray]
    share: Mapping[str, np.ndarray]
    landmarks: Mapping[str, np.ndarray]
    footfalls: tuple[Footfall, ...]
    marker_map: str
    lab_rotation: np.ndarray
    analog_time: np.ndarray
    analog_contact: Mapping[str, PlanarWrench]
    analog_F_f_socket: np.ndarray

    def torque(self, name: str) -> np.ndarray:
        """True generalized force of a coordinate, (n,): N·m for joints."""
        return self.tau[:, self.names.index(name)]

    @property
    def subsystem_joints(self) -> tuple[str, ...]:
        """Prosthesis (subsystem) joint names."""
        return tuple(self.models.sub.names[3:])


def _axis(text: str, what: str) -> np.ndarray:
    t = str(text).strip().lower()
    sign = -1.0 if t.startswith("-") else 1.0
    t = t.lstrip("+-")
    if t not in ("x", "y", "z"):
        raise ValidationError(f"synthetic_trial: {what} must be one of +x -x +y -y +z -z, got {text!r}")
    e = np.zeros(3)
    e["xyz".index(t)] = sign
    return e


def lab_rotation(forward: str = "+x", vertical: str = "+z") -> np.ndarray:
    """Lab ← world rotation (3, 3) for a lab whose walkway runs along ``forward`` with ``vertical`` up: columns
    are the lab directions of world x (forward), y (up) and z = x × y (right)."""
    f, u = _axis(forward, "lab_forward"), _axis(vertical, "lab_vertical")
    if abs(f @ u) > 0.5:
        raise ValidationError(f"synthetic_trial: lab_forward {forward!r} and lab_vertical {vertical!r} must be "
                              "different axes")
    return np.column_stack([f, u, np.cross(f, u)])


def _solve(full: RigidModel, design: GaitDesign, t: np.ndarray) -> tuple[tuple[np.ndarray, ...], FullSystemID,
                                                                         dict, dict]:
    q, v, a = design.evaluate(t)
    stance = design.stance(t)
    share = design.share(t)
    fid = full_system_id(full, q, v, a, contact=stance,
                         share={s: np.clip(share[s], 1e-12, 1.0) for s in SIDES})
    return (q, v, a), fid, stance, share


def _event_offset(design: GaitDesign, duration: float, rate: float, start_phase: float) -> float:
    """Gait time at trial time 0: ``start_phase`` of a stride, nudged by less than a frame so that every event
    lies at least a tenth of a frame from every frame (storage rounding of event and frame times cannot then
    move a frame into the other phase)."""
    best, best_d = 0.0, -1.0
    for k in range(40):
        t0 = start_phase * design.period_s + k / (40.0 * rate)
        ev = design.with_t0(t0).event_times(0.0, duration)
        d = min((abs(te * rate - round(te * rate)) for te, _, _ in ev), default=0.5)
        if d > best_d + 1e-9:
            best, best_d = t0, d
        if d >= 0.45:
            break
    if best_d < 0.1:
        raise ValidationError("synthetic_trial: could not place the gait events away from the frames")  # a bug
    return best


def _pelvis_offsets(mmap: Any) -> dict[str, np.ndarray]:
    """Pelvis markers relative to the hip joint centre, in pelvis axes (x along PSIS → ASIS, y up, z right),
    such that the map's hip_l and hip_r definitions give that centre (their sagittal parts must agree)."""
    from mocap_id.kinematics.frame import SagittalFrame
    from mocap_id.kinematics.markers import landmarks as eval_landmarks

    used = [lab for k in ("hip_l", "hip_r") if k in mmap.landmarks for lab in _first_labels(mmap, k)]
    unknown = sorted(set(used) - set(_PELVIS_LOCAL))
    if unknown:
        raise ValidationError(f"synthetic_trial: marker map '{mmap.name}' defines the hip joint centres from "
                              f"{', '.join(unknown)}; only Plug-in-Gait-style pelvis markers "
                              f"({', '.join(_PELVIS_LOCAL)}) can be placed")
    local = {lab: np.array([_PELVIS_LOCAL[lab]]) for lab in dict.fromkeys(used)}
    L = eval_landmarks(local, mmap, names=[k for k in ("hip_l", "hip_r") if k in mmap.landmarks],
                       frame=SagittalFrame.world())
    hips = np.array([L[k][0, :2] for k in L])
    if np.ptp(hips, axis=0).max() > 1e-12:
        raise ValidationError(f"synthetic_trial: marker map '{mmap.name}' puts hip_l and hip_r at different "
                              "sagittal positions; the model has one hip point")
    h = np.array([hips[0, 0], hips[0, 1], 0.0])
    return {lab: x[0] - h for lab, x in local.items()}


def _first_labels(mmap: Any, landmark: str) -> list[str]:
    """Marker labels of the first alternative of every point of a landmark definition."""
    return [m for p in mmap.landmarks[landmark].points() for m in p.alternatives[0]]


def _markers(mmap: Any, L: Mapping[str, np.ndarray], pelvis_angle: np.ndarray,
             landmark_names: Sequence[str]) -> dict[str, np.ndarray]:
    """World marker trajectories (n, 3) that make the map reproduce the landmarks ``landmark_names``."""
    out: dict[str, np.ndarray] = {}
    pelvis = _pelvis_offsets(mmap)
    hip = L["hip_r"] if "hip_r" in L else L["hip_l"]
    c, s = np.cos(pelvis_angle), np.sin(pelvis_angle)
    for lab, r in pelvis.items():
        out[lab] = np.column_stack([hip[:, 0] + c * r[0] - s * r[1], hip[:, 1] + s * r[0] + c * r[1],
                                    np.full(hip.shape[0], r[2])])
    for name in landmark_names:
        if name in ("hip_l", "hip_r"):
            continue
        if name not in mmap.landmarks:
            raise ValidationError(f"synthetic_trial: marker map '{mmap.name}' does not define landmark {name}")
        d = mmap.landmarks[name]
        if d.has_offset:
            raise ValidationError(f"synthetic_trial: landmark {name} of marker map '{mmap.name}' has an offset; "
                                  "only the hip joint centres may be regressions")
        labels = d.origin.alternatives[0]
        side = name[-1] if name[-2:] in ("_l", "_r") else None
        if len(labels) > 2 and side is None:
            raise ValidationError(f"synthetic_trial: landmark {name} is the mean of {len(labels)} markers; "
                                  "at most 2 can be placed")
        for j, lab in enumerate(labels):
            if side is not None:
                z = _LATERAL_M if side == "r" else -_LATERAL_M
            elif len(labels) == 1:
                z = 0.0
            else:  # a mean of several markers: spread symmetrically across the body
                z = _SHOULDER_HALF_WIDTH_M * (1.0 - 2.0 * j / (len(labels) - 1))
            p = L[name].copy()
            p[:, 2] = z
            out[lab] = p
    return out


def synthetic_trial(models: SystemModels | None = None, *, duration_s: float = 4.0, rate_hz: float = 100.0,
                    analog_rate_hz: float = 1000.0, speed_m_s: float = 1.1, plates: int = 2,
                    plate_footfalls: Sequence[int] | None = None, load_cell: bool = True,
                    lab_forward: str = "+x", lab_vertical: str = "+z", marker_map: str | None = None,
                    stance_fraction: float = 0.6, seed: int | None = None,
                    motion: Any = None) -> SyntheticTrial:
    """A kinematically prescribed walking trial, exactly consistent with ``models`` (module docstring).

    Parameters
    ----------
    models : SystemModels, optional
        Default: the paper's subject with the AMPRO3-informed prosthesis (right transfemoral). An able-bodied
        model with a virtual socket works alike.
    duration_s : float
        s (at least two strides: ~2.4 s at 1.1 m/s).
    rate_hz, analog_rate_hz : float
        Marker and analog rates, Hz; the analog rate must be a whole multiple of the marker rate (C3D stores a
        whole number of analog samples per frame).
    speed_m_s : float
        Mean walking speed, m/s; the stride time follows from it (:func:`design_gait`).
    plates : int
        Number of force plates, each under one complete footfall, 0 for none.
    plate_footfalls : sequence of int, optional
        Indices into the trial's complete footfalls (both feet, by strike time) that get a plate. Default: the
        prosthesis-side (socket-side) footfall nearest the middle of the trial and the ``plates − 1`` footfalls
        after it.
    load_cell : bool
        Add the docs/FORMATS.md §Sensor channels SOCKET_FX, SOCKET_FY, SOCKET_MZ.
    lab_forward, lab_vertical : str
        Lab axes of the walking direction and of up, e.g. "+x" and "+z" (default: Z-up lab, walking along +X),
        "-y" and "+y" ...: to exercise the sagittal-frame detection.
    marker_map : str, optional
        Shipped map to place markers for. Default: "plugin_gait_prosthesis" for a human–prosthesis model,
        "plugin_gait" otherwise.
    stance_fraction : float
        Stance share of the stride.
    motion : callable, optional
        ``motion(design) -> GaitDesign``: changes the designed gait before anything is measured from it (e.g.
        :func:`mocap_id.synthetic.running.with_impacts`); the result stays exactly model-consistent.
    seed : int, optional
        None: the trial starts at 30 % of the right stride. An integer: at a random point of the stride and
        with the walkway shifted by a random amount along the lab's forward axis (±0.5 m); the motion itself
        is the same.

    Returns
    -------
    SyntheticTrial

    Raises
    ------
    ValidationError
        Bad arguments (rates, durations, axes, plate counts), a marker map whose landmarks cannot be placed,
        plates that would overlap another footfall.
    """
    from mocap_id.io.maps import load_marker_map
    from mocap_id.kinematics.coordinates import landmarks_from_coordinates

    if models is None:
        from mocap_id.io.definitions import load_models

        models = load_models()
    if not isinstance(models, SystemModels):
        raise ValidationError(f"synthetic_trial: models must be SystemModels, got {type(models).__name__}")
    for name, v in (("duration_s", duration_s), ("rate_hz", rate_hz), ("analog_rate_hz", analog_rate_hz)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValidationError(f"synthetic_trial: {name} must be a positive number, got {v!r}")
    k_an = round(analog_rate_hz / rate_hz)
    if k_an < 1 or abs(k_an * rate_hz - analog_rate_hz) > 1e-9 * analog_rate_hz:
        raise ValidationError(f"synthetic_trial: analog_rate_hz {analog_rate_hz:g} must be a whole multiple of "
                              f"rate_hz {rate_hz:g} (C3D stores a whole number of analog samples per frame)")
    if not (isinstance(plates, int) and plates >= 0):
        raise ValidationError(f"synthetic_trial: plates must be a whole number >= 0, got {plates!r}")
    full = models.full
    R = lab_rotation(lab_forward, lab_vertical)
    amputee = "prosthesis" in full.spec.metadata
    map_name = marker_map or ("plugin_gait_prosthesis" if amputee else "plugin_gait")
    mmap = load_marker_map(map_name)
    rng = np.random.default_rng(seed) if seed is not None else None
    start_phase = float(rng.uniform(0.0, 1.0)) if rng is not None else 0.3
    shift = float(rng.uniform(-0.5, 0.5)) if rng is not None else 0.0

    base = design_gait(full, speed_m_s=speed_m_s, stance_fraction=stance_fraction, frame_rate_hz=rate_hz)
    base = base if motion is None else motion(base)
    if duration_s < 2.0 * base.period_s:
        raise ValidationError(f"synthetic_trial: duration_s {duration_s:g} s is shorter than two strides "
                              f"({2 * base.period_s:.3g} s at {speed_m_s:g} m/s)")
    n = round(duration_s * rate_hz)
    time = np.arange(n) / rate_hz
    design = base.with_t0(_event_offset(base, time[-1], rate_hz, start_phase))
    # walk centred on the lab origin (plus the random shift): base_x = 0 at mid-trial
    off = design.offset.copy()
    ix = design.names.index("base_x")
    q_mid = design.evaluate(np.array([0.5 * time[-1]]))[0][0, ix]
    off[ix] += shift - q_mid
    design = replace(design, offset=off)
    analog_time = np.arange(n * k_an) / analog_rate_hz

    (q, v, a), fid, stance, share = _solve(full, design, time)
    _, fid_an, _, _ = _solve(full, design, analog_time)

    # landmarks and markers
    legs = ("l", "r")
    L = landmarks_from_coordinates(full, q, legs=legs)
    names_needed = ["shoulder", "hip_l", "hip_r"] + [k for k in L if k not in ("shoulder", "hip_l", "hip_r")]
    pelvis_angle = q[:, design.names.index("base_rz")] - _PELVIS_TILT_RAD
    world_markers = _markers(mmap, L, pelvis_angle, names_needed)
    markers = {lab: x @ R.T for lab, x in world_markers.items()}

    # footfalls and plates
    ev = design.event_times(-design.period_s, time[-1] + design.period_s)
    strikes = [(te, s) for te, s, kind in ev if kind == "strike"]
    feet: list[Footfall] = []
    for te, s in strikes:
        to = te + stance_fraction * design.period_s
        feet.append(Footfall(s, te, to, bool(te >= time[0] + 0.5 / rate_hz and to <= time[-1] - 0.5 / rate_hz)))
    complete = [i for i, f in enumerate(feet) if f.complete]
    if plate_footfalls is None:
        socket_side = full.spec.side
        mid = 0.5 * time[-1]
        cand = [i for i in complete if feet[i].side == socket_side]
        first = min(cand, key=lambda i: abs(0.5 * (feet[i].strike_s + feet[i].off_s) - mid)) if cand else None
        chosen = [] if plates == 0 or first is None else complete[complete.index(first):][:plates]
        if len(chosen) < plates:  # not enough footfalls after the middle one: take the last `plates` ones
            chosen = complete[-plates:] if plates else []
    else:
        chosen = [complete[i] for i in plate_footfalls]
    if len(chosen) != plates:
        raise ValidationError(f"synthetic_trial: {plates} plate(s) asked for but the trial has "
                              f"{len(complete)} complete footfall(s) ({duration_s:g} s)")
    force_plates = []
    kin_an = forward_kinematics(full.tree, *design.evaluate(analog_time))
    for k, i in enumerate(sorted(chosen)):
        name = f"FP{k + 1}"
        feet[i] = replace(feet[i], plate=name)
        force_plates.append(_plate(name, feet[i], analog_time, fid_an.contact[feet[i].side], R))
    _check_plates(force_plates, feet, kin_an, full, analog_time, R)

    # load cell, events
    analogs: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    if load_cell:
        for j, ch in enumerate(("SOCKET_FX", "SOCKET_FY", "SOCKET_MZ")):
            analogs[ch] = fid_an.F_f_socket[:, j].copy()
            units[ch] = "N.m" if ch.endswith("MZ") else "N"
    events = tuple(Event("Foot Strike" if kind == "strike" else "Foot Off", _SIDE_WORD[s], float(te), "file")
                   for te, s, kind in design.event_times(time[0], time[-1]))
    trial = Trial(
        source=f"synthetic: {full.spec.name}", time=time, markers=markers,
        analog_time=analog_time if (analogs or force_plates) else np.zeros(0), analogs=analogs,
        analog_units=units, force_plates=tuple(force_plates), events=events,
        metadata={"point_rate_Hz": float(rate_hz), "analog_rate_Hz": float(analog_rate_hz),
                  "synthetic": {"generator": "mocap_id.synthetic.trials.synthetic_trial", "model": full.spec.name,
                                "speed_m_s": design.speed_m_s, "speed_requested_m_s": float(speed_m_s),
                                "stride_s": design.period_s,
                                "stance_fraction": float(stance_fraction), "marker_map": map_name,
                                "lab_forward": lab_forward, "lab_vertical": lab_vertical, "seed": seed,
                                "design_quality": dict(design.quality)}})
    return SyntheticTrial(
        trial=trial, models=models, design=design, time=time, names=full.names, q=q, v=v, a=a, tau=fid.tau,
        actuated=fid.actuated, u=fid.u, F_f_socket=fid.F_f_socket, F_f_world=fid.F_f_world,
        contact=dict(fid.contact), stance=stance, share=share, landmarks=L, footfalls=tuple(feet),
        marker_map=map_name, lab_rotation=R, analog_time=analog_time, analog_contact=dict(fid_an.contact),
        analog_F_f_socket=fid_an.F_f_socket)


def _plate(name: str, foot: Footfall, t: np.ndarray, w: PlanarWrench, R: np.ndarray) -> ForcePlate:
    """A level plate at floor height (world y = 0) under one footfall: force on the body, COP on the surface,
    zero free moment, lab axes; zero force and NaN COP outside the footfall."""
    on = (t >= foot.strike_s) & (t < foot.off_s)
    F = np.where(on[:, None], np.nan_to_num(w.force), 0.0)
    P = np.nan_to_num(w.point)
    Mo = np.where(on, np.nan_to_num(w.moment) + P[:, 0] * F[:, 1] - P[:, 1] * F[:, 0], 0.0)
    loaded = on & (F[:, 1] > _UNLOADED_N)
    F[~loaded] = 0.0
    z = _LATERAL_M if foot.side == "r" else -_LATERAL_M
    cop = np.full((t.size, 3), np.nan)
    cop[loaded, 0] = Mo[loaded] / F[loaded, 1]  # moment about the origin of a force on y = 0: x Fy
    cop[loaded, 1] = 0.0
    cop[loaded, 2] = z
    xs = cop[loaded & (F[:, 1] > 20.0), 0]
    xc = 0.5 * (xs.min() + xs.max()) if xs.size else float(np.nanmean(cop[:, 0]))
    lx, lz = _PLATE_SIZE_M
    corners_w = np.array([[xc + lx / 2, 0.0, lz / 2], [xc - lx / 2, 0.0, lz / 2], [xc - lx / 2, 0.0, -lz / 2],
                          [xc + lx / 2, 0.0, -lz / 2]])
    F3 = np.column_stack([F, np.zeros(t.size)])
    return ForcePlate(name=name, time=t.copy(), force=F3 @ R.T, cop=cop @ R.T, free_moment=np.zeros((t.size, 3)),
                      plate_type=2, corners=corners_w @ R.T, threshold_N=_UNLOADED_N)


def _check_plates(force_plates: Sequence[ForcePlate], feet: Sequence[Footfall], kin: Any, full: RigidModel,
                  t: np.ndarray, R: np.ndarray) -> None:
    """Every loaded COP lies on its plate; no other stance foot stands on a plate; plates do not overlap."""
    spans = []
    for p in force_plates:
        cw = p.corners @ R  # back to world
        x0, x1 = cw[:, 0].min(), cw[:, 0].max()
        cop = p.cop @ R
        ok = np.isfinite(cop[:, 0])
        if ok.any() and (cop[ok, 0].min() < x0 or cop[ok, 0].max() > x1):
            raise ValidationError(f"synthetic_trial: the COP leaves plate {p.name} "
                                  f"({cop[ok, 0].min():.3f}..{cop[ok, 0].max():.3f} m outside {x0:.3f}..{x1:.3f})")
        spans.append((x0, x1, p.name))
    spans.sort()
    for (_, a1, na), (b0, _, nb) in pairwise(spans):
        if b0 < a1:
            raise ValidationError(f"synthetic_trial: plates {na} and {nb} overlap")
    fr = full.tree.frames
    for f in feet:
        on = (t >= f.strike_s) & (t < f.off_s)
        if not on.any():
            continue
        xs = np.concatenate([kin.point(*fr[f"foot_{f.side}_{k}"])[on, 0] for k in ("heel", "toe")])
        for x0, x1, name in spans:
            if name != f.plate and xs.max() > x0 and xs.min() < x1:
                raise ValidationError(f"synthetic_trial: the {_SIDE_WORD[f.side].lower()} footfall at "
                                      f"{f.strike_s:.3f} s would stand on plate {name}, which is not under it")
