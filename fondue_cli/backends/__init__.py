"""Backends: where the commands go. :mod:`.base` the protocol (also for the Franka backend),
:mod:`.sim` the PyBullet world, :mod:`.joint_path` the move to the plan's start,
:mod:`.model_error` the ``--model-error`` perturbations."""
