"""Analysis settings from a TOML file (``mocap-id analyze --settings F``): the fields of
:class:`mocap_id.pipeline.AnalysisSettings`, e.g.::

    derivative = "butterworth"   # window | butterworth | savgol
    cutoff_hz = 6.0
    marker_map = "plugin_gait"
    plate_threshold_N = 20.0
    vertical = "+z"              # optional overrides of the detected lab axes
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

from mocap_id._validate import reject_unknown
from mocap_id.io.toml import read_toml
from mocap_id.errors import ValidationError


def settings_from_mapping(d: Mapping[str, Any], source: str = "mapping", base: Any = None):
    from mocap_id.pipeline import AnalysisSettings

    names = {f.name for f in fields(AnalysisSettings)}
    reject_unknown(d, names, source)
    kw = dict(d)
    if "event_precedence" in kw:
        kw["event_precedence"] = tuple(kw["event_precedence"])
    if "marker_map" in kw and (str(kw["marker_map"]).endswith(".toml")):
        kw["marker_map"] = str((Path(source).parent / kw["marker_map"]).resolve())
    try:
        from dataclasses import replace

        return replace(base, **kw) if base is not None else AnalysisSettings(**kw)
    except TypeError as exc:
        raise ValidationError(f"{source}: {exc}") from None


def load_settings(path: str | Path | None, base: Any = None):
    """Read settings from TOML; ``None`` gives the defaults (or ``base``)."""
    from mocap_id.pipeline import AnalysisSettings

    if path is None:
        return base or AnalysisSettings()
    return settings_from_mapping(read_toml(path, "settings"), source=str(path), base=base)
