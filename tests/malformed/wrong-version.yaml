# expect: 2:9: unsupported format version 2 | this fondue reads `fondue: 1`
fondue: 2
duration: 2.0
arms:
  right: {goal: {position: [0.5, 0.0, 0.3]}}
