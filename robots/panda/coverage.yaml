# How far (m) each link's collision surface (example-robot-data's meshes) may lie outside its
# spheres in spheres.yaml: fit_spheres' tolerance (scripts/build_shipped_arms.py). The own check
# asks each sphere this clearance at least (torch_gvimp.defaults.sphere_margins).
panda_link0: 0.01
panda_link1: 0.01
panda_link2: 0.01
panda_link3: 0.01
panda_link4: 0.01
panda_link5: 0.01
panda_link6: 0.01
panda_link7: 0.01
panda_hand: 0.005
panda_leftfinger: 0.005
panda_rightfinger: 0.005
