<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenamespace="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heeltoe_dynamics</name>
  <version>0.1.0</version>
  <description>Dynamic model by Lagrange and Kane, contact phases, joint torques, ground reactions and ZMP; the dynamics node.</description>
  <maintainer email="heeltoe@example.com">heeltoe developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>heeltoe_planner</exec_depend>
  <exec_depend>heeltoe_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>heeltoe_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-sympy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
