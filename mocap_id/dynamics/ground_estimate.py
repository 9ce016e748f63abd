"""Ground reactions of feet that no plate measures, estimated within physics (docs/THEORY.md §Pipeline item 5).

The paper's contact-constraint solve (:func:`mocap_id.dynamics.inverse.full_system_id` with ``contact``) makes a
foot with no plate under it carry whatever wrench zeroes the floating-base rows of the full-system inverse
dynamics. It is exact for model-consistent data, but the constraints are two-sided: on real recordings the solved
wrench can pull on the foot or put its centre of pressure metres outside the sole. This module solves, per frame,
a small quadratic programme instead:

* **Unknowns**: a contact force at the heel and at the toe of each unmeasured stance foot (the model's sole points
  ``foot_<s>_heel`` and ``foot_<s>_toe``). In the sagittal plane the friction cone |Fx| ≤ μ Fy is exactly the
  cone spanned by the two generators (+μ, 1) and (−μ, 1), so each point force is ``c₊ (μ, 1) + c₋ (−μ, 1)`` with
  ``c₊, c₋ ≥ 0``. Normal force ≥ 0, friction inside the cone (μ = 0.6, :data:`FRICTION_COEFFICIENT`, the
  friction coefficient of the control and simulation defaults, docs/FORMATS.md §Defaults) and a centre of
  pressure between heel and toe are then all one condition: every coefficient is non-negative.
* **Objective**: explain the base residual ``b`` (the 3 floating-base rows the measured loads leave, about the
  base origin) as well as possible, ``‖S (A c − b)‖²`` with forces in units of body weight and moments in body
  weight × 1 m (:data:`MOMENT_LENGTH_M`: a CoP error of a few cm under body weight weighs like a few % of body
  weight of force). In double support with both feet estimated, the split is underdetermined (3 base rows, 8
  coefficients) and follows two documented rules, both weighted far below the base rows so that the dynamics
  come first: the vertical load follows Ren, Jones & Howard's smooth-transition assumption (2008, J Biomech
  41:2750–2759, doi:10.1016/j.jbiomech.2008.06.001; the cosine share the caller passes, the pipeline's
  ``transition_share``), ``s_b Fy_a − s_a Fy_b = 0`` with weight :data:`SHARE_WEIGHT` (0.01), and the rest of the
  split (horizontal forces, centres of pressure) is the **minimum effort** one: the squared net moments of the
  actuated joints, in body weight × 1 m, weight :data:`EFFORT_WEIGHT` (0.001). Joint moments are affine in the
  contact forces (the generalized force of each generator is ``Jᵀ`` of a unit force), so this stays a
  least-squares problem. On real walking it gives the leading foot braking and the trailing foot propelling; a
  proportional split of the horizontal force as well (tried first) made both feet push forward and doubled the
  hip moments of Gait.c3d's double support (±2.4 N·m/kg). A last term of weight :data:`NORM_WEIGHT` (1e-5) on
  the coefficients makes the heel/toe split of the friction unique. In single support these terms only choose
  among wrenches that explain the base rows equally: they move the residual by ~1e-3 N and the torques of the
  shipped synthetic sample by ≤ 1.4e-4 N·m relative to the constraint solve.
* **Solver**: with only non-negativity constraints the QP is a non-negative least-squares problem, solved exactly
  (finite active-set steps, no tolerance to tune) by ``scipy.optimize.nnls`` (Lawson & Hanson 1974). scipy
  suffices: the problems have 4 or 8 unknowns and at most 3 + 6 + 1 + 8 rows, and a general QP solver (OSQP) would add a
  dependency and an iteration tolerance for nothing.

What the physics cannot explain stays in the base residual and is reported per frame
(:attr:`GroundEstimate.residual`); :func:`unexplained` applies the documented bound that makes a frame invalid.
Where the constraint solve's wrench is physical (single support, COP on the sole, pushing, inside the cone) the
estimate finds the same wrench (to the ~1e-3 N bias above), because both then zero the residual and single
support has only one such wrench.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from mocap_id.dynamics.planar import TreeKinematics, point_wrench_generalized
from mocap_id.model.tree import PlanarTree

#: Friction coefficient of the friction cone, μ (docs/FORMATS.md §Defaults "control": the same 0.6).
FRICTION_COEFFICIENT = 0.6
#: Length that turns a residual moment into a force for the objective, m (moments in body weight × 1 m).
MOMENT_LENGTH_M = 1.0
#: Weight of the smooth-transition rows relative to the residual rows (dimensionless).
SHARE_WEIGHT = 1e-2
#: Weight of the minimum-effort rows: the actuated joints' net moments in body weight × 1 m (dimensionless).
EFFORT_WEIGHT = 1e-3
#: Weight of the rows on the coefficients themselves, in body weight (dimensionless): makes the solution unique.
NORM_WEIGHT = 1e-5
#: An estimated foot's frame is invalid where the unexplained residual force exceeds this fraction of body weight
#: (Hicks et al. 2015, J Biomech Eng 137:020905, doi:10.1115/1.4029304: residual forces within 5 % of the peak
#: external force; with no plate, body weight stands in for the peak).
RESIDUAL_FORCE_FRACTION = 0.05
#: ... or the unexplained residual moment exceeds this fraction of body weight × centre-of-mass height (the same
#: source: residual moments within 1 % of COM height × peak external force).
RESIDUAL_MOMENT_FRACTION = 0.01


@dataclass(frozen=True)
class GroundEstimate:
    """Per-frame estimate of the unmeasured feet's ground reactions.

    Attributes
    ----------
    wrench : ndarray, shape (n, n_feet, 3)
        Per foot (in the order of ``feet`` given to :func:`estimate_contacts`): (Fx, Fy) in N, world axes, and the
        moment about the foot's sole point in N·m; zero where the foot is not estimated.
    heel, toe : ndarray, shape (n, n_feet, 2)
        The point forces at the heel and toe, N, world axes.
    cop : ndarray, shape (n, n_feet, 2)
        m, the centre of pressure: the point of the heel–toe segment about which the two point forces have no
        moment (NaN where the foot is not estimated or carries no load).
    residual : ndarray, shape (n, 3)
        What the estimate leaves of the base rows: (Fx, Fy) N, Mz N·m about the base origin (where nothing is
        estimated it is the base rows themselves).
    """

    wrench: np.ndarray
    heel: np.ndarray
    toe: np.ndarray
    cop: np.ndarray
    residual: np.ndarray


def estimate_contacts(tree: PlanarTree, kin: TreeKinematics, tau0: np.ndarray, base: np.ndarray,
                      joints: np.ndarray, feet: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]],
                      active: np.ndarray, share: np.ndarray, weight_N: float,
                      mu: float = FRICTION_COEFFICIENT) -> GroundEstimate:
    """Contact forces at heel and toe of the ``active`` feet that best explain the base rows (module docstring).

    Parameters
    ----------
    tree : PlanarTree
        The full model's tree.
    kin : TreeKinematics
        Its forward kinematics over the n frames.
    tau0 : ndarray, shape (n, nj)
        Generalized forces of the inverse dynamics with the measured loads only (base rows: what the unmeasured
        feet must supply, N and N·m about the base origin; joint rows: net joint moments, N·m).
    base : ndarray of int, shape (3,)
        Indices of the floating-base coordinates (x, y, rz) in ``tau0``.
    joints : ndarray of int
        Indices of the actuated joints (their squared moments are the minimum-effort term).
    feet : list of (joint, heel_local, toe_local, sole_local)
        Per foot: the foot body's joint index and its heel, toe and sole points in that joint's frame, m.
    active : bool ndarray, shape (n, n_feet)
        Frames in which each foot is estimated.
    share : ndarray, shape (n, n_feet)
        Smooth-transition load share of each foot (used where two feet are active), in (0, 1].
    weight_N : float
        Body weight, N (scales the objective).
    mu : float
        Friction coefficient.

    Returns
    -------
    GroundEstimate
    """
    n, nf = active.shape
    heel = np.zeros((n, nf, 2))
    toe = np.zeros((n, nf, 2))
    W = np.zeros((n, nf, 3))
    cop = np.full((n, nf, 2), np.nan)
    b = tau0[:, base]
    res = np.array(b, dtype=float, copy=True)
    gen = np.array([[mu, 1.0], [-mu, 1.0]])  # friction-cone generators (fx, fy)
    zero = np.zeros(n)
    pts, cols = [], []
    for j, h, t, s_ in feet:
        ph, pt, ps = kin.point(j, h), kin.point(j, t), kin.point(j, s_)
        pts.append((ph, pt, ps))
        c = []  # (n, nj) generalized force of a unit coefficient: heel+, heel-, toe+, toe-
        for p in (ph, pt):
            for gx, gy in gen:
                c.append(point_wrench_generalized(tree, kin, j, np.column_stack([zero + gx, zero + gy]), p, zero))
        cols.append(np.stack(c, axis=2))  # (n, nj, 4)
    scale_b = np.array([1.0, 1.0, 1.0 / MOMENT_LENGTH_M]) / weight_N
    scale_t = 1.0 / (weight_N * MOMENT_LENGTH_M)
    for k in np.flatnonzero(active.any(axis=1)):
        on = np.flatnonzero(active[k])
        m = on.size
        G = np.concatenate([cols[f][k] for f in on], axis=1)  # (nj, 4 m)
        A = G[base]
        rows = [A * scale_b[:, None], EFFORT_WEIGHT * G[joints] * scale_t]
        rhs = [b[k] * scale_b, EFFORT_WEIGHT * tau0[k, joints] * scale_t]
        if m == 2:  # smooth transition of the vertical load: s_b Fy_a − s_a Fy_b = 0
            sa, sb = share[k, on[0]], share[k, on[1]]
            tot = sa + sb
            S = np.zeros((1, 4 * m))
            S[0, :4] = sb / tot
            S[0, 4:] = -sa / tot
            rows.append(SHARE_WEIGHT * S / weight_N)
            rhs.append(np.zeros(1))
        rows.append(NORM_WEIGHT * np.eye(4 * m) / weight_N)
        rhs.append(np.zeros(4 * m))
        c, _ = nnls(np.vstack(rows), np.concatenate(rhs))  # coefficients: N of normal force per generator
        res[k] = b[k] - A @ c
        for i, f in enumerate(on):
            ch = c[4 * i:4 * i + 4]
            fh = gen.T @ ch[:2]
            ft = gen.T @ ch[2:]
            heel[k, f], toe[k, f] = fh, ft
            ph, pt, ps = pts[f][0][k], pts[f][1][k], pts[f][2][k]
            F = fh + ft
            rh, rt = ph - ps, pt - ps
            M = rh[0] * fh[1] - rh[1] * fh[0] + rt[0] * ft[1] - rt[1] * ft[0]
            W[k, f] = (F[0], F[1], M)
            d = pt - ph  # zero moment about heel + u d: u (d × f_h + d × f_t) = d × f_t
            dh, dt = d[0] * fh[1] - d[1] * fh[0], d[0] * ft[1] - d[1] * ft[0]
            if dh + dt > 1e-9 * weight_N:
                cop[k, f] = ph + (dt / (dh + dt)) * d
    return GroundEstimate(wrench=W, heel=heel, toe=toe, cop=cop, residual=res)


def unexplained(residual: np.ndarray, weight_N: float, com_height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Frames whose residual exceeds the documented bounds, and why.

    Parameters
    ----------
    residual : ndarray, shape (n, 3)
        (Fx, Fy) N, Mz N·m: what the estimate leaves unexplained.
    weight_N : float
        Body weight, N.
    com_height_m : float
        Height of the centre of mass in standing, m (e.g. 0.55 × body height).

    Returns
    -------
    bad : bool ndarray, shape (n,)
        ``|F_res| > RESIDUAL_FORCE_FRACTION × weight`` or ``|M_res| > RESIDUAL_MOMENT_FRACTION × weight ×
        com_height``.
    why : ndarray of str, shape (n,)
        Empty where not bad, else a phrase with the numbers.
    """
    f_lim = RESIDUAL_FORCE_FRACTION * weight_N
    m_lim = RESIDUAL_MOMENT_FRACTION * weight_N * com_height_m
    fr = np.hypot(residual[:, 0], residual[:, 1])
    mr = np.abs(residual[:, 2])
    bad_f, bad_m = fr > f_lim, mr > m_lim
    why = np.full(residual.shape[0], "", dtype=object)
    for k in np.flatnonzero(bad_f | bad_m):
        parts = []
        if bad_f[k]:
            parts.append(f"residual force {fr[k]:.0f} N > {f_lim:.0f} N")
        if bad_m[k]:
            parts.append(f"residual moment {mr[k]:.0f} N·m > {m_lim:.1f} N·m")
        why[k] = "estimate cannot explain the dynamics: " + ", ".join(parts)
    return bad_f | bad_m, why.astype(str)
