# yaml-language-server: $schema=schemas/task.schema.json
# Hole insertion (thesis 2.2.5, fig. 2.8): be 8 cm above the hole at 75 % of the motion and
# come down along the hole's axis for the last quarter — the straight final stretch.
fondue: 1
name: insert-peg
duration: 3.0
planner:
  knot_dt: 0.01
arms:
  right:
    base: {position: [0.0, -0.35, 0.0]}
    start: home
    goal:
      position: [0.55, -0.20, 0.12]
constraints:
  - type: approach
    arm: right
    at: 0.75
    axis: [0, 0, 1]        # the hole's axis, pointing out of the hole
    distance: 0.08
