# expect: 6:12: planner.knot_dt = 0.0105 s is not a whole multiple of dt = 0.001 s
fondue: 1
duration: 2.1
dt: 0.001
planner:
  knot_dt: 0.0105
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
