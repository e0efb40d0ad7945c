# Collision spheres of the planar two-link arm: radius 0.05, every 0.05 m along each link,
# as [x, y, z, r] in the link frame (the link points along its x axis, 0.5 m long).
# link1: x = 0, 0.05, ..., 0.45 (its end x = 0.5 is link2's start); link2: x = 0, ..., 0.5
# (tip included): 21 spheres covering the arm from base to tip without duplicates.
link1:
  - [0.0, 0.0, 0.0, 0.05]
  - [0.05, 0.0, 0.0, 0.05]
  - [0.1, 0.0, 0.0, 0.05]
  - [0.15, 0.0, 0.0, 0.05]
  - [0.2, 0.0, 0.0, 0.05]
  - [0.25, 0.0, 0.0, 0.05]
  - [0.3, 0.0, 0.0, 0.05]
  - [0.35, 0.0, 0.0, 0.05]
  - [0.4, 0.0, 0.0, 0.05]
  - [0.45, 0.0, 0.0, 0.05]
link2:
  - [0.0, 0.0, 0.0, 0.05]
  - [0.05, 0.0, 0.0, 0.05]
  - [0.1, 0.0, 0.0, 0.05]
  - [0.15, 0.0, 0.0, 0.05]
  - [0.2, 0.0, 0.0, 0.05]
  - [0.25, 0.0, 0.0, 0.05]
  - [0.3, 0.0, 0.0, 0.05]
  - [0.35, 0.0, 0.0, 0.05]
  - [0.4, 0.0, 0.0, 0.05]
  - [0.45, 0.0, 0.0, 0.05]
  - [0.5, 0.0, 0.0, 0.05]
