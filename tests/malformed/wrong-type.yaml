# expect: 3:11: duration must be a number (s), not the text 'two seconds'
fondue: 1
duration: two seconds
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
