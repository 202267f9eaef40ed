image: mini_warehouse.pgm
mode: trinary
resolution: 0.05
origin: [-0.4, -0.4, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
# aifnav extensions (ignored by Nav2 map_server)
start_pose: [3, 0.75, 1.5707963267948966]
goal_pose: [3, 5.55, 0]
landmarks:
  aisle_1: [3, 2.55, 0]
  aisle_2: [3, 4.05, 0]
  movable_box: [5.4, 3.3, 0]
  top_aisle: [3, 5.55, 0]
