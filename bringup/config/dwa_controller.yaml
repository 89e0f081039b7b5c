# ROS parameters of the dwa_controller node (python -m dwa_controller.node).
# The orchestrator adds use_sim_time, max_speed_mps, max_accel_mps2, hull_radius_m,
# capture_radius_m and arrive_radius_m from the scenario. Every other parameter defaults to its settings dataclass
# (dwa_controller.dwa.DwaSettings, segments.SegmentSettings, progress.ProgressSettings,
# node.NodeSettings, critics.*Settings); the values below are those defaults, listed to be tuned.
# Floats must be written with a decimal point (ROS parameter types).
dwa_controller:
  ros__parameters:
    rate_hz: 10.0                 # control timer [1/sim s]
    odom_timeout_s: 1.0           # older odometry -> zero command [sim s] (10+ missed 20 Hz updates)
    plan_timeout_s: 0.0           # 0: a plan never goes stale
    obstacles_timeout_s: 1.0
    flow_timeout_s: 120.0
    tracks_timeout_s: 5.0
    replan_min_interval_s: 3.0
    evaluation_every_n: 5         # /dwa/evaluation (all samples) every 5th cycle: serialising it costs ~10-25 ms
    require_map: true             # zero command until /uav/water_map arrived
    hold_evade_margin_m: 0.15     # holding at the final target: a predicted obstacle this close -> move away
    surge_model_tolerance_mps: 0.3  # window from the modelled response to the last command while within this of the measured surge
    # dynamic window, sampling, rollouts (paper: 0.8 m/s, 0.8 m/s^2)
    max_yaw_rate_radps: 1.0
    max_yaw_accel_radps2: 2.0
    min_speed_mps: 0.0            # no reversing
    window_time_s: 0.25
    v_samples: 11
    w_samples: 21
    horizon_s: 3.0
    yaw_rate_hold_s: 1.0          # rollouts turn this long, then straighten (0: classic constant arcs)
    constant_arcs_too: true       # ... and every (v, w) is also scored as a constant arc (2x rollouts)
    turn_slowdown_start_rad: 0.6  # goal this far off the bow lowers the top speed ...
    turn_slowdown_full_rad: 1.4   # ... down to turn_speed_mps here
    turn_speed_mps: 0.35
    step_s: 0.1
    velocity_response: ramp       # ramp | instant
    current_mode: along_rollout   # along_rollout | at_boat
    normalization: none           # none | max | minmax (per-critic, across the valid samples)
    evade_reverse_speed_mps: 0.0  # blocked: escape commands over the whole range, none astern (Rover GUIDED cannot reverse)
    # segments
    homing_radius_m: 1.5
    homing_speed_mps: 0.6
    lookahead_m: 3.0
    lookahead_step_m: 0.25        # a local goal out of sight is pulled back along the path this much at a time
    sight_clearance_m: 0.5        # ... until the straight line to it keeps this distance from the reefs (boat centre)
    collect_match_radius_m: 1.5
    homing_timeout_s: 30.0
    final_decel_mps2: 0.4
    station_keep_radius_m: 1.0    # holding at the final target: drifted further -> approach again
    progress:
      required_movement_radius_m: 0.5
      movement_time_allowance_s: 10.0
      oscillation_window_s: 8.0
      oscillation_max_flips: 8
      recovery_duration_s: 2.0
    critics:
      heading: {weight: 0.3}      # paper alpha, eq. 8
      reef: {weight: 0.3, range_m: 1.0, contact_margin_m: 0.05, homing_range_m: 0.3}   # 0.3 m range while homing on a floater
      obstacles: {weight: 0.3, range_m: 1.0, contact_margin_m: 0.05, lookahead_s: 3.0}   # + 3 s beyond the horizon
      path: {weight: 0.4, scale_m: 1.0}                # eq. 9
      velocity: {weight: 0.4}     # paper gamma, eq. 10
      apf: {weight: 1.0, safety_distance_m: 0.75, eta: 0.5, homing_safety_distance_m: 0.3}   # eq. 4, gamma = 0.75, k_rep = 1/2; reefs within 0.3 m while homing
      progress: {weight: 1.0}
      twirling: {weight: 0.05}
