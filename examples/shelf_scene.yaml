# A 3-D scene of primitives for the WAM: a table, a box on it and a ball, on a 2 cm grid.
origin: [-1.2, -1.2, -1.2]
shape: [121, 121, 121]
cell_size: 0.02
obstacles:
  - box: {center: [0.6, 0.0, -0.35], size: [0.6, 1.2, 0.05]}          # table top
  - box: {center: [0.6, 0.0, -0.1], size: [0.2, 0.2, 0.45], rpy: [0, 0, 0.4]}   # a box on it, turned 0.4 rad
  - sphere: {center: [0.3, 0.55, 0.5], radius: 0.12}
