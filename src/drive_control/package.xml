<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drive_control</name>
  <version>0.1.0</version>
  <description>Drive controllers: cascaded PI, PID speed loop, vector control.</description>
  <maintainer email="rig@example.org">Drive rig developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>drive_core</exec_depend>
  <exec_depend>drive_estimators</exec_depend>
  <exec_depend>drive_ros</exec_depend>
  <exec_depend>drive_plant</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
