# A MoveIt planning scene (moveit_msgs/PlanningScene written as YAML): a table with two cans and a
# cereal box lying on its side, in front of an arm whose base is at the origin of `world`.
# Read it with torch_gvimp.scenes.moveit.load_planning_scene; see that module for the form.
#
# - The table has an object pose (0.7 m ahead, turned 30° about z) and its five boxes (top, legs)
#   are given relative to that pose by primitive_poses.
# - can_1 has no pose: its primitive pose is in the header frame (world).
# - can_2 has a pose; its cylinder sits 7 cm above it.
# - cereal is turned -20° about z by its pose and laid on its side (90° about x) by its primitive
#   pose: in the world its 0.3 m edge is horizontal and its 0.2 m edge vertical.
# Dimensions follow shape_msgs/SolidPrimitive: box [x, y, z], cylinder [height, radius].
name: table_with_cans
world:
  collision_objects:
    - id: table
      header: {frame_id: world}
      pose:
        position: {x: 0.7, y: 0.0, z: 0.0}
        orientation: {x: 0.0, y: 0.0, z: 0.25881904510252074, w: 0.9659258262890683}   # 30° about z
      primitives:
        - {type: box, dimensions: [0.6, 0.9, 0.04]}     # top, upper surface at z = 0.40
        - {type: box, dimensions: [0.04, 0.04, 0.36]}   # legs
        - {type: box, dimensions: [0.04, 0.04, 0.36]}
        - {type: box, dimensions: [0.04, 0.04, 0.36]}
        - {type: box, dimensions: [0.04, 0.04, 0.36]}
      primitive_poses:
        - {position: {x: 0.0, y: 0.0, z: 0.38}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
        - {position: {x: 0.26, y: 0.41, z: 0.18}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
        - {position: {x: -0.26, y: 0.41, z: 0.18}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
        - {position: {x: 0.26, y: -0.41, z: 0.18}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
        - {position: {x: -0.26, y: -0.41, z: 0.18}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
      operation: add
    - id: can_1
      header: {frame_id: world}
      primitives:
        - {type: cylinder, dimensions: [0.12, 0.035]}
      primitive_poses:
        - {position: {x: 0.55, y: 0.15, z: 0.46}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
    - id: can_2
      header: {frame_id: world}
      pose:
        position: {x: 0.75, y: -0.2, z: 0.4}
        orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
      primitives:
        - {type: cylinder, dimensions: [0.14, 0.03]}
      primitive_poses:
        - {position: {x: 0.0, y: 0.0, z: 0.07}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}}
    - id: cereal
      header: {frame_id: world}
      pose:
        position: {x: 0.85, y: 0.15, z: 0.4}
        orientation: {x: 0.0, y: 0.0, z: -0.17364817766693033, w: 0.984807753012208}   # -20° about z
      primitives:
        - {type: box, dimensions: [0.06, 0.2, 0.3]}
      primitive_poses:
        - {position: {x: 0.0, y: 0.0, z: 0.1}, orientation: {x: 0.7071067811865476, y: 0.0, z: 0.0, w: 0.7071067811865476}}   # 90° about x
