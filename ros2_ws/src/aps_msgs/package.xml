<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aps_msgs</name>
  <version>0.1.0</version>
  <description>
    Message definitions of the self-triggered artificial pancreas emulation: CGM measurements,
    insulin schedules, transmission requests, pump deliveries, plant state, safety events, the
    emulation's lockstep barrier and a latched run description.
  </description>
  <maintainer email="maintainers@users.noreply.selftriggeredartificial.example">Selftriggeredartificial maintainers</maintainer>
  <!-- No project license has been chosen yet. -->
  <license>TODO</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
