"""A running-like synthetic trial with impacts, exactly consistent with the model, at marker rates of 1–10 kHz
(docs/VALIDATION.md §"Fitted defaults on impacts").

:func:`with_impacts` adds to a :class:`~mocap_id.synthetic.trials.GaitDesign` a short vertical dip of the body
(and a knee flexion) just after each foot becomes the only one on the ground: a Gaussian in position,

    Δq(τ) = −A exp(−s² / (2σ²)),  s = τ − τ_impact,

whose acceleration A/σ² · (1 − s²/σ²) · exp(−s²/(2σ²)) is a sharp upward spike at the impact (σ = 4 ms: the
vertical ground reaction rises by ~1 body weight in ~5 ms, as in heel-strike running) flanked by two shallow
dips. It is written as harmonics of the stride (its Fourier series, truncated where the Gaussian's coefficients
have fallen below 1e-12 of the first), so the motion keeps analytic derivatives and the trial built from it by
:func:`~mocap_id.synthetic.trials.synthetic_trial` is model-consistent: the ground reactions are solved from the
motion through the model's own inverse dynamics, the joint moments are the truth. :func:`running_like_trial`
builds such a trial with a short double support (stance 55 % of the stride), at the rates asked for.

Why: the paper's fixed 0.05 s window (or a fixed 6 Hz Butterworth) averages such an impact away and so do the
kinetics computed from it, while a window or cut-off fitted to the data keeps it; this is the known answer the
fitted defaults are tested against (tests/test_fitted_defaults_impacts.py).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from mocap_id.errors import ValidationError
from mocap_id.synthetic.trials import _PHASE0, SIDES, GaitDesign, SyntheticTrial, synthetic_trial

__all__ = ["IMPACT_DEFAULTS", "with_impacts", "running_like_trial"]

#: Impact shape: ``sigma_s`` the Gaussian's width, s; ``dip_m`` the vertical dip of the body (base_y), m (A / σ² =
#: 12.5 m/s² of upward acceleration at the impact, ~1.3 g: about 1.3 body weights more vertical force for ~5 ms);
#: ``knee_rad`` the stance knee's extra flexion, rad, same shape; ``delay`` the impact's time after the strike as a
#: fraction of the double support (1: when the other foot leaves), plus 3 σ.
IMPACT_DEFAULTS: Mapping[str, float] = {"sigma_s": 0.004, "dip_m": 2.0e-4, "knee_rad": 0.0, "delay": 1.0}


def _gaussian_series(T: float, tau0: float, amp: float, sigma: float, K: int) -> tuple[float, np.ndarray,
                                                                                   np.ndarray]:
    """(mean, cos (K,), sin (K,)) of the T-periodic train of ``amp · exp(−(τ − τ0)² / (2σ²))``.

    The pulse is narrow (σ ≪ T), so its Fourier integral over one period equals the one over the real line:
    P_k = amp σ √(2π) exp(−(kωσ)² / 2) e^{−ikωτ0}; q = P_0/T + (2/T) Σ Re(P_k e^{ikωτ}).
    """
    w = 2.0 * math.pi / T * np.arange(1, K + 1)
    mag = amp * sigma * math.sqrt(2.0 * math.pi) * np.exp(-0.5 * (w * sigma) ** 2)
    return (amp * sigma * math.sqrt(2.0 * math.pi) / T, 2.0 / T * mag * np.cos(w * tau0),
            2.0 / T * mag * np.sin(w * tau0))


def _pitch_per_dip(full: Any, design: GaitDesign, tau0: float, side: str) -> float:
    """rad of HAT pitch (base_rz) per m of vertical dip (base_y), same pulse shape, that keeps the impact's extra
    ground reaction at the stance foot's centre of pressure: a pure vertical acceleration of the body acts at
    its centre of mass, up to ~0.3 m behind the foot just after double support, which would carry the centre of
    pressure off the foot; the body's pitch acceleration supplies the moment about the foot instead. The
    wrench is linear in the accelerations, so two unit accelerations at the impact time give the ratio."""
    from mocap_id.dynamics.inverse import full_system_id

    t = np.array([tau0 - design.t0_s])
    q, v, a = design.evaluate(t)
    iy, ir = design.names.index("base_y"), design.names.index("base_rz")
    contact = {s: np.array([s == side]) for s in SIDES}

    def wrench(acc: np.ndarray) -> tuple[float, float]:
        w = full_system_id(full, q, v, acc, contact=contact).contact[side]
        Mo = float(w.moment[0] + w.point[0, 0] * w.force[0, 1] - w.point[0, 1] * w.force[0, 0])
        return float(w.force[0, 1]), Mo

    fy0, mo0 = wrench(a)
    ey, er = a.copy(), a.copy()
    ey[0, iy] += 1.0
    er[0, ir] += 1.0
    (fy_y, mo_y), (fy_r, mo_r) = wrench(ey), wrench(er)
    fy_y, mo_y, fy_r, mo_r = fy_y - fy0, mo_y - mo0, fy_r - fy0, mo_r - mo0
    cop0 = mo0 / fy0
    # (mo_y A + mo_r B) = cop0 (fy_y A + fy_r B): the extra wrench acts at the current centre of pressure
    return (cop0 * fy_y - mo_y) / (mo_r - cop0 * fy_r)


def with_impacts(design: GaitDesign, *, sigma_s: float = IMPACT_DEFAULTS["sigma_s"],
                 dip_m: float = IMPACT_DEFAULTS["dip_m"], knee_rad: float = IMPACT_DEFAULTS["knee_rad"],
                 delay: float = IMPACT_DEFAULTS["delay"], full: Any = None) -> GaitDesign:
    """``design`` with an impact after each strike (module docstring): a vertical dip of the base of ``dip_m``
    (m) and a stance-knee flexion of ``knee_rad`` (rad), Gaussian of width ``sigma_s`` (s), centred ``delay`` ×
    the double support + 3 σ after the foot's strike (in single support by default). With the model ``full``
    the body also pitches with the same shape so that the extra load stays at the foot's centre of pressure
    (:func:`_pitch_per_dip`); without it the extra load acts at the centre of mass.

    Returns
    -------
    GaitDesign
        More harmonics (the Gaussian's); the stride, speed, stance and events unchanged.
    """
    for name, v in (("sigma_s", sigma_s), ("dip_m", dip_m), ("knee_rad", knee_rad), ("delay", delay)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValidationError(f"with_impacts: {name} must be a finite number >= 0, got {v!r}")
    if not 0 < sigma_s < 0.05 * design.period_s:
        raise ValidationError(f"with_impacts: sigma_s must be > 0 and under 5 % of the stride "
                              f"({0.05 * design.period_s:.3g} s), got {sigma_s!r}")
    T = design.period_s
    # harmonics until the Gaussian's coefficient is 1e-12 of the first: exp(-(kωσ)²/2) = 1e-12
    K = max(design.harmonics, int(math.ceil(math.sqrt(2 * math.log(1e12)) / (2 * math.pi / T * sigma_s))))
    pad = K - design.harmonics
    cos = np.pad(design.cos, ((0, 0), (0, pad)))
    sin = np.pad(design.sin, ((0, 0), (0, pad)))
    offset = design.offset.copy()
    names = design.names
    d = (design.stance_fraction - 0.5) * T
    for s in SIDES:
        tau0 = _PHASE0[s] * T + delay * d + 3 * sigma_s  # gait time of this foot's impact
        parts = [("base_y", -dip_m)]
        if full is not None and dip_m:
            parts.append(("base_rz", -dip_m * _pitch_per_dip(full, design, tau0, s)))
        knee = next((n for n in names if n in (f"knee_{s}", f"p_knee_{s}") or n.endswith(f"knee_{s}")), None)
        if knee is not None and knee_rad:
            parts.append((knee, knee_rad))  # docs/NOTATION.md: knee flexion +
        for name, amp in parts:
            if name not in names or amp == 0:
                continue
            i = names.index(name)
            c0, c, sn = _gaussian_series(T, tau0, amp, sigma_s, K)
            offset[i] += c0
            cos[i] += c
            sin[i] += sn
    quality = {**dict(design.quality), "impacts": {"sigma_s": sigma_s, "dip_m": dip_m, "knee_rad": knee_rad,
                                                   "delay": delay, "harmonics": K}}
    return replace(design, offset=offset, cos=cos, sin=sin, quality=quality)


def running_like_trial(models: Any = None, *, rate_hz: float = 1000.0, analog_rate_hz: float | None = None,
                       duration_s: float = 2.6, stance_fraction: float = 0.55,
                       **impact: float) -> SyntheticTrial:
    """A model-consistent trial with impacts at ``rate_hz`` (markers) and ``analog_rate_hz`` (plates; default
    the marker rate), stance ``stance_fraction`` of the stride (a short double support), two plates under
    consecutive footfalls, no load cell; ``impact`` overrides :data:`IMPACT_DEFAULTS`.

    Returns
    -------
    SyntheticTrial
        As :func:`~mocap_id.synthetic.trials.synthetic_trial`; its ``u`` are the true joint moments at the marker
        frames, N·m.
    """
    if models is None:
        from mocap_id.io.definitions import load_models

        models = load_models()
    opts = {**IMPACT_DEFAULTS, **impact}
    return synthetic_trial(models, duration_s=duration_s, rate_hz=rate_hz,
                           analog_rate_hz=analog_rate_hz or rate_hz, stance_fraction=stance_fraction,
                           load_cell=False, motion=lambda d: with_impacts(d, full=models.full, **opts))
