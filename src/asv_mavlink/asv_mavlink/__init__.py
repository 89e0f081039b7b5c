"""The companion computer's MAVLink link to an ArduPilot Rover boat (the MAVROS role): the
``mavlink_bridge`` node (bridge_node) and its pure core (bridge_core). Drives the simulated boat
of asv_sim and a real one alike; it does not depend on the simulator."""
