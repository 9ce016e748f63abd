"""Every file read or written: C3D, OpenSim, delimited text, TOML (settings, marker maps, definitions, gaits),
batch manifests and results folders (written atomically, read back for the reports)."""
