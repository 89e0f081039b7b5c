# One radar surface-velocity reading taken by the UAV.
# Frame: map (ENU, metres, origin at the scenario's home position).

builtin_interfaces/Time stamp      # time the reading completed (end of the dwell) [sim time]
geometry_msgs/Point position       # sampled point on the water surface, map ENU [m]; z = 0
geometry_msgs/Vector3 velocity     # measured surface velocity, map ENU [m/s]; z = 0
float64 speed_std_mps              # 1-sigma of the speed measurement [m/s]
float64 direction_std_rad          # 1-sigma of the direction measurement [rad]
float64 dwell_s                    # integration time of the reading [s]
