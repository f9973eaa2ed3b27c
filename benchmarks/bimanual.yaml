# The benchmark task of benchmarks/plan.py: two arms, 5 s, a meet, a halfspace and a via.
# knot_dt is set by the benchmark (50, 20, 10 and 1 ms).
fondue: 1
name: bimanual-benchmark
duration: 5.0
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
    offset: [0.0, 0.10, 0.0]
    velocity: match
  - type: halfspace          # the right arm stays 25 cm above the table
    arm: right
    normal: [0, 0, 1]
    offset: 0.25
    during: [0.0, 1.0]
  - type: via                # the left arm passes over a mark at 25 %
    arm: left
    at: 0.25
    position: [0.55, 0.35, 0.26]
