# expect: 10:9: constraints[0] (via).at = 1.2 is outside the motion | use at_s for seconds
fondue: 1
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: via
    arm: right
    position: [0.5, 0.1, 0.3]
    at: 1.2
