"""Backends: where the commands go. :mod:`.base` the protocol (also for the Franka backend),
:mod:`.sim` the PyBullet world, :mod:`.joint_path` the move to the plan's start,
:mod:`.model_error` the ``--model-error`` perturbations."""

from fondue_cli.quiet import quiet_c_output as _quiet

with _quiet():  # PyBullet prints its build time on stdout when first imported
    import pybullet as _pybullet  # noqa: F401
