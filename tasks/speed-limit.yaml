# A speed limit: no axis faster than 0.25 m/s, and stay inside a workspace box. Without
# the limit the plan peaks at about 0.37 m/s in x; with it the motion cruises at the limit.
fondue: 1
name: speed-limit
duration: 3.0
planner:
  knot_dt: 0.01
arms:
  right:
    start: home
    goal: {position: [0.30, 0.60, 0.30]}
constraints:
  - type: box
    arm: right
    during: [0.0, 1.0]
    speed_max: 0.25
    position_min: [0.2, -0.1, 0.15]
    position_max: [0.7, 0.7, null]   # null: no bound on that axis
