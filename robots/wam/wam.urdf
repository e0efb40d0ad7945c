<?xml version="1.0"?>
<!--
  7-DOF Barrett WAM written from its standard DH parameters (SPEC.md section 2):
    T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i),  DH frame i = T_1 ... T_i, frame 0 = wam_base.
    a     = [0, 0, 0.045, -0.045, 0, 0, 0]
    alpha = [-pi/2, pi/2, -pi/2, pi/2, -pi/2, pi/2, 0]
    d     = [0, 0, 0.55, 0, 0.3, 0, 0.06]
  A URDF joint applies its origin, then its motion; so
    wam_link<i> = DH frame (i-1) . Rz(theta_i): joint wam_j<i> (axis z) has as origin the fixed
                  part Tz(d) Tx(a) Rx(alpha) of DH row i-1 (identity for i = 1);
    wam_dh_<i>  = DH frame i: a fixed child of wam_link<i> whose origin is the fixed part of row i.
  Tz(d) Tx(a) Rx(alpha) is the URDF origin xyz = "a 0 d", rpy = "alpha 0 0".
  The collision spheres of SPEC.md (robots/wam/spheres.yaml) live on the wam_dh_<i> frames; the
  collision/visual primitives below roughly follow them.  Base at the origin.
-->
<robot name="barrett_wam">
  <link name="wam_base"/>
  <link name="wam_link1"/>
  <joint name="wam_j1" type="revolute">
    <parent link="wam_base"/>
    <child link="wam_link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="60" velocity="2"/>
  </joint>
  <link name="wam_dh_1">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.15"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.15"/></geometry>
    </collision>
  </link>
  <joint name="wam_dh_1_joint" type="fixed">
    <parent link="wam_link1"/>
    <child link="wam_dh_1"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="wam_link2"/>
  <joint name="wam_j2" type="revolute">
    <parent link="wam_link1"/>
    <child link="wam_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="60" velocity="2"/>
  </joint>
  <link name="wam_dh_2">
    <visual>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="wam_dh_2_joint" type="fixed">
    <parent link="wam_link2"/>
    <child link="wam_dh_2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>
  <link name="wam_link3"/>
  <joint name="wam_j3" type="revolute">
    <parent link="wam_link2"/>
    <child link="wam_link3"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="60" velocity="2"/>
  </joint>
  <link name="wam_dh_3">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="wam_dh_3_joint" type="fixed">
    <parent link="wam_link3"/>
    <child link="wam_dh_3"/>
    <origin xyz="0.045 0 0.55" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="wam_link4"/>
  <joint name="wam_j4" type="revolute">
    <parent link="wam_link3"/>
    <child link="wam_link4"/>
    <origin xyz="0.045 0 0.55" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.9" upper="3.1" effort="60" velocity="2"/>
  </joint>
  <link name="wam_dh_4">
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="wam_dh_4_joint" type="fixed">
    <parent link="wam_link4"/>
    <child link="wam_dh_4"/>
    <origin xyz="-0.045 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>
  <link name="wam_link5"/>
  <joint name="wam_j5" type="revolute">
    <parent link="wam_link4"/>
    <child link="wam_link5"/>
    <origin xyz="-0.045 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.76" upper="1.24" effort="60" velocity="2"/>
  </joint>
  <link name="wam_dh_5"/>
  <joint name="wam_dh_5_joint" type="fixed">
    <parent link="wam_link5"/>
    <child link="wam_dh_5"/>
    <origin xyz="0 0 0.3" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="wam_link6"/>
  <joint name="wam_j6" type="revolute">
    <parent link="wam_link5"/>
    <child link="wam_link6"/>
    <origin xyz="0 0 0.3" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="60" velocity="2"/>
  </joint>
  <link name="wam_dh_6">
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="wam_dh_6_joint" type="fixed">
    <parent link="wam_link6"/>
    <child link="wam_dh_6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>
  <link name="wam_link7"/>
  <joint name="wam_j7" type="revolute">
    <parent link="wam_link6"/>
    <child link="wam_link7"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="60" velocity="2"/>
  </joint>
  <link name="wam_dh_7">
    <visual>
      <origin xyz="0 0 0.105" rpy="0 0 0"/>
      <geometry><box size="0.3 0.09 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.105" rpy="0 0 0"/>
      <geometry><box size="0.3 0.09 0.05"/></geometry>
    </collision>
  </link>
  <joint name="wam_dh_7_joint" type="fixed">
    <parent link="wam_link7"/>
    <child link="wam_dh_7"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>
</robot>
