<?xml version="1.0"?>
<!--
  Planar two-link arm (SPEC.md section 2): two revolute links of 0.5 m in the x-y plane, joint
  axes z.  link1 starts at the base origin and points along its x axis; joint2 sits at x = 0.5 of
  link1; link2 points along its own x axis and ends at ee (x = 0.5 of link2).
  Limits: revolute, [-pi, pi] on both joints (a full turn without wrapping; the one_obstacle
  scene moves from (0, 0) to (pi/2, 0)).
  Collision spheres (spheres.yaml): radius 0.05, every 0.05 m along each link; link1 carries
  x = 0, 0.05, ..., 0.45 and link2 x = 0, 0.05, ..., 0.50 (21 spheres), so the whole 1 m of arm is
  covered from base to tip with no two spheres at the same point (link1's end is link2's start).
  The collision capsules below (cylinder + end spheres, radius 0.05) match that model.
  Loaded by torch_gvimp.robots.load("planar_2link") with workspace_dim = 2 (z dropped).
-->
<robot name="planar_2link">
  <link name="base_link"/>
  <link name="link1">
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <link name="link2">
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <link name="ee"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="10" velocity="3"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="10" velocity="3"/>
  </joint>
  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
</robot>
