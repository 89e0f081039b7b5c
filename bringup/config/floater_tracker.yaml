# ROS parameters of the floater_tracker node (python -m drift_predictor.tracker_node): overrides only.
# The tuned values are the defaults of drift_predictor.tracking.TrackerSettings and
# tracker_node.TrackerNodeSettings; floats need a decimal point, integers none (ROS parameter types).
/**/floater_tracker:   # any namespace (run_all.py --namespace)
  ros__parameters: {}
