"""The ``mocap-id`` command line (installed as ``mocap_id.cli``): thin typer shells over library calls."""
