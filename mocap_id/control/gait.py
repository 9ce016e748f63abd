"""Gait parameters of the two-domain prosthesis walking controller (paper Sec. IV-B).

A :class:`Gait` holds, for each domain ``pt`` (prosthesis stance) and ``pw`` (prosthesis swing), a
:class:`DomainGait`: the Bézier coefficients α of the five relative-degree-2 outputs, the hip-velocity target
v_hip of the relative-degree-1 output, and the start/end values δp⁺, δp⁻ of the linearized hip position that
define the phase τ (paper eq. 22). Output rows, in order, are :data:`mocap_id.control.outputs.Y2_NAMES`:
stance calf, stance hip, non-stance hip, non-stance knee, non-stance ankle (rad).

``to_dict`` / ``from_dict`` use plain Python types only (floats, lists, strings), so the io layer can write and
read them as TOML; keys carry their units (``v_hip_m_s``, ``p_plus_m``, ``p_minus_m``; α in rad).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mocap_id._validate import number, reject_unknown
from mocap_id.errors import MissingFieldError, ValidationError

N_Y2 = 5
Y2_NAMES = ("stance_calf", "stance_hip", "nonstance_hip", "nonstance_knee", "nonstance_ankle")
DOMAINS = ("pt", "pw")
DEFAULT_DEGREE = 6   # docs/FORMATS.md §Defaults: the paper's "6th order" Bézier
DEFAULT_EPS = 10.0   # docs/FORMATS.md §Defaults: FROST / DURUS ε, 1/s
MIN_PHASE_SPAN_M = 1e-6  # |δp⁻ − δp⁺| below this makes τ = (δp − δp⁺)/(δp⁻ − δp⁺) meaningless


def _finite(x: Any, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not math.isfinite(x):
        raise ValidationError(f"{what} must be a finite number, got {x!r}")
    return float(x)


@dataclass(frozen=True, eq=False)
class DomainGait:
    """Desired outputs of one domain.

    Attributes
    ----------
    alpha : ndarray, shape (5, M + 1)
        Bézier coefficients of the relative-degree-2 outputs (rows :data:`Y2_NAMES`), rad. Stored read-only.
    v_hip : float
        Target forward hip velocity y1ᵈ, m/s.
    p_plus, p_minus : float
        δp_hip at the start (τ = 0) and end (τ = 1) of the step, m. Must differ.
    """

    alpha: np.ndarray
    v_hip: float
    p_plus: float
    p_minus: float

    def __post_init__(self) -> None:
        a = np.array(self.alpha, dtype=float)  # a copy: the caller's array stays theirs
        if a.ndim != 2 or a.shape[0] != N_Y2 or a.shape[1] < 2:
            raise ValidationError(f"alpha must have shape (5, M+1) with M >= 1 (rows {', '.join(Y2_NAMES)}); "
                                  f"got {np.shape(self.alpha)}")
        if not np.all(np.isfinite(a)):
            raise ValidationError("alpha must be finite")
        a.setflags(write=False)
        object.__setattr__(self, "alpha", a)
        for name in ("v_hip", "p_plus", "p_minus"):
            object.__setattr__(self, name, _finite(getattr(self, name), name))
        if abs(self.p_minus - self.p_plus) < MIN_PHASE_SPAN_M:
            raise ValidationError(f"p_minus ({self.p_minus:g} m) and p_plus ({self.p_plus:g} m) must differ by at "
                                  f"least {MIN_PHASE_SPAN_M:g} m: the phase τ divides by their difference")

    @property
    def degree(self) -> int:
        """Bézier degree M."""
        return self.alpha.shape[1] - 1

    @property
    def phase_span(self) -> float:
        """δp⁻ − δp⁺, m."""
        return self.p_minus - self.p_plus

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DomainGait):
            return NotImplemented
        return (np.array_equal(self.alpha, other.alpha) and self.v_hip == other.v_hip
                and self.p_plus == other.p_plus and self.p_minus == other.p_minus)

    __hash__ = None  # type: ignore[assignment]  (mutable-looking array content: not hashable)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (TOML-ready): ``v_hip_m_s``, ``p_plus_m``, ``p_minus_m``, ``alpha_rad`` (rows)."""
        return {"v_hip_m_s": self.v_hip, "p_plus_m": self.p_plus, "p_minus_m": self.p_minus,
                "alpha_rad": [[float(c) for c in row] for row in self.alpha]}

    @staticmethod
    def from_dict(d: Mapping[str, Any], source: str = "gait") -> DomainGait:
        """The domain gait of a :meth:`to_dict` mapping, validated (errors name ``source``)."""
        if not isinstance(d, Mapping):
            raise ValidationError(f"{source}: expected a table, got {type(d).__name__}")
        reject_unknown(d, {"v_hip_m_s", "p_plus_m", "p_minus_m", "alpha_rad"}, source)
        if "alpha_rad" not in d:
            raise MissingFieldError(f"{source}: required field 'alpha_rad' is missing")
        rows = d["alpha_rad"]
        if (not isinstance(rows, (list, tuple)) or not rows
                or not all(isinstance(r, (list, tuple)) for r in rows)
                or len({len(r) for r in rows}) != 1):
            raise ValidationError(f"{source}: 'alpha_rad' must be a list of {N_Y2} equally long lists of numbers")
        for r in rows:
            for c in r:
                _finite(c, f"{source}: 'alpha_rad' entry")
        try:
            return DomainGait(alpha=np.array(rows, dtype=float), v_hip=number(d, "v_hip_m_s", source),
                              p_plus=number(d, "p_plus_m", source), p_minus=number(d, "p_minus_m", source))
        except ValidationError as e:
            msg = str(e)
            raise ValidationError(msg if msg.startswith(source) else f"{source}: {msg}") from None


@dataclass(frozen=True, eq=False)
class Gait:
    """Both domains' desired outputs and the controller gain.

    Attributes
    ----------
    pt, pw : DomainGait
        Prosthesis stance and prosthesis swing.
    degree : int
        Bézier degree M of every output (default 6, docs/FORMATS.md §Defaults).
    eps : float
        ε of μ = −[ε y1; 2ε ẏ2 + ε² y2] (poles at −ε), 1/s; default 10 (docs/FORMATS.md §Defaults).
    notes : str
        Provenance (optimizer, data fit, hand design).
    """

    pt: DomainGait
    pw: DomainGait
    degree: int = DEFAULT_DEGREE
    eps: float = DEFAULT_EPS
    notes: str = ""

    def __post_init__(self) -> None:
        if isinstance(self.degree, bool) or not isinstance(self.degree, (int, np.integer)) or self.degree < 1:
            raise ValidationError(f"gait degree must be an integer >= 1, got {self.degree!r}")
        object.__setattr__(self, "degree", int(self.degree))
        for name in DOMAINS:
            g = getattr(self, name)
            if not isinstance(g, DomainGait):
                raise ValidationError(f"gait.{name} must be a DomainGait, got {type(g).__name__}")
            if g.degree != self.degree:
                raise ValidationError(f"gait.{name}.alpha has shape {g.alpha.shape}; degree {self.degree} needs "
                                      f"(5, {self.degree + 1})")
        eps = _finite(self.eps, "eps")
        if eps <= 0:
            raise ValidationError(f"eps must be > 0 (1/s), got {eps:g}")
        object.__setattr__(self, "eps", eps)
        if not isinstance(self.notes, str):
            raise ValidationError(f"gait notes must be a string, got {type(self.notes).__name__}")

    def domain(self, name: str) -> DomainGait:
        """The :class:`DomainGait` of ``"pt"`` or ``"pw"``."""
        if name not in DOMAINS:
            raise ValidationError(f"domain must be one of {', '.join(DOMAINS)}; got {name!r}")
        return getattr(self, name)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Gait):
            return NotImplemented
        return (self.pt == other.pt and self.pw == other.pw and self.degree == other.degree
                and self.eps == other.eps and self.notes == other.notes)

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (TOML-ready): ``degree``, ``eps_1_s``, ``notes``, ``outputs`` (row names), ``pt``, ``pw``."""
        return {"degree": self.degree, "eps_1_s": self.eps, "notes": self.notes, "outputs": list(Y2_NAMES),
                "pt": self.pt.to_dict(), "pw": self.pw.to_dict()}

    @staticmethod
    def from_dict(d: Mapping[str, Any], source: str = "gait") -> Gait:
        """Inverse of :meth:`to_dict`; ``eps_1_s``, ``notes`` and ``outputs`` are optional (``outputs``, if
        present, must list :data:`Y2_NAMES` in order: rows cannot be reordered silently)."""
        if not isinstance(d, Mapping):
            raise ValidationError(f"{source}: expected a table, got {type(d).__name__}")
        reject_unknown(d, {"degree", "eps_1_s", "notes", "outputs", "pt", "pw"}, source)
        if "outputs" in d and list(d["outputs"]) != list(Y2_NAMES):
            raise ValidationError(f"{source}: 'outputs' must be {list(Y2_NAMES)}, got {d['outputs']!r}")
        for name in DOMAINS:
            if name not in d:
                raise MissingFieldError(f"{source}: required table '{name}' is missing")
        pt = DomainGait.from_dict(d["pt"], f"{source} [pt]")
        pw = DomainGait.from_dict(d["pw"], f"{source} [pw]")
        degree = d.get("degree", pt.degree)
        eps = number(d, "eps_1_s", source, required=False, default=DEFAULT_EPS, positive=True)
        notes = d.get("notes", "")
        return Gait(pt=pt, pw=pw, degree=degree, eps=eps, notes=notes)
