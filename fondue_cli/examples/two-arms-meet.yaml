# yaml-language-server: $schema=schemas/task.schema.json
# Two arms meet at mid motion (thesis 2.2.5 fig. 2.9, 4.1.3 fig. 4.8): at 50 % the left
# tool is exactly 30 cm to the left of the right tool (the Panda hands are 21 cm wide), with
# equal velocities — the offset b of the thesis that keeps the robots from colliding.
# The planner chooses the meeting point; both arms are planned in one joint QP.
fondue: 1
name: two-arms-meet
duration: 4.0
planner:
  knot_dt: 0.01
arms:
  left:
    base: {position: [0.0, 0.45, 0.0]}
    start: home
    goal: {position: [0.45, 0.60, 0.30]}
  right:
    base: {position: [0.0, -0.45, 0.0]}
    start: home
    goal: {position: [0.45, -0.60, 0.30]}
constraints:
  - type: meet
    arms: [left, right]
    at: 0.5
    offset: [0.0, 0.30, 0.0]   # position_left - position_right
    velocity: match
