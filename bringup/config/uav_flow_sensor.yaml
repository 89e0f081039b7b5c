# ROS parameters of the uav_flow_sensor node (python -m uav_flow_sensor.node): overrides only.
# The tuned values are the defaults of the node's settings dataclasses (survey.*, radar.*,
# camera.*, map.*, and the node's own). The orchestrator adds scenario_path, seed and
# use_sim_time; a scenario's `uav:` mapping overrides these at start-up. Floats must be written
# with a decimal point (ROS parameter types).
/**/uav_flow_sensor:   # any namespace (run_all.py --namespace)
  ros__parameters: {}
