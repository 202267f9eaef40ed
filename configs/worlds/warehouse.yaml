image: warehouse.pgm
mode: trinary
resolution: 0.05
origin: [-0.4, -0.4, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
# aifnav extensions (ignored by Nav2 map_server)
start_pose: [1, 1.2, 0]
goal_pose: [17.8, 1.4, 0]
landmarks:
  aisle_east_1: [14.6, 5.05, 0]
  aisle_west_1: [5.4, 5.05, 0]
  back_aisle: [10, 12.3, 0]
  cross_aisle: [10, 7.45, 1.5707963267948966]
  loading_area: [7.5, 1, 0]
  office: [17.8, 1.4, 0]
