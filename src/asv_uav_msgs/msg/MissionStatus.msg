# Mission progress, from the simulator's ground truth (evaluation only; the control stack never reads it,
# but for segment_index when the planner restarts mid-mission).
uint8 STATE_STARTING = 0
uint8 STATE_RUNNING = 1
uint8 STATE_COMPLETED = 2          # every floater collected or lost and the final target reached
uint8 STATE_TIMEOUT = 3

std_msgs/Header header
uint8 state
uint32 total                       # floaters in the scenario
uint32 collected
uint32 lost                        # left the area or stranded
uint32 remaining                   # total - collected - lost
float64 elapsed_s                  # sim time since the mission started [s]
float64 distance_travelled_m       # boat's ground track length [m]
uint32 collisions                  # contact events (reef or moving obstacle), counted once per contact
uint32 reef_collisions
uint32 obstacle_collisions
float64 min_clearance_reef_m       # smallest hull-to-reef distance so far [m]
float64 min_clearance_obstacle_m   # smallest hull-to-moving-obstacle distance so far [m]
bool final_target_reached
uint32 segment_index              # the mission segment under way (index into the scenario's segments); the
                                   # planner reads it only to resume there after a restart
