# Batch of radar surface-velocity readings. header.frame_id = "map" (ENU).
std_msgs/Header header             # stamp = publication time [sim time]
uint32 survey_id                   # increments with every survey flight (re-surveys included)
FlowSample[] samples
