"""asv_common.status holds the messages' numbers."""
from asv_common.status import MISSION_STATE_NAMES, MissionState, TrackStatus


def test_track_status_is_the_messages():
    from asv_uav_msgs.msg import FloaterTrack
    for s in TrackStatus:
        assert getattr(FloaterTrack, f"STATUS_{s.name}") == s.value


def test_mission_state_is_the_messages():
    from asv_uav_msgs.msg import MissionStatus
    for s in MissionState:
        assert getattr(MissionStatus, f"STATE_{s.name}") == s.value
    assert MISSION_STATE_NAMES[2] == "COMPLETED"
