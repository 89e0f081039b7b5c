<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>asv_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the UAV-ASV cleaning system: cleanup.launch.py, the nodes' parameter files and the scenarios (share/asv_bringup), recorder, replay, rerun viewer, TF publisher, mission monitor and the run_all orchestrator.</description>
  <maintainer email="maintainers@asv-uav-cleanup.org">ASV-UAV cleanup maintainers</maintainer>
  <license>Apache-2.0</license>
  <!-- the launch file and run_all.py start the nodes of every package -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>asv_uav_msgs</exec_depend>
  <exec_depend>asv_common</exec_depend>
  <exec_depend>asv_sim</exec_depend>
  <exec_depend>asv_world</exec_depend>
  <exec_depend>asv_mavlink</exec_depend>
  <exec_depend>uav_flow_sensor</exec_depend>
  <exec_depend>drift_predictor</exec_depend>
  <exec_depend>dwa_controller</exec_depend>
  <exec_depend>global_planner</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rosidl_adapter</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-rerun-sdk-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-mcap-ros2-support-pip</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
