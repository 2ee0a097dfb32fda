cmake_minimum_required(VERSION 3.16)
project(heeltoe_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GaitParameters.msg"
  "msg/GaitMetrics.msg"
  "msg/GaitPattern.msg"
  "msg/DynamicsResult.msg"
  "msg/PatternSummary.msg"
  "msg/FrontSummary.msg"
  "msg/SampledCycle.msg"
  "srv/PlanGait.srv"
  "srv/PlanGaits.srv"
  "srv/ComputeDynamics.srv"
  "srv/EvaluateGaits.srv"
  "srv/GetPattern.srv"
  "srv/ListPatterns.srv"
  "action/OptimizeGait.action"
  DEPENDENCIES trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
