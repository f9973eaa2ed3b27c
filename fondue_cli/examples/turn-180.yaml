# yaml-language-server: $schema=schemas/task.schema.json
# A half turn of the gripper about its own axis while it moves: the start and goal
# orientations are 180 degrees apart, the edge case where the shortest rotation's axis is
# ambiguous (q_goal is orthogonal to q_start on S^3): both ways round are as short. The
# via orientation at 50 % says which way to turn (the other would run joint 7 past its
# limit); quaternions must never flip sign between samples.
fondue: 1
name: turn-180
duration: 4.0
planner:
  knot_dt: 0.01
arms:
  right:
    start: home                                # pointing down, rpy [180, 0, 0]
    goal:
      position: [0.45, 0.15, 0.30]
      orientation: {rpy_deg: [180, 0, 180]}    # the same, turned by 180 degrees about z
constraints:
  - type: orientation_via
    name: turn anticlockwise (seen from above)
    arm: right
    at: 0.5
    orientation: {rpy_deg: [180, 0, 90]}
