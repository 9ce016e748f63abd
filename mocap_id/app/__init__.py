"""The use cases: what the ``mocap-id`` commands and a user's script call.

One module per use case, each importing what it needs from the floors below when it runs, so that the CLI starts
fast:

- :mod:`~mocap_id.app.analyze`: trial files to results folders (``mocap-id analyze``), and re-rendering a
  folder's reports (``mocap-id report``);
- :mod:`~mocap_id.app.pipeline`: one trial (a :class:`~mocap_id.io.trial.Trial`) to an
  :class:`~mocap_id.app.result.AnalysisResult` (full system and equivalent subsystem) or a
  :class:`~mocap_id.app.result.ProsthesisResult` (the prosthesis alone);
- :mod:`~mocap_id.app.models`: ``mocap-id model show / check / export-urdf``;
- :mod:`~mocap_id.app.samples`: ``mocap-id sample``;
- :mod:`~mocap_id.app.walking`: ``mocap-id simulate`` and ``mocap-id gait optimize / fit``;
- :mod:`~mocap_id.app.sample_gait`: the stride of the bundled real trial that gait fitting starts from;
- :mod:`~mocap_id.app.batch`: ``mocap-id batch`` over a manifest of subjects and trials.

Floors and the import table: ``docs/ARCHITECTURE.md``.
"""
