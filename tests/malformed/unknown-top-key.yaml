# expect: 4:1: unknown key 'constraint' in the task file | did you mean 'constraints'?
fondue: 1
duration: 2.0
constraint: []
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
