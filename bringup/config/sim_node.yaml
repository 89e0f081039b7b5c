# ROS parameters of the simulator (python -m asv_sim.sim_node): overrides only. The tuned values
# are the defaults of asv_sim.sim_node.SimSettings and the autopilot's AutopilotSettings. The
# orchestrator adds scenario_path, seed, rtf, mavlink_port and timeout_s (and mavlink_key_file,
# sysid_enforce with --mavlink-key-file). sim_node runs on wall
# time and publishes /clock (never give it use_sim_time:=true). Floats must be written with a
# decimal point.
/**/sim_node:   # any namespace (run_all.py --namespace)
  ros__parameters: {}
