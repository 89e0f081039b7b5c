<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>asv_world</name>
  <version>0.1.0</version>
  <description>The world a mission runs in: scenario schema (area, reefs, floaters, moving obstacles, true current) and the flow model, shared by the boat and UAV simulators.</description>
  <maintainer email="maintainers@asv-uav-cleanup.org">ASV-UAV cleanup maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
