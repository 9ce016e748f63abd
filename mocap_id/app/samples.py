"""The ``mocap-id sample`` use cases: list the embedded sample files, regenerate the simulated one."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class SampleList:
    """The embedded sample files (``mocap-id sample``)."""

    files: tuple[tuple[str, str], ...]
    readme: str

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready): name and path of each sample file, and the README."""
        return {"files": [{"name": n, "path": p} for n, p in self.files], "readme": self.readme}

    def to_text(self) -> str:
        """What ``mocap-id sample`` prints: one line per sample file."""
        lines = ["embedded samples (provenance and licences: README.md beside them):"]
        lines += [f"  {n:<32} {p}" for n, p in self.files]
        return "\n".join(lines)


def list_samples() -> SampleList:
    """The files of ``mocap_id.sample`` with their installed paths."""
    import mocap_id.sample as sample

    return SampleList(files=tuple((n, str(sample.path(n))) for n in sample.names()),
                      readme=str(sample.path("README.md")))


def regenerate_samples(folder: str | Path | None = None) -> dict[str, Path]:
    """Re-create the generated embedded samples (``mocap-id sample --regenerate``): ``amputee_sim.c3d`` and its
    subject file, simulated from the shipped ``gait_optimized.toml``
    (:func:`mocap_id.synthetic.from_simulation.write_sample`), into ``folder`` (default: the installed sample folder, i.e.
    ``data/sample/`` of an editable install). Returns the written paths."""
    from mocap_id.synthetic.from_simulation import write_sample

    if folder is None:
        import mocap_id.sample as sample

        folder = sample.path("README.md").parent
    return write_sample(folder)
