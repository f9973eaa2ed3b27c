# expect: 7:5: constraints[0] (via) is missing the required key 'arm' | add `arm:`
fondue: 1
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: via
    at: 0.5
    position: [0.5, 0.1, 0.3]
