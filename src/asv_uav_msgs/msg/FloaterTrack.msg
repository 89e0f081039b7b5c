# A tracked floating object (also used for the simulator's ground truth on /sim/floaters).
uint8 STATUS_TENTATIVE = 0         # seen, not yet confirmed
uint8 STATUS_CONFIRMED = 1         # confirmed; a cleaning target
uint8 STATUS_LOST = 2              # not seen for too long (truth: left the area or stranded)
uint8 STATUS_COLLECTED = 3         # collected by the boat

uint32 id                          # stable identity
uint8 status
geometry_msgs/Point position       # estimated position, map ENU [m]; z = 0
geometry_msgs/Vector3 velocity     # estimated ground velocity, map ENU [m/s]; z = 0
float64[16] covariance             # row-major covariance of state [x, y, vx, vy] (m^2, m^2/s, m^2/s^2)
builtin_interfaces/Time last_update   # time of the last associated detection [sim time]
uint32 hits                        # associated detections so far
uint32 misses                      # consecutive frames covering the track without a detection
