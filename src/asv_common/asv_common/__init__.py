"""Shared ROS-side helpers of the ASV-UAV cleaning stack: QoS profiles, message validation,
parameter binding of frozen settings dataclasses, time conversion and the Jazzy node main()."""
