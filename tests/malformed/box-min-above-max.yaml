# expect: 9:19: constraints[0] (box): position_min exceeds position_max on some axis
fondue: 1
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: box
    arm: right
    position_min: [0.6, -1, 0]
    position_max: [0.5, 1, 1]
