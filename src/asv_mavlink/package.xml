<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>asv_mavlink</name>
  <version>0.1.0</version>
  <description>ROS 2 &lt;-&gt; MAVLink bridge for an ArduPilot Rover boat (the MAVROS role): cmd_vel to velocity setpoints, odometry and vehicle state from telemetry, arm/mode services.</description>
  <maintainer email="maintainers@asv-uav-cleanup.org">ASV-UAV cleanup maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>asv_common</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>asv_uav_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pymavlink-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
