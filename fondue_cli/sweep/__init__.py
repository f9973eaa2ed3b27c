"""`fondue sweep`: a recipe, unedited, on many perturbed kitchens, and its success rate.

The thesis's claim ("allow robots to understand the goal of their task and not actions that
lead to it") as a measurement. The modules follow a rollout's path:

* :mod:`fondue_cli.task.scene_edit` — moving, turning and resizing an object with what belongs
  to it (in ``task``: a recipe's ``locate`` step edits its scene with it too);
* :mod:`.layout` — is a perturbed kitchen physically sensible (on the table, nothing overlapping);
* :mod:`.draw` — one seeded draw of the perturbations (:mod:`fondue_cli.task.perturbations`);
* :mod:`.reach` — are the recipe's goals within the arms' reach in that kitchen;
* :mod:`.rollout` — one rollout from its seed alone (the world it runs in: the fidelity seam);
* :mod:`.dispatch` — many rollouts as Ray tasks (or one after another), results as they finish;
* :mod:`.stats`, :mod:`.report`, :mod:`.plot` — the success rate and its interval, the
  failures grouped, the report (JSON, CSV) and the figure;
* :mod:`.progress` — the progress bar.

Layer: below ``commands``, above ``recipe`` (it runs recipes).
"""

#: How a rollout's world is simulated (:func:`fondue_cli.sweep.rollout.build_world`): PyBullet
#: at 1 kHz, or the arms following their planned joint paths exactly.
FIDELITIES = ("physics", "kinematic")
