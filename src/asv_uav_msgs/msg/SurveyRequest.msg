# A request for a new UAV survey of the whole area (the topic twin of the /uav/survey service, which
# stays for operators). Published by global_planner when a mission segment starts.

std_msgs/Header header
string reason
