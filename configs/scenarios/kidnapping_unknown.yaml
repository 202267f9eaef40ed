# Kidnapping into the unknown (the dead-reckoning fallback) in the 20 × 14 m warehouse.
# At t = 420 s, while the agent revisits the fourth aisle, the robot is carried without
# notice into the east aisles (18.6, 6.4), which the agent has not seen yet. What it
# shows: the agent is lost at once, finds nothing on its map to relocalise on, and after
# `model.relocalise_timeout` steps trusts its dead reckoning again and goes on learning.
#   aifnav explore --in-process --scenario kidnapping_unknown
world: warehouse
robot: turtlebot3_lds
max_steps: 160
events:
  - at: {time: 420.0}
    event: {type: teleport, pose: {x: 18.6, y: 6.4, yaw: 3.1416}}
