# Every sample of one DWA control cycle, in the spirit of Nav2 DWB's evaluation topic.
std_msgs/Header header             # frame_id = "map"
string[] critic_names
float64[] critic_weights
DwaSample[] samples
int32 best_index                   # -1 when every sample was invalid
geometry_msgs/Point segment_target # the key node the controller is tracking, map ENU [m]
uint32 segment_index
float64 cycle_time_s               # wall time of the cycle [s]
