# header.frame_id = "map" (ENU); header.stamp = time the states refer to [sim time]
std_msgs/Header header
FloaterTrack[] tracks
