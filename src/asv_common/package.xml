<?xml version="1.0"?>
<package format="3">
  <name>asv_common</name>
  <version>0.1.0</version>
  <description>Shared ROS helpers: QoS profiles, validation, settings-dataclass parameters, node main().</description>
  <maintainer email="maintainers@asv-uav-cleanup.org">ASV-UAV cleanup maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>asv_uav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <export><build_type>ament_python</build_type></export>
</package>
