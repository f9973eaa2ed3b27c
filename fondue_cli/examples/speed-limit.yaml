# yaml-language-server: $schema=schemas/task.schema.json
# A speed limit: no axis faster than 0.10 m/s, and stay inside a workspace box. Without
# the limit the plan would peak at 0.11 m/s in y; with it the motion cruises at the limit.
fondue: 1
name: speed-limit
duration: 4.0
planner:
  knot_dt: 0.01
arms:
  right:
    start: home
    goal: {position: [0.45, 0.30, 0.35]}
constraints:
  - type: box
    arm: right
    during: [0.0, 1.0]
    speed_max: 0.10
    position_min: [0.2, -0.1, 0.15]
    position_max: [0.7, 0.7, null]   # null: no bound on that axis
