# The GPMP2 baseline (MAP by Levenberg-Marquardt) on the narrow_gap scene, with the smaller
# collision radius the paper uses for GPMP2 there (r = 0.5 instead of GVI's 1.5).
scene: narrow_gap
robot: {name: point2d, radius: 0.5}
planner: {type: gpmp2, iterations: 50}
seeds: 4
