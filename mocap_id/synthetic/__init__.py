"""Trial generators for tests, benchmarks and the embedded sample: model-consistent motion-capture trials with
known torques.

- :mod:`~mocap_id.synthetic.trials`: a gait prescribed kinematically on the full model, loads solved from it
  (:func:`~mocap_id.synthetic.trials.synthetic_trial`);
- :mod:`~mocap_id.synthetic.from_simulation`: trials written from a closed-loop walking simulation
  (:func:`~mocap_id.synthetic.from_simulation.trial_from_simulation`, and the embedded sample
  ``amputee_sim.c3d`` by :func:`~mocap_id.synthetic.from_simulation.write_sample`).

They use every floor below the use cases and none of them (``docs/ARCHITECTURE.md``).
"""
