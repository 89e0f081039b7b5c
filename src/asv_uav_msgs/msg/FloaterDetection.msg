# One camera detection of a floating object. No identity: the tracker associates.
geometry_msgs/Point position       # detected position on the water, map ENU [m]; z = 0
float64 position_std_m             # 1-sigma of the position error, each axis [m]
float64 confidence                 # detector confidence in [0, 1]
