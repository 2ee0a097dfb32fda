<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenamespace="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heeltoe_planner</name>
  <version>0.1.0</version>
  <description>Walking-pattern planner with heel-off and toe-off: ankle and hip splines, inverse kinematics, the planner node.</description>
  <maintainer email="heeltoe@example.com">heeltoe developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>heeltoe_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>heeltoe_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
