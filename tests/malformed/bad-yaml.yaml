# expect: 6:3: this is not valid YAML: expected ',' or '}'
fondue: 1
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}
  left: x
