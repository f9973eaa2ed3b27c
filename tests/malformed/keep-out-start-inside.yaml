# expect: 7:5: constraints[0] (keep_out during 0.000-2.000 s, line 7): the start (home) of arm 'right' is inside the keep-out sphere (0.004 m from its centre, radius 0.05 m)
fondue: 1
duration: 2.0
arms:
  right: {start: home, goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - type: keep_out
    arm: right
    center: [0.31, 0.0, 0.49]
    radius: 0.05
