"""What one trial's analysis returns: :class:`AnalysisResult` (full system and equivalent subsystem) and
:class:`ProsthesisResult` (the prosthesis alone), plain data with their result tables and ``summary.json``
content. Computed by :mod:`mocap_id.app.pipeline`; written by :mod:`mocap_id.io.results`; rendered by
:mod:`mocap_id.report`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import pandas as pd

from mocap_id._plain import plain
from mocap_id.dynamics.inverse import FullSystemID, PlanarWrench, SubsystemID
from mocap_id.kinematics.defaults import PLATE_DEFAULTS
from mocap_id.kinematics.gait_cycles import normalize_strides


def socket_wrench_table(index: pd.Index, F_f_world: np.ndarray, F_f_socket: np.ndarray) -> pd.DataFrame:
    """``tables/socket_wrench.csv``: F_f by the residual limb on the prosthesis, world axes (N, N, N·m) then socket
    axes; ``F_f_world``, ``F_f_socket`` shape (n, 3)."""
    return pd.DataFrame(np.hstack([F_f_world, F_f_socket]), index=index, columns=[
        "Fx_world_N", "Fy_world_N", "Mz_Nm", "Fx_socket_N", "Fy_socket_N", "Mz_socket_Nm"])


#: Version of the results-folder layout (``summary.json`` ``schema_version``).
SCHEMA_VERSION = "1.0"


@dataclass(frozen=True)
class AnalysisResult:
    """Everything computed for one trial: plain data, no plotting. SI units; docs/NOTATION.md names and signs.

    Attributes
    ----------
    trial : str
        Source of the trial.
    time : ndarray, shape (n,)
        s, the analyzed frames.
    names : tuple of str
        Full-system coordinate names.
    q, v, a : ndarray, shape (n, 12)
    full : FullSystemID
    sub : SubsystemID
        The subsystem fed the full system's socket kinematics and F_f (the equivalence).
    sub_load_cell : SubsystemID or None
        The subsystem fed the measured F_f of a load cell.
    grf : Mapping[str, PlanarWrench]
        Measured ground reactions per foot after assignment and filtering (NaN point where unloaded).
    contact : Mapping[str, ndarray]
        Per foot, frames solved with contact constraints (in stance without a plate).
    events : GaitEvents
    domains : Domains
    strides : Mapping[str, tuple]
        Side → complete strides.
    spatiotemporal : Spatiotemporal or None
    subsystem_joints : tuple of str
        The subsystem joints (prosthesis, or distal to the virtual socket).
    equivalence_max_abs_Nm : Mapping[str, float]
        max |u_s − ū| per subsystem joint.
    load_cell_torque_diff_max_abs_Nm : Mapping[str, float] or None
    metadata : Mapping[str, Any]
    support : Mapping[str, ndarray of str]
        Per foot and frame, where its load came from: "plate", "estimated" (the default off the plates),
        "contact constraint" (with ``ground_reactions_off_plates = "contact_constraints"``) or "swing".
    frame_status : Mapping[str, ndarray of str]
        Per foot side and frame, "valid" or "invalid: <why>" (:mod:`mocap_id.app.validity`). The torques of a
        side's joints are NaN in :meth:`torque`, the tables, the peaks and the gait cycles where it is invalid;
        ``full`` keeps every computed number.
    """

    trial: str
    time: np.ndarray
    names: tuple[str, ...]
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    full: FullSystemID
    sub: SubsystemID
    sub_load_cell: SubsystemID | None
    grf: Mapping[str, PlanarWrench]
    contact: Mapping[str, np.ndarray]
    events: Any
    domains: Any
    strides: Mapping[str, tuple]
    spatiotemporal: Any
    subsystem_joints: tuple[str, ...]
    equivalence_max_abs_Nm: Mapping[str, float]
    load_cell_torque_diff_max_abs_Nm: Mapping[str, float] | None
    metadata: Mapping[str, Any] = field(default_factory=dict)
    support: Mapping[str, np.ndarray] = field(default_factory=dict)
    frame_status: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def body_mass_kg(self) -> float:
        """Subject's total mass, kg (prosthesis included)."""
        return float(self.metadata["subject"]["mass_kg"])

    def valid(self, side: str) -> np.ndarray:
        """(n,) bool: frames whose kinetics of foot side ``side`` ("l", "r") are reported (docs/FORMATS.md
        §Frame status); all True where no status was computed."""
        st = self.frame_status.get(side)
        if st is None:
            return np.ones(self.time.size, bool)
        return np.char.equal(np.asarray(st).astype(str), "valid")

    def joint_valid(self, name: str) -> np.ndarray:
        """(n,) bool: frames whose torque of joint ``name`` is reported (its side's status)."""
        side = name.rsplit("_", 1)[-1]
        return self.valid(side) if side in ("l", "r") else np.ones(self.time.size, bool)

    def torque(self, name: str) -> np.ndarray:
        """Net joint moment (N·m) of a coordinate, full system; NaN in the frames whose side is invalid."""
        return np.where(self.joint_valid(name), self.full.torque(name), np.nan)

    def peak_torques(self) -> dict[str, dict[str, Any]]:
        """Per actuated joint: max and min of the full-system torque over the valid frames, N·m and N·m/kg, when
        they occur (``max_at_s``, ``min_at_s``) and whether the peak frame's foot load was estimated rather than
        measured (``max_from_estimated``, ``min_from_estimated``; ``from_estimated`` if either is)."""
        m = self.body_mass_kg
        out: dict[str, dict[str, Any]] = {}
        for j in self.full.actuated:
            t = self.torque(j)
            if not np.isfinite(t).any():
                out[j] = {"max_Nm": None, "min_Nm": None, "max_Nm_per_kg": None, "min_Nm_per_kg": None,
                          "from_estimated": False, "note": "no valid frame"}
                continue
            kmax, kmin = int(np.nanargmax(t)), int(np.nanargmin(t))
            side = j.rsplit("_", 1)[-1]
            sup = np.asarray(self.support.get(side, np.full(t.size, "plate"))).astype(str)
            est = np.isin(sup, ("estimated", "contact constraint"))
            out[j] = {"max_Nm": float(t[kmax]), "min_Nm": float(t[kmin]), "max_Nm_per_kg": float(t[kmax] / m),
                      "min_Nm_per_kg": float(t[kmin] / m), "max_at_s": float(self.time[kmax]),
                      "min_at_s": float(self.time[kmin]), "max_from_estimated": bool(est[kmax]),
                      "min_from_estimated": bool(est[kmin]), "from_estimated": bool(est[kmax] or est[kmin])}
        return out

    def _masked(self, values: np.ndarray, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """(n, k) ``values`` with NaN where each column's joint is invalid."""
        mask = np.column_stack([self.joint_valid(nm) for nm in names]) if len(names) else np.ones_like(values, bool)
        return np.where(mask, values, np.nan)

    def tables(self) -> dict[str, pd.DataFrame]:
        """Result tables, one row per frame (index ``time_s``) unless said otherwise."""
        idx = pd.Index(self.time, name="time_s")
        out: dict[str, pd.DataFrame] = {}
        out["kinematics"] = pd.concat([
            pd.DataFrame(self.q, index=idx, columns=list(self.names)),
            pd.DataFrame(self.v, index=idx, columns=[f"{n}_vel" for n in self.names]),
            pd.DataFrame(self.a, index=idx, columns=[f"{n}_acc" for n in self.names])], axis=1)
        act, sn = list(self.full.actuated), list(self.sub.names)
        out["torques"] = pd.DataFrame(self._masked(self.full.u, act), index=idx, columns=act)
        out["subsystem_torques"] = pd.DataFrame(self._masked(self.sub.u_bar, sn), index=idx, columns=sn)
        out["equivalence"] = pd.DataFrame(out["torques"][sn].to_numpy() - out["subsystem_torques"].to_numpy(),
                                          index=idx, columns=sn)
        if self.sub_load_cell is not None:
            out["subsystem_torques_load_cell"] = pd.DataFrame(self._masked(self.sub_load_cell.u_bar, sn),
                                                              index=idx, columns=sn)
        sw = self.full
        out["socket_wrench"] = socket_wrench_table(idx, sw.F_f_world, sw.F_f_socket)
        out["residuals"] = pd.DataFrame(sw.residual, index=idx, columns=["Fx_N", "Fy_N", "Mz_Nm"])
        cols = {}
        thr = float(self.metadata.get("ground_reactions", {}).get("cop_threshold_N",
                                                                  PLATE_DEFAULTS["cop_threshold_N"]))
        for s, w in self.grf.items():
            cop = cop_of(w, thr)
            cols.update({f"{s}_Fx_N": w.force[:, 0], f"{s}_Fy_N": w.force[:, 1], f"{s}_cop_x_m": cop[:, 0],
                         f"{s}_cop_y_m": cop[:, 1]})
        for s, w in sw.contact.items():
            cols.update({f"{s}_contact_Fx_N": w.force[:, 0], f"{s}_contact_Fy_N": w.force[:, 1],
                         f"{s}_contact_cop_x_m": w.point[:, 0]})
        out["ground_reactions"] = pd.DataFrame(cols, index=idx)
        power = {j: self.torque(j) * self.v[:, self.names.index(j)] for j in self.full.actuated}
        out["powers"] = pd.DataFrame(power, index=idx)
        out["domains"] = pd.DataFrame({"domain": self.domains.label, "paper_domain": self.domains.domain,
                                       **{f"support_{s}": v for s, v in self.support.items()}}, index=idx)
        if self.frame_status:
            fs: dict[str, Any] = {}
            for s in self.support:
                st = np.asarray(self.frame_status[s]).astype(str)
                fs[f"load_{s}"] = np.asarray(self.support[s]).astype(str)
                fs[f"status_{s}"] = np.where(st == "valid", "valid", "invalid")
                fs[f"why_{s}"] = np.where(st == "valid", "", np.char.replace(st, "invalid: ", ""))
            fs["status"] = np.where(np.all([fs[f"status_{s}"] == "valid" for s in self.support], axis=0),
                                    "valid", "invalid")
            out["frame_status"] = pd.DataFrame(fs, index=idx)
        out["events"] = self.events.to_frame()
        out.update(self.gait_cycles())
        if self.spatiotemporal is not None:
            out["spatiotemporal"] = self.spatiotemporal.per_stride
            out["spatiotemporal_summary"] = self.spatiotemporal.summary.reset_index()
            out["symmetry"] = self.spatiotemporal.symmetry.reset_index()
        return out

    def gait_cycles(self) -> dict[str, pd.DataFrame]:
        """Per side with complete strides: that leg's joint angles (rad), torques (N·m) and powers (W)
        normalized to 0–100 % of its gait cycle (foot strike to foot strike), mean and SD over strides.
        Tables ``cycles_<side>``: index ``percent``, columns ``<joint>_angle_mean``, ``..._sd``,
        ``<joint>_torque_mean`` …, plus ``n_strides``."""
        out = {}
        for s, st in self.strides.items():
            # strides reaching outside the analyzed frames (an event before the first frame, e.g. a simulated
            # trial that starts at an impact) cannot be normalized: leave them out, and the side if none is left
            st = tuple(x for x in st if self.time[0] <= x.strike and x.next_strike <= self.time[-1])
            if not st:
                continue
            joints = [j for j in (f"hip_{s}", f"knee_{s}", f"ankle_{s}") if j in self.names]
            idx = [self.names.index(j) for j in joints]
            torque = np.column_stack([self.full.torque(j) for j in joints])
            sig = np.hstack([self.q[:, idx], torque, torque * self.v[:, idx]])
            ns = normalize_strides(self.time, sig, st)
            if ns.values.shape[2] == 0:
                continue
            mean, sd = ns.mean(), ns.sd()
            # kinetics only over strides whose every frame is valid for this side (docs/FORMATS.md §Frame status)
            ok = self.valid(s)
            whole = np.array([bool(ok[(self.time >= x.strike) & (self.time <= x.next_strike)].all())
                              for x in ns.strides], bool)
            kin = slice(len(joints), 3 * len(joints))
            kv = ns.values[:, kin][:, :, whole]
            mean[:, kin] = kv.mean(axis=2) if kv.shape[2] else np.nan
            sd[:, kin] = kv.std(axis=2, ddof=1) if kv.shape[2] >= 2 else np.nan
            cols = {}
            for k, (j, kind) in enumerate([(j, kd) for kd in ("angle", "torque", "power") for j in joints]):
                cols[f"{j}_{kind}_mean"] = mean[:, k]
                cols[f"{j}_{kind}_sd"] = sd[:, k]
            df = pd.DataFrame(cols, index=pd.Index(ns.percent, name="percent"))
            df["n_strides"] = ns.values.shape[2]
            df["n_strides_kinetics"] = int(whole.sum())
            out[f"cycles_{s}"] = df
        return out

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content (docs/FORMATS.md §summary.json)."""
        md = dict(self.metadata)
        md["equivalence_max_abs_Nm"] = dict(self.equivalence_max_abs_Nm)
        if self.load_cell_torque_diff_max_abs_Nm is not None:
            md["load_cell_torque_diff_max_abs_Nm"] = dict(self.load_cell_torque_diff_max_abs_Nm)
        md["peak_torques"] = self.peak_torques()
        r = np.abs(self.full.residual)
        keys = ("Fx_N", "Fy_N", "Mz_Nm")
        md["residuals_max_abs"] = {k: float(r[:, i].max()) for i, k in enumerate(keys)}
        # single-frame spikes (impacts) are told from a steady error by the median and where the maximum is
        md["residuals_median_abs"] = {k: float(np.median(r[:, i])) for i, k in enumerate(keys)}
        md["residuals_max_at_s"] = {k: float(self.time[int(np.argmax(r[:, i]))]) for i, k in enumerate(keys)}
        if self.sub_load_cell is not None and self.load_cell_torque_diff_max_abs_Nm is not None:
            med, at = {}, {}
            for i, j in enumerate(self.sub.names):
                d = np.abs(self.sub_load_cell.u_bar[:, i] - self.full.torque(j))
                ok = self.joint_valid(j) & np.isfinite(d)
                med[j] = float(np.median(d[ok])) if ok.any() else None
                at[j] = float(self.time[ok][int(np.argmax(d[ok]))]) if ok.any() else None
            md["load_cell_torque_diff_median_abs_Nm"] = med
            md["load_cell_torque_diff_max_at_s"] = at
        return plain(md)


def cop_of(w: PlanarWrench, threshold_N: float) -> np.ndarray:
    """The COP (n, 2) of a filtered load where its vertical force exceeds ``threshold_N``, NaN elsewhere."""
    return np.where((w.force[:, 1] > threshold_N)[:, None], w.point, np.nan)



@dataclass(frozen=True)
class ProsthesisResult:
    """The prosthesis-only (subsystem) analysis: what a prosthesis with on-board sensors sees.

    Attributes
    ----------
    trial : str
    time : ndarray, shape (n,)
    names : tuple of str
        Subsystem coordinate names (socket world pose, then the joints).
    q, v, a : ndarray, shape (n, 3 + m_s)
    sub : SubsystemID
        ū and F_f (from a measured foot GRF), or ū and F̄ (from a load cell).
    source : str
        Which sensor gave the foot load, with frame counts ("plate: 58 frames, swing: 74 frames, ...").
    events : GaitEvents
    metadata : Mapping[str, Any]
    frame_source : ndarray of str, shape (n,)
        Per frame: "plate", "load cell", "swing" (no load on the foot) or "no sensor" (stance without either:
        torques NaN).
    """

    trial: str
    time: np.ndarray
    names: tuple[str, ...]
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    sub: SubsystemID
    source: str
    events: Any
    metadata: Mapping[str, Any] = field(default_factory=dict)
    frame_source: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=str))

    def torque(self, name: str) -> np.ndarray:
        """Subsystem torque ū of prosthesis joint ``name``, N·m, shape (n,)."""
        return self.sub.u_bar[:, list(self.sub.names).index(name)]

    def tables(self) -> dict[str, pd.DataFrame]:
        """Result tables, one row per frame (index ``time_s``) except ``events``."""
        idx = pd.Index(self.time, name="time_s")
        return {"kinematics": pd.DataFrame(self.q, index=idx, columns=list(self.names)),
                "subsystem_torques": pd.DataFrame(self.sub.u_bar, index=idx, columns=list(self.sub.names)),
                "socket_wrench": socket_wrench_table(idx, self.sub.F_f_world, self.sub.F_f_socket),
                "events": self.events.to_frame()}

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content: the metadata as plain data."""
        return plain(dict(self.metadata))
