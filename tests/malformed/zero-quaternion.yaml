# expect: 8:20: arms.right.goal.orientation has zero norm and is no rotation
fondue: 1
duration: 2.0
arms:
  right:
    goal:
      position: [0.5, 0.0, 0.3]
      orientation: {w: 0, x: 0, y: 0, z: 0}
