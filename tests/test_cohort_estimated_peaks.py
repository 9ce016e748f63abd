"""The cohort report treats peaks on estimated frames explicitly (issue 12 item 2): marked per trial, left out of
the subject means with a count, marked when every trial's peak is estimated; the batch record's means alike."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from mocap_id.io.cohort_folder import CohortData, TrialSide
from mocap_id.report.cohort import peak_subject_rows, peak_trial_rows


def _data() -> CohortData:
    # S1: three trials, the second's knee_r max on an estimated frame; S2: one trial, both peaks estimated
    rows = []
    for sid, trial, kmax, est_max, est_min in (("S1", "t1", 1.0, False, False), ("S1", "t2", 5.0, True, False),
                                               ("S1", "t3", 2.0, False, False), ("S2", "t1", 3.0, True, True)):
        rows.append({"subject_id": sid, "trial": trial, "knee_r_max_Nm": 70 * kmax, "knee_r_min_Nm": -10.0,
                     "knee_r_max_Nm_per_kg": kmax, "knee_r_min_Nm_per_kg": -0.5,
                     "knee_r_max_from_estimated": est_max, "knee_r_min_from_estimated": est_min})
    df = pd.DataFrame(rows)
    records = [{"subject_id": r["subject_id"], "stem": r["trial"], "status": "ok"} for r in rows]
    sides = {(r["subject_id"], r["trial"]): TrialSide("r", False) for r in rows}
    return CohortData(Path("."), {"trials": records}, df, pd.DataFrame(), sides)


def test_trial_rows_mark_the_estimated_peaks():
    rows = {(r[0], r[1]): r for r in peak_trial_rows(_data())}
    assert rows[("S1", "t2")][4:] == ["350 (est.)", "-10", "5 (est.)", "-0.5"]
    assert rows[("S1", "t1")][4:] == ["70", "-10", "1", "-0.5"]
    assert rows[("S2", "t1")][4:] == ["210 (est.)", "-10 (est.)", "3 (est.)", "-0.5 (est.)"]


def test_subject_means_leave_estimated_peaks_out_and_say_how_many():
    rows = {r[0]: r for r in peak_subject_rows(_data())}
    s1 = rows["S1"]
    assert s1[3] == "3 (1 est.)"
    assert s1[4] == "105" and s1[6] == "1.5"  # mean of t1 and t3 (70, 140 N·m; 1, 2 N·m/kg), not of all three
    assert s1[5] == "-10" and s1[7] == "-0.5"  # the minima are all measured: all three
    s2 = rows["S2"]  # every peak estimated: their mean, marked, rather than an empty cell
    assert s2[3] == "1 (1 est.)" and s2[4] == "210 (est.)" and s2[7] == "-0.5 (est.)"
