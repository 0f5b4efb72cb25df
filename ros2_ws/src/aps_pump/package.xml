<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aps_pump</name>
  <version>0.1.0</version>
  <description>Insulin pump node: applies the buffered schedule, falls back to basal</description>
  <maintainer email="maintainers@example.org">APS maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>aps_msgs</exec_depend>
  <exec_depend>aps_common</exec_depend>
  <exec_depend>aps_offline</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
