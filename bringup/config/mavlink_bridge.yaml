# ROS parameters of the MAVLink bridge (python -m asv_mavlink.bridge_node), the MAVROS role.
# The orchestrator adds connection (tcp:127.0.0.1:<mavlink_port>), auto_arm (true) and
# use_sim_time. Every field of asv_mavlink.bridge_core.BridgeSettings can be set here; see
# docs/mavlink.md for a real ArduPilot Rover boat. Floats need a decimal point.
mavlink_bridge:
  ros__parameters:
    connection: "tcp:127.0.0.1:5760"   # or udpin:127.0.0.1:14550, /dev/ttyACM0:57600
    source_system: 255                 # GCS system id (ArduPilot SYSID_MYGCS must match it)
    source_component: 190
    target_system: 0                   # 0: from the first vehicle HEARTBEAT
    target_component: 0
    gcs_heartbeat_hz: 2.0              # [Hz, wall]; the sim runs rtf x faster and its FS_TIMEOUT (5 s) is sim time
    stream_rate_hz: 20.0               # LOCAL_POSITION_NED + ATTITUDE [Hz]
    status_rate_hz: 2.0                # SYS_STATUS, GLOBAL_POSITION_INT, VFR_HUD [Hz]
    stream_retry_s: 3.0                # re-request streams when no LOCAL_POSITION_NED [s, wall]
    cmd_rate_hz: 10.0                  # re-send the latest fresh command [Hz, wall], >= 10
    cmd_timeout_s: 0.5                 # stop sending a command this old [s, wall]
    cmd_max_age_s: 2.0                 # reject /asv/cmd_vel stamped older than this [s, sim]
    command_mode: "velocity_yaw_rate"  # type_mask 1511; "velocity" = 3559
    max_forward_mps: 2.0
    max_reverse_mps: 0.0               # Rover uses |v|: a negative vx would drive forward
    max_lateral_mps: 0.0               # a boat cannot strafe
    max_yaw_rate_rps: 1.5
    auto_arm: false                    # the orchestrator sets true
    auto_arm_retry_s: 2.0
    link_timeout_s: 3.0                # [s, wall]
    reconnect_silence_s: 6.0           # re-create the connection after this much silence [s, wall]
    reconnect_min_s: 0.5
    reconnect_max_s: 5.0
    ack_timeout_s: 3.0
    state_rate_hz: 2.0                 # /asv/state (also on change) [Hz, wall]
