# All floater detections of one camera frame. header.frame_id = "map" (ENU).
std_msgs/Header header             # stamp = capture time of the frame [sim time]
uint32 survey_id                   # survey flight that produced the frame
geometry_msgs/Polygon footprint    # camera footprint on the water, map ENU [m] (a miss inside it is informative)
FloaterDetection[] detections
