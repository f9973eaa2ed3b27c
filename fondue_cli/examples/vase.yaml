# yaml-language-server: $schema=schemas/task.schema.json
# The vase (thesis fig. 1.2): pick the cap at 50 %, end on top of the bottle, and keep
# 5 cm away from the vase standing between them. keep_out is not convex: the planner
# replaces the sphere by tangent planes and repeats until the plan stops changing.
fondue: 1
name: vase
duration: 4.0
planner:
  knot_dt: 0.02
objects:                    # position = the centre of the shape
  vase:   {position: [0.55, 0.00, 0.15], shape: {cylinder: {radius: 0.05, height: 0.30}}}
  cap:    {position: [0.45, 0.25, 0.05]}
  bottle: {position: [0.45, -0.25, 0.10], shape: {cylinder: {radius: 0.04, height: 0.20}}}
arms:
  right:
    start: home
    goal:
      relative_to: bottle
      position: [0.0, 0.0, 0.15]   # 5 cm above the bottle's top
constraints:
  - type: via
    name: grab the cap
    arm: right
    at: 0.5
    relative_to: cap
    position: [0.0, 0.0, 0.0]
    velocity: [0, 0, 0]
  - type: keep_out           # 5 cm of clearance around the vase's centre line
    arm: right
    relative_to: vase
    center: [0.0, 0.0, 0.0]
    radius: 0.15
    during: [0.5, 1.0]
