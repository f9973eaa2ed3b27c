# expect: 8:20: arms.right.goal.orientation mixes or lacks orientation forms (has rpy_deg, w)
fondue: 1
duration: 2.0
arms:
  right:
    goal:
      position: [0.5, 0.0, 0.3]
      orientation: {rpy_deg: [180, 0, 0], w: 1}
