# expect: 9:11: constraints[0] (via).at_s = 2.5 s is outside the motion (0 .. 2 s)
fondue: 1
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: via
    arm: right
    at_s: 2.5
    position: [0.5, 0.1, 0.3]
