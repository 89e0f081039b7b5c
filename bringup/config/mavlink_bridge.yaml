# ROS parameters of the MAVLink bridge (python -m asv_mavlink.bridge_node), the MAVROS role.
# The orchestrator adds connection (tcp:127.0.0.1:<mavlink_port>), auto_arm (true), the map
# origin (origin_lat_deg, origin_lon_deg), mavlink_key_file (with --mavlink-key-file) and
# use_sim_time. Every field of asv_mavlink.bridge_core.BridgeSettings can be set here (overrides
# only: its defaults are the tuned values); see docs/mavlink.md for a real ArduPilot Rover boat.
# Floats need a decimal point.
/**/mavlink_bridge:   # any namespace (run_all.py --namespace)
  ros__parameters: {}
