<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aps_bag</name>
  <version>0.1.0</version>
  <description>Recorder node and aps-bag tools: rosbag2 (MCAP) bags of APS runs, info, count, replay, report</description>
  <maintainer email="maintainers@example.org">APS maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>aps_msgs</exec_depend>
  <exec_depend>aps_common</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>aps_offline</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-zstandard-pip</exec_depend>
  <exec_depend>python3-lz4-pip</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
