# expect: 2:1: the task file is missing the required key 'duration'
fondue: 1
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
