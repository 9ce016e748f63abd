"""Validity of every frame's kinetics, per foot side (docs/FORMATS.md §Frame status).

A joint's net moment from the inverse dynamics depends only on the loads on the subtree below it: the hip, knee
and ankle torques of side ``s`` depend on foot ``s``'s ground reaction and on nothing else that is external. So
each side gets, per frame, a **load source** (``support``: "plate", "estimated" or "contact constraint", "swing")
and a **status**, "valid" or "invalid: <why>". A side's frame is invalid where its foot's load is not measured and
the estimate of it is not physical or not supported by the dynamics:

* the ground-reaction estimate cannot explain the base residual beyond the bound of
  :func:`mocap_id.dynamics.ground_estimate.unexplained` (5 % of body weight of force, 1 % of body weight × COM
  height of moment; Hicks et al. 2015, doi:10.1115/1.4029304): the sides whose feet were estimated in that frame
  are blamed (a plate and a swing foot are what was measured);
* the solved reaction pulls on the foot (negative normal force; only the two-sided contact constraints can);
* its centre of pressure lies outside the foot: beyond the heel–toe extent of the foot's landmarks by more than
  :data:`COP_MARGIN_M`.

Torques of invalid frames are NaN in the result tables and left out of peaks and gait-cycle curves
(:class:`mocap_id.app.result.AnalysisResult`).
"""

from __future__ import annotations

import warnings
from typing import Any, Mapping

import numpy as np

from mocap_id.dynamics.ground_estimate import unexplained
from mocap_id.dynamics.inverse import FullSystemID

#: m, how far beyond the heel or toe landmark a solved centre of pressure may lie before it counts as outside the
#: foot: the landmarks are marker positions projected to the sole, and the estimate's contact points are the
#: model's heel and toe, which are placed from the same markers via the segment lengths (differences of ~1 cm).
COP_MARGIN_M = 0.02
#: Centre of mass height in standing as a fraction of body height (Winter 2009, Biomechanics and Motor Control of
#: Human Movement, 4th ed., Table 4.1: ~0.55-0.57 for the whole body); scales the residual moment bound.
COM_HEIGHT_FRACTION = 0.55
STATUS_KEYS = ("plate", "estimated", "swing", "invalid")


def frame_validity(prepared: Any, full: FullSystemID, contact: Mapping[str, np.ndarray],
                   support: Mapping[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Per side, the frame status ("valid" or "invalid: …") and the ``contact_validity`` counts.

    Parameters
    ----------
    prepared : pipeline._Prepared
        The prepared trial (feet landmarks, subject, legs).
    full : FullSystemID
        The full-system inverse dynamics (its ``residual`` and solved ``contact`` wrenches).
    contact : mapping side -> bool ndarray (n,)
        Frames in which the foot's load was solved (estimated or contact-constrained).
    support : mapping side -> ndarray of str (n,)
        The load source per frame.

    Returns
    -------
    status : dict side -> ndarray of str, shape (n,)
    validity : dict side -> dict
        ``frames`` (solved frames), ``negative_normal_force`` and ``cop_outside_foot`` (counted over the frames
        reported valid: zero by construction, kept so readers see it), the same counts over all solved frames
        (``..._all_solved``), and ``min_normal_force_N`` over the valid solved frames.
    """
    legs = prepared.legs
    n = prepared.time.size
    weight = float(prepared.models.full.spec.total_mass * prepared.models.full.spec.gravity)
    com_h = COM_HEIGHT_FRACTION * float(prepared.subject.height_m)
    bad_res, why_res = unexplained(np.asarray(full.residual, float), weight, com_h)
    status = {s: np.full(n, "valid", dtype=object) for s in legs}
    validity: dict[str, Any] = {}
    for s in legs:
        on = np.asarray(contact[s], bool)
        why = np.full(n, "", dtype=object)
        w = full.contact.get(s)
        neg = np.zeros(n, bool)
        outside = np.zeros(n, bool)
        if w is not None:
            heel_x, toe_x = prepared.feet[s].heel[:, 0], prepared.feet[s].toe[:, 0]
            lo, hi = np.minimum(heel_x, toe_x) - COP_MARGIN_M, np.maximum(heel_x, toe_x) + COP_MARGIN_M
            fy = np.asarray(w.force[:, 1], float)
            cop = np.asarray(w.point[:, 0], float)
            with np.errstate(invalid="ignore"):
                neg = on & (fy < 0)
                outside = on & np.isfinite(cop) & ((cop < lo) | (cop > hi))
            for k in np.flatnonzero(neg):
                why[k] = f"negative normal force {fy[k]:.1f} N"
            for k in np.flatnonzero(outside & ~neg):
                why[k] = "centre of pressure outside the foot"
        unexpl = on & bad_res & (why == "")
        why[unexpl] = why_res[unexpl]
        bad = why != ""
        status[s] = np.where(bad, np.char.add("invalid: ", why.astype(str)), "valid").astype(object)
        good_on = on & ~bad
        fy_valid = (np.asarray(w.force[:, 1], float)[good_on] if w is not None else np.zeros(0))
        validity[s] = {"frames": int(on.sum()), "valid_frames": int(good_on.sum()),
                       "negative_normal_force": int((neg & ~bad).sum()),
                       "cop_outside_foot": int((outside & ~bad).sum()),
                       "negative_normal_force_all_solved": int(neg.sum()),
                       "cop_outside_foot_all_solved": int(outside.sum()),
                       "unexplained_residual_all_solved": int((on & bad_res).sum()),
                       "min_normal_force_N": float(fy_valid.min()) if fy_valid.size else None,
                       "counted_over": "frames whose torques are reported valid (the *_all_solved keys: every "
                                       "frame whose load was solved)",
                       "cop_margin_m": COP_MARGIN_M}
    return status, validity


def frame_status_counts(support: Mapping[str, np.ndarray], status: Mapping[str, np.ndarray]
                        ) -> dict[str, dict[str, int]]:
    """``summary.json`` ``frame_status``: per side, every frame counted once as "plate", "estimated" (estimated or
    contact-constrained), "swing" or "invalid" (invalid wins over the load source)."""
    out = {}
    for s, sup in support.items():
        sup = np.asarray(sup).astype(str)
        bad = ~np.char.equal(np.asarray(status[s]).astype(str), "valid")
        est = np.isin(sup, ("estimated", "contact constraint"))
        out[s] = {"plate": int(((sup == "plate") & ~bad).sum()), "estimated": int((est & ~bad).sum()),
                  "swing": int(((sup == "swing") & ~bad).sum()), "invalid": int(bad.sum())}
    return out


def frame_ranges(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index pairs of the runs of True in ``mask`` (inclusive)."""
    m = np.asarray(mask, bool).astype(np.int8)
    d = np.diff(np.concatenate([[0], m, [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), (np.flatnonzero(d == -1) - 1).tolist()))


def warn_invalid(source: str, time: np.ndarray, status: Mapping[str, np.ndarray], stacklevel: int = 3) -> None:
    """One warning naming the invalid frames per side (0-based analyzed frames, with their times)."""
    parts = []
    for s, st in status.items():
        bad = ~np.char.equal(np.asarray(st).astype(str), "valid")
        if not bad.any():
            continue
        runs = frame_ranges(bad)
        txt = ", ".join(f"{a}–{b} ({time[a]:.3f}–{time[b]:.3f} s)" if b > a else f"{a} ({time[a]:.3f} s)"
                        for a, b in runs[:8])
        if len(runs) > 8:
            txt += f" and {len(runs) - 8} more run(s)"
        reasons = sorted({str(x).split(": ", 2)[1].split(":")[0] for x in np.asarray(st)[bad]})
        parts.append(f"{s}: {int(bad.sum())} frame(s) {txt} [{'; '.join(reasons)}]")
    if parts:
        warnings.warn(f"trial '{source}': torques not reported (NaN) where a foot's ground reaction is not "
                      "supported — " + "; ".join(parts) + " (tables/frame_status.csv says why per frame)",
                      stacklevel=stacklevel)
