"""Time derivatives of joint coordinates (and consistent smoothing of force data).

Three methods, one entry point :func:`differentiate` (docs/THEORY.md §Pipeline item 4,
docs/FORMATS.md §Defaults "derivatives"):

``"window"`` (default, the paper's method, Gehlhar, Reher & Ames, Sec. III-B)
    Velocities and discrete accelerations by three-point central differences on the **real time stamps**
    (non-uniform steps allowed); the accelerations are then averaged over a centred time window of
    ``window_s = 0.05`` s. Positions and velocities are *not* filtered. Ground reactions are averaged over the
    same window (:func:`smooth_like`).
``"butterworth"``
    2nd-order low-pass Butterworth run forward and backward (zero lag, 4th-order effective) with Winter's
    cut-off correction, so that the whole filter is -3 dB at ``cutoff_hz = 6`` Hz; then central differences
    of the filtered signal. Needs uniform sampling.
``"savgol"``
    Savitzky-Golay fit (``savgol_window_s = 0.1`` s, ``savgol_order = 3``); position, velocity and acceleration are the
    value and derivatives of the local polynomial. Needs uniform sampling. Ground reactions go through the
    operator of the accelerations (:func:`smooth_like`), not the plain Savitzky-Golay smoothing.

Every method returns a :class:`Derivatives` whose ``settings`` dict records exactly what was done (plain
Python numbers and strings, ready for a result's JSON metadata).

Arrays are time-first: ``x`` has shape ``(n_samples,)`` or ``(n_samples, k)``; results have its shape.
Units: ``t`` in s; derivatives in units of ``x`` per s and per s².

This module is part of the math core: numpy and scipy only, no file I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from scipy import signal

from mocap_id._validate import positive_number
from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.kinematics.defaults import DERIVATIVE_DEFAULTS, DERIVATIVE_METHODS
from mocap_id.kinematics.time_stamps import nominal_time_stamps

__all__ = [
    "Derivatives",
    "Smoothed",
    "METHODS",
    "DEFAULTS",
    "differentiate",
    "smooth_like",
    "central_differences",
    "window_average",
    "zero_lag_butterworth",
    "winter_correction",
]

#: Derivative methods and their default options (:mod:`mocap_id.kinematics.defaults`).
METHODS = DERIVATIVE_METHODS
DEFAULTS: Mapping[str, Mapping[str, Any]] = DERIVATIVE_DEFAULTS

_MIN_SAMPLES = 4  # the one-sided second-derivative stencil at each end uses 4 samples
_CENTRAL = (
    "three-point central differences on the time stamps (non-uniform weights; exact for quadratics), "
    "one-sided second-order stencils at the ends (3 samples for velocity, 4 for acceleration)"
)


@dataclass(frozen=True)
class Derivatives:
    """Positions and their first two time derivatives, and how they were obtained.

    Attributes
    ----------
    time : ndarray, shape (n,)
        s, the time stamps used: the input's, or the nominal rate's exact stamps when the input is them
        rounded (``settings["time_stamps"]`` says which).
    position : ndarray, shape like ``x``: (n,) or (n, k)
        Units of ``x``. The input itself for ``method="window"``; the filtered or fitted signal otherwise.
    velocity : ndarray, shape like ``position``
        Units of ``x`` per s.
    acceleration : ndarray, shape like ``position``
        Units of ``x`` per s².
    settings : dict
        What was done, for result metadata: ``method``, the method's options (``window_s``; ``cutoff_hz``,
        ``order``, ``passes``, ``winter_correction``, ``cutoff_per_pass_hz``, ``padding``, ``pad_samples``;
        ``savgol_window_s``, ``savgol_order``; ``window_samples``: samples per window, the median for ``"window"``),
        ``sample_rate_hz``, ``n_samples``, ``differentiation``, ``edges``, ``time_stamps`` (``"as in the
        file"``, or the nominal rate whose exact stamps replaced rounded printed ones:
        :func:`mocap_id.kinematics.time_stamps.nominal_time_stamps`).
        JSON-serialisable; treat as read-only.

    The arrays are read-only.
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    settings: dict[str, Any]

    def __post_init__(self) -> None:
        for arr in (self.time, self.position, self.velocity, self.acceleration):
            arr.flags.writeable = False


@dataclass(frozen=True)
class Smoothed:
    """A signal filtered by :func:`smooth_like`, and exactly how (at its own sampling rate).

    Attributes
    ----------
    time : ndarray, shape (n,)
        s.
    values : ndarray, shape like the input
        Units of the input.
    settings : dict
        As :attr:`Derivatives.settings`, with the rate-dependent entries (``sample_rate_hz``,
        ``cutoff_per_pass_hz``, ``pad_samples``, ``window_samples``) recomputed for this signal.
    """

    time: np.ndarray
    values: np.ndarray
    settings: dict[str, Any]

    def __post_init__(self) -> None:
        for arr in (self.time, self.values):
            arr.flags.writeable = False


# ----------------------------------------------------------------------------------------------------
# input checks (raised once, here at the public boundary)


def _check_time(t: Any) -> np.ndarray:
    tt = np.array(t, dtype=np.float64)  # a copy: results are made read-only and must not alias the input
    if tt.ndim != 1:
        raise DataQualityError(f"time stamps must be a 1-D array of seconds, got shape {tt.shape}")
    bad = ~np.isfinite(tt)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DataQualityError(
            f"time stamps must be finite; {int(bad.sum())} are NaN/inf (first at sample {i})"
        )
    if tt.size >= 2:
        steps = np.diff(tt)
        nonpos = steps <= 0
        if nonpos.any():
            i = int(np.flatnonzero(nonpos)[0])
            raise DataQualityError(
                f"time stamps must be strictly increasing; t[{i}] = {tt[i]:.6g} s is followed by "
                f"t[{i + 1}] = {tt[i + 1]:.6g} s ({int(nonpos.sum())} non-increasing step(s) in total)"
            )
    return tt


def _check_samples(t: np.ndarray, x: Any, *, name: str = "x") -> np.ndarray:
    """Return ``x`` as a float array (n,) or (n, k), after checking its length and finiteness."""
    xx = np.array(x, dtype=np.float64)  # a copy: results never alias the caller's data
    if xx.ndim not in (1, 2):
        raise DataQualityError(
            f"{name} must be time-first with shape (n_samples,) or (n_samples, k), got shape {xx.shape}"
        )
    if xx.shape[0] != t.size:
        raise DataQualityError(
            f"{name} has {xx.shape[0]} samples but there are {t.size} time stamps; they must match"
        )
    bad = ~np.isfinite(xx)
    if bad.any():
        first = np.argwhere(bad)[0]
        col = f", column {int(first[1])}" if xx.ndim == 2 else ""
        raise DataQualityError(
            f"{name} must be finite; {int(bad.sum())} value(s) are NaN/inf (first at sample {int(first[0])}"
            f"{col}, t = {t[int(first[0])]:.6g} s); fill or trim gaps before differentiating"
        )
    if t.size < _MIN_SAMPLES:
        raise DataQualityError(
            f"differentiation needs at least {_MIN_SAMPLES} samples (the one-sided stencils at the ends), "
            f"got {t.size}"
        )
    return xx


_positive = positive_number  # the shared check (mocap_id._validate)


def _int_at_least(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValidationError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _uniform_step(t: np.ndarray, method: str, rtol: float) -> float:
    """Mean time step in s; DataQualityError naming the largest deviation from the median step (the normal
    one, whatever the outliers) if the steps are not uniform."""
    steps = np.diff(t)
    median = float(np.median(steps))
    dev = np.abs(steps - median)
    i = int(np.argmax(dev))
    if dev[i] > rtol * median:
        raise DataQualityError(
            f"method={method!r} needs uniformly sampled time stamps; the largest step deviation is "
            f"{dev[i]:.3g} s ({100 * dev[i] / median:.3g} % of the median step {median:.6g} s) between "
            f"samples {i} and {i + 1} (t = {t[i]:.6g} -> {t[i + 1]:.6g} s), allowed {100 * rtol:.3g} %; "
            f"resample to a uniform grid, or use method='window', which works on the real time stamps"
        )
    return float((t[-1] - t[0]) / (t.size - 1))  # the mean: exact rate also for rounded printed time stamps


def _in_window_bounds(t: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Index ranges ``[lo, hi)`` of the samples with ``|t_j - t_i| <= window_s / 2`` for each ``i``.

    Samples exactly on the boundary are included; the tolerance only absorbs rounding of the time stamps.
    """
    tol = max(1e-9 * window_s, 64 * np.finfo(float).eps * float(np.max(np.abs(t))))
    half = window_s / 2
    lo = np.searchsorted(t, t - half - tol, side="left")
    hi = np.searchsorted(t, t + half + tol, side="right")
    return lo, hi


# ----------------------------------------------------------------------------------------------------
# building blocks


def _stencil_weights(offsets: np.ndarray, deriv: int) -> np.ndarray:
    """Weights ``w`` with ``sum_j w_j f(t + offsets_j) = f^(deriv)(t)`` exactly for polynomials of degree
    ``len(offsets) - 1`` (a Vandermonde solve, scaled by the largest offset for conditioning)."""
    scale = float(np.max(np.abs(offsets)))
    s = offsets / scale
    k = np.arange(offsets.size)
    vander = s[None, :] ** k[:, None]
    rhs = np.zeros(offsets.size)
    rhs[deriv] = math.factorial(deriv)
    return np.linalg.solve(vander, rhs) / scale**deriv


def _central(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Checked-input core of :func:`central_differences`; ``x`` is (n,) or (n, k)."""
    # First derivative: numpy's three-point non-uniform formula (interior and, with edge_order=2, the ends):
    # f'_i ~ -h2/(h1(h1+h2)) f_{i-1} + (h2-h1)/(h1 h2) f_i + h1/(h2(h1+h2)) f_{i+1}.
    v = np.gradient(x, t, axis=0, edge_order=2)
    a = np.empty_like(x)
    h1 = (t[1:-1] - t[:-2]).reshape((-1,) + (1,) * (x.ndim - 1))
    h2 = (t[2:] - t[1:-1]).reshape(h1.shape)
    # Second derivative, three-point non-uniform formula (exact for quadratics; O(h^2) on uniform grids,
    # O(h2 - h1) where neighbouring steps differ):
    a[1:-1] = 2.0 * (x[:-2] / (h1 * (h1 + h2)) - x[1:-1] / (h1 * h2) + x[2:] / (h2 * (h1 + h2)))
    # Ends: one-sided four-point stencils (exact for cubics, second-order accurate).
    # Summed term by term, so every column is computed alike whatever the shape of x.
    w0 = _stencil_weights(t[:4] - t[0], 2)
    w1 = _stencil_weights(t[-4:] - t[-1], 2)
    a[0] = sum(w0[j] * x[j] for j in range(4))
    a[-1] = sum(w1[j] * x[j - 4] for j in range(4))
    return v, a


def central_differences(t: Any, x: Any) -> tuple[np.ndarray, np.ndarray]:
    r"""First and second time derivatives by three-point central differences on the real time stamps.

    With ``h1 = t[i] - t[i-1]`` and ``h2 = t[i+1] - t[i]``, interior samples use the non-uniform three-point
    formulas

    .. math::

        \dot x_i &= -\frac{h_2}{h_1(h_1+h_2)} x_{i-1} + \frac{h_2-h_1}{h_1 h_2} x_i
                   + \frac{h_1}{h_2(h_1+h_2)} x_{i+1}, \\
        \ddot x_i &= \frac{2}{h_1(h_1+h_2)} x_{i-1} - \frac{2}{h_1 h_2} x_i
                    + \frac{2}{h_2(h_1+h_2)} x_{i+1}.

    Both are exact for quadratics on any grid. The velocity formula is second-order accurate on any grid; the
    acceleration formula is second-order where ``h1 == h2`` and first-order (error ``(h2 - h1) x'''/3``) where
    neighbouring steps differ. The first and last samples use one-sided stencils, second-order accurate: three
    samples for the velocity, four for the acceleration (exact for cubics). No sample is dropped.

    Parameters
    ----------
    t : array_like, shape (n,)
        Time stamps in s, strictly increasing, n >= 4.
    x : array_like, shape (n,) or (n, k)
        Samples, time-first, finite.

    Returns
    -------
    velocity, acceleration : ndarray, shape like ``x``
        Units of ``x`` per s and per s².

    Raises
    ------
    DataQualityError
        Time stamps not strictly increasing or not finite, NaN/inf in ``x``, lengths that differ, n < 4.

    Examples
    --------
    The ends are as exact as the interior on a quadratic, even on an irregular grid:

    >>> import numpy as np
    >>> t = np.array([0.0, 0.01, 0.03, 0.04, 0.07])
    >>> v, a = central_differences(t, 3.0 * t**2 + t)
    >>> np.round(v, 12).tolist(), np.round(a, 9).tolist()
    ([1.0, 1.06, 1.18, 1.24, 1.42], [6.0, 6.0, 6.0, 6.0, 6.0])
    """
    tt = _check_time(t)
    return _central(tt, _check_samples(tt, x))


def window_average(t: Any, x: Any, window_s: float = DERIVATIVE_DEFAULTS["window"]["window_s"]) -> np.ndarray:
    """Centred moving average over a time window, on the real time stamps.

    Sample ``i`` becomes the mean of all samples ``j`` with ``|t[j] - t[i]| <= window_s / 2`` (boundary
    samples included). On a uniform grid of step ``h`` that is ``N = 2 floor(window_s / (2h)) + 1`` samples,
    e.g. 5 at 100 Hz for 0.05 s, 11 at 200 Hz. Its gain on a sinusoid of frequency ``f`` is
    ``sin(N pi f h) / (N sin(pi f h))``, which tends to ``sinc(f N h) = sin(pi f N h) / (pi f N h)`` for fine
    sampling: 0.9836 at 2 Hz for ``N h = 0.05`` s. It is zero-phase in the interior.

    **Edges**: near the ends the window is *truncated* to the samples that exist (not re-centred), so the
    first and last ``~window_s / 2`` seconds are averaged over a one-sided window and biased towards the
    interior where the signal has a slope (see the example).

    Used for accelerations (:func:`differentiate`, ``method="window"``) and, with the same window, for ground
    reactions (:func:`smooth_like`).

    Parameters
    ----------
    t : array_like, shape (n,)
        Time stamps in s, strictly increasing.
    x : array_like, shape (n,) or (n, k)
        Samples, time-first, finite (any unit).
    window_s : float
        Full width of the window in s. Default 0.05 s (the paper's).

    Returns
    -------
    ndarray, shape like ``x``
        Units of ``x``.

    Raises
    ------
    ValidationError
        ``window_s`` not a positive number.
    DataQualityError
        Bad time stamps, NaN/inf in ``x``, lengths that differ, fewer than 4 samples.

    Examples
    --------
    A ramp is kept in the interior but not in the first and last 0.025 s:

    >>> import numpy as np
    >>> t = np.arange(7) * 0.01
    >>> np.round(window_average(t, t, 0.05), 4).tolist()
    [0.01, 0.015, 0.02, 0.03, 0.04, 0.045, 0.05]
    """
    tt = _check_time(t)
    xx = _check_samples(tt, x)
    return _window_average(tt, xx, _positive(window_s, "window_s", "s"))


def _window_average(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    lo, hi = _in_window_bounds(t, window_s)
    offset = x.mean(axis=0)  # cumulative sums of the deviations keep rounding at the scale of the signal
    csum = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x - offset, axis=0)])
    count = (hi - lo).reshape((-1,) + (1,) * (x.ndim - 1))
    return (csum[hi] - csum[lo]) / count + offset


def winter_correction(passes: int = 2, order: int = 2) -> float:
    """Winter's cut-off correction factor ``C = (2**(1/passes) - 1)**(1/(2 order))``.

    Running a Butterworth low-pass of ``order`` ``passes`` times multiplies its attenuation; designing each
    pass for the prewarped cut-off ``tan(pi fc / fs) / C`` puts the -3 dB point of the whole cascade back at
    ``fc``. For one forward and one backward pass of a 2nd-order filter ``C = 0.802`` (Winter 2009, Sec. 3.4).

    Parameters
    ----------
    passes : int
        Number of passes (2 = forward + backward).
    order : int
        Order of the filter in each pass.

    Returns
    -------
    float
        ``C`` (dimensionless, < 1 for passes > 1).

    Examples
    --------
    >>> round(winter_correction(), 4)
    0.8022

    References
    ----------
    .. [1] D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley, 2009,
       doi:10.1002/9780470549148.
    """
    p = _int_at_least(passes, "passes", 1)
    n = _int_at_least(order, "order", 1)
    return float((2.0 ** (1.0 / p) - 1.0) ** (1.0 / (2 * n)))


def _butterworth_design(fs: float, cutoff_hz: float, order: int) -> tuple[np.ndarray, float]:
    """Second-order sections of one pass and its design cut-off in Hz (Winter-corrected, prewarped)."""
    nyquist = fs / 2
    if cutoff_hz >= nyquist:
        raise ValidationError(
            f"cutoff_hz must be below the Nyquist frequency {nyquist:.6g} Hz of data sampled at {fs:.6g} Hz, "
            f"got {cutoff_hz:.6g} Hz"
        )
    c = winter_correction(2, order)
    # Winter's correction on the prewarped frequency: the bilinear transform maps analog tan(pi f / fs)
    # to digital f, so this makes the forward-backward cascade exactly -3 dB at cutoff_hz (always < Nyquist).
    per_pass = fs / math.pi * math.atan(math.tan(math.pi * cutoff_hz / fs) / c)
    sos = signal.butter(order, per_pass, btype="low", output="sos", fs=fs)
    return sos, per_pass


def _pad_samples(n: int, fs: float, cutoff_hz: float) -> int:
    """Odd-reflection padding: three periods of the cut-off, at most n - 1 samples.

    Each pass starts in the steady state of a constant, so a slope at the end of the padding starts a
    transient; its time constant is 1 / (zeta omega) = 0.03 s for a 2nd-order pass at 7.43 Hz (6 Hz nominal),
    and three periods of the cut-off (0.5 s) let it decay by exp(-16) before the data begin."""
    return min(n - 1, math.ceil(3 * fs / cutoff_hz))


def _butterworth(t: np.ndarray, x: np.ndarray, cutoff_hz: float, order: int, rtol: float):
    dt = _uniform_step(t, "butterworth", rtol)
    fs = 1.0 / dt
    sos, per_pass = _butterworth_design(fs, cutoff_hz, order)
    pad = _pad_samples(t.size, fs, cutoff_hz)
    y = signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=pad)
    settings = {
        "method": "butterworth",
        "cutoff_hz": cutoff_hz,
        "order": order,
        "passes": 2,
        "effective_order": 2 * order,
        "winter_correction": winter_correction(2, order),
        "cutoff_per_pass_hz": per_pass,
        "padding": "odd",
        "pad_samples": pad,
        "pad_s": pad * dt,
        "initial_conditions": "steady state for the first padded sample (scipy sosfiltfilt)",
        "sample_rate_hz": fs,
        "uniform_rtol": rtol,
        "edges": f"odd reflection about the end samples over {pad} samples before filtering",
    }
    return y, settings


def zero_lag_butterworth(
    t: Any, x: Any, cutoff_hz: float = DERIVATIVE_DEFAULTS["butterworth"]["cutoff_hz"], *,
    order: int = DERIVATIVE_DEFAULTS["butterworth"]["order"],
    uniform_rtol: float = DERIVATIVE_DEFAULTS["butterworth"]["uniform_rtol"]
) -> np.ndarray:
    """Low-pass Butterworth run forward and backward, Winter-corrected so the whole filter is -3 dB at
    ``cutoff_hz``.

    Each pass is an ``order``-th order Butterworth designed for the corrected cut-off
    ``(fs / pi) atan(tan(pi cutoff_hz / fs) / C)``, ``C`` = :func:`winter_correction` (0.802 for order 2):
    7.43 Hz for 6 Hz at 100 Hz. The cascade has order ``2 order`` and zero phase. **Edges**: the signal is
    extended at each end by odd reflection about the end sample (value and slope continue) over three periods
    of the cut-off, ``ceil(3 fs / cutoff_hz)`` samples (50 at 100 Hz and 6 Hz; at most ``n - 1``), and each
    pass starts in steady state (scipy ``sosfiltfilt``, ``padtype="odd"``). Records shorter than the padding
    (0.5 s at 6 Hz) keep some start-up transient at their ends.

    Parameters
    ----------
    t : array_like, shape (n,)
        Time stamps in s, strictly increasing and uniform (see ``uniform_rtol``).
    x : array_like, shape (n,) or (n, k)
        Samples, time-first, finite.
    cutoff_hz : float
        -3 dB frequency of the whole forward-backward filter, Hz. Default 6 Hz (Winter; Visual3D).
    order : int
        Order of each pass. Default 2.
    uniform_rtol : float
        Largest allowed deviation of a time step from the median step, as a fraction of the median step.

    Returns
    -------
    ndarray, shape like ``x``

    Raises
    ------
    ValidationError
        ``cutoff_hz`` not positive or not below the Nyquist frequency; bad ``order``.
    DataQualityError
        Non-uniform time stamps (the message names the largest deviation), bad time stamps, NaN/inf.

    Examples
    --------
    The correction at work: a 6 Hz sinusoid comes out at 1/sqrt(2) of its amplitude, in phase:

    >>> import numpy as np
    >>> t = np.arange(400) * 0.01
    >>> y = zero_lag_butterworth(t, np.sin(2 * np.pi * 6.0 * t), 6.0)
    >>> s, c, mid = np.sin(2 * np.pi * 6.0 * t), np.cos(2 * np.pi * 6.0 * t), slice(100, 300)
    >>> gain_in_phase = y[mid] @ s[mid] / (s[mid] @ s[mid])
    >>> gain_quadrature = y[mid] @ c[mid] / (c[mid] @ c[mid])
    >>> round(float(gain_in_phase), 4), abs(round(float(gain_quadrature), 4))
    (0.7071, 0.0)
    """
    tt = _check_time(t)
    xx = _check_samples(tt, x)
    y, _ = _butterworth(
        tt,
        xx,
        _positive(cutoff_hz, "cutoff_hz", "Hz"),
        _int_at_least(order, "order", 1),
        _positive(uniform_rtol, "uniform_rtol", "fraction of the step"),
    )
    return y


def _savgol_length(window_s: float, dt: float) -> int:
    """Samples within +-window_s/2 of the centre (the same rule as :func:`window_average`)."""
    return 2 * math.floor(window_s / (2 * dt) + 1e-9) + 1


def _savgol(t: np.ndarray, x: np.ndarray, window_s: float, order: int, rtol: float, *, derivs: bool):
    """Savitzky–Golay over ``window_s`` (the ``savgol_window_s`` option) with polynomial ``order``
    (``savgol_order``)."""
    dt = _uniform_step(t, "savgol", rtol)
    length = _savgol_length(window_s, dt)
    if length <= order:
        raise ValidationError(
            f"savgol_window_s = {window_s:.6g} s holds {length} samples at {1 / dt:.6g} Hz; a Savitzky-Golay fit "
            f"of order {order} needs at least {order + 1} (savgol_window_s >= {order * dt:.4g} s)"
        )
    if length > t.size:
        raise DataQualityError(
            f"the Savitzky-Golay window of {window_s:.6g} s holds {length} samples but the data have only "
            f"{t.size}; record longer or shorten savgol_window_s"
        )
    if derivs:
        out = [signal.savgol_filter(x, length, order, deriv=d, delta=dt, axis=0, mode="interp") for d in (0, 1, 2)]
    else:  # ground reactions: the operator the accelerations went through (see _savgol_force_smoothing)
        out = [_savgol_force_smoothing(x, length, order, dt)]
    settings = {
        "method": "savgol",
        "savgol_window_s": window_s,
        "window_samples": length,
        "savgol_order": order,
        "sample_rate_hz": 1.0 / dt,
        "uniform_rtol": rtol,
        "edges": f"the polynomial fitted to the first/last {length} samples is evaluated there "
        f"(scipy savgol_filter mode='interp')",
        "force_smoothing": "the Savitzky-Golay second-derivative filter written as a smoothing of the discrete "
        "second differences (its weights summed twice), applied to the ground reactions: m*a and F go through "
        "one linear operator, ends included",
    }
    return out, settings


def _second_difference_form(h2: np.ndarray, dt: float) -> np.ndarray:
    """Weights ``k`` (length ``len(h2) - 2``) with ``h2 @ x == k @ D2x``, ``D2x[c] = (x[c-1] - 2 x[c] +
    x[c+1]) / dt**2`` at the interior samples ``c = 1 .. len(h2) - 2`` of the window.

    Exists because ``h2`` annihilates constants and ramps (a second-derivative filter exact for polynomials of
    degree >= 1): ``k`` is ``h2`` summed twice, times ``dt**2``, and sums to 1 (exact on ``t**2 / 2``)."""
    return np.cumsum(np.cumsum(h2))[:-2] * dt**2


def _savgol_force_smoothing(x: np.ndarray, length: int, order: int, dt: float) -> np.ndarray:
    """Smooth ``x`` (n,) or (n, k) with the operator ``S`` for which the Savitzky-Golay acceleration is
    ``S(D2 x)`` (``D2``: the three-point second difference).

    The plain Savitzky-Golay smoothing (``deriv=0``) has another frequency response than the second-derivative
    filter divided by that of ``d2/dt2`` (0.95 against 0.75 at 300 Hz for a 21-sample window at 10 kHz), so
    ``m a`` and a smoothed ``F`` would disagree at impacts. Here the force at sample ``i`` gets the weights of
    the acceleration at ``i`` re-expressed on the second differences (:func:`_second_difference_form`): in the
    interior a fixed kernel of ``length - 2`` samples, at the first and last ``length // 2`` samples the rows
    of the end polynomial fits (scipy ``savgol_filter``'s ``mode='interp'``), exactly as for the
    accelerations."""
    n, half = x.shape[0], length // 2
    flat = x.reshape(n, -1)
    k = _second_difference_form(signal.savgol_coeffs(length, order, deriv=2, delta=dt, use="dot"), dt)
    y = np.empty_like(flat)
    for col in range(flat.shape[1]):  # interior: correlate with k centred on the sample
        y[:, col] = np.correlate(np.pad(flat[:, col], half - 1), k, mode="valid")
    for i in range(half):  # the end rows, from the polynomial fitted to the first / last `length` samples
        head = _second_difference_form(
            signal.savgol_coeffs(length, order, deriv=2, delta=dt, pos=i, use="dot"), dt)
        tail = _second_difference_form(
            signal.savgol_coeffs(length, order, deriv=2, delta=dt, pos=length - 1 - i, use="dot"), dt)
        y[i] = head @ flat[1:length - 1]
        y[n - 1 - i] = tail @ flat[n - length + 1:n - 1]
    return y.reshape(x.shape)


# ----------------------------------------------------------------------------------------------------
# entry points


def _options(method: Any, options: Mapping[str, Any]) -> dict[str, Any]:
    if method not in METHODS:
        raise ValidationError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    unknown = sorted(set(options) - set(DEFAULTS[method]))
    if unknown:
        raise ValidationError(
            f"unknown option(s) {unknown} for method={method!r}; allowed: {sorted(DEFAULTS[method])}"
        )
    opts = {**DEFAULTS[method], **options}
    for key in ("window_s", "savgol_window_s"):
        if key in opts:
            opts[key] = _positive(opts[key], key, "s")
    if "cutoff_hz" in opts:
        opts["cutoff_hz"] = _positive(opts["cutoff_hz"], "cutoff_hz", "Hz")
    if "order" in opts:
        opts["order"] = _int_at_least(opts["order"], "order", 1)
    if "savgol_order" in opts:
        opts["savgol_order"] = _int_at_least(opts["savgol_order"], "savgol_order", 2)  # 2: acceleration is not 0
    if "uniform_rtol" in opts:
        opts["uniform_rtol"] = _positive(opts["uniform_rtol"], "uniform_rtol", "fraction of the step")
    return opts


def _window_settings(t: np.ndarray, window_s: float) -> dict[str, Any]:
    if t[-1] - t[0] < window_s:
        raise DataQualityError(
            f"the data span {t[-1] - t[0]:.4g} s ({t.size} samples), shorter than window_s = "
            f"{window_s:.4g} s; too few samples for the window"
        )
    lo, hi = _in_window_bounds(t, window_s)
    interior = int(np.median(hi - lo))
    step = float(np.median(np.diff(t)))
    if interior < 3:
        raise ValidationError(
            f"window_s = {window_s:.6g} s averages only {interior} sample(s) at the median step "
            f"{step:.4g} s, i.e. it does not average; use window_s >= {2 * step:.4g} s or another method"
        )
    return {
        "method": "window",
        "window_s": window_s,
        "window_rule": "centred: mean of all samples with |t_j - t_i| <= window_s/2 (boundary included)",
        "window_samples": interior,
        "sample_rate_hz": 1.0 / step,
        "edges": "window truncated to the available samples within window_s/2 of the ends (not re-centred)",
    }


def differentiate(t: Any, x: Any, method: str = "window", **options: Any) -> Derivatives:
    """Velocities and accelerations of sampled coordinates, by the paper's method or an alternative.

    ``method="window"`` (default; Gehlhar, Reher & Ames, Sec. III-B: "we computed discrete accelerations. By
    averaging these over a time window we obtain accelerations"):
        ``velocity`` and discrete accelerations by :func:`central_differences` on the real time stamps, then
        ``acceleration`` = :func:`window_average` of the discrete accelerations over ``window_s`` (default
        0.05 s; truncated at the ends). ``position`` is ``x`` and ``velocity`` is not averaged.
        On a sinusoid of frequency ``f`` sampled at step ``h`` the interior acceleration is the exact one
        times ``sinc(f h)**2`` (the second difference) times ``sin(N pi f h) / (N sin(pi f h))`` (the
        N-sample average).
    ``method="butterworth"`` (options ``cutoff_hz=6.0``, ``order=2``, ``uniform_rtol=0.05``):
        ``position`` = :func:`zero_lag_butterworth` of ``x``; velocity and acceleration by
        :func:`central_differences` of the filtered signal (no further averaging).
    ``method="savgol"`` (options ``savgol_window_s=0.1``, ``savgol_order=3``, ``uniform_rtol=0.05``):
        ``position``, ``velocity``, ``acceleration`` are the value and first two derivatives of the local
        least-squares polynomial (``scipy.signal.savgol_filter`` with ``deriv=0, 1, 2``), window of the
        samples within ``+-savgol_window_s/2``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Time stamps in s, strictly increasing (uniform for ``"butterworth"`` and ``"savgol"``).
    x : array_like, shape (n,) or (n, k)
        Samples, time-first, finite; e.g. joint coordinates in m and rad.
    method : {"window", "butterworth", "savgol"}
    **options
        Per method, as above; defaults in :data:`DEFAULTS`.

    Returns
    -------
    Derivatives
        Arrays shaped like ``x``; ``settings`` records what was done.

    Raises
    ------
    ValidationError
        Unknown method or option, non-positive window or cut-off, cut-off not below Nyquist, a window that
        holds too few samples to average or fit.
    DataQualityError
        Time stamps not strictly increasing or not finite; non-uniform time stamps where required; NaN/inf;
        fewer samples than the method needs (4, or the window).

    Examples
    --------
    At 100 Hz the paper's 0.05 s window averages 5 discrete accelerations; in the interior of a 2 Hz
    sinusoid it keeps 98.30 % of the amplitude: 98.43 % from the 5-sample average times 99.87 % from the
    second difference:

    >>> import numpy as np
    >>> t = np.arange(301) * 0.01
    >>> d = differentiate(t, np.sin(2 * np.pi * 2.0 * t))
    >>> exact = -(2 * np.pi * 2.0) ** 2 * np.sin(2 * np.pi * 2.0 * t)
    >>> a, e = d.acceleration[10:-10], exact[10:-10]
    >>> d.settings["window_samples"], round(float(a @ e / (e @ e)), 4)
    (5, 0.983)
    >>> differentiate(t, t, method="butterworth").settings["cutoff_per_pass_hz"]  # doctest: +ELLIPSIS
    7.43...
    """
    tt, stamps = nominal_time_stamps(_check_time(t))  # printed stamps rounded: the nominal rate's exact ones
    xx = _check_samples(tt, x)
    opts = _options(method, options)
    if method == "window":
        settings = _window_settings(tt, opts["window_s"])
        v, a_discrete = _central(tt, xx)
        p, a = xx, _window_average(tt, a_discrete, opts["window_s"])
        settings["averaged"] = (
            "acceleration only (position and velocity are the data and central differences)"
        )
    elif method == "butterworth":
        p, settings = _butterworth(tt, xx, opts["cutoff_hz"], opts["order"], opts["uniform_rtol"])
        v, a = _central(tt, p)
    else:
        (p, v, a), settings = _savgol(
            tt, xx, opts["savgol_window_s"], opts["savgol_order"], opts["uniform_rtol"], derivs=True
        )
    settings["differentiation"] = (
        "analytic derivatives of the local Savitzky-Golay polynomial" if method == "savgol" else _CENTRAL
    )
    settings["n_samples"] = int(tt.size)
    settings["time_stamps"] = stamps
    return Derivatives(time=tt, position=p, velocity=v, acceleration=a, settings=settings)


def smooth_like(t: Any, x: Any, settings: Mapping[str, Any]) -> Smoothed:
    """Filter a signal (e.g. ground reactions) consistently with kinematics differentiated by
    :func:`differentiate` (docs/THEORY.md §Pipeline item 4: inconsistent filtering causes spiky moments at
    heel strike).

    Reads only the defining entries of ``settings`` (``method`` and its options); everything that depends on
    the sampling rate is recomputed for ``t``, so force data at 1000 Hz get the same filter in seconds and Hz
    as kinematics at 100 Hz:

    - ``"window"``: :func:`window_average` over the same ``window_s`` (the paper: ground reactions averaged
      over the same window); the window is truncated at the ends in the same way.
    - ``"butterworth"``: :func:`zero_lag_butterworth` with the same ``cutoff_hz`` and ``order``.
    - ``"savgol"``: the operator the Savitzky-Golay accelerations went through, with the same
      ``savgol_window_s`` and ``savgol_order``: its second-derivative filter re-expressed as a smoothing of the
      three-point second differences (not the ``deriv=0`` smoothing, whose frequency response differs), so that
      ``m a - F`` is as small as with the other methods.

    Parameters
    ----------
    t : array_like, shape (n,)
        Time stamps of the signal in s (its own rate).
    x : array_like, shape (n,) or (n, k)
        Samples, time-first, finite (forces in N, moments in N·m, ...). Fill or zero NaN first, e.g. the COP
        of an unloaded plate.
    settings : mapping
        :attr:`Derivatives.settings` of the kinematics.

    Returns
    -------
    Smoothed
        ``values`` shaped like ``x``; ``settings`` at this signal's rate.

    Raises
    ------
    MissingFieldError
        ``settings`` lacks ``method`` or one of its options.
    ValidationError, DataQualityError
        As :func:`differentiate`.

    Examples
    --------
    Forces at 1000 Hz, kinematics at 100 Hz: same 6 Hz, a slightly different digital design per pass.

    >>> import numpy as np
    >>> t_kin, t_grf = np.arange(101) * 0.01, np.arange(1001) * 0.001
    >>> kin = differentiate(t_kin, np.sin(t_kin), method="butterworth")
    >>> grf = smooth_like(t_grf, 700.0 + 0.0 * t_grf, kin.settings)
    >>> round(kin.settings["cutoff_per_pass_hz"], 3), round(grf.settings["cutoff_per_pass_hz"], 3)
    (7.431, 7.479)
    >>> bool(np.allclose(grf.values, 700.0))
    True
    """
    if "method" not in settings:
        raise MissingFieldError(
            f"settings must contain 'method' (one of {METHODS}); got keys {sorted(settings)}"
        )
    method = settings["method"]
    if method not in METHODS:
        raise ValidationError(
            f"settings['method'] must be one of {', '.join(map(repr, METHODS))}, got {method!r}"
        )
    defining = [k for k in DEFAULTS[method] if k != "uniform_rtol"]  # uniform_rtol is optional
    missing = [k for k in defining if k not in settings]
    if missing:
        raise MissingFieldError(
            f"settings for method={method!r} must contain {missing}; got keys {sorted(settings)}"
        )
    opts = {k: settings[k] for k in defining}
    if "uniform_rtol" in settings:
        opts["uniform_rtol"] = settings["uniform_rtol"]
    opts = _options(method, opts)
    tt, stamps = nominal_time_stamps(_check_time(t))
    xx = _check_samples(tt, x)
    if method == "window":
        new = _window_settings(tt, opts["window_s"])
        y = _window_average(tt, xx, opts["window_s"])
    elif method == "butterworth":
        y, new = _butterworth(tt, xx, opts["cutoff_hz"], opts["order"], opts["uniform_rtol"])
    else:
        (y,), new = _savgol(tt, xx, opts["savgol_window_s"], opts["savgol_order"], opts["uniform_rtol"],
                            derivs=False)
    new["n_samples"] = int(tt.size)
    new["time_stamps"] = stamps
    return Smoothed(time=tt, values=y, settings=new)
