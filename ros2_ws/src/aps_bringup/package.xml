<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aps_bringup</name>
  <version>0.1.0</version>
  <description>Launch harness, run CLI and parameter files of the APS node graph</description>
  <maintainer email="maintainers@example.org">APS maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>aps_msgs</exec_depend>
  <exec_depend>aps_common</exec_depend>
  <exec_depend>aps_plant</exec_depend>
  <exec_depend>aps_cgm</exec_depend>
  <exec_depend>aps_controller</exec_depend>
  <exec_depend>aps_pump</exec_depend>
  <exec_depend>aps_bag</exec_depend>
  <exec_depend>aps_offline</exec_depend>
  <exec_depend>aps_viz</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- launch/graph.launch.py (ros2 launch); not needed by aps-run or aps-start -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
