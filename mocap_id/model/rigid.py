"""Planar rigid-body inertia: mass, centre of mass and moment of inertia about the COM (about +z)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable


@dataclass(frozen=True)
class PlanarInertia:
    """Sagittal-plane inertia of one rigid body, expressed in that body's frame.

    Attributes
    ----------
    mass : float
        kg, >= 0.
    com : tuple of float
        (x, y) of the centre of mass in the body frame, m.
    izz : float
        Moment of inertia about the axis through the COM parallel to z, kg·m², >= 0.
    """

    mass: float
    com: tuple[float, float]
    izz: float

    def moved(self, offset: tuple[float, float], angle: float = 0.0) -> "PlanarInertia":
        """The same body expressed in a parent frame in which this body's frame sits at ``offset``, rotated by
        ``angle`` (rad, about +z)."""
        c, s = math.cos(angle), math.sin(angle)
        x, y = self.com
        return PlanarInertia(self.mass, (offset[0] + c * x - s * y, offset[1] + s * x + c * y), self.izz)

    @staticmethod
    def combine(parts: Iterable["PlanarInertia"]) -> "PlanarInertia":
        """Composite of rigidly joined parts, all expressed in the same frame (parallel-axis theorem)."""
        parts = list(parts)
        m = sum(p.mass for p in parts)
        if m <= 0:
            return PlanarInertia(0.0, (0.0, 0.0), sum(p.izz for p in parts))
        cx = sum(p.mass * p.com[0] for p in parts) / m
        cy = sum(p.mass * p.com[1] for p in parts) / m
        izz = sum(p.izz + p.mass * ((p.com[0] - cx) ** 2 + (p.com[1] - cy) ** 2) for p in parts)
        return PlanarInertia(m, (cx, cy), izz)

    def izz_about(self, point: tuple[float, float]) -> float:
        """Moment of inertia about ``point`` (body frame), kg·m²."""
        return self.izz + self.mass * ((self.com[0] - point[0]) ** 2 + (self.com[1] - point[1]) ** 2)
