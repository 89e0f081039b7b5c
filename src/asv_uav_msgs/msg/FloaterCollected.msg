# The boat's bin sensor: a floater went into the collector. No identity, like the real sensor.
std_msgs/Header header             # stamp = collection time [sim time]; frame_id = "map"
geometry_msgs/Point position       # boat's capture point at that moment, map ENU [m]
uint32 count                       # total collected so far
