"""Task and recipe files -> typed, validated models (docs/task-format.md, docs/recipe-format.md).

* :mod:`.yamlnodes`: YAML with a file:line:column mark on every node; :mod:`.reader`: typed
  reads of those nodes that record a diagnostic instead of raising;
* :mod:`.load`: a task file -> :class:`~fondue_cli.task.model.Task` (top level, timing, arms,
  tracking), with :mod:`.poses` (objects, poses, orientations) and :mod:`.constraints` (the
  ``constraints:`` list on the knot grid);
* :mod:`.reach`: the home pose, and whether the poses are within the arm's reach;
* :mod:`.scene`, :mod:`.recipe`, :mod:`.expressions`: the FondueBot kitchen, recipes and
  their conditions; :mod:`.scene_edit`: an object moved, turned or resized with what belongs
  to it (the sweep's perturbations, the estimates of a recipe's ``locate`` step);
* :mod:`.model`: what they all return.
"""
