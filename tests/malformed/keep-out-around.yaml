# expect: 11:42: constraints[0] (keep_out) keeps out around the unknown object 'vace' | did you mean 'vase'? | 12:56: `radius` does not go with `around` | 13:77: constraints[2] (keep_out).point must be one of tool, flange, wrist; 'elbow' is not | 14:5: constraints[3] (keep_out) needs `radius`
fondue: 1
duration: 2.0
objects:
  vase: {position: [0.5, 0.0, 0.1], shape: {cylinder: {radius: 0.04, height: 0.2}}}
arms:
  right:
    start: {position: [0.4, -0.2, 0.3], orientation: {rpy_deg: [180, 0, 0]}}
    goal: {position: [0.4, 0.2, 0.3]}
constraints:
  - {type: keep_out, arm: right, around: vace, clearance: 0.05}
  - {type: keep_out, arm: right, around: vase, radius: 0.1}
  - {type: keep_out, arm: right, center: [0.5, 0, 0.1], radius: 0.1, point: elbow}
  - {type: keep_out, arm: right, center: [0.5, 0, 0.1]}
