<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aps_offline</name>
  <version>0.1.0</version>
  <description>Offline set computations for the self-triggered artificial pancreas: polytopes, maximal RCI set, safe time, schedules, figures (no ROS needed; also pip-installable as aps-offline)</description>
  <maintainer email="maintainers@example.org">APS maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-highspy-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
