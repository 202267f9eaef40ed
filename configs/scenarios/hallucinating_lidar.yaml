# Hallucinating lidar in the 36 m² mini warehouse. For the first 40 s the beams of the
# rear 63° (bearings 2.6 to 3.7 rad in the sensor frame) read maximum range, through the
# walls: the agent imagines passages out of the arena. What it should show: once the
# lidar is sound again, the failed moves erase the edges into those phantom places, and
# the run completes without a collision.
#   aifnav explore --in-process --scenario hallucinating_lidar
world: mini_warehouse
robot: turtlebot3_lds
events:
  - at: {time: 0.0}
    event: {type: lidar_fault, sector: {from: 2.6, to: 3.7}, duration: 40.0}
