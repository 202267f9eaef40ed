image: tolman.pgm
mode: trinary
resolution: 0.05
origin: [-0.4, -0.4, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
# aifnav extensions (ignored by Nav2 map_server)
start_pose: [5, 0.75, 1.5707963267948966]
goal_pose: [5, 12.5, 1.5707963267948966]
landmarks:
  block_a: [5, 5.5, 0]
  block_b: [5, 9.75, 0]
  junction_1: [5, 3.5, 1.5707963267948966]
  junction_2: [5, 7.5, 1.5707963267948966]
  route_2_corner: [1.5, 5.5, 1.5707963267948966]
  route_3_corner: [11.5, 8, 1.5707963267948966]
