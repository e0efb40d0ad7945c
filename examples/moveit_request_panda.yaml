# A MoveIt motion plan request (moveit_msgs/MotionPlanRequest as YAML), the form of a
# MotionBenchMaker request file: the Panda's start state, with its fingers, and a joint goal.
# torch-gvimp plan --robot panda --scene examples/moveit_table_scene.yaml --request examples/moveit_request_panda.yaml
group_name: panda_arm
allowed_planning_time: 5.0
num_planning_attempts: 1
planner_id: ""
start_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7,
           panda_finger_joint1, panda_finger_joint2]
    position: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.04, 0.04]
  is_diff: false
goal_constraints:
  - name: ""
    joint_constraints:
      - {joint_name: panda_joint1, position: 0.8, tolerance_above: 0.001, tolerance_below: 0.001, weight: 1.0}
      - {joint_name: panda_joint2, position: -0.3, tolerance_above: 0.001, tolerance_below: 0.001, weight: 1.0}
      - {joint_name: panda_joint3, position: 0.0, tolerance_above: 0.001, tolerance_below: 0.001, weight: 1.0}
      - {joint_name: panda_joint4, position: -2.0, tolerance_above: 0.001, tolerance_below: 0.001, weight: 1.0}
      - {joint_name: panda_joint5, position: 0.0, tolerance_above: 0.001, tolerance_below: 0.001, weight: 1.0}
      - {joint_name: panda_joint6, position: 1.9, tolerance_above: 0.001, tolerance_below: 0.001, weight: 1.0}
      - {joint_name: panda_joint7, position: 0.785, tolerance_above: 0.001, tolerance_below: 0.001, weight: 1.0}
