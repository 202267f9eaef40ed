# Moved box (the paper's moved-obstacle experiment) in the 36 m² mini warehouse. A pallet
# (1.0 × 0.6 m) is stored inside the middle rack, out of sight. Once the robot has
# reached the place in the left side aisle beside the rack's end (it slowed within 0.4 m
# of (0.55, 3.2), as it does on each place it reaches) and is 1.5 m away, the pallet is
# pulled out onto that place, closing the side aisle between the lower and the middle
# aisle. What it shows: when the agent next tries to go there, the move fails, the edges
# into that state weaken, the agent reaches the far side along the middle aisle
# instead, and the rest of its map stays as it was.
#   aifnav explore --in-process --scenario moved_box
world: mini_warehouse
robot: turtlebot3_lds
events:
  - at: {time: 0.0}
    event: {type: add_box, id: pallet, obstacle: {pose: {x: 3.0, y: 3.45, yaw: 0}, size_x: 1.0, size_y: 0.6}}
  - at: {visited: {x: 0.55, y: 3.2, radius: 0.4, away: 1.5}}
    event: {type: move_box, id: pallet, pose: {x: 0.6, y: 3.2, yaw: 0}}
