# yaml-language-server: $schema=../schemas/scene.schema.json
# The FondueBot's table (thesis 4.2.1, fig. 4.10): two Pandas side by side facing the table,
# the caquelon on its burner between them, the wine and the spatula on the right arm's side,
# the cheese on the left's, a serving place at the front left. Positions are the centres of
# the shapes, in metres, world frame (z up, the table top at z = 0). Frames are where a
# gripper takes an object: the tool frame's pose (between the fingertips) in the object's frame.
fondue: 1
scene: fonduebot
table: {center: [0.55, 0.0], size: [0.9, 1.6], height: 0.0}
arms:
  left:  {base: {position: [0.0, 0.45, 0.0]}}
  right: {base: {position: [0.0, -0.45, 0.0]}}
objects:
  burner:
    position: [0.55, 0.0, 0.02]
    shape: {cylinder: {radius: 0.10, height: 0.04}}
  caquelon:                                   # the fondue pot, on the burner
    position: [0.55, 0.0, 0.09]
    shape: {cylinder: {radius: 0.10, height: 0.10}}
    parts:                                    # the handle, towards the left arm
      - {shape: {box: {size: [0.03, 0.12, 0.02]}}, position: [0.0, 0.15, 0.03]}
    mass: 1.5
    frames:
      handle: {position: [0.0, 0.17, 0.03], orientation: {rpy_deg: [180, 0, -90]}}  # from above, across
      opening: {position: [0.0, 0.0, 0.05]}
  probe:                                      # the PT1000, clipped on the pot's rim
    position: [0.635, 0.0, 0.15]
    shape: {cylinder: {radius: 0.004, height: 0.12}}
  wine_bottle:                                # 1.4 dl: 0.7 dl per person
    position: [0.58, -0.33, 0.09]
    shape: {cylinder: {radius: 0.03, height: 0.18}}
    mass: 0.35
    frames:
      grasp:                                  # from the side, fingers across; the bottle is round:
        position: [0.0, 0.0, 0.02]            # any turn about its axis grasps it alike, and the
        orientation: {rpy_deg: [0, 90, -40]}  # recipe takes the one with the largest margin
        candidates: {every_deg: 30}
      mouth: {position: [0.0, 0.0, 0.09]}
    contents: {wine_ml: 70 * persons}
  cheese_pack:                                # 400 g: 200 g per person
    position: [0.45, 0.32, 0.03]
    shape: {box: {size: [0.10, 0.06, 0.06]}}
    mass: 0.40
    frames:
      grasp: {position: [0.0, 0.0, 0.02], orientation: {rpy_deg: [180, 0, 0]}}     # from above
      mouth: {position: [0.0, 0.0, 0.03]}   # the open top
    contents: {cheese_g: 200 * persons}
  spatula_support:
    position: [0.60, -0.51, 0.05]
    shape: {box: {size: [0.05, 0.05, 0.10]}}
  spatula:                                    # upright on its raised support
    position: [0.60, -0.51, 0.20]
    shape: {box: {size: [0.015, 0.03, 0.20]}}
    mass: 0.06
    frames:
      grasp: {position: [0.0, 0.0, 0.04], orientation: {rpy_deg: [0, 90, -40]}}
      tip: {position: [0.0, 0.0, -0.10]}
  serving_place:                              # where the fondue is served (a marker: no shape)
    position: [0.60, 0.30, 0.09]
  bottle_place: {position: [0.58, -0.33, 0.09]}   # where things are put back
  cheese_place: {position: [0.45, 0.32, 0.03]}
  spatula_place: {position: [0.60, -0.51, 0.20]}
sensors:
  pot_temperature: {model: caquelon, burner: burner}
cameras:                                      # rendered in the simulator (docs/recipe-format.md, Cameras)
  scene:                                      # over the table, a little towards its front: all of it in view
    mount: world
    position: [0.80, 0.0, 1.45]
    look_at: [0.55, 0.0, 0.0]                 # the table's centre; the arms at the top of the image
    width: 320
    height: 240
    fov_deg: 50
    far: 3.0
    rate_hz: 2
  left_wrist:                                 # on the side of each hand, looking past the fingers
    mount: {arm: left, link: panda_hand}
    position: [-0.065, 0.0, 0.03]             # the side facing away from the arm's base when at home
    orientation: {rpy_deg: [0, 18, 0]}        # tilted towards the fingers' axis
    width: 320
    height: 240
    fov_deg: 60
    near: 0.02
    far: 2.0
    rate_hz: 2
  right_wrist:
    mount: {arm: right, link: panda_hand}
    position: [-0.065, 0.0, 0.03]
    orientation: {rpy_deg: [0, 18, 0]}
    width: 320
    height: 240
    fov_deg: 60
    near: 0.02
    far: 2.0
    rate_hz: 2
