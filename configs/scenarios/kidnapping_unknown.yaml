# Kidnapping into the unknown (the dead-reckoning fallback) in the 20 × 14 m warehouse.
# At t = 420 s, while the agent explores the north-east corner, the robot is carried
# without notice 14 m away into the west end of the second aisle (4.6, 9.9), which the
# agent has not seen yet. What it
# shows: the agent is lost at once, finds nothing on its map to relocalise on, and after
# `model.relocalise_timeout` steps trusts its dead reckoning again and goes on learning.
#   aifnav explore --in-process --scenario kidnapping_unknown
world: warehouse
robot: turtlebot3_lds
max_steps: 160
events:
  - at: {time: 420.0}
    event: {type: teleport, pose: {x: 4.6, y: 9.9, yaw: 0.0}}
