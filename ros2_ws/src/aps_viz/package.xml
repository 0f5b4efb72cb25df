<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aps_viz</name>
  <version>0.1.0</version>
  <description>Foxglove bridge node (live graph on a Foxglove WebSocket server) and the C-infinity 3-D scene</description>
  <maintainer email="maintainers@example.org">APS maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>aps_msgs</exec_depend>
  <exec_depend>aps_common</exec_depend>
  <exec_depend>aps_bag</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>aps_offline</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-websockets</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
