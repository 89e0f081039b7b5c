# Request from the local controller to the global planner.
uint8 REASON_STUCK = 0             # no progress within the progress radius over the window
uint8 REASON_OSCILLATING = 1
uint8 REASON_BLOCKED = 2           # every DWA sample invalid
uint8 REASON_SEGMENT_DONE = 3      # a cleaning point was reached

std_msgs/Header header
uint8 reason
string detail
