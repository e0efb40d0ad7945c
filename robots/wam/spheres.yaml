# Collision spheres of the 7-DOF Barrett WAM: exactly the 16 spheres of SPEC.md section 2.
# Each row is [x, y, z, r] in the frame after joint link+1 (SPEC's link index from 0), i.e. the
# DH frame link+1 = T_1 ... T_{link+1}, which wam.urdf names wam_dh_<link+1>.
wam_dh_1:      # link 0
  - [0.0, 0.0, 0.0, 0.15]
wam_dh_2:      # link 1
  - [0.0, 0.0, 0.2, 0.06]
  - [0.0, 0.0, 0.3, 0.06]
  - [0.0, 0.0, 0.4, 0.06]
  - [0.0, 0.0, 0.5, 0.06]
wam_dh_3:      # link 2
  - [0.0, 0.0, 0.0, 0.06]
wam_dh_4:      # link 3
  - [0.0, 0.0, 0.1, 0.06]
  - [0.0, 0.0, 0.2, 0.06]
  - [0.0, 0.0, 0.3, 0.06]
wam_dh_6:      # link 5
  - [0.0, 0.0, 0.1, 0.06]
wam_dh_7:      # link 6 (hand)
  - [0.1, -0.025, 0.08, 0.04]
  - [0.1, 0.025, 0.08, 0.04]
  - [-0.1, 0.0, 0.08, 0.04]
  - [0.15, -0.025, 0.13, 0.04]
  - [0.15, 0.025, 0.13, 0.04]
  - [-0.15, 0.0, 0.13, 0.04]
