# The shipped 7-DOF WAM moving its hand from one side of a box on a table to the other.
robot: wam
scene: shelf_scene.yaml      # relative paths are read from this file's folder
start: [-0.8, 0.9, 0.0, 1.2, 0.0, 0.5, 0.0]
goal: [0.8, 0.9, 0.0, 1.2, 0.0, 0.5, 0.0]
problem:
  n_states: 20
  total_time: 4.0
  sigma_obs: 2.0e-4
  epsilon: 0.1
planner:
  iterations: 20
  low_temp_iterations: 12
