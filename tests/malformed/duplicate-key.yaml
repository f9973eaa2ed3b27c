# expect: 4:1: duplicate key 'duration' (first given at line 3)
fondue: 1
duration: 2.0
duration: 3.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
