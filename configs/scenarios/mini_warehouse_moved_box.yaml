# The paper's moved-obstacle experiment in the 36 m² mini warehouse: a box stands in an
# aisle, and is moved after a minute of simulated time onto the aisle's middle.
#   aifnav explore --world mini_warehouse --robot turtlebot3_lds \
#       --scenario configs/scenarios/mini_warehouse_moved_box.yaml
- at: {time: 0.0}
  event: {type: add_box, id: box, obstacle: {pose: {x: 5.4, y: 3.3, yaw: 0}, size_x: 1.0, size_y: 0.6}}
- at: {time: 60.0}
  event: {type: move_box, id: box, pose: {x: 3.0, y: 3.3, yaw: 0}}
