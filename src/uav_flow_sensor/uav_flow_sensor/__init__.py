"""The UAV: survey flight, radar surface-velocity samples, camera floater detections and the water map."""
