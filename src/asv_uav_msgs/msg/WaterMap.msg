# Water map as mapped by the UAV. header.frame_id = "map" (ENU, metres, origin at home).
std_msgs/Header header
geometry_msgs/Polygon boundary     # navigable area boundary, map ENU [m]
geometry_msgs/Polygon[] obstacles  # reefs, banks, islands: closed polygons, map ENU [m]
string[] obstacle_names            # same length as obstacles
float64 origin_latitude_deg        # WGS84 latitude of the map origin [deg]
float64 origin_longitude_deg       # WGS84 longitude of the map origin [deg]
