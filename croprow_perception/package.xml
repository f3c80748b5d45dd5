<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>croprow_perception</name>
  <version>0.1.0</version>
  <description>U-Net + Triangle Scan Method crop-row detection, its ROS 2 node and offline bag detection</description>
  <maintainer email="maintainers@croprow.invalid">croprow maintainers</maintainer>
  <license>Apache-2.0</license>
  <!-- every dependency the code imports (tests/test_architecture.py checks this list) -->
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>croprow_msgs_py</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip: torch (no rosdep key: pip install torch) -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
