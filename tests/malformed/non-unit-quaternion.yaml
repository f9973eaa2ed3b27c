# expect: 8:20: arms.right.goal.orientation has norm 2, not 1 | divide by the norm: {w: 1, x: 0, y: 0, z: 0}
fondue: 1
duration: 2.0
arms:
  right:
    goal:
      position: [0.5, 0.0, 0.3]
      orientation: {w: 2, x: 0, y: 0, z: 0}
