<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>croprow_perception</name>
  <version>0.1.0</version>
  <description>U-Net + Triangle Scan Method crop-row detection and its ROS 2 node</description>
  <maintainer email="maintainers@croprow.invalid">croprow maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>croprow_msgs_py</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <!-- torch: pip install torch (no rosdep key) -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
