# expect: 9:11: constraints[0] (meet).arms names 'right' twice | a meeting needs two different arms
fondue: 1
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: meet
    at: 0.5
    arms: [right, right]
