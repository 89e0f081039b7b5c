# ROS parameters of the drift_predictor node (python -m drift_predictor.predictor_node).
# The orchestrator overrides `mode` (none | uniform | field) and passes use_sim_time:=true.
# Overrides only: everything not listed keeps the (tuned) default of its settings dataclass
# (drift_predictor.prediction.PredictionSettings, drift_predictor.field.FieldSettings,
# drift_predictor.predictor_node.PredictorNodeSettings).
/**/drift_predictor:   # any namespace (run_all.py --namespace)
  ros__parameters:
    field:
      signal_stds_mps: [0.002, 0.005, 0.01, 0.02, 0.05, 0.12]
