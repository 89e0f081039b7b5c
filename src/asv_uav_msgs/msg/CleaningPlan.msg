# Cleaning plan from the global planner. header.frame_id = "map" (ENU).
std_msgs/Header header             # stamp = planning time [sim time]
uint32 plan_id                     # increments with every (re)plan
string planner                     # "rrt_star" or "improved"
string replan_reason               # why this plan was made
CleaningTarget[] targets           # ordered: planned targets first in visiting order, skipped ones after
geometry_msgs/Point final_target   # where the mission ends, map ENU [m]
nav_msgs/Path path                 # whole path, start -> intercepts -> final target
uint32[] key_node_indices          # index into path.poses of each planned target's intercept, then of the final target
builtin_interfaces/Time eta_final  # predicted arrival at the final target [sim time]
float64 planning_time_s            # wall time spent planning [s]
uint32 iterations                  # tree iterations used over all legs
uint32 node_count                  # tree nodes over all legs
