# A point robot (radius 1 m) crossing a 40 m x 30 m yard past two walls and a round pillar.
robot:
  name: point2d
  radius: 1.0
scene:
  origin: [-20.0, -15.0]   # position of grid node (0, 0)
  shape: [401, 301]        # nodes per axis: 40 m x 30 m at 0.1 m
  cell_size: 0.1
  obstacles:
    - box: {center: [-6.0, -3.0], size: [4.0, 16.0]}
    - box: {center: [5.0, 4.0], size: [4.0, 16.0], angle: 0.3}   # rotated by 0.3 rad
    - sphere: {center: [-1.0, 10.0], radius: 2.5}
start: [-15.0, -10.0]
goal: [15.0, 9.0]
problem:
  n_states: 15
  total_time: 2.5
  qc: 0.8
  sigma_obs: 0.004
  epsilon: 0.6
  interpolation: 2        # also check 2 GP-interpolated states per segment
planner:
  type: gvi
  temperature: 10
  high_temperature: 100
  low_temp_iterations: 8
  iterations: 20
seeds: 4
