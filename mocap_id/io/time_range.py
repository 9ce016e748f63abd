"""A trial cut to a time range, like the ``time_range`` of OpenSim's IK and ID setup files.

Frame-based data (markers, coordinates) and events are cut to the frames with ``t0 <= time <= t1``; force plates
and analogs keep all their samples (the analysis resamples them onto the kept frames and drops the rest), so a
load that starts just before ``t0`` is still averaged into the first kept frame as it would be without a range.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mocap_id.errors import DataQualityError, ValidationError
from mocap_id.io.trial import Trial


def parse_time_range(text: str) -> tuple[float, float]:
    """``"T0,T1"`` (seconds) as two floats, ``T0 < T1``.

    Parameters
    ----------
    text : str
        Two numbers separated by a comma (or whitespace), as in OpenSim's ``<time_range> 0.45 1.8``.

    Returns
    -------
    tuple of float

    Raises
    ------
    ValidationError
        Not two finite numbers, or ``T0 >= T1``.
    """
    parts = [p for p in str(text).replace(",", " ").split() if p]
    try:
        t0, t1 = (float(p) for p in parts)
    except ValueError:
        raise ValidationError(f"time range {text!r}: expected two times in s, 'T0,T1' (e.g. 0.45,1.8)") from None
    if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
        raise ValidationError(f"time range {text!r}: expected finite times T0 < T1 in s")
    return t0, t1


def clip_time_range(trial: Trial, t0: float, t1: float, min_frames: int = 5) -> Trial:
    """The frames of ``trial`` with ``t0 <= time <= t1`` (see the module docstring).

    Parameters
    ----------
    trial : Trial
    t0, t1 : float
        s, on the trial's clock.
    min_frames : int
        Fewest frames the range must keep.

    Returns
    -------
    Trial
        ``metadata["time_range_s"]`` = ``[t0, t1]`` and ``metadata["time_range_frames"]`` = frames kept of all.

    Raises
    ------
    DataQualityError
        Fewer than ``min_frames`` frames in the range (the message gives the trial's own range).
    """
    t = np.asarray(trial.time, float)
    keep = (t >= t0) & (t <= t1)
    if int(keep.sum()) < min_frames:
        span = f"{t[0]:.3f}-{t[-1]:.3f} s" if t.size else "no frames"
        raise DataQualityError(f"trial '{trial.source}': time range {t0:g}-{t1:g} s keeps {int(keep.sum())} "
                               f"frame(s) (at least {min_frames} are needed); the trial spans {span}")
    md = {**dict(trial.metadata), "time_range_s": [float(t0), float(t1)],
          "time_range_frames": {"kept": int(keep.sum()), "of": int(t.size)}}
    frames = md.get("frames")
    if isinstance(frames, np.ndarray) and frames.shape == t.shape:
        md["frames"] = frames[keep]
    return replace(trial, time=t[keep], markers={k: np.asarray(v)[keep] for k, v in trial.markers.items()},
                   coordinates={k: np.asarray(v)[keep] for k, v in trial.coordinates.items()},
                   events=tuple(e for e in trial.events if t0 <= e.time <= t1), metadata=md)
