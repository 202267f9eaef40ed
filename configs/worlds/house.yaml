image: house.pgm
mode: trinary
resolution: 0.05
origin: [-0.4, -0.4, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
# aifnav extensions (ignored by Nav2 map_server)
start_pose: [0.8, 4.8, 0]
goal_pose: [8.8, 6.6, 0]
landmarks:
  bathroom: [6, 6.5, 0]
  bedroom_1: [2.8, 6.8, 0]
  bedroom_2: [8.8, 6.6, 0]
  hallway: [6, 4.8, 0]
  kitchen: [8.5, 3.2, 0]
  living_room: [2.5, 2.5, 0]
