# ROS parameters of the dwa_controller node (python -m dwa_controller.node): overrides only.
# The tuned values are the defaults of the settings dataclasses (dwa_controller.dwa.DwaSettings,
# segments.SegmentSettings, progress.ProgressSettings (progress.*), controller.NodeSettings,
# critics.*Settings (critics.<name>.*)); their field descriptions say what each one does.
# The orchestrator adds use_sim_time, max_speed_mps, max_accel_mps2, hull_radius_m,
# capture_radius_m and arrive_radius_m from the scenario.
# Floats must be written with a decimal point (ROS parameter types).
/**/dwa_controller:   # any namespace (run_all.py --namespace)
  ros__parameters: {}
