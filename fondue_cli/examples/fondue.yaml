# yaml-language-server: $schema=schemas/recipe.schema.json
# The FondueBot (thesis 4.2): two Pandas make a cheese fondue for two.
#   1. the right arm pours the wine (0.7 dl per person) into the caquelon on the burner;
#   2. wait until the wine is at 73 degrees C;
#   3. the left arm pours the cheese (200 g per person);
#   4. the left arm holds the pot by its handle while the right arm stirs with the spatula
#      until the mix is at 73 degrees C (the cheese has melted), then puts the spatula back;
#   5. the left arm serves: it carries the pot to the serving place.
# Every goal is written relative to an object of the scene, so the same recipe works when
# the bottle stands elsewhere or the pot is bigger; the first step looks where the pot, the
# bottle, the cheese and the spatula are (and how big), so it works when nobody told it where
# they are (`fondue sweep --hidden`).
fondue: 1
recipe: fondue
parameters:
  persons: 2
scene: scenes/fonduebot.yaml
planner: {knot_dt: 0.01}
tracking:
  controller: osc
  posture: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # every motion relaxes towards home
steps:
  # -- 0. look ---------------------------------------------------------------------------
  - name: find the pot, the bottle, the cheese and the spatula
    locate: {objects: [caquelon, wine_bottle, cheese_pack, spatula], camera: scene}   # their poses from the depth image
  # -- 1. wine ---------------------------------------------------------------------------
  - name: reach the bottle
    move:
      duration: 5.0
      arms:
        right:
          goal: {relative_to: wine_bottle.grasp, position: [0, 0, 0], orientation: {w: 1, x: 0, y: 0, z: 0}}
      constraints:
        # from the side: back along the fingers' approach axis (the grasp frame's z), turned before
        - {type: approach, arm: right, at: 0.7, axis: [0, 0, -1], distance: 0.10, relative_to: wine_bottle.grasp}
        - {type: halfspace, arm: right, normal: [0, 0, 1], offset: 0.03}           # above the table
        - {type: orientation_via, arm: right, at: 0.7, orientation: {w: 1, x: 0, y: 0, z: 0}, relative_to: wine_bottle.grasp}
    on_failure: {retry: 1}
  - name: grasp the bottle
    gripper: {arm: right, grasp: wine_bottle.grasp}
  - name: lift the bottle
    move:
      duration: 1.5
      arms:
        right: {goal: {relative_to: wine_bottle, position: [0.0, 0.0, 0.14]}}   # 12 cm straight up
  - name: carry the bottle over the pot, upright
    move:
      duration: 3.0
      arms:
        right: {goal: {relative_to: caquelon.opening, position: [0.0, -0.09, 0.20]}}
      constraints:
        - {type: halfspace, arm: right, normal: [0, 0, 1], offset: 0.2}
  - name: tilt the bottle over the pot
    move:
      duration: 2.5
      arms:
        right:
          goal:
            relative_to: caquelon.opening
            position: [0.0, -0.09, 0.17]
            orientation: {rpy_deg: [-50, -10, -90]}     # tipped 100 degrees towards the pot
  - name: pour the wine
    wait: {until: "wine_bottle.wine_ml <= 1", timeout: 30}
  - name: bottle upright again
    move:
      duration: 2.0
      arms:
        right:
          goal: {relative_to: caquelon.opening, position: [0.0, -0.09, 0.20], orientation: {rpy_deg: [0, 90, -40]}}
  - name: put the bottle back
    move:
      duration: 3.0
      arms:
        right: {goal: {relative_to: bottle_place, position: [0.0, 0.0, 0.02], orientation: {rpy_deg: [0, 90, -40]}}}
      constraints:
        - {type: approach, arm: right, at: 0.7, axis: [0, 0, 1], distance: 0.10}   # down onto its place
  - name: release the bottle
    gripper: {arm: right, release: true}
  - name: back away from the bottle
    move:
      duration: 2.0
      arms:
        right: {goal: {relative_to: wine_bottle.grasp, position: [-0.10, 0.0, -0.11]}}   # up (-x) and back (-z)
  # -- 2. warm the wine ------------------------------------------------------------------
  - name: warm the wine to 73 degrees C
    wait: {until: "pot_temperature >= 73", timeout: 900}
  # -- 3. cheese ------------------------------------------------------------------------
  - name: reach the cheese
    move:
      duration: 3.0
      arms:
        left:
          goal: {relative_to: cheese_pack.grasp, position: [0, 0, 0], orientation: {w: 1, x: 0, y: 0, z: 0}}
      constraints:
        - {type: approach, arm: left, at: 0.7, axis: [0, 0, 1], distance: 0.10}    # from above
  - name: grasp the cheese
    gripper: {arm: left, grasp: cheese_pack.grasp}
  - name: lift the cheese
    move:
      duration: 1.5
      arms:
        left: {goal: {relative_to: cheese_pack, position: [0.0, 0.0, 0.14]}}   # 12 cm up
  - name: carry the cheese over the pot
    move:
      duration: 3.0
      arms:
        left: {goal: {relative_to: caquelon.opening, position: [0.0, 0.05, 0.20]}}
      constraints:
        - {type: halfspace, arm: left, normal: [0, 0, 1], offset: 0.12}
  - name: tip the cheese out
    move:
      duration: 2.0
      arms:
        left:
          goal: {relative_to: caquelon.opening, position: [0.0, 0.03, 0.14], orientation: {rpy_deg: [80, 0, 0]}}
  - name: pour the cheese
    wait: {until: "cheese_pack.cheese_g <= 1", timeout: 30}
  - name: put the pack back
    move:
      duration: 3.0
      arms:
        left: {goal: {relative_to: cheese_place, position: [0.0, 0.0, 0.02], orientation: {rpy_deg: [180, 0, 0]}}}
      constraints:
        - {type: approach, arm: left, at: 0.7, axis: [0, 0, 1], distance: 0.10}
  - name: release the pack
    gripper: {arm: left, release: true}
  - name: lift the hand off the pack
    move:
      duration: 1.5
      arms:
        left: {goal: {relative_to: cheese_place, position: [0.0, 0.0, 0.17]}}
  # -- 4. stir --------------------------------------------------------------------------
  - name: left to the handle, right to the spatula
    move:
      duration: 3.0
      planner: {clearance: 0.008}   # the spatula stands beside the bottle: 8 mm for this reach
      arms:
        left:
          goal: {relative_to: caquelon.handle, position: [0, 0, 0], orientation: {w: 1, x: 0, y: 0, z: 0}}
        right:
          goal: {relative_to: spatula.grasp, position: [0, 0, 0], orientation: {w: 1, x: 0, y: 0, z: 0}}
      constraints:
        - {type: approach, arm: left, at: 0.7, axis: [0, 0, 1], distance: 0.08}
        - {type: approach, arm: right, at: 0.7, axis: [0, 0, -1], distance: 0.10, relative_to: spatula.grasp}
        - {type: separation, arms: [left, right], distance: 0.25}   # the hands never close
  - name: hold the pot
    gripper: {arm: left, grasp: caquelon.handle}
  - name: take the spatula
    gripper: {arm: right, grasp: spatula.grasp}
  - name: spatula into the pot
    move:
      duration: 4.0
      arms:
        left: {goal: here}                    # holds the pot
        right: {goal: {relative_to: caquelon.opening, position: [0.0, -0.02, 0.10], orientation: {rpy_deg: [0, 90, 0]}}}
      constraints:
        - {type: halfspace, arm: right, normal: [0, 0, 1], offset: 0.2, during: [0.0, 0.6]}
        - {type: separation, arms: [left, right], distance: 0.12}
  - name: stir until the cheese has melted
    repeat:
      until: "pot_temperature >= 73"
      timeout: 900
      steps:
        - move:
            duration: 1.0
            arms: {right: {goal: {relative_to: caquelon.opening, position: [0.04, -0.02, 0.10]}}}
        - move:
            duration: 1.0
            arms: {right: {goal: {relative_to: caquelon.opening, position: [0.0, 0.02, 0.10]}}}
        - move:
            duration: 1.0
            arms: {right: {goal: {relative_to: caquelon.opening, position: [-0.04, -0.02, 0.10]}}}
        - move:
            duration: 1.0
            arms: {right: {goal: {relative_to: caquelon.opening, position: [0.0, -0.06, 0.10]}}}
  - name: spatula out of the pot
    move:
      duration: 2.0
      arms:
        right: {goal: {relative_to: caquelon.opening, position: [0.0, 0.0, 0.30]}}
  - name: put the spatula back
    move:
      duration: 3.0
      arms:
        right: {goal: {relative_to: spatula_place, position: [0.0, 0.0, 0.04], orientation: {rpy_deg: [0, 90, -40]}}}
      constraints:
        - {type: approach, arm: right, at: 0.7, axis: [0, 0, 1], distance: 0.10}
  - name: release the spatula
    gripper: {arm: right, release: true}
  - name: back away from the spatula
    move:
      duration: 2.0
      arms:
        right: {goal: {relative_to: spatula_place, position: [-0.09, 0.08, 0.04]}}
  # -- 5. serve -------------------------------------------------------------------------
  - name: serve the fondue
    move:
      duration: 4.0
      arms:
        left: {goal: {relative_to: serving_place, position: [0.0, 0.17, 0.03]}}
      constraints:
        - {type: halfspace, arm: left, normal: [0, 0, 1], offset: 0.1}
  - name: check the fondue
    check: "caquelon.wine_ml >= 0.9 * 70 * persons and caquelon.cheese_g >= 0.9 * 200 * persons and pot_temperature >= 73"
  - name: let go of the pot
    gripper: {arm: left, release: true}
