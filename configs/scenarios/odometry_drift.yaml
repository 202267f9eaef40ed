# Odometry drift in the 36 m² mini warehouse. For the whole run the wheel odometry bends
# by 0.01 rad per metre driven (unequal wheel radii), on top of the profile's random
# drift: raw odometry ends metres from the truth. What it should show: the agent's
# believed pose, corrected on the places it knows, stays within 1 m of the truth.
#   aifnav explore --in-process --scenario odometry_drift
world: mini_warehouse
robot: turtlebot3_lds
events:
  - at: {time: 0.0}
    event: {type: odometry_fault, heading_bias_per_m: 0.01}
