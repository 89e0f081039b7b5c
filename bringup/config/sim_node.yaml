# ROS parameters of the simulator (python -m asv_sim.sim_node). The orchestrator adds
# scenario_path, seed, rtf, mavlink_port and timeout_s. sim_node runs on wall time and publishes
# /clock (never give it use_sim_time:=true). Floats must be written with a decimal point.
sim_node:
  ros__parameters:
    # --- simulation (SimSettings) ---
    dt_s: 0.0                       # physics step [s]; 0 = the scenario's sim.dt_s (default 0.05)
    tick_hz: 50.0                   # wall-clock loop rate [Hz]
    max_catchup_steps: 40           # most physics steps per tick (beyond: the sim runs slower than rtf)
    truth_rate_hz: 20.0             # /sim/odom, /sim/floaters, /sim/obstacles [1/sim s]
    mission_status_rate_hz: 5.0     # /sim/mission_status [1/sim s] (also on every state change)
    flow_truth_rate_hz: 1.0         # /sim/flow_truth [1/sim s]
    flow_truth_resolution_m: 0.5    # /sim/flow_truth cell size [m]
    obstacle_sensor_rate_hz: 10.0   # /asv/obstacles (lidar) [1/sim s]
    obstacle_sensor_range_m: 6.0    # lidar range, boat centre to obstacle edge [m]
    obstacle_sensor_noise_m: 0.02   # lidar position noise, 1 sigma [m]
    obstacle_sensor_velocity_noise_mps: 0.02   # lidar velocity noise, 1 sigma [m/s]
    # --- MAVLink autopilot (AutopilotSettings); timeouts and rates are in SIM time ---
    guid_timeout_s: 3.0             # GUIDED: stop when no setpoint for this long (GUID_TIMEOUT)
    failsafe_timeout_s: 5.0         # HOLD when no GCS heartbeat for this long (FS_TIMEOUT)
    heartbeat_hz: 1.0
    sys_status_hz: 1.0
    global_position_int_hz: 10.0
    local_position_ned_hz: 10.0
    attitude_hz: 10.0
    vfr_hud_hz: 4.0
    max_clients: 8
    heading_gain_per_s: 2.0         # velocity-only setpoints (type_mask 3559): yaw rate per rad of course error
    loiter_radius_m: 0.3
    loiter_speed_gain_per_s: 0.5
