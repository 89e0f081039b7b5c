"""The world a mission runs in: the scenario schema (area, reefs, floaters, moving obstacles, the
true current) and the flow model. Shared by the simulators of the boat (asv_sim) and of the UAV's
sensors (uav_flow_sensor); no ROS."""
