# expect: 11:20: arms.right.goal is relative to the unknown object 'bottel' | known objects: bottle
fondue: 1
duration: 2.0
objects:
  bottle: {position: [0.5, 0.0, 0.0]}
arms:
  right:
    start: home
    goal:
      position: [0.0, 0.0, 0.25]
      relative_to: bottel
