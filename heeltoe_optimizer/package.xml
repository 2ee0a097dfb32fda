<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenamespace="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heeltoe_optimizer</name>
  <version>0.1.0</version>
  <description>Energy and stability objectives, realisability, genetic and Pareto optimisation across speeds; the optimiser node; paper-reproduction studies.</description>
  <maintainer email="heeltoe@example.com">heeltoe developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>heeltoe_dynamics</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>heeltoe_planner</exec_depend>
  <exec_depend>heeltoe_patterns</exec_depend>
  <exec_depend>heeltoe_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>heeltoe_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
