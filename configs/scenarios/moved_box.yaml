# Moved box (the paper's moved-obstacle experiment) in the 36 m² mini warehouse. A pallet
# (1.0 × 0.6 m) is stored inside the middle rack, out of sight; at t = 60 s it is pulled
# out into the left side aisle, between the lower and the middle aisle, onto a place the
# agent has visited. What it shows: when the agent next tries to go there, the
# move fails, the edges into that state weaken, the agent reaches the far side along the
# middle aisle instead, and the rest of its map stays as it was.
#   aifnav explore --in-process --scenario moved_box
world: mini_warehouse
robot: turtlebot3_lds
events:
  - at: {time: 0.0}
    event: {type: add_box, id: pallet, obstacle: {pose: {x: 3.0, y: 3.45, yaw: 0}, size_x: 1.0, size_y: 0.6}}
  - at: {time: 60.0}
    event: {type: move_box, id: pallet, pose: {x: 0.6, y: 3.45, yaw: 0}}
