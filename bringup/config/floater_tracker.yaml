# ROS parameters of the floater_tracker node (python -m drift_predictor.tracker_node).
# Defaults of drift_predictor.tracking.TrackerSettings and tracker_node.TrackerNodeSettings;
# floats need a decimal point, integers none (ROS parameter types).
floater_tracker:
  ros__parameters:
    # data association and life cycle
    gate_chi2: 9.21                 # Mahalanobis gate (chi-square 2 dof, 99 %)
    confirm_hits: 3                 # M of ...
    confirm_window: 5               # ... N covered frames
    lost_misses: 5                  # consecutive covered misses before LOST ...
    lost_timeout_s: 5.0             # ... spanning at least this long [s]
    tentative_timeout_s: 10.0
    reacquire_max_distance_m: 3.0
    # Kalman filter (velocity: Ornstein-Uhlenbeck around the flow estimate)
    measurement_std_m: 0.1          # used only when a detection carries no std
    flow_time_constant_s: 10.0
    flow_model_std_mps: 0.12        # the flow estimate's std misses unresolved vortex cores (tracking.py)
    no_flow_velocity_std_mps: 0.3
    no_flow_velocity_walk_mps15: 0.01
    position_diffusion_mps05: 0.005
    # collection events (/asv/collected)
    collect_radius_m: 1.0
    collect_suppress_radius_m: 0.5
    collect_suppress_s: 5.0
    # node
    process_rate_hz: 10.0
    publish_rate_hz: 2.0
    max_detection_age_s: 10.0
    max_future_s: 1.0
    max_flow_age_s: 120.0
    area_tolerance_m: 0.5
