# expect: no plan of arm 'right' satisfies every constraint | 7:5: conflicts: constraints[0] (via at 0.800 s, line 7) | 11:5: conflicts: constraints[1] (halfspace during 0.000-2.000 s, line 11)
fondue: 1
duration: 2.0
arms:
  right: {start: home, goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: via
    arm: right
    at: 0.4
    position: [0.5, 0.1, 0.1]
  - type: halfspace
    arm: right
    normal: [0, 0, 1]
    offset: 0.2
  - type: box
    arm: right
    speed_max: 3.0
