"""Guard of the walking domains: the swing foot reaches the ground (paper Sec. IV-A,
docs/THEORY.md §Impacts and flat foot, §Pitfalls 7).

The guard is the zero crossing, moving downward, of the swing **sole point**'s height above the ground, with
the swing foot ahead of the stance foot. It is located by the integrator's event detection (``solve_ivp``
finds the root on its dense output), never by stepping past it. It is **gated**: right after an impact the old
stance sole — now the swing sole — sits exactly at height 0, so the guard only becomes active once the swing
sole has risen above a clearance and a minimum time has passed (:class:`Gate`). A downward crossing behind the
stance foot is not a touchdown of this hybrid model (it is a scuff); :mod:`mocap_id.simulate.hybrid` stops
there with a status rather than inventing a reset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import Domain


@dataclass(frozen=True)
class Gate:
    """When the touchdown guard may fire.

    Attributes
    ----------
    clearance : float or None
        The swing sole must first have risen at least this high above the ground (m); ``None``: no height
        condition. Default 5 mm: above constraint drift and event tolerances (< 1 µm), below any real foot lift.
    min_time : float
        And at least this long after the start of the domain (s). Default 0.
    """

    clearance: float | None = 0.005
    min_time: float = 0.0

    def __post_init__(self):
        if self.clearance is not None and not self.clearance >= 0.0:
            raise ValueError(f"gate clearance must be >= 0 m or None, got {self.clearance}")
        if not self.min_time >= 0.0:
            raise ValueError(f"gate min_time must be >= 0 s, got {self.min_time}")


#: A guard that is always active (for tests that show why gating matters).
UNGATED = Gate(clearance=None, min_time=0.0)


class SwingFoot:
    """Swing-foot geometry of one domain (a scratch workspace with its own ``pin.Data``).

    Parameters
    ----------
    models : SystemModels
    d : Domain
        A walking domain (``d.has_contact``).
    ground_y : float
        Height of the ground plane (m, world y).
    """

    def __init__(self, models: SystemModels, d: Domain, ground_y: float):
        if not d.has_contact:
            raise ValueError("the flight domain has no swing foot guard")
        rm = models.full
        self._model, self._data = rm.model, rm.data()
        self._sole = rm.frame_id[f"foot_{d.swing_side}_sole"]
        self._stance = rm.frame_id[f"foot_{d.stance_side}_sole"]
        self._n = rm.nv
        self.ground_y = float(ground_y)

    def _fk(self, x):
        pin.forwardKinematics(self._model, self._data, x[:self._n])

    def height(self, x: np.ndarray) -> float:
        """Swing sole point height above the ground (m) at state ``x`` (24,)."""
        self._fk(x)
        return float(pin.updateFramePlacement(self._model, self._data, self._sole).translation[1] - self.ground_y)

    def ahead(self, x: np.ndarray) -> float:
        """Swing sole x minus stance sole x (m): > 0 when the swing foot is ahead."""
        self._fk(x)
        xs = pin.updateFramePlacement(self._model, self._data, self._sole).translation[0]
        return float(xs - pin.updateFramePlacement(self._model, self._data, self._stance).translation[0])

    def height_rate(self, x: np.ndarray) -> float:
        """d/dt of the swing sole height (m/s)."""
        pin.forwardKinematics(self._model, self._data, x[:self._n], x[self._n:])
        return float(pin.getFrameVelocity(self._model, self._data, self._sole,
                                          pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear[1])


def guard_touchdown(models: SystemModels, d: Domain, x: np.ndarray, ground_y: float) -> float:
    """Guard function of domain ``d``: swing sole point height above ``ground_y`` (m). The guard set is its
    zero crossing downward with the swing foot ahead (:func:`swing_ahead` > 0)."""
    return SwingFoot(models, d, ground_y).height(np.asarray(x, float))


def swing_ahead(models: SystemModels, d: Domain, x: np.ndarray) -> float:
    """Swing sole x minus stance sole x (m)."""
    return SwingFoot(models, d, 0.0).ahead(np.asarray(x, float))


def touchdown_event(foot: SwingFoot):
    """``solve_ivp`` event for the guard: terminal, direction −1 (height decreasing through 0)."""

    def event(t, x):
        return foot.height(x)

    event.terminal = True
    event.direction = -1.0
    return event


def clearance_event(foot: SwingFoot, clearance: float, *, terminal: bool = True):
    """``solve_ivp`` event that opens the gate: the swing sole rising through ``clearance`` (m); direction +1."""

    def event(t, x):
        return foot.height(x) - clearance

    event.terminal = terminal
    event.direction = 1.0
    return event
