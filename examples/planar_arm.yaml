# The shipped 2-link planar arm (links of 0.5 m) swinging past two boxes. Settings not given here
# come from the planar-arm defaults (docs/problem-format.md, "Defaults and precedence").
robot: planar_2link
scene:
  bounds: [[-1.2, -1.2], [1.2, 1.2]]
  cell_size: 0.01
  obstacles:
    - box: {center: [0.55, 0.75], size: [0.5, 0.3]}
    - box: {center: [-0.5, -0.6], size: [0.3, 0.3], angle: 0.5}
start: [0.0, 0.0]
goal: [2.4, 0.0]
problem:
  n_states: 20
  total_time: 6.0
