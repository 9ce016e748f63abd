"""One stride of real able-bodied walking, cut into the two walking domains, for fitting a gait.

Outside the math core (it runs the analysis pipeline on a file). The bundled sample ``Gait.c3d`` (CC-BY 4.0,
``data/sample/README.md``) is an able-bodied trial with a virtual socket on the right thigh, so the pipeline's
joint coordinates are already on the amputee layout: left (intact-side) angles on the intact leg, right angles
on the residual hip and the "prosthesis" knee and ankle. Domains follow the model's single-support hybrid
system: pt from a right (prosthesis-side) strike to the next left strike, pw from there to the next right
strike. The real double support inside each interval is not modelled (the impact is instantaneous).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mocap_id.control.fit import GaitFit, fit_gait
from mocap_id.errors import ValidationError
from mocap_id.model.build import RigidModel


@dataclass(frozen=True)
class StrideSamples:
    """Joint-coordinate samples of one stride per domain.

    Attributes
    ----------
    pt, pw : tuple (t, q)
        Times (n,) in s and coordinates (n, 12) in rad/m, the end frames included.
    names : tuple of str
        Coordinate names (columns of q).
    events : dict
        ``strike_pros``, ``strike_intact``, ``next_strike_pros`` (s).
    source : str
    """

    pt: tuple[np.ndarray, np.ndarray]
    pw: tuple[np.ndarray, np.ndarray]
    names: tuple[str, ...]
    events: dict
    source: str


def _interp(time: np.ndarray, q: np.ndarray, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    """Frames strictly inside (t0, t1) plus linearly interpolated end samples at exactly t0 and t1."""
    inside = (time > t0) & (time < t1)
    ts = np.concatenate([[t0], time[inside], [t1]])
    Q = np.column_stack([np.interp(ts, time, q[:, j]) for j in range(q.shape[1])])
    return ts, Q


def stride_from_result(result) -> StrideSamples:
    """Cut the first complete prosthesis-side stride of an :class:`~mocap_id.app.pipeline.AnalysisResult`."""
    side = result.domains.prosthesis_side
    other = "l" if side == "r" else "r"
    strides = result.strides.get(side, ())
    if not strides:
        raise ValidationError(f"{result.trial}: no complete stride of side {side}: too little data to fit a gait")
    st = strides[0]
    mid = [e.time for e in result.events.events
           if e.side == other and e.kind == "strike" and st.strike < e.time < st.next_strike]
    if not mid:
        raise ValidationError(f"{result.trial}: no {other} strike inside the {side} stride")
    q = np.asarray(result.q, float)
    if np.any(~np.isfinite(q)):
        keep = np.all(np.isfinite(q), axis=1)
        time, q = result.time[keep], q[keep]
    else:
        time = result.time
    ev = {"strike_pros": float(st.strike), "strike_intact": float(mid[0]), "next_strike_pros": float(st.next_strike)}
    return StrideSamples(pt=_interp(time, q, ev["strike_pros"], ev["strike_intact"]),
                         pw=_interp(time, q, ev["strike_intact"], ev["next_strike_pros"]),
                         names=tuple(result.names), events=ev, source=str(result.trial))


#: Analysis settings the stride is cut with (beyond the defaults). The gait fitted to it is the simulations'
#: reference (runs 1-5, their tests and the docs/VALIDATION.md figures), so it must not move when an analysis
#: default does: the strikes that bound the stride are the plates' 20 N crossings, the threshold the gait was
#: fitted with (the analysis default is now a per-plate threshold fitted to the noise, a few N, which moves the
#: strikes by 5-26 ms and the fitted gait with them: run 1 then diverges in its second pw step).
STRIDE_SETTINGS = {"plate_threshold_N": 20.0}


def sample_stride(path: str | Path | None = None, subject: str | Path | None = None) -> StrideSamples:
    """The stride of the bundled ``Gait.c3d`` (or another trial) through :func:`mocap_id.app.pipeline.analyze_file`."""
    import warnings

    from mocap_id import sample
    from mocap_id.app.pipeline import analyze_file
    from mocap_id.io.settings import AnalysisSettings

    path = sample.path("Gait.c3d") if path is None else path
    subject = sample.path("gait_subject.toml") if subject is None else subject
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reader's label/baseline warnings are about the plates, not q
        res = analyze_file(path, subject, settings=AnalysisSettings(**STRIDE_SETTINGS))
    return stride_from_result(res)


def fit_sample_gait(full: RigidModel, stride: StrideSamples | None = None, **kw) -> GaitFit:
    """Fit a gait for ``full`` to a stride (default: :func:`sample_stride`)."""
    stride = sample_stride() if stride is None else stride
    if tuple(stride.names) != tuple(full.names):
        raise ValidationError(f"stride coordinates {stride.names} do not match the model's {full.names}")
    notes = kw.pop("notes", f"fitted to one stride of {Path(stride.source).name} "
                            f"({stride.events['strike_pros']:.3f}-{stride.events['next_strike_pros']:.3f} s)")
    return fit_gait(full, {"pt": stride.pt, "pw": stride.pw}, notes=notes, **kw)
