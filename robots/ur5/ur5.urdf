<?xml version="1.0"?>
<!--
  Universal Robots UR5 (CB series), written from the published DH parameters
  (scripts/build_shipped_arms.py):  T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
    d     = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823]
    a     = [0, -0.425, -0.39225, 0, 0, 0]
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]
  regrouped per joint as origin Rx(alpha_(i-1)) Tx(a_(i-1)) Tz(d_i), rotation about its z: each link
  frame sits on its joint axis at height d_i (Universal Robots' current ROS convention).
  base_link is the ROS base (REP-103); "base" = base_link rotated by pi about z is the controller's
  base (DH frame 0); tool0 = wrist_3_link is the controller's tool flange (DH frame 6); "flange" is
  tool0 with x out of the flange (ROS-Industrial).  No gripper.
  Limits: +-2 pi on every joint, +-pi on the elbow (Universal Robots' ROS description).
  Collision/visual: one box, cylinder or capsule (cylinder + end spheres) per link that
  holds the link's collision mesh in example-robot-data; the base plate is a cylinder and the box
  of its cable stub, checked exactly against the other links (tg.robots.load("ur5") passes
  exact_links=["base_link"]).  Collision spheres for planning: spheres.yaml.
-->
<robot name="ur5">
  <link name="base_link">
    <visual><origin xyz="0 0 0.009" rpy="0 0 0"/><geometry><cylinder radius="0.074" length="0.0243"/></geometry></visual>
    <visual><origin xyz="0 -0.0882 0.0055" rpy="0 0 0"/><geometry><box size="0.0105 0.0438 0.0173"/></geometry></visual>
    <collision><origin xyz="0 0 0.009" rpy="0 0 0"/><geometry><cylinder radius="0.074" length="0.0243"/></geometry></collision>
    <collision><origin xyz="0 -0.0882 0.0055" rpy="0 0 0"/><geometry><box size="0.0105 0.0438 0.0173"/></geometry></collision>
  </link>
  <link name="base"/>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>
  <link name="shoulder_link">
    <visual><origin xyz="0 -0.0054 0.0016" rpy="-3.141592 0 -3.14157"/><geometry><box size="0.1192 0.1305 0.134"/></geometry></visual>
    <collision><origin xyz="0 -0.0054 0.0016" rpy="-3.141592 0 -3.14157"/><geometry><box size="0.1192 0.1305 0.134"/></geometry></collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
  </joint>
  <link name="upper_arm_link">
    <visual><origin xyz="-0.2126 0 0.1375" rpy="1.570796 0 1.571667"/><geometry><box size="0.1197 0.1341 0.5449"/></geometry></visual>
    <collision><origin xyz="-0.2126 0 0.1375" rpy="1.570796 0 1.571667"/><geometry><box size="0.1197 0.1341 0.5449"/></geometry></collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
  </joint>
  <link name="forearm_link">
    <visual><origin xyz="-0.1858 -0.009 0.0152" rpy="-2.896717 1.551023 0.293868"/><geometry><box size="0.1063 0.1165 0.4902"/></geometry></visual>
    <collision><origin xyz="-0.1858 -0.009 0.0152" rpy="-2.896717 1.551023 0.293868"/><geometry><box size="0.1063 0.1165 0.4902"/></geometry></collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.15"/>
  </joint>
  <link name="wrist_1_link">
    <visual><origin xyz="0.0001 0.0048 -0.003" rpy="1.570797 1e-06 0"/><geometry><box size="0.0778 0.0853 0.105"/></geometry></visual>
    <collision><origin xyz="0.0001 0.0048 -0.003" rpy="1.570797 1e-06 0"/><geometry><box size="0.0778 0.0853 0.105"/></geometry></collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0.10915" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_2_link">
    <visual><origin xyz="-0.0001 -0.0048 -0.0034" rpy="1.570798 2e-06 -3.14159"/><geometry><box size="0.0779 0.0845 0.105"/></geometry></visual>
    <collision><origin xyz="-0.0001 -0.0048 -0.0034" rpy="1.570798 2e-06 -3.14159"/><geometry><box size="0.0779 0.0845 0.105"/></geometry></collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.09465 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_3_link">
    <visual><origin xyz="0.0004 -0.0028 -0.0177" rpy="3.141593 0 2.513274"/><geometry><cylinder radius="0.0406" length="0.0348"/></geometry></visual>
    <collision><origin xyz="0.0004 -0.0028 -0.0177" rpy="3.141593 0 2.513274"/><geometry><cylinder radius="0.0406" length="0.0348"/></geometry></collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0823 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.2"/>
  </joint>
  <link name="flange"/>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 -1.5707963267948966 -1.5707963267948966"/>
  </joint>
  <link name="tool0"/>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 1.5707963267948966"/>
  </joint>
</robot>
