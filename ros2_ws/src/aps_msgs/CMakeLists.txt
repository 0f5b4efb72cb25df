cmake_minimum_required(VERSION 3.8)
project(aps_msgs)

find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(rosidl_default_generators REQUIRED)

set(msg_files
  "msg/CgmSample.msg"
  "msg/CgmMeasurement.msg"
  "msg/StateEstimate.msg"
  "msg/InsulinSchedule.msg"
  "msg/TransmissionRequest.msg"
  "msg/PumpDelivery.msg"
  "msg/PlantState.msg"
  "msg/SafetyEvent.msg"
  "msg/StepSync.msg"
  "msg/RunInfo.msg"
  "msg/MealAnnouncement.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)

ament_package()
