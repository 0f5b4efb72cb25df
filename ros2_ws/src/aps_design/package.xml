<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aps_design</name>
  <version>0.1.0</version>
  <description>Per-patient model identification on simglucose and clinical C-infinity/alpha design (no ROS needed)</description>
  <maintainer email="maintainers@example.org">APS maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>aps_plant</exec_depend>
  <exec_depend>aps_controller</exec_depend>
  <exec_depend>aps_offline</exec_depend>
  <exec_depend>aps_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-simglucose-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
