<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenamespace="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heeltoe_bringup</name>
  <version>0.1.0</version>
  <description>The launch file and the main job that start the whole heeltoe node suite with its parameter files; the optimisation goal client.</description>
  <maintainer email="heeltoe@example.com">heeltoe developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>heeltoe_msgs</exec_depend>
  <exec_depend>heeltoe_ros</exec_depend>
  <exec_depend>heeltoe_planner</exec_depend>
  <exec_depend>heeltoe_dynamics</exec_depend>
  <exec_depend>heeltoe_optimizer</exec_depend>
  <exec_depend>heeltoe_patterns</exec_depend>
  <exec_depend>heeltoe_recording</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
