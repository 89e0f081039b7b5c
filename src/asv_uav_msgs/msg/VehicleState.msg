# Autopilot state as seen through the MAVLink bridge.
std_msgs/Header header
bool connected                     # link alive: a HEARTBEAT arrived within the link timeout
bool armed
string mode                        # ArduPilot Rover mode name: MANUAL, HOLD, LOITER, GUIDED, ...
uint32 custom_mode                 # ArduPilot Rover custom_mode number
uint8 system_status                # MAV_STATE
float64 heartbeat_age_s            # wall time since the last HEARTBEAT [s]
uint32 reconnects                  # link re-establishments since start
uint32 commands_sent               # SET_POSITION_TARGET_LOCAL_NED messages sent
