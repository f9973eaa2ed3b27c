# expect: 11:5: the start of arm 'right' (its hand point [0, 0, -0.2104]) is inside the keep-out around 'lamp' (0.060 m from it, 0.1 m kept)
fondue: 1
duration: 2.0
objects:
  lamp: {position: [0.4, -0.2, 0.45], shape: {sphere: {radius: 0.05}}}
arms:
  right:
    start: {position: [0.4, -0.2, 0.3], orientation: {rpy_deg: [180, 0, 0]}}
    goal: {position: [0.4, 0.2, 0.3]}
constraints:
  - {type: keep_out, arm: right, around: lamp, clearance: 0.05, point: wrist}
