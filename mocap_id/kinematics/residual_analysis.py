"""Filter settings fitted to a trial: Winter's residual analysis and the equivalent averaging window
(issue 12 item 4).

Winter's residual analysis (D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley,
2009, §3.4.4.3, doi:10.1002/9780470549148): the RMS difference ``R(fc)`` between a signal and its zero-lag
low-pass filtered version is computed over a range of cut-offs. Above the signal's bandwidth only noise is
removed and ``R`` falls on a straight line; the line's intercept ``a`` at 0 Hz estimates the noise RMS, and the
cut-off is where the residual curve comes down to ``a`` (the horizontal through the intercept meets the curve):
below it, more signal than noise would be removed.

The paper's method averages accelerations over a window rather than low-pass filtering them;
:func:`equivalent_window` gives the window whose frequency response is -3 dB at the fitted cut-off, as the
Winter-corrected zero-lag Butterworth is (docs/FORMATS.md §Defaults "derivatives").

numpy and scipy only, no file I/O.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mocap_id.kinematics.defaults import FITTED

__all__ = ["FITTED", "residual_cutoff", "equivalent_window", "window_gain", "fitted_derivative_options"]

#: Cut-offs tried, as fractions of the sample rate: from 0.5 Hz (or fs/1000) to 0.4 fs, the noise region
#: its upper half (0.2-0.4 fs), where a trial's movement (< 10-15 Hz for gait at >= 100 Hz) has no power.
_HI_FRACTION, _NOISE_FRACTION = 0.4, 0.2


def residual_cutoff(t: Any, x: Any, *, n_cutoffs: int = 80) -> dict[str, Any]:
    """Winter's residual-analysis cut-off of each column of ``x``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Time stamps in s, uniform (the nominal rate's exact stamps if printed rounded).
    x : array_like, shape (n,) or (n, k)
        Samples, time-first, finite (e.g. joint coordinates in m and rad).
    n_cutoffs : int
        Cut-offs tried, log-spaced from ``max(0.5 Hz, fs/1000)`` to ``0.4 fs``.

    Returns
    -------
    dict
        ``cutoff_hz`` (list of k floats, Hz: per column, where the residual curve meets the intercept of the
        straight line fitted to its noise region, ``0.2-0.4 fs``), ``noise_rms`` (list, units of ``x``: the
        intercepts), ``sample_rate_hz``, ``method`` (a sentence with the citation). A column with no noise
        (residual below 1e-12 of its range in the noise region) gets the highest cut-off tried.
    """
    from mocap_id.kinematics.derivatives import _butterworth, _check_samples, _check_time

    tt = _check_time(t)
    xx = _check_samples(tt, x)
    cols = xx.reshape(tt.size, -1)
    fs = (tt.size - 1) / float(tt[-1] - tt[0])
    lo, hi = max(0.5, fs / 1000.0), _HI_FRACTION * fs
    cutoffs = np.geomspace(lo, hi, n_cutoffs)
    resid = np.empty((n_cutoffs, cols.shape[1]))
    for j, fc in enumerate(cutoffs):
        y, _ = _butterworth(tt, cols, float(fc), 2, 0.05)
        resid[j] = np.sqrt(np.mean((cols - y) ** 2, axis=0))
    noise = cutoffs >= _NOISE_FRACTION * fs
    out_fc, out_a = [], []
    for c in range(cols.shape[1]):
        r = resid[:, c]
        slope, intercept = np.polyfit(cutoffs[noise], r[noise], 1)
        a = max(float(intercept), 0.0)
        scale = float(np.ptp(cols[:, c])) or 1.0
        if a <= 1e-12 * scale:
            out_fc.append(float(hi))
        else:
            below = np.flatnonzero(r <= a)
            out_fc.append(float(cutoffs[below[0]]) if below.size else float(hi))
        out_a.append(a)
    return {
        "cutoff_hz": out_fc,
        "noise_rms": out_a,
        "sample_rate_hz": fs,
        "cutoffs_tried_hz": [float(lo), float(hi), int(n_cutoffs)],
        "method": "Winter's residual analysis (Winter 2009, 4th ed., sec. 3.4.4.3): RMS residual of a zero-lag "
                  "2nd-order Butterworth (Winter-corrected) against cut-off; straight line fitted over "
                  f"{_NOISE_FRACTION:g}-{_HI_FRACTION:g} fs (noise only); cut-off where the residual falls to "
                  "the line's intercept at 0 Hz",
    }


def window_gain(n_samples: int, f_hz: float, fs_hz: float) -> float:
    """Gain of the centred ``n_samples``-sample moving average on a sinusoid of ``f_hz`` sampled at ``fs_hz``:
    ``sin(N pi f / fs) / (N sin(pi f / fs))`` (dimensionless)."""
    w = math.pi * f_hz / fs_hz
    return 1.0 if w == 0 else math.sin(n_samples * w) / (n_samples * math.sin(w))


def equivalent_window(cutoff_hz: float, fs_hz: float) -> dict[str, Any]:
    """The averaging window whose frequency response is -3 dB closest to ``cutoff_hz``.

    Parameters
    ----------
    cutoff_hz : float
        Hz, the -3 dB frequency to match (e.g. from :func:`residual_cutoff`).
    fs_hz : float
        Hz, the sample rate the window will average at.

    Returns
    -------
    dict
        ``window_s`` (s: ``(N - 1) / fs``, so that the centred rule of
        :func:`mocap_id.kinematics.derivatives.window_average` holds exactly ``N`` samples), ``window_samples``
        ``N`` (odd, at least 3: fewer does not average), ``gain_at_cutoff`` (the window's gain at
        ``cutoff_hz``; 0.7071 is -3 dB). For fine sampling ``N / fs`` tends to ``0.443 / cutoff_hz``.

    Examples
    --------
    >>> w = equivalent_window(6.0, 100.0)
    >>> w["window_samples"], round(w["gain_at_cutoff"], 3)
    (7, 0.738)
    """
    target = 1.0 / math.sqrt(2.0)
    best = None
    for n in range(3, max(5, int(fs_hz / cutoff_hz) + 4), 2):
        g = window_gain(n, cutoff_hz, fs_hz)
        if best is None or abs(g - target) < abs(best[1] - target):
            best = (n, g)
    n, g = best
    return {"window_s": round((n - 1) / fs_hz, 12), "window_samples": n, "gain_at_cutoff": g,
            "rule": "odd sample count whose moving-average gain at the fitted cut-off is closest to -3 dB"}




def fitted_derivative_options(t: Any, x: Any, method: str, options: dict[str, Any]) -> tuple[dict[str, Any], Any]:
    """Resolve ``"fitted"`` options of a derivative method for one trial.

    ``window_s = "fitted"`` (method ``"window"``) becomes :func:`equivalent_window` of the median over the
    columns of :func:`residual_cutoff`; ``cutoff_hz = "fitted"`` (``"butterworth"``) becomes that median cut-off.
    One value per trial, so that every coordinate and the ground reactions go through one filter (the paper's
    consistency, docs/THEORY.md §Pipeline item 4). Numbers given explicitly are returned unchanged.

    Parameters
    ----------
    t : array_like, shape (n,)
        s.
    x : array_like, shape (n, k)
        The trial's coordinates, time-first.
    method : str
        The derivative method.
    options : dict
        Its options, some possibly ``"fitted"``.

    Returns
    -------
    options : dict
        With numbers only.
    report : dict or None
        ``None`` if nothing was fitted, else ``fitted`` (the option name), ``value``, ``cutoff_hz`` (the median),
        ``cutoff_hz_per_coordinate``, ``noise_rms_per_coordinate``, and the method text.
    """
    opts = dict(options)
    key = {"window": "window_s", "butterworth": "cutoff_hz"}.get(method)
    if key is None or opts.get(key) != FITTED:
        return opts, None
    ra = residual_cutoff(t, x)
    fc = float(np.median(ra["cutoff_hz"]))
    report = {"fitted": key, "cutoff_hz": fc, "cutoff_hz_per_coordinate": ra["cutoff_hz"],
              "noise_rms_per_coordinate": ra["noise_rms"], "sample_rate_hz": ra["sample_rate_hz"],
              "method": ra["method"] + "; the median over the coordinates is used for all of them"}
    if key == "window_s":
        w = equivalent_window(fc, ra["sample_rate_hz"])
        opts[key] = w["window_s"]
        report.update(value=w["window_s"], window_samples=w["window_samples"], gain_at_cutoff=w["gain_at_cutoff"],
                      conversion="the averaging window whose gain at the fitted cut-off is closest to -3 dB "
                                 "(the -3 dB point of the Winter-corrected zero-lag Butterworth)")
    else:
        opts[key] = fc
        report["value"] = fc
    return opts, report
