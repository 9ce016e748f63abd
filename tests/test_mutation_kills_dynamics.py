"""Fast tests that kill mutants benchmarks/mutation.py found alive in the dynamics modules: each asserts an
independent value (a documented rule or a hand-computed answer), not the code's own output."""

from __future__ import annotations

import numpy as np

from mocap_id.dynamics.inverse import full_system_id
from mocap_id.io.definitions import load_models
from mocap_id.synthetic.trials import synthetic_trial


def test_double_support_estimate_splits_the_vertical_load_by_the_given_shares():
    """With both feet off the plates the estimate's documented rule pulls the vertical load toward the
    smooth-transition shares, Fy_l / (Fy_l + Fy_r) → s_l / (s_l + s_r) (docs/FORMATS.md §Settings,
    ``ground_reactions_off_plates = "estimate"``; a soft row, weighted 1e-2 against the dynamics). On the model's
    own motion, shares 0.8 / 0.2 must give the left foot a larger part of the vertical load than 0.2 / 0.8 in
    every double-support frame, reach 80 % within 0.01 where the dynamics allow it, and 20 % the other way."""
    st = synthetic_trial(load_models())
    both = st.stance["l"] & st.stance["r"]
    contact = {s: both for s in ("l", "r")}
    frac = {}
    for sl in (0.8, 0.2):
        share = {"l": np.where(both, sl, 1.0), "r": np.where(both, 1.0 - sl, 1.0)}
        es = full_system_id(st.models.full, st.q, st.v, st.a, contact=contact, share=share, off_plates="estimate")
        fl, fr = es.contact["l"].force[both, 1], es.contact["r"].force[both, 1]
        frac[sl] = fl / (fl + fr)
    assert both.sum() > 20
    assert np.all(frac[0.8] >= frac[0.2] - 1e-9) and np.median(frac[0.8] - frac[0.2]) > 0.1
    assert np.min(np.abs(frac[0.8] - 0.8)) < 0.01 and np.min(np.abs(frac[0.2] - 0.2)) < 0.01
