<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>croprow_msgs_py</name>
  <version>0.1.0</version>
  <description>croprow graph contract: topic names, QoS, the line model and message, image conversion, stamps, diagnostics keys, errors, the parameter mechanism, the node runner, the verb and node plug-in interface, bag files</description>
  <maintainer email="maintainers@croprow.invalid">croprow maintainers</maintainer>
  <license>Apache-2.0</license>
  <!-- every dependency the code imports (tests/test_architecture.py checks this list) -->
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>croprow_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip: rosbags (no rosdep key: pip install rosbags) -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
