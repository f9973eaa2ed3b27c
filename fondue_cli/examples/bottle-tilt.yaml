# yaml-language-server: $schema=schemas/task.schema.json
# Pour: carry a bottle from its place to over the pot, tilt it by 100 degrees there at 60 %
# of the motion, and bring it back upright to where it was — a full pose task with a
# position via and an orientation via at the same instant.
fondue: 1
name: bottle-tilt
duration: 4.0
planner:
  knot_dt: 0.01
objects:
  pot: {position: [0.55, 0.0, 0.08], shape: {cylinder: {radius: 0.11, height: 0.12}}}
arms:
  right:
    base: {position: [0.0, -0.35, 0.0]}
    start:
      position: [0.45, -0.40, 0.40]
      orientation: {rpy_deg: [-90, 0, 0]}    # gripper horizontal, the bottle upright in it
    goal:
      position: [0.45, -0.40, 0.40]
      orientation: {rpy_deg: [-90, 0, 0]}
constraints:
  - type: via
    name: over the pot
    arm: right
    at: 0.6
    relative_to: pot
    position: [0.0, -0.12, 0.40]
    velocity: [0, 0, 0]
  - type: orientation_via
    name: bottle tilted by 100 degrees
    arm: right
    at: 0.6
    orientation: {rpy_deg: [10, 0, 0]}      # -90 + 100 degrees about x: neck down over the pot
  - type: halfspace
    arm: right
    normal: [0, 0, 1]
    offset: 0.25
