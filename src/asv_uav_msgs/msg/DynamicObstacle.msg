# A moving obstacle (another boat, a swimmer's buoy...), as perceived by the boat.
uint32 id
geometry_msgs/Point position       # centre, map ENU [m]; z = 0
geometry_msgs/Vector3 velocity     # ground velocity, map ENU [m/s]; z = 0
float64 radius_m                   # radius of the obstacle's disc [m]
