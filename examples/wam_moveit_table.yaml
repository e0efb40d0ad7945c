# The shipped 7-DOF WAM reaching over a table with two cans and a cereal box, from a MoveIt
# planning scene read as it is (moveit_table_scene.yaml). The scene is boxes and cylinders only,
# so it is planned on their exact distances without a grid (field: auto picks exact in 3-D).
robot: wam
scene: moveit_table_scene.yaml      # relative paths are read from this file's folder
start: [-1.0, 0.5, 0.0, 1.4, 0.0, 0.6, 0.0]
goal: [0.5, 0.0, 0.0, 1.2, 0.0, 0.5, 0.0]
