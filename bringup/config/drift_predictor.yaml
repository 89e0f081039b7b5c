# ROS parameters of the drift_predictor node (python -m drift_predictor.predictor_node).
# The orchestrator overrides `mode` (none | uniform | field) and passes use_sim_time:=true.
# Everything not listed keeps the default of its settings dataclass
# (drift_predictor.prediction.PredictionSettings, drift_predictor.field.FieldSettings,
# drift_predictor.predictor_node.PredictorNodeSettings).
drift_predictor:
  ros__parameters:
    mode: field                       # prediction mode
    horizon_s: 120.0                  # prediction horizon, counted from now [s]
    step_s: 1.0                       # spacing of the predicted points [s]
    diffusion_std_m_per_sqrt_s: 0.006 # unmodelled motion (wind, the floater's random walk) [m/sqrt(s)]
    no_flow_speed_std_mps: 0.3        # drift 1-sigma before any flow sample [m/s]
    field:
      length_scales_m: [1.0, 1.5, 2.5, 4.0, 8.0]     # GP (RBF) length-scale candidates [m]
      signal_stds_mps: [0.002, 0.005, 0.01, 0.02, 0.05, 0.12]
      micro_scale_stds_mps: [0.0, 0.02]        # sub-resolution variability candidates [m/s]
      max_samples: 300
      temporal_model: true            # trend and period when the data support them (BIC)
      min_period_s: 8.0
      max_period_s: 600.0
    node:
      refit_period_s: 1.0             # refit check (only when new samples arrived) [s sim]
      publish_period_s: 0.5           # /predictor/flow_field and /predictor/predictions [s sim]
      grid_resolution_m: 0.5          # flow-field grid cell [m]
      max_sample_age_s: 600.0
      area_tolerance_m: 0.5
