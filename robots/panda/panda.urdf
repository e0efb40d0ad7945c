<?xml version="1.0"?>
<!--
  Franka Emika Panda, written from Franka's published modified-DH table (scripts/build_shipped_arms.py):
    joint i: origin Rx(alpha_(i-1)) Tx(a_(i-1)) Tz(d_i), rotation about its z;
    a     = [0, 0, 0, 0.0825, -0.0825, 0, 0.088],  d = [0.333, 0, 0.316, 0, 0.384, 0, 0]
    alpha = [0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2];  flange panda_link8 at d = 0.107 above panda_link7.
  panda_hand = flange rotated -pi/4 about z; panda_hand_tcp 0.1034 above it; two prismatic fingers
  0.0584 above it, 0 .. 0.04 m each along +-y of the hand, finger 2 mimicking finger 1.
  Joint limits, velocities and torques: Franka's datasheet.  Link frames, names and joint zeros are
  those of Franka's own description (franka_description, example-robot-data).
  Collision/visual: one box, cylinder or capsule (cylinder + end spheres) per link that
  holds the link's collision geometry in example-robot-data.  Collision spheres for planning: spheres.yaml.
-->
<robot name="panda">
  <link name="panda_link0">
    <visual><origin xyz="-0.0429 0 0.07" rpy="0 0 -0.628319"/><geometry><cylinder radius="0.1147" length="0.1403"/></geometry></visual>
    <collision><origin xyz="-0.0429 0 0.07" rpy="0 0 -0.628319"/><geometry><cylinder radius="0.1147" length="0.1403"/></geometry></collision>
  </link>
  <link name="panda_link1">
    <visual><origin xyz="0 -0.0347 -0.0755" rpy="-0.298393 0.001389 -3.140486"/><geometry><box size="0.1104 0.1424 0.2758"/></geometry></visual>
    <collision><origin xyz="0 -0.0347 -0.0755" rpy="-0.298393 0.001389 -3.140486"/><geometry><box size="0.1104 0.1424 0.2758"/></geometry></collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link2">
    <visual><origin xyz="0 -0.0764 0.0345" rpy="-1.86806 0.001394 3.140005"/><geometry><box size="0.1104 0.1424 0.2777"/></geometry></visual>
    <collision><origin xyz="0 -0.0764 0.0345" rpy="-1.86806 0.001394 3.140005"/><geometry><box size="0.1104 0.1424 0.2777"/></geometry></collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link3">
    <visual><origin xyz="0.0333 0.0269 -0.0415" rpy="0.703715 0.223207 1.803128"/><geometry><box size="0.1256 0.132 0.2485"/></geometry></visual>
    <collision><origin xyz="0.0333 0.0269 -0.0415" rpy="0.703715 0.223207 1.803128"/><geometry><box size="0.1256 0.132 0.2485"/></geometry></collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link4">
    <visual><origin xyz="-0.0406 0.0458 0.0163" rpy="-1.969141 -0.665849 0.960133"/><geometry><cylinder radius="0.0755" length="0.1288"/></geometry></visual>
    <visual><origin xyz="-0.0008 -0.0009 0.036" rpy="0 0 0"/><geometry><sphere radius="0.0755"/></geometry></visual>
    <visual><origin xyz="-0.0804 0.0925 -0.0033" rpy="0 0 0"/><geometry><sphere radius="0.0755"/></geometry></visual>
    <collision><origin xyz="-0.0406 0.0458 0.0163" rpy="-1.969141 -0.665849 0.960133"/><geometry><cylinder radius="0.0755" length="0.1288"/></geometry></collision>
    <collision><origin xyz="-0.0008 -0.0009 0.036" rpy="0 0 0"/><geometry><sphere radius="0.0755"/></geometry></collision>
    <collision><origin xyz="-0.0804 0.0925 -0.0033" rpy="0 0 0"/><geometry><sphere radius="0.0755"/></geometry></collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link5">
    <visual><origin xyz="-0.003 0.0426 -0.1089" rpy="-2.891241 0.030169 3.109852"/><geometry><box size="0.1102 0.1299 0.3398"/></geometry></visual>
    <collision><origin xyz="-0.003 0.0426 -0.1089" rpy="-2.891241 0.030169 3.109852"/><geometry><box size="0.1102 0.1299 0.3398"/></geometry></collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link6">
    <visual><origin xyz="0.0423 0.0154 0.0103" rpy="3.141051 1.350902 3.134021"/><geometry><box size="0.0885 0.1333 0.1828"/></geometry></visual>
    <collision><origin xyz="0.0423 0.0154 0.0103" rpy="3.141051 1.350902 3.134021"/><geometry><box size="0.0885 0.1333 0.1828"/></geometry></collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link7">
    <visual><origin xyz="0.012 0.0121 0.0794" rpy="-0.836006 1.570519 3.091575"/><geometry><box size="0.0551 0.0881 0.1421"/></geometry></visual>
    <collision><origin xyz="0.012 0.0121 0.0794" rpy="-0.836006 1.570519 3.091575"/><geometry><box size="0.0551 0.0881 0.1421"/></geometry></collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link8"/>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="panda_hand">
    <visual><origin xyz="-0.0043 -0.0018 0.0205" rpy="-1.571777 0.248263 -3.140522"/><geometry><box size="0.0628 0.0927 0.2048"/></geometry></visual>
    <collision><origin xyz="-0.0043 -0.0018 0.0205" rpy="-1.571777 0.248263 -3.140522"/><geometry><box size="0.0628 0.0927 0.2048"/></geometry></collision>
  </link>
  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link8"/>
    <child link="panda_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="panda_hand_tcp"/>
  <joint name="panda_hand_tcp_joint" type="fixed">
    <parent link="panda_hand"/>
    <child link="panda_hand_tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
  <link name="panda_leftfinger">
    <visual><origin xyz="0 0.013 0.0278" rpy="-0.067684 0 3.141593"/><geometry><box size="0.0223 0.0252 0.0554"/></geometry></visual>
    <collision><origin xyz="0 0.013 0.0278" rpy="-0.067684 0 3.141593"/><geometry><box size="0.0223 0.0252 0.0554"/></geometry></collision>
  </link>
  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_hand"/>
    <child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="100" velocity="0.2"/>
  </joint>
  <link name="panda_rightfinger">
    <visual><origin xyz="0 -0.013 0.0278" rpy="0.067684 0 -3.141593"/><geometry><box size="0.0223 0.0252 0.0554"/></geometry></visual>
    <collision><origin xyz="0 -0.013 0.0278" rpy="0.067684 0 -3.141593"/><geometry><box size="0.0223 0.0252 0.0554"/></geometry></collision>
  </link>
  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_hand"/>
    <child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="100" velocity="0.2"/>
    <mimic joint="panda_finger_joint1" multiplier="1" offset="0"/>
  </joint>
</robot>
