# yaml-language-server: $schema=schemas/task.schema.json
# Plain reach: from the ready pose (home) to a point on the table, at rest at both ends.
# The simplest task: no constraints, the plan is the minimum-acceleration motion
# (a cubic in time per axis), straight in space.
fondue: 1
name: reach
duration: 2.0
planner:
  knot_dt: 0.01
arms:
  right:
    robot: panda
    base: {position: [0.0, 0.0, 0.0]}
    start: home
    goal:
      position: [0.55, 0.20, 0.25]
tracking:
  controller: osc
