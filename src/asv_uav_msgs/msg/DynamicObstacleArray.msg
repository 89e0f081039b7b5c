# header.frame_id = "map" (ENU); header.stamp = time of the observation [sim time]
std_msgs/Header header
DynamicObstacle[] obstacles
