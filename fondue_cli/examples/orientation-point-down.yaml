# yaml-language-server: $schema=schemas/task.schema.json
# The thesis's orientation experiment (4.1.3, fig. 4.4): 100 steps from a gripper pointing
# forward to one pointing straight down at the table. (fondue's home already points down,
# so the start here is a place in front of the arm with the gripper turned to point along +x;
# at 45 cm from the base and 40 cm high the wrist folds into the elbow's limit and the joints
# would accelerate at 5 times the Panda's limits: the whole-arm plan refuses it.)
# Unconstrained and at rest at both ends, the plan is the geodesic — a slerp — with the
# timing of a one-dimensional minimum-effort motion.
fondue: 1
name: orientation-point-down
duration: 2.0
planner:
  knot_dt: 0.02            # 100 steps (2 s: in 1 s the wrist would exceed its joint speed)
arms:
  right:
    start:
      position: [0.50, 0.0, 0.50]
      orientation: {rpy_deg: [0, 90, 0]}     # tool z axis along +x: pointing forward
    goal:
      position: [0.50, 0.0, 0.50]
      orientation: {rpy_deg: [180, 0, 0]}    # tool z axis along -z: pointing down
