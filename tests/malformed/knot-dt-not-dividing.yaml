# expect: 5:12: planner.knot_dt = 0.03 s does not divide duration = 1 s | use a duration of 0.99 or 1.02 s
fondue: 1
duration: 1.0
planner:
  knot_dt: 0.03
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
