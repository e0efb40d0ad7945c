# How far (m) each link's collision surface (example-robot-data's meshes) may lie outside its
# spheres in spheres.yaml: fit_spheres' tolerance (scripts/build_shipped_arms.py). The own check
# asks each sphere this clearance at least (torch_gvimp.defaults.sphere_margins).
base_link: 0.01
shoulder_link: 0.01
upper_arm_link: 0.01
forearm_link: 0.01
wrist_1_link: 0.0
wrist_2_link: 0.0
wrist_3_link: 0.0
