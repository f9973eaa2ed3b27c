# yaml-language-server: $schema=schemas/task.schema.json
# A via point and a table: pass over a mark on the table at 40 % (at_s also works), and
# never go below 7 cm above the table top (z = 0, the height of the arm's base) — at every
# 1 ms sample, not only at the knots.
fondue: 1
name: via-table
duration: 3.0
planner:
  knot_dt: 0.02
arms:
  right:
    start: home
    goal: {position: [0.45, -0.30, 0.10]}
constraints:
  - type: via
    arm: right
    at: 0.4
    position: [0.60, 0.15, 0.08]
  - type: halfspace
    arm: right
    normal: [0, 0, 1]
    offset: 0.07             # 7 cm above the table top
    during: [0.0, 1.0]
