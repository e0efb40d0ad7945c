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
  Collision/visual: one capsule (cylinder + end spheres) per link that holds the link's collision
  geometry in example-robot-data.  Collision spheres for planning: spheres.yaml.
-->
<robot name="panda">
  <link name="panda_link0">
    <visual><origin xyz="-0.046 0.0017 0.0569" rpy="-2.922022 -1.302983 2.85448"/><geometry><cylinder radius="0.1176" length="0.0354"/></geometry></visual>
    <visual><origin xyz="-0.029 0.0006 0.0614" rpy="0 0 0"/><geometry><sphere radius="0.1176"/></geometry></visual>
    <visual><origin xyz="-0.0631 0.0027 0.0523" rpy="0 0 0"/><geometry><sphere radius="0.1176"/></geometry></visual>
    <collision><origin xyz="-0.046 0.0017 0.0569" rpy="-2.922022 -1.302983 2.85448"/><geometry><cylinder radius="0.1176" length="0.0354"/></geometry></collision>
    <collision><origin xyz="-0.029 0.0006 0.0614" rpy="0 0 0"/><geometry><sphere radius="0.1176"/></geometry></collision>
    <collision><origin xyz="-0.0631 0.0027 0.0523" rpy="0 0 0"/><geometry><sphere radius="0.1176"/></geometry></collision>
  </link>
  <link name="panda_link1">
    <visual><origin xyz="-0.0002 -0.0327 -0.0749" rpy="-2.841305 -0.008379 0.055372"/><geometry><cylinder radius="0.0785" length="0.1583"/></geometry></visual>
    <visual><origin xyz="0.0005 -0.0561 0.0007" rpy="0 0 0"/><geometry><sphere radius="0.0785"/></geometry></visual>
    <visual><origin xyz="-0.0009 -0.0093 -0.1505" rpy="0 0 0"/><geometry><sphere radius="0.0785"/></geometry></visual>
    <collision><origin xyz="-0.0002 -0.0327 -0.0749" rpy="-2.841305 -0.008379 0.055372"/><geometry><cylinder radius="0.0785" length="0.1583"/></geometry></collision>
    <collision><origin xyz="0.0005 -0.0561 0.0007" rpy="0 0 0"/><geometry><sphere radius="0.0785"/></geometry></collision>
    <collision><origin xyz="-0.0009 -0.0093 -0.1505" rpy="0 0 0"/><geometry><sphere radius="0.0785"/></geometry></collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-2.8973" upper="2.8973" effort="87.0" velocity="2.175"/>
  </joint>
  <link name="panda_link2">
    <visual><origin xyz="0.0003 -0.0757 0.0323" rpy="1.861764 -0.012209 -0.016401"/><geometry><cylinder radius="0.0787" length="0.1554"/></geometry></visual>
    <visual><origin xyz="0.0012 -0.0013 0.0546" rpy="0 0 0"/><geometry><sphere radius="0.0787"/></geometry></visual>
    <visual><origin xyz="-0.0007 -0.1501 0.0101" rpy="0 0 0"/><geometry><sphere radius="0.0787"/></geometry></visual>
    <collision><origin xyz="0.0003 -0.0757 0.0323" rpy="1.861764 -0.012209 -0.016401"/><geometry><cylinder radius="0.0787" length="0.1554"/></geometry></collision>
    <collision><origin xyz="0.0012 -0.0013 0.0546" rpy="0 0 0"/><geometry><sphere radius="0.0787"/></geometry></collision>
    <collision><origin xyz="-0.0007 -0.1501 0.0101" rpy="0 0 0"/><geometry><sphere radius="0.0787"/></geometry></collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-1.7628" upper="1.7628" effort="87.0" velocity="2.175"/>
  </joint>
  <link name="panda_link3">
    <visual><origin xyz="0.0392 0.0158 -0.0426" rpy="2.769407 -0.709519 -2.201143"/><geometry><cylinder radius="0.0787" length="0.1271"/></geometry></visual>
    <visual><origin xyz="0.0806 0.0334 0.0023" rpy="0 0 0"/><geometry><sphere radius="0.0787"/></geometry></visual>
    <visual><origin xyz="-0.0023 -0.0017 -0.0876" rpy="0 0 0"/><geometry><sphere radius="0.0787"/></geometry></visual>
    <collision><origin xyz="0.0392 0.0158 -0.0426" rpy="2.769407 -0.709519 -2.201143"/><geometry><cylinder radius="0.0787" length="0.1271"/></geometry></collision>
    <collision><origin xyz="0.0806 0.0334 0.0023" rpy="0 0 0"/><geometry><sphere radius="0.0787"/></geometry></collision>
    <collision><origin xyz="-0.0023 -0.0017 -0.0876" rpy="0 0 0"/><geometry><sphere radius="0.0787"/></geometry></collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-2.8973" upper="2.8973" effort="87.0" velocity="2.175"/>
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
    <axis xyz="0 0 1.0"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87.0" velocity="2.175"/>
  </joint>
  <link name="panda_link5">
    <visual><origin xyz="-0.0003 0.0355 -0.1081" rpy="-0.319327 0.001639 -0.000264"/><geometry><cylinder radius="0.0768" length="0.213"/></geometry></visual>
    <visual><origin xyz="-0.0004 0.0021 -0.2092" rpy="0 0 0"/><geometry><sphere radius="0.0768"/></geometry></visual>
    <visual><origin xyz="-0.0001 0.069 -0.007" rpy="0 0 0"/><geometry><sphere radius="0.0768"/></geometry></visual>
    <collision><origin xyz="-0.0003 0.0355 -0.1081" rpy="-0.319327 0.001639 -0.000264"/><geometry><cylinder radius="0.0768" length="0.213"/></geometry></collision>
    <collision><origin xyz="-0.0004 0.0021 -0.2092" rpy="0 0 0"/><geometry><sphere radius="0.0768"/></geometry></collision>
    <collision><origin xyz="-0.0001 0.069 -0.007" rpy="0 0 0"/><geometry><sphere radius="0.0768"/></geometry></collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-2.8973" upper="2.8973" effort="12.0" velocity="2.61"/>
  </joint>
  <link name="panda_link6">
    <visual><origin xyz="0.0429 0.0077 0.0072" rpy="2.8532 1.43505 2.811843"/><geometry><cylinder radius="0.0779" length="0.0761"/></geometry></visual>
    <visual><origin xyz="0.0051 0.0092 0.0121" rpy="0 0 0"/><geometry><sphere radius="0.0779"/></geometry></visual>
    <visual><origin xyz="0.0806 0.0062 0.0023" rpy="0 0 0"/><geometry><sphere radius="0.0779"/></geometry></visual>
    <collision><origin xyz="0.0429 0.0077 0.0072" rpy="2.8532 1.43505 2.811843"/><geometry><cylinder radius="0.0779" length="0.0761"/></geometry></collision>
    <collision><origin xyz="0.0051 0.0092 0.0121" rpy="0 0 0"/><geometry><sphere radius="0.0779"/></geometry></collision>
    <collision><origin xyz="0.0806 0.0062 0.0023" rpy="0 0 0"/><geometry><sphere radius="0.0779"/></geometry></collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-0.0175" upper="3.7525" effort="12.0" velocity="2.61"/>
  </joint>
  <link name="panda_link7">
    <visual><origin xyz="0.0149 0.0109 0.0759" rpy="-1.385657 0.851082 -0.7197"/><geometry><cylinder radius="0.0511" length="0.0627"/></geometry></visual>
    <visual><origin xyz="-0.0086 -0.0094 0.0721" rpy="0 0 0"/><geometry><sphere radius="0.0511"/></geometry></visual>
    <visual><origin xyz="0.0385 0.0312 0.0797" rpy="0 0 0"/><geometry><sphere radius="0.0511"/></geometry></visual>
    <collision><origin xyz="0.0149 0.0109 0.0759" rpy="-1.385657 0.851082 -0.7197"/><geometry><cylinder radius="0.0511" length="0.0627"/></geometry></collision>
    <collision><origin xyz="-0.0086 -0.0094 0.0721" rpy="0 0 0"/><geometry><sphere radius="0.0511"/></geometry></collision>
    <collision><origin xyz="0.0385 0.0312 0.0797" rpy="0 0 0"/><geometry><sphere radius="0.0511"/></geometry></collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1.0"/>
    <limit lower="-2.8973" upper="2.8973" effort="12.0" velocity="2.61"/>
  </joint>
  <link name="panda_link8"/>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="panda_hand">
    <visual><origin xyz="0.0001 -0.0019 0.0326" rpy="-1.54652 0.002192 -0.00214"/><geometry><cylinder radius="0.0576" length="0.144"/></geometry></visual>
    <visual><origin xyz="-0.0001 -0.0738 0.0308" rpy="0 0 0"/><geometry><sphere radius="0.0576"/></geometry></visual>
    <visual><origin xyz="0.0002 0.0701 0.0343" rpy="0 0 0"/><geometry><sphere radius="0.0576"/></geometry></visual>
    <collision><origin xyz="0.0001 -0.0019 0.0326" rpy="-1.54652 0.002192 -0.00214"/><geometry><cylinder radius="0.0576" length="0.144"/></geometry></collision>
    <collision><origin xyz="-0.0001 -0.0738 0.0308" rpy="0 0 0"/><geometry><sphere radius="0.0576"/></geometry></collision>
    <collision><origin xyz="0.0002 0.0701 0.0343" rpy="0 0 0"/><geometry><sphere radius="0.0576"/></geometry></collision>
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
    <visual><origin xyz="0 0.0121 0.0277" rpy="0.064627 0 0"/><geometry><cylinder radius="0.0175" length="0.0433"/></geometry></visual>
    <visual><origin xyz="0 0.0135 0.0061" rpy="0 0 0"/><geometry><sphere radius="0.0175"/></geometry></visual>
    <visual><origin xyz="0 0.0107 0.0493" rpy="0 0 0"/><geometry><sphere radius="0.0175"/></geometry></visual>
    <collision><origin xyz="0 0.0121 0.0277" rpy="0.064627 0 0"/><geometry><cylinder radius="0.0175" length="0.0433"/></geometry></collision>
    <collision><origin xyz="0 0.0135 0.0061" rpy="0 0 0"/><geometry><sphere radius="0.0175"/></geometry></collision>
    <collision><origin xyz="0 0.0107 0.0493" rpy="0 0 0"/><geometry><sphere radius="0.0175"/></geometry></collision>
  </link>
  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_hand"/>
    <child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="0" upper="0.04" effort="100.0" velocity="0.2"/>
  </joint>
  <link name="panda_rightfinger">
    <visual><origin xyz="0 -0.0121 0.0277" rpy="3.076965 0 0"/><geometry><cylinder radius="0.0175" length="0.0433"/></geometry></visual>
    <visual><origin xyz="0 -0.0107 0.0493" rpy="0 0 0"/><geometry><sphere radius="0.0175"/></geometry></visual>
    <visual><origin xyz="0 -0.0135 0.0061" rpy="0 0 0"/><geometry><sphere radius="0.0175"/></geometry></visual>
    <collision><origin xyz="0 -0.0121 0.0277" rpy="3.076965 0 0"/><geometry><cylinder radius="0.0175" length="0.0433"/></geometry></collision>
    <collision><origin xyz="0 -0.0107 0.0493" rpy="0 0 0"/><geometry><sphere radius="0.0175"/></geometry></collision>
    <collision><origin xyz="0 -0.0135 0.0061" rpy="0 0 0"/><geometry><sphere radius="0.0175"/></geometry></collision>
  </link>
  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_hand"/>
    <child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 -1.0 0"/>
    <limit lower="0" upper="0.04" effort="100.0" velocity="0.2"/>
    <mimic joint="panda_finger_joint1" multiplier="1" offset="0"/>
  </joint>
</robot>
