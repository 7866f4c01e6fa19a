"""csfc built-in machine models: kinematic chains described by TOML files.

* :mod:`csfc_machines.kinematics`: the chains (vectorised inverse/forward
  kinematics with branch, singularity and unwinding handling) and
  :func:`~csfc_machines.kinematics.kinematic_error`;
* :mod:`csfc_machines.machine_file`: the machine TOML format;
* :mod:`csfc_machines.plugin`: one machine plugin per built-in file, plus
  ``file`` for a user's own machine file.
"""
