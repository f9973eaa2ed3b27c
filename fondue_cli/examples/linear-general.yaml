# yaml-language-server: $schema=schemas/task.schema.json
# The general linear form (thesis fig. 4.30): sum_i W_i s_i = b. Here one constraint ties
# two instants of one arm: the position at 75 % must equal the position at 25 % shifted by
# 20 cm in y (p(0.75) - p(0.25) = [0, 0.2, 0]) — "come back over the same spot, offset".
fondue: 1
name: linear-general
duration: 3.0
planner:
  knot_dt: 0.01
arms:
  right:
    start: home
    goal: {position: [0.40, 0.30, 0.30]}
constraints:
  - type: linear
    terms:
      - {arm: right, at: 0.75, quantity: position, weights: [1, 1, 1]}
      - {arm: right, at: 0.25, quantity: position, weights: [-1, -1, -1]}
    sense: eq
    rhs: [0.0, 0.20, 0.0]
