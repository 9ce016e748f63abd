"""Contact validity of a flat-foot single-support simulation (docs/THEORY.md §Impacts and flat foot,
§Pitfalls 8).

The walking domains hold the stance foot with **two-sided** holonomic constraints, so the simulation never
fails by itself: it will "walk" with the ground pulling the foot down, the centre of pressure far outside the
sole or the swing foot under the floor. These checks are the real pass/fail criteria, evaluated at every
recorded sample and reported with counts and worst values — never clipped or hidden:

- normal force of the stance foot ``F_y > 0`` (the ground can only push);
- friction ``|F_x| ≤ μ F_y`` (μ = 0.6 by default, docs/FORMATS.md §Defaults);
- centre of pressure inside the sole: ``COP = sole point + M_z / F_y`` along the ground, between the heel and
  toe x (else the foot would roll about its heel or toe);
- swing-foot clearance: no point of the swing sole (heel, toe) below the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import Domain

FRICTION_DEFAULT = 0.6  # docs/FORMATS.md §Defaults
#: Depth (m) below which a swing-sole point counts as under the ground: far above constraint drift and event
#: tolerances (~1e-9 m), far below a real scuff (mm).
PENETRATION_TOL = 1e-6


@dataclass(frozen=True)
class ContactReport:
    """Per-sample contact quantities of one domain and their summary.

    Attributes
    ----------
    normal_force : ndarray, shape (n,)
        Stance-foot F_y (N).
    tangential_force : ndarray, shape (n,)
        Stance-foot F_x (N).
    friction_ratio : ndarray, shape (n,)
        |F_x| / F_y where F_y > 0, else NaN.
    cop_x : ndarray, shape (n,)
        Centre of pressure x (m, world) where F_y > 0, else NaN.
    heel_x, toe_x : ndarray, shape (n,)
        Stance heel and toe x (m, world).
    cop_margin : ndarray, shape (n,)
        Signed distance of the COP inside the sole, min(COP − heel, toe − COP) (m); < 0 outside; NaN where
        F_y ≤ 0.
    clearance : ndarray, shape (n,)
        Lowest swing-sole point (heel or toe) above the ground (m).
    mu : float
    penetration_tol : float
    n_tension, n_slip, n_cop_outside, n_penetration : int
        Samples with F_y ≤ 0, with |F_x| > μ F_y (and F_y > 0), with the COP outside the sole (and F_y > 0),
        with clearance < −penetration_tol.
    """

    normal_force: np.ndarray
    tangential_force: np.ndarray
    friction_ratio: np.ndarray
    cop_x: np.ndarray
    heel_x: np.ndarray
    toe_x: np.ndarray
    cop_margin: np.ndarray
    clearance: np.ndarray
    mu: float
    penetration_tol: float
    n_tension: int
    n_slip: int
    n_cop_outside: int
    n_penetration: int

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.normal_force.size)

    @property
    def n_invalid(self) -> int:
        """Samples that break at least one condition."""
        bad = (self.normal_force <= 0.0) | (self.friction_ratio > self.mu) | (self.cop_margin < 0.0) | (
            self.clearance < -self.penetration_tol)
        return int(np.count_nonzero(bad))

    @property
    def ok(self) -> bool:
        """True when no sample breaks a condition."""
        return self.n_invalid == 0

    @property
    def min_normal_force(self) -> float:
        """Smallest stance-foot F_y over the samples, N (NaN if none)."""
        return float(np.min(self.normal_force)) if self.n_samples else np.nan

    @property
    def max_friction_ratio(self) -> float:
        """Worst |F_x|/F_y over samples with F_y > 0 (NaN if none)."""
        r = self.friction_ratio[np.isfinite(self.friction_ratio)]
        return float(np.max(r)) if r.size else np.nan

    @property
    def min_cop_margin(self) -> float:
        """Worst COP margin (m; most negative = furthest outside), over samples with F_y > 0."""
        r = self.cop_margin[np.isfinite(self.cop_margin)]
        return float(np.min(r)) if r.size else np.nan

    @property
    def min_clearance(self) -> float:
        """Lowest swing-sole clearance over the samples, m (NaN if none)."""
        return float(np.min(self.clearance)) if self.n_samples else np.nan

    def summary(self) -> dict:
        """Counts and worst values as plain numbers."""
        return {"n_samples": self.n_samples, "n_invalid": self.n_invalid, "n_tension": self.n_tension,
                "n_slip": self.n_slip, "n_cop_outside": self.n_cop_outside, "n_penetration": self.n_penetration,
                "min_normal_force_N": self.min_normal_force, "max_friction_ratio": self.max_friction_ratio,
                "min_cop_margin_m": self.min_cop_margin, "min_clearance_m": self.min_clearance, "mu": self.mu}


def contact_validity(models: SystemModels, d: Domain, q: np.ndarray, F: np.ndarray, ground_y: float, *,
                     mu: float = FRICTION_DEFAULT, penetration_tol: float = PENETRATION_TOL) -> ContactReport:
    """Check contact validity at every sample of a walking domain.

    Parameters
    ----------
    models : SystemModels
    d : Domain
        A walking domain (pt or pw).
    q : ndarray, shape (n, 12)
        Configurations.
    F : ndarray, shape (n, 6)
        Constraint wrenches from the KKT solve: stance foot (F_x, F_y, M_z at the sole point, world axes, on the
        foot by the ground), then the socket rows (unused here).
    ground_y : float
        Ground height (m).
    mu : float
        Friction coefficient (default 0.6, docs/FORMATS.md §Defaults).
    penetration_tol : float
        Depth (m) tolerated before a swing-sole point counts as under the ground.
    """
    if not d.has_contact:
        raise ValueError("contact validity needs a walking domain (pt or pw)")
    q = np.atleast_2d(np.asarray(q, float))
    F = np.atleast_2d(np.asarray(F, float))
    if F.shape[0] != q.shape[0] or F.shape[1] < 3:
        raise ValueError(f"F must be (n, 6) matching q (n, 12); got {F.shape} and {q.shape}")
    rm = models.full
    data = rm.data()
    ids = [rm.frame_id[f"foot_{d.stance_side}_{p}"] for p in ("sole", "heel", "toe")]
    sw = [rm.frame_id[f"foot_{d.swing_side}_{p}"] for p in ("heel", "toe")]
    n = q.shape[0]
    P = np.empty((n, 3, 2))
    clear = np.empty(n)
    for k in range(n):
        pin.forwardKinematics(rm.model, data, q[k])
        for j, fid in enumerate(ids):
            P[k, j] = pin.updateFramePlacement(rm.model, data, fid).translation[:2]
        clear[k] = min(pin.updateFramePlacement(rm.model, data, fid).translation[1] for fid in sw) - ground_y
    fx, fy, mz = F[:, 0], F[:, 1], F[:, 2]
    push = fy > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(push, np.abs(fx) / fy, np.nan)
        cop = np.where(push, P[:, 0, 0] + mz / fy, np.nan)
    heel, toe = P[:, 1, 0], P[:, 2, 0]
    margin = np.where(push, np.minimum(cop - heel, toe - cop), np.nan)
    return ContactReport(normal_force=fy.copy(), tangential_force=fx.copy(), friction_ratio=ratio, cop_x=cop,
                         heel_x=heel, toe_x=toe, cop_margin=margin, clearance=clear, mu=float(mu),
                         penetration_tol=float(penetration_tol), n_tension=int(np.count_nonzero(~push)),
                         n_slip=int(np.count_nonzero(push & (ratio > mu))),
                         n_cop_outside=int(np.count_nonzero(push & (margin < 0.0))),
                         n_penetration=int(np.count_nonzero(clear < -penetration_tol)))
