"""asv_common.status holds the messages' numbers."""
from asv_common.status import MISSION_STATE_NAMES, Diagnostic, DiagnosticLevel, MissionState, TrackStatus


def test_track_status_is_the_messages():
    from asv_uav_msgs.msg import FloaterTrack
    for s in TrackStatus:
        assert getattr(FloaterTrack, f"STATUS_{s.name}") == s.value


def test_mission_state_is_the_messages():
    from asv_uav_msgs.msg import MissionStatus
    for s in MissionState:
        assert getattr(MissionStatus, f"STATE_{s.name}") == s.value
    assert MISSION_STATE_NAMES[2] == "COMPLETED"


def test_diagnostic_levels_are_the_messages():
    from diagnostic_msgs.msg import DiagnosticStatus
    for s in DiagnosticLevel:
        assert getattr(DiagnosticStatus, s.name) == bytes([s.value])


def test_diagnostic_line_to_message():
    from asv_common.diagnostics_ros import diagnostic_array
    from builtin_interfaces.msg import Time
    d = Diagnostic("run_all: dwa_controller", DiagnosticLevel.WARN, "running, restarted 1 time(s)",
                   (("pid", "12"), ("restarts", "1")), "/asv2")
    msg = diagnostic_array(Time(sec=7, nanosec=5), [d, Diagnostic("b", DiagnosticLevel.OK, "ok")])
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (7, 5)
    st = msg.status[0]
    assert (st.level, st.name, st.message, st.hardware_id) == (b"\x01", d.name, d.message, "/asv2")
    assert [(kv.key, kv.value) for kv in st.values] == [("pid", "12"), ("restarts", "1")]
    assert msg.status[1].level == b"\x00" and list(msg.status[1].values) == []
