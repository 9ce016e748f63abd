"""Known answer for the fitted defaults (issue 12 item 4, "what it must show"): a model-consistent running-like
trial with impacts (mocap_id.synthetic.running: markers at 1 kHz, plates at 10 kHz, a ~1.3 g impact of 4 ms
after each double support, the ground reactions solved from the motion by the model's own inverse dynamics).
With the defaults fitted to the data (window or Butterworth cut-off by residual analysis, plate threshold from
the plates' noise) the hip, knee and ankle moments come back close to the truth; the old fixed defaults (0.05 s
window or 6 Hz, 20 N) average the impact away and are measurably worse."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mocap_id.app.pipeline import analyze_trial
from mocap_id.io.definitions import load_models
from mocap_id.io.settings import AnalysisSettings
from mocap_id.synthetic.running import running_like_trial
from mocap_id.synthetic.trials import synthetic_trial

OLD = {"window_s": 0.05, "plate_threshold_N": 20.0}  # the fixed defaults before the fit


@pytest.fixture(scope="module")
def run():
    st = running_like_trial(load_models(), rate_hz=1000.0, analog_rate_hz=10000.0)
    # the frames every stance foot of which is on a plate (the kinetics measured, not estimated)
    on = {s: np.zeros(st.time.size, bool) for s in ("l", "r")}
    for f in st.footfalls:
        if f.plate:
            on[f.side] |= (st.time >= f.strike_s) & (st.time < f.off_s)
    measured = np.all([~st.stance[s] | on[s] for s in ("l", "r")], axis=0) & (on["l"] | on["r"])

    def rms(**settings) -> tuple[dict[str, float], dict]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the smoothing warnings of the old defaults are the point here
            res = analyze_trial(st.trial, None, None, AnalysisSettings(marker_map=st.marker_map, **settings))
        idx = [res.full.actuated.index(j) for j in st.actuated]
        err = (res.full.u[:, idx] - st.u)[measured]
        return dict(zip(st.actuated, np.sqrt(np.mean(err ** 2, axis=0)))), res.metadata

    return st, measured, rms


def _by_kind(r: dict[str, float]) -> dict[str, float]:
    """Worst side per joint kind, N·m RMS."""
    return {k: max(v for j, v in r.items() if j.startswith(k)) for k in ("hip", "knee", "ankle")}


def test_the_trial_has_impacts_and_measured_stances(run):
    st, measured, _ = run
    assert measured.sum() > 1000  # two plate stances of ~0.67 s at 1 kHz
    plain = synthetic_trial(st.models, duration_s=2.6, rate_hz=1000.0, analog_rate_hz=1000.0, stance_fraction=0.55,
                            load_cell=False)  # the same gait without the impacts
    extra = np.nansum([st.contact[s].force[:, 1] - plain.contact[s].force[:, 1] for s in ("l", "r")], axis=0)
    W = st.models.full.spec.total_mass * st.models.full.spec.gravity
    assert extra.max() > 1.0 * W  # each impact adds over a body weight of vertical force (seen 1.25)...
    # ... for a few ms: the frames above half of it, over the trial's impacts (Gaussian of σ = 4 ms: ~5 ms each)
    n_impacts = len([f for f in st.footfalls if 0 < f.strike_s < st.time[-1] - 0.1])
    assert (extra > 0.5 * extra.max()).sum() <= 7 * n_impacts
    assert st.design.quality["impacts"]["harmonics"] > 100  # the 4 ms Gaussian needs its high harmonics


def test_fitted_defaults_recover_the_true_moments_and_the_old_ones_do_not(run):
    _, _, rms = run
    fit, md = rms()
    old, _ = rms(**OLD)
    assert md["derivatives"]["method"] == "window" and "fitted" in md["derivatives"]
    assert all(v == 2.0 for v in md["ground_reactions"]["threshold_N"].values())  # noise-free plates: the floor
    fit, old = _by_kind(fit), _by_kind(old)
    # bounds about twice the errors seen (hip 0.97, knee 0.24, ankle 0.25 N·m RMS): what remains is the fitted
    # 5-sample window's averaging of a 4 ms impact, which the same window applied to the ground reactions does
    # not undo exactly (the dynamics are nonlinear in the motion); against 9.5 / 7.0 / 7.8 with the old defaults
    assert fit["hip"] < 2.0 and fit["knee"] < 0.5 and fit["ankle"] < 0.5, fit
    assert all(old[k] > 5.0 for k in old), old  # the impact is averaged away (seen 7-9.5 N·m)
    assert all(old[k] > 5 * fit[k] for k in old), (old, fit)  # seen 10x (hip) to 30x (knee, ankle)


def test_fitted_butterworth_and_the_plate_threshold_each_matter(run):
    _, _, rms = run
    bw, md = rms(derivative="butterworth")
    bw6, _ = rms(derivative="butterworth", cutoff_hz=6.0, plate_threshold_N=20.0)
    _, md20 = rms(derivative="butterworth", plate_threshold_N=20.0)
    bw, bw6 = _by_kind(bw), _by_kind(bw6)
    assert md["derivatives"]["cutoff_hz"] > 100.0  # the fit keeps the impact's band (seen 400 Hz)
    # twice the seen 0.18 / 0.07 / 0.08 N·m: the block average of ten 10-kHz plate samples per frame against
    # the truth at the frame instant, and the filter's small loss at the impact
    assert bw["hip"] < 0.4 and bw["knee"] < 0.15 and bw["ankle"] < 0.16, bw
    assert all(bw6[k] > 8.0 for k in bw6), bw6  # the classic 6 Hz (seen 10-11.6 N·m)
    # the fixed 20 N cuts the first and last milliseconds of each contact: the leading foot's load rises from 0
    # as a quintic smoothstep (~ s^3 at first) over the 61 ms double support, so 20 N is reached after 5.0-5.5 ms
    # and left 6.4 ms before the off (50-64 samples at 10 kHz; the data set: 57 and 71), the fitted 2 N
    # after (2 / 20)^(1/3) = 0.46 of that (23-29 samples). (The moments barely show it here: in those frames
    # the foot's load is estimated instead.)
    st = run[0]
    truth = {f.plate: (f.strike_s, f.off_s) for f in st.footfalls if f.plate}
    lost = {}
    for key, meta in (("fitted", md), ("20 N", md20)):
        lost[key] = [(a["start_s"] - truth[a["plate"]][0], truth[a["plate"]][1] - a["end_s"])
                     for a in meta["ground_reactions"]["assignment"]]
    assert len(lost["fitted"]) == len(lost["20 N"]) == 2
    for (f0, f1), (x0, x1) in zip(lost["fitted"], lost["20 N"]):
        assert 0 < f0 < 0.0035 and 0 < f1 < 0.0035  # s; seen 2.3-3.0 ms
        assert x0 > 0.0045 and x1 > 0.0055  # s; seen 5.0-6.4 ms
        # the cube-root law between the two levels, within a sample or two of the 10 kHz crossings
        assert f0 == pytest.approx(0.1 ** (1 / 3) * x0, abs=2e-4) and f1 == pytest.approx(0.1 ** (1 / 3) * x1,
                                                                                          abs=2e-4)
