# expect: 8:10: constraints[0] (halfspace).arm names the unknown arm 'rihgt' | did you mean 'right'?
fondue: 1
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: halfspace
    arm: rihgt
    normal: [0, 0, 1]
    offset: 0.05
