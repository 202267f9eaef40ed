# Kidnapping in the 20 × 14 m warehouse, whose aisles look alike. At t = 420 s the robot
# is carried without notice into the first aisle (8.1, 2.55), a place the agent has
# explored. What it
# should show: the agent reports Lost, stops learning, relocalises on its known map and
# resumes exploring.
#   aifnav explore --in-process --scenario kidnapping
world: warehouse
robot: turtlebot3_lds
max_steps: 200
events:
  - at: {time: 420.0}
    event: {type: teleport, pose: {x: 8.1, y: 2.55, yaw: 3.1416}}
