"""Periodic orbits: the two-step Poincaré map, its fixed point and its eigenvalues
(docs/THEORY.md §Periodic orbits).

The Poincaré map P takes the post-impact state of step k to the post-impact state of step k + 2 (one pt and one
pw domain). The tools here are generic over any map ``P: R^n → R^n`` (:func:`fd_jacobian`,
:func:`fixed_point`, :func:`nontrivial_eigenvalues`); :class:`GaitSection` and :func:`step_map` wrap
:func:`~mocap_id.simulate.hybrid.simulate` as such a map on constraint-consistent coordinates.

Section coordinates (:class:`GaitSection`). A post-impact state of domain d has θ_f = 0, θ̇_f = 0 and J q̇ = 0
for the new stance foot, whose sole point is on the ground; walking is invariant to translation along x. What is
left is ``z = (base_rz, θ_a, θ̇_a)`` — the trunk pitch and the 6 actuated joint angles and velocities (13
numbers); the base position follows from putting the stance sole at (0, ground), the base and socket velocities
from J q̇ = 0. The image of P is one dimension smaller again: at a post-impact instant the *other* foot (the
previous stance foot) also rests on the ground, ``g(z) = 0`` (:meth:`GaitSection.other_sole_height`). So ∂P/∂z
has one eigenvalue that is zero by construction; :func:`nontrivial_eigenvalues` removes it exactly by
restricting ∂P/∂z to the tangent space of {g = 0} instead of guessing which small eigenvalue is "trivial".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import Anchor, Controller, Domain, consistent_state, sole_pose


class PoincareError(RuntimeError):
    """The step map could not be evaluated (the simulation stopped before completing its steps)."""


def fd_jacobian(f: Callable[[np.ndarray], np.ndarray], z: np.ndarray, *, step: float = 1e-6,
                central: bool = True, fz: np.ndarray | None = None) -> np.ndarray:
    """Finite-difference Jacobian ∂f/∂z.

    Parameters
    ----------
    f : callable
        R^n → R^m.
    z : ndarray, shape (n,)
    step : float
        Relative step: component i is perturbed by ``step · max(1, |z_i|)``. For central differences the
        truncation error is O(step²) and the rounding error O(ε_f / step), with ε_f the noise of f (for an
        integrated map: its tolerance); 1e-6 suits maps accurate to ~1e-12, use ~sqrt(ε_f) otherwise.
    central : bool
        Central (2n evaluations) or forward (n, reusing ``fz`` if given) differences.

    Returns
    -------
    ndarray, shape (m, n)
    """
    z = np.asarray(z, float)
    cols = []
    f0 = None if central else (np.asarray(f(z), float) if fz is None else np.asarray(fz, float))
    for i in range(z.size):
        hi = step * max(1.0, abs(z[i]))
        e = np.zeros_like(z)
        e[i] = hi
        if central:
            cols.append((np.asarray(f(z + e), float) - np.asarray(f(z - e), float)) / (2.0 * hi))
        else:
            cols.append((np.asarray(f(z + e), float) - f0) / hi)
    return np.column_stack(cols)


def nontrivial_eigenvalues(jac: np.ndarray, image_normals: np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues of ∂P/∂z with the directions that are zero by construction removed.

    If the image of P lies in a manifold {g(z) = 0} with normals ``image_normals`` (k, n) at the fixed point,
    the range of ∂P/∂z lies in the tangent space T (an orthonormal basis of the null space of the normals),
    so ∂P/∂z = T Tᵀ ∂P/∂z and its eigenvalues are those of Tᵀ (∂P/∂z) T plus k exact zeros.

    Returns
    -------
    ndarray, shape (n − k,)
        Complex eigenvalues, sorted by decreasing modulus.
    """
    jac = np.asarray(jac, float)
    A = jac
    if image_normals is not None:
        G = np.atleast_2d(np.asarray(image_normals, float))
        _, s, Vt = np.linalg.svd(G)
        rank = int(np.sum(s > s.max() * 1e-12)) if s.size else 0
        T = Vt[rank:].T
        A = T.T @ jac @ T
    ev = np.linalg.eigvals(A).astype(complex)
    return ev[np.argsort(-np.abs(ev), kind="stable")]


@dataclass(frozen=True)
class FixedPoint:
    """Result of :func:`fixed_point`.

    Attributes
    ----------
    z : ndarray, shape (n,)
        The fixed point found (or the last iterate).
    residual : float
        max |P(z) − z|.
    converged : bool
    iterations : int
        Newton iterations taken.
    history : tuple of float
        max |P(z) − z| at each iterate (the initial guess first).
    jacobian : ndarray, shape (n, n)
        ∂P/∂z at ``z`` (finite differences).
    eigenvalues : ndarray
        :func:`nontrivial_eigenvalues` of ``jacobian`` (with the image normals if given).
    """

    z: np.ndarray
    residual: float
    converged: bool
    iterations: int
    history: tuple[float, ...]
    jacobian: np.ndarray
    eigenvalues: np.ndarray

    @property
    def spectral_radius(self) -> float:
        """max |λ| of the non-trivial eigenvalues (< 1: locally exponentially stable)."""
        return float(np.max(np.abs(self.eigenvalues))) if self.eigenvalues.size else 0.0


def fixed_point(P: Callable[[np.ndarray], np.ndarray], z0: np.ndarray, *, tol: float = 1e-9, max_iter: int = 20,
                step: float = 1e-6, central: bool = True,
                image_normals: Callable[[np.ndarray], np.ndarray] | None = None) -> FixedPoint:
    """Newton's method on ``P(z) − z = 0`` with a finite-difference Jacobian, a minimum-norm least-squares step
    (so a neutral direction, eigenvalue 1, does not blow the step up) and a backtracking line search.

    Parameters
    ----------
    P : callable
        The map R^n → R^n.
    z0 : ndarray, shape (n,)
        Initial guess.
    tol : float
        Stop when max |P(z) − z| ≤ tol (in the units of z).
    max_iter : int
    step, central :
        Finite-difference settings (:func:`fd_jacobian`).
    image_normals : callable, optional
        ``z -> (k, n)`` normals of the manifold holding the image of P, for :func:`nontrivial_eigenvalues`.

    Returns
    -------
    FixedPoint
    """
    z = np.asarray(z0, float).copy()
    r = np.asarray(P(z), float) - z
    hist = [float(np.max(np.abs(r)))]
    it = 0
    jac = None
    while hist[-1] > tol and it < max_iter:
        jac = fd_jacobian(P, z, step=step, central=central, fz=r + z)
        # least squares: a neutral direction of P (an eigenvalue 1, e.g. a family of fixed points) makes
        # ∂P/∂z − I singular; the minimum-norm step then moves only along the directions that converge
        delta = np.linalg.lstsq(jac - np.eye(z.size), -r, rcond=1e-10)[0]
        lam, best = 1.0, None
        for _ in range(12):  # backtracking: accept the first step that reduces the residual
            zt = z + lam * delta
            try:
                rt = np.asarray(P(zt), float) - zt
            except PoincareError:  # the trial point does not complete its steps: shorten the step
                lam *= 0.5
                continue
            if np.all(np.isfinite(rt)) and np.max(np.abs(rt)) < hist[-1]:
                best = (zt, rt)
                break
            lam *= 0.5
        it += 1
        if best is None:
            break
        z, r = best
        hist.append(float(np.max(np.abs(r))))
        jac = None
    if jac is None:
        jac = fd_jacobian(P, z, step=step, central=central, fz=r + z)
    normals = image_normals(z) if image_normals is not None else None
    return FixedPoint(z=z, residual=hist[-1], converged=hist[-1] <= tol, iterations=it, history=tuple(hist),
                      jacobian=jac, eigenvalues=nontrivial_eigenvalues(jac, normals))


class GaitSection:
    """Post-impact states of domain ``d`` in coordinates ``z = (base_rz, θ_a, θ̇_a)`` (13,) (module docstring).

    Parameters
    ----------
    models : SystemModels
    d : Domain
        The domain the section's states start (pt or pw).
    ground_y : float
        Ground height (m).
    """

    def __init__(self, models: SystemModels, d: Domain, ground_y: float = 0.0):
        if not d.has_contact:
            raise ValueError("a gait section needs a walking domain (pt or pw)")
        rm = models.full
        self.models, self.domain, self.ground_y = models, d, float(ground_y)
        self._n = rm.nv
        self._rz = rm.index["base_rz"]
        self._bx, self._by = rm.index["base_x"], rm.index["base_y"]
        self._act = rm.actuated

    @property
    def dimension(self) -> int:
        """Dimension of z: 1 + 2 m (13)."""
        return 1 + 2 * self._act.size

    def to_coords(self, x: np.ndarray) -> np.ndarray:
        """z (13,) of a state x (24,) (the base position and socket coordinates are dropped)."""
        x = np.asarray(x, float)
        q, v = x[:self._n], x[self._n:]
        return np.concatenate([[q[self._rz]], q[self._act], v[self._act]])

    def from_coords(self, z: np.ndarray) -> np.ndarray:
        """The post-impact state (24,) of ``z``: stance sole point at (0, ground_y), θ_f = 0, J q̇ = 0."""
        z = np.asarray(z, float)
        k = self._act.size
        q = np.zeros(self._n)
        v = np.zeros(self._n)
        q[self._rz] = z[0]
        q[self._act] = z[1:1 + k]
        v[self._act] = z[1 + k:]
        p = sole_pose(self.models.full, q, self.domain.stance_side)  # base at the origin: a pure translation
        q[self._bx] -= p[0]
        q[self._by] += self.ground_y - p[1]
        # flat ground: the stance foot level at (0, ground_y); base_rz is then solved, so z[0] is a trivial
        # direction of the map (eigenvalue 0), as a foot tilt is not a state of a walker on flat ground
        level = Anchor(0.0, self.ground_y, 0.0)
        return consistent_state(self.models, self.domain, level, q, v)

    def other_sole_height(self, z: np.ndarray) -> float:
        """Height above the ground of the swing foot's sole point (m) at ``from_coords(z)``: 0 on the image
        of the two-step map (that foot was the previous stance foot)."""
        x = self.from_coords(z)
        return float(sole_pose(self.models.full, x[:self._n], self.domain.swing_side)[1] - self.ground_y)

    def image_normals(self, z: np.ndarray, step: float = 1e-7) -> np.ndarray:
        """(1, 13) gradient of :meth:`other_sole_height` (central differences), for
        :func:`nontrivial_eigenvalues`."""
        return fd_jacobian(lambda w: np.array([self.other_sole_height(w)]), z, step=step)


def step_map(models: SystemModels, controller: Controller, section: GaitSection, *, steps: int = 2,
             simulate_fn=None, **simulate_kwargs) -> Callable[[np.ndarray], np.ndarray]:
    """The ``steps``-step Poincaré map on ``section`` coordinates: ``z ↦ to_coords(final post-impact state)``.

    ``steps`` must be even so the map returns to ``section.domain`` (2: the two-step map). ``simulate_fn``
    defaults to :func:`~mocap_id.simulate.hybrid.simulate` (any function with its signature and result type
    will do); ``simulate_kwargs`` go to it (tolerances, gate …). Raises :class:`PoincareError` when a run does
    not complete.
    """
    if steps < 2 or steps % 2:
        raise ValueError(f"steps must be a positive even number, got {steps}")
    if simulate_fn is None:
        from mocap_id.simulate.hybrid import simulate as simulate_fn

    kwargs = dict(simulate_kwargs)
    kwargs.setdefault("ground_y", section.ground_y)

    def P(z):
        res = simulate_fn(models, controller, section.from_coords(z), section.domain, steps=steps, **kwargs)
        if not res.ok:
            raise PoincareError(f"step map: the simulation ended with {res.status!r}: {res.message}")
        return section.to_coords(res.final_state)

    return P
