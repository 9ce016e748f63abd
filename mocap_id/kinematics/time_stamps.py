"""Time stamps printed rounded: recognise the nominal rate behind them (issue 12 item 6).

Text formats print time with a few decimals: OpenSim TRC/MOT files at 60 Hz read 0.017, 0.033, 0.050 … (1 ms
rounding), so the steps alternate 0.016/0.017 s, a 5.9 % spread that the uniform-grid methods refuse and that
the central differences take for real timing jitter. When every stamp is within the file's rounding of
``t0 + i / rate`` for a round nominal rate, the exact stamps ``t0 + i / rate`` are what the recording system
sampled, and :func:`nominal_time_stamps` returns them with a note saying so (Visual3D and OpenSim likewise take
the rate from the header rather than from printed times). Anything else (dropped frames, real jitter, stamps
that are not rounded decimals) is left exactly as it is.

numpy only, no file I/O.
"""

from __future__ import annotations

import numpy as np

__all__ = ["nominal_time_stamps"]

_MAX_DECIMALS = 6  # 1 µs: finer printing is not rounding that matters
_REL = 1e-6  # fraction of the rounding step allowed for the binary representation of printed decimals


def _resolution(t: np.ndarray) -> float | None:
    """The coarsest decimal step ``10**-d`` (d = 0..6) of which every stamp is a multiple, else None."""
    for d in range(_MAX_DECIMALS + 1):
        scaled = t * 10.0**d
        if np.all(np.abs(scaled - np.round(scaled)) <= _REL):
            return 10.0**-d
    return None


def nominal_time_stamps(t: np.ndarray) -> tuple[np.ndarray, str]:
    """The exact stamps of a uniformly sampled series whose printed time stamps are rounded, and a note.

    The rate is the least-squares slope of ``t`` against the sample index rounded to a whole Hz (then to
    0.01 Hz, for rates such as 59.94 Hz); the first stamp is ``t[0]`` or, if within the rounding, the nearest
    whole frame ``k / rate``. The exact stamps replace ``t`` only if every stamp lies within half the
    rounding step (the file's decimals) of them.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time stamps in s, finite and strictly increasing.

    Returns
    -------
    time : ndarray, shape (n,)
        s: ``t0 + arange(n) / rate`` when the stamps are that series rounded, else ``t`` itself.
    note : str
        How the stamps were obtained, for result metadata: ``"as in the file"``, or the nominal rate, the
        rounding step and the largest rounding found.

    Examples
    --------
    >>> import numpy as np
    >>> t, note = nominal_time_stamps(np.round(np.arange(5) / 60.0, 3))
    >>> np.round(t * 60, 9).tolist(), note.split(":")[0]
    ([0.0, 1.0, 2.0, 3.0, 4.0], 'nominal rate 60 Hz')
    """
    t = np.asarray(t, dtype=np.float64)
    n = t.size
    if n < 3:
        return t, "as in the file"
    steps = np.diff(t)
    if np.ptp(steps) <= 1e-9 * float(np.median(steps)):
        return t, "as in the file"
    q = _resolution(t)
    if q is None:
        return t, "as in the file"
    i = np.arange(n, dtype=np.float64)
    slope = float(np.polyfit(i, t, 1)[0])
    fitted = 1.0 / slope
    limit = 0.5 * q * (1.0 + _REL) + 1e-12
    for rate in (float(round(fitted)), round(fitted, 2)):
        if rate <= 0:
            continue
        for t0 in (t[0], round(t[0] * rate) / rate):
            exact = t0 + i / rate
            dev = float(np.max(np.abs(t - exact)))
            if dev <= limit:
                return exact, (
                    f"nominal rate {rate:g} Hz: the file's stamps are {t0:.6g} s + i/{rate:g} Hz rounded to "
                    f"{q:g} s (largest rounding {dev:.3g} s, steps {steps.min():.6g}-{steps.max():.6g} s); "
                    "the exact stamps are used"
                )
    return t, "as in the file"
