<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>croprow_control</name>
  <version>0.1.0</version>
  <description>Visual-servoing row-following control law, safety monitor and the controller node</description>
  <maintainer email="maintainers@croprow.invalid">croprow maintainers</maintainer>
  <license>Apache-2.0</license>
  <!-- every dependency the code imports (tests/test_architecture.py checks this list) -->
  <exec_depend>croprow_interfaces</exec_depend>
  <exec_depend>croprow_msgs_py</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
