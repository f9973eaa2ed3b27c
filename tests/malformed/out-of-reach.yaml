# expect: 7:7: arm 'right' cannot reach its goal pose: 1.50 m from the shoulder, the Panda reaches at most
fondue: 1
duration: 2.0
arms:
  right:
    goal:
      position: [1.5, 0.0, 0.3]
