# ROS parameters of the uav_flow_sensor node (python -m uav_flow_sensor.node).
# The orchestrator adds scenario_path, seed and use_sim_time; a scenario's `uav:` mapping
# overrides these at start-up. Floats must be written with a decimal point (ROS parameter types).
uav_flow_sensor:
  ros__parameters:
    tick_rate_hz: 10.0          # main timer [Hz, sim]
    pose_rate_hz: 5.0           # /uav/pose [Hz, sim]
    truth_max_age_s: 2.0        # oldest /sim/floaters the camera still uses [s]
    survey:
      altitude_m: 12.0          # camera footprint side = 2 * altitude * tan(fov / 2)
      speed_mps: 3.0
      line_spacing_m: 2.5
      margin_m: 0.5
      sample_spacing_m: 2.0
      dwell_s: 3.0
      resurvey_period_s: 0.0    # 0: re-survey only on the /uav/survey service
      coarse_spacing_m: 3.5     # first pass over the whole area at this spacing, then the rest (0: one pass)
    radar:
      speed_noise_floor_mps: 0.01
      speed_noise_fraction: 0.05
      direction_noise_deg: 3.0
      min_detectable_speed_mps: 0.02
      dropout_probability: 0.05
      dwell_s: 3.0              # integration time; capped at survey.dwell_s
    camera:
      position_sigma_m: 0.1
      miss_probability: 0.1
      false_positive_rate: 0.05 # expected false detections per frame
      field_of_view_deg: 90.0
      frame_rate_hz: 1.0
    map:
      resolution_m: 0.1         # /map cell size [m]
