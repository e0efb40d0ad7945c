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
  Collision/visual: one capsule (cylinder + end spheres) per link that holds the link's collision
  mesh in example-robot-data.  Collision spheres for planning: spheres.yaml.
-->
<robot name="ur5">
  <link name="base_link">
    <visual><origin xyz="-0.0046 -0.0168 0.0075" rpy="-1.569966 0.221939 -0.221756"/><geometry><cylinder radius="0.0751" length="0.0401"/></geometry></visual>
    <visual><origin xyz="-0.009 -0.0364 0.0075" rpy="0 0 0"/><geometry><sphere radius="0.0751"/></geometry></visual>
    <visual><origin xyz="-0.0001 0.0028 0.0075" rpy="0 0 0"/><geometry><sphere radius="0.0751"/></geometry></visual>
    <collision><origin xyz="-0.0046 -0.0168 0.0075" rpy="-1.569966 0.221939 -0.221756"/><geometry><cylinder radius="0.0751" length="0.0401"/></geometry></collision>
    <collision><origin xyz="-0.009 -0.0364 0.0075" rpy="0 0 0"/><geometry><sphere radius="0.0751"/></geometry></collision>
    <collision><origin xyz="-0.0001 0.0028 0.0075" rpy="0 0 0"/><geometry><sphere radius="0.0751"/></geometry></collision>
  </link>
  <link name="base"/>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>
  <link name="shoulder_link">
    <visual><origin xyz="0.0001 -0.0037 -0.002" rpy="0.573829 0.10841 0.032016"/><geometry><cylinder radius="0.0879" length="0.0049"/></geometry></visual>
    <visual><origin xyz="-0.0002 -0.0024 -0.0041" rpy="0 0 0"/><geometry><sphere radius="0.0879"/></geometry></visual>
    <visual><origin xyz="0.0004 -0.005 0" rpy="0 0 0"/><geometry><sphere radius="0.0879"/></geometry></visual>
    <collision><origin xyz="0.0001 -0.0037 -0.002" rpy="0.573829 0.10841 0.032016"/><geometry><cylinder radius="0.0879" length="0.0049"/></geometry></collision>
    <collision><origin xyz="-0.0002 -0.0024 -0.0041" rpy="0 0 0"/><geometry><sphere radius="0.0879"/></geometry></collision>
    <collision><origin xyz="0.0004 -0.005 0" rpy="0 0 0"/><geometry><sphere radius="0.0879"/></geometry></collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150.0" velocity="3.15"/>
  </joint>
  <link name="upper_arm_link">
    <visual><origin xyz="-0.2126 0.0002 0.1405" rpy="-1.396498 -1.566369 1.392139"/><geometry><cylinder radius="0.0919" length="0.4253"/></geometry></visual>
    <visual><origin xyz="0.0001 -0.0008 0.1404" rpy="0 0 0"/><geometry><sphere radius="0.0919"/></geometry></visual>
    <visual><origin xyz="-0.4252 0.0011 0.1407" rpy="0 0 0"/><geometry><sphere radius="0.0919"/></geometry></visual>
    <collision><origin xyz="-0.2126 0.0002 0.1405" rpy="-1.396498 -1.566369 1.392139"/><geometry><cylinder radius="0.0919" length="0.4253"/></geometry></collision>
    <collision><origin xyz="0.0001 -0.0008 0.1404" rpy="0 0 0"/><geometry><sphere radius="0.0919"/></geometry></collision>
    <collision><origin xyz="-0.4252 0.0011 0.1407" rpy="0 0 0"/><geometry><sphere radius="0.0919"/></geometry></collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150.0" velocity="3.15"/>
  </joint>
  <link name="forearm_link">
    <visual><origin xyz="-0.1859 -0.0007 0.0206" rpy="-3.105831 -1.49294 3.102933"/><geometry><cylinder radius="0.0702" length="0.4162"/></geometry></visual>
    <visual><origin xyz="0.0216 -0.0013 0.0368" rpy="0 0 0"/><geometry><sphere radius="0.0702"/></geometry></visual>
    <visual><origin xyz="-0.3934 -0.0001 0.0044" rpy="0 0 0"/><geometry><sphere radius="0.0702"/></geometry></visual>
    <collision><origin xyz="-0.1859 -0.0007 0.0206" rpy="-3.105831 -1.49294 3.102933"/><geometry><cylinder radius="0.0702" length="0.4162"/></geometry></collision>
    <collision><origin xyz="0.0216 -0.0013 0.0368" rpy="0 0 0"/><geometry><sphere radius="0.0702"/></geometry></collision>
    <collision><origin xyz="-0.3934 -0.0001 0.0044" rpy="0 0 0"/><geometry><sphere radius="0.0702"/></geometry></collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150.0" velocity="3.15"/>
  </joint>
  <link name="wrist_1_link">
    <visual><origin xyz="0 0.0038 -0.0024" rpy="1.408156 -0.015111 -0.012833"/><geometry><cylinder radius="0.0578" length="0.0176"/></geometry></visual>
    <visual><origin xyz="0.0001 0.0125 -0.0038" rpy="0 0 0"/><geometry><sphere radius="0.0578"/></geometry></visual>
    <visual><origin xyz="-0.0002 -0.0049 -0.001" rpy="0 0 0"/><geometry><sphere radius="0.0578"/></geometry></visual>
    <collision><origin xyz="0 0.0038 -0.0024" rpy="1.408156 -0.015111 -0.012833"/><geometry><cylinder radius="0.0578" length="0.0176"/></geometry></collision>
    <collision><origin xyz="0.0001 0.0125 -0.0038" rpy="0 0 0"/><geometry><sphere radius="0.0578"/></geometry></collision>
    <collision><origin xyz="-0.0002 -0.0049 -0.001" rpy="0 0 0"/><geometry><sphere radius="0.0578"/></geometry></collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0.10915" rpy="0 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.2"/>
  </joint>
  <link name="wrist_2_link">
    <visual><origin xyz="-0.0005 -0.0038 -0.0032" rpy="1.715912 -0.018194 -0.021045"/><geometry><cylinder radius="0.0573" length="0.0206"/></geometry></visual>
    <visual><origin xyz="-0.0004 0.0063 -0.0017" rpy="0 0 0"/><geometry><sphere radius="0.0573"/></geometry></visual>
    <visual><origin xyz="-0.0007 -0.014 -0.0046" rpy="0 0 0"/><geometry><sphere radius="0.0573"/></geometry></visual>
    <collision><origin xyz="-0.0005 -0.0038 -0.0032" rpy="1.715912 -0.018194 -0.021045"/><geometry><cylinder radius="0.0573" length="0.0206"/></geometry></collision>
    <collision><origin xyz="-0.0004 0.0063 -0.0017" rpy="0 0 0"/><geometry><sphere radius="0.0573"/></geometry></collision>
    <collision><origin xyz="-0.0007 -0.014 -0.0046" rpy="0 0 0"/><geometry><sphere radius="0.0573"/></geometry></collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.09465 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.2"/>
  </joint>
  <link name="wrist_3_link">
    <visual><origin xyz="0.0003 -0.0027 -0.0162" rpy="-1.477763 0.151083 -0.137687"/><geometry><cylinder radius="0.043" length="0.0044"/></geometry></visual>
    <visual><origin xyz="0 -0.0049 -0.0164" rpy="0 0 0"/><geometry><sphere radius="0.043"/></geometry></visual>
    <visual><origin xyz="0.0007 -0.0006 -0.016" rpy="0 0 0"/><geometry><sphere radius="0.043"/></geometry></visual>
    <collision><origin xyz="0.0003 -0.0027 -0.0162" rpy="-1.477763 0.151083 -0.137687"/><geometry><cylinder radius="0.043" length="0.0044"/></geometry></collision>
    <collision><origin xyz="0 -0.0049 -0.0164" rpy="0 0 0"/><geometry><sphere radius="0.043"/></geometry></collision>
    <collision><origin xyz="0.0007 -0.0006 -0.016" rpy="0 0 0"/><geometry><sphere radius="0.043"/></geometry></collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0823 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.2"/>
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
