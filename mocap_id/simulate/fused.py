"""The fused closed-loop right-hand side of runs 1 and 2: flow and controller in one compiled call.

:class:`~mocap_id.simulate.domains.DomainFlow` and the run controllers are separate objects: the flow solves
eq. 17 (with the Baumgarte term), hands its :class:`~mocap_id.simulate.domains.FlowContext` to the controller,
the controller solves its law and the flow forms ẋ. That is the reference path; each step is a handful of numpy
calls and one evaluation costs 30–40× one ``pinocchio.aba``. :class:`FusedRHS` computes the same ẋ with two
``pinocchio.computeAllTerms`` (full model, subsystem) and one call of a compiled kernel
(:mod:`mocap_id.control.kernels`), for the walking domains ``pt`` and ``pw``. It is used by
:func:`~mocap_id.simulate.hybrid.simulate` when the controller offers it (``controller.fused_rhs``) and the
kernels are compiled (numba installed: the ``fast`` extra); otherwise the reference path runs. Both give the
same ẋ and u to rounding (tests/test_simulate_fast.py); the recorder always uses the reference path.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mocap_id.control import kernels
from mocap_id.control.workspace import ControlWorkspace
from mocap_id.simulate.domains import Anchor, Domain

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def available() -> bool:
    """True when the compiled kernels can be used (numba installed)."""
    return kernels.HAVE_NUMBA


class FusedRHS:
    """ẋ(t, x) of one walking domain under run 1's or run 2's controller (see the module docstring).

    Parameters
    ----------
    ws : ControlWorkspace
        The controller's workspace of this domain (its constants).
    d : Domain
        ``pt`` or ``pw``.
    anchor : Anchor
        Stance anchor (world); the evaluation measures base_x from it, as the flow does.
    baumgarte : float
        ω (rad/s) of the plant's constraint stabilisation.
    theorem : bool
        Run 2 (theorem mode, with the pointwise theorem difference) or run 1 (the full-system law).
    log : list or None
        Run 2: every evaluation appends (t, domain, max|u − u(x)|) here, as the controller's own log.

    Attributes
    ----------
    n_evaluations : int
    last_u : ndarray, shape (m,)
        u of the last evaluation (N·m).
    """

    def __init__(self, ws: ControlWorkspace, d: Domain, anchor: Anchor, baumgarte: float, *, theorem: bool,
                 log: list | None = None):
        if d.name not in ("pt", "pw"):
            raise ValueError(f"the fused right-hand side covers the walking domains pt and pw, not {d.name!r}")
        models = ws.models
        full, sub = models.full, models.sub
        self.d, self.theorem, self.log = d, theorem, log
        self._n = full.nv
        self._model, self._data = full.model, full.data()
        self._smodel, self._sdata = sub.model, sub.data()
        self._fid = full.frame_id[f"foot_{d.stance_side}_sole"]
        self._bx = full.index["base_x"]
        self._ax = float(anchor.x)
        # base_x from the anchor: its x is 0 in the evaluation frame (DomainFlow's translation invariance)
        self._anchor = np.array([0.0, anchor.y, anchor.angle])
        self._omega = float(baumgarte)
        c = ws.kernel_constants()
        self._c = c
        self._sock = np.ascontiguousarray(full.group("f"), dtype=np.int64)
        self._ns = sub.nv
        self._qb, self._vb = np.empty(sub.nv), np.empty(sub.nv)
        # the kernel's constant arguments, bound once (a dict lookup per argument per call is ~1 µs)
        self._mid = (c["B"], self._sock, self._omega, c["K0"], c["hip"], c["J2"], c["dtau"], c["p_plus"], c["span"],
                     c["v_hip"], c["eps"], c["bz"])
        self._sub_tail = (c["Ks"], c["shiprow"], c["sdtau"], c["k2"])
        self._sock_fid, self._sub_fid, self._stance = c["sock_fid"], c["sub_fid"], c["stance"]
        self._th0, self._row, self._s_idx, self._Bb = c["sock_th0"], c["sock_row"], c["s_idx"], c["Bb"]
        self._pos_r, self._order = c["pos_r"], c["order"]
        self.n_evaluations = 0
        self.last_u = None

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """ẋ (2n,) at state x = (q, v) (world base_x)."""
        n = self._n
        q = x[:n].copy()
        q[self._bx] -= self._ax
        v = x[n:]
        model, data, fid = self._model, self._data, self._fid
        pin.computeAllTerms(model, data, q, v)
        Jf = pin.getFrameJacobian(model, data, fid, _LWA)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector
        Mf = data.oMf[fid]
        head = (data.M, data.nle, Jf, acc, Mf.translation, Mf.rotation, self._anchor, q, v)
        self.n_evaluations += 1
        if not self.theorem:
            xd, u, ok = kernels.rhs_full(*head, *self._mid)
            if not ok:
                raise np.linalg.LinAlgError(f"singular matrix in the fused right-hand side of domain {self.d.name}")
            self.last_u = u
            return xd
        # T(x): socket pose and velocity by the full model's kinematics (computeAllTerms did the velocity pass)
        sf = self._sock_fid
        pos = pin.updateFramePlacement(model, data, sf).translation
        vel = pin.getFrameVelocity(model, data, sf, _LWA).vector
        angle = self._th0 + q @ self._row
        qb, vb, s_idx = self._qb, self._vb, self._s_idx
        qb[0], qb[1], qb[2] = pos[0], pos[1], angle
        qb[3:] = q[s_idx]
        vb[0], vb[1], vb[2] = vel[0], vel[1], vel[5]
        vb[3:] = v[s_idx]
        smodel, sdata = self._smodel, self._sdata
        pin.computeAllTerms(smodel, sdata, qb, vb)
        stance = self._stance
        if stance:
            sfid = self._sub_fid
            Jfb = pin.getFrameJacobian(smodel, sdata, sfid, _LWA)
            accb = pin.getFrameClassicalAcceleration(smodel, sdata, sfid, _LWA).vector
        else:
            Jfb, accb = _NO_JAC, _NO_ACC
        xd, u, diff, ok = kernels.rhs_theorem(*head, *self._mid, sdata.M, sdata.nle, Jfb, accb, self._Bb, qb, vb,
                                              stance, *self._sub_tail, angle, self._pos_r, self._order)
        if not ok:
            raise np.linalg.LinAlgError(f"singular matrix in the fused right-hand side of domain {self.d.name}")
        self.last_u = u
        if self.log is not None:
            self.log.append((float(t), self.d.name, float(diff)))
        return xd


_NO_JAC = np.zeros((6, 1))
_NO_ACC = np.zeros(6)


class CompliantFusedRHS:
    """ẋ(t, x) of the compliant-socket plant (:mod:`~mocap_id.simulate.socket`) under the human's full-system law
    and the prosthesis torque held by a sampled controller (``held(t)``), in one compiled call
    (:func:`~mocap_id.control.kernels.rhs_compliant`); the same ẋ as ``CompliantFlow.rhs`` with that controller,
    to rounding.

    Parameters
    ----------
    ws : ControlWorkspace
    d : Domain
    anchor : Anchor
    baumgarte : float
    socket : SocketCompliance
    held : callable
        t -> ū_s (m_s,) held at t (N·m).
    """

    def __init__(self, ws: ControlWorkspace, d: Domain, anchor: Anchor, baumgarte: float, socket, held):
        full = ws.models.full
        self.d, self._held = d, held
        self._n = full.nv
        self._model, self._data = full.model, full.data()
        self._fid = full.frame_id[f"foot_{d.stance_side}_sole"]
        self._bx = full.index["base_x"]
        self._ax = float(anchor.x)
        self._anchor = np.array([0.0, anchor.y, anchor.angle])
        self._omega = float(baumgarte)
        self._c = ws.kernel_constants()
        self._sock = np.ascontiguousarray(full.group("f"), dtype=np.int64)
        self._ks = np.ascontiguousarray(socket.stiffness, dtype=float)
        self._cs = np.ascontiguousarray(socket.damping, dtype=float)
        self._pos_s = np.ascontiguousarray(ws._pos_s, dtype=np.int64)
        self.n_evaluations = 0
        self.last_u = None

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """ẋ (2n,) at x = (q, v) (world base_x)."""
        n, c = self._n, self._c
        q = x[:n].copy()
        q[self._bx] -= self._ax
        v = np.ascontiguousarray(x[n:])
        model, data, fid = self._model, self._data, self._fid
        pin.computeAllTerms(model, data, q, v)
        Jf = pin.getFrameJacobian(model, data, fid, _LWA)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector
        Mf = data.oMf[fid]
        u_s = np.ascontiguousarray(self._held(t), dtype=float)
        xd, self.last_u, ok = kernels.rhs_compliant(data.M, data.nle, Jf, acc, Mf.translation, Mf.rotation, self._anchor, q, v,
                                          c["B"], self._sock, self._omega, c["K0"], c["hip"], c["J2"], c["dtau"],
                                          c["p_plus"], c["span"], c["v_hip"], c["eps"], c["bz"], self._ks, self._cs,
                                          u_s, self._pos_s)
        self.n_evaluations += 1
        if not ok:
            raise np.linalg.LinAlgError(f"singular matrix in the compliant right-hand side of domain {self.d.name}")
        return xd
