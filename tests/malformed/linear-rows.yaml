# expect: 10:10: constraints[0] (linear).rhs must be a list of 3 numbers, not a list of 2 items
fondue: 1
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: linear
    terms: [{arm: right, at: 0.5, quantity: position, weights: [1, 1, 1]}]
    sense: le
    rhs: [0.6, 0.2]
