<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>croprow_bringup</name>
  <version>0.1.0</version>
  <description>the croprow command, launcher, lifecycle manager, live view, DDS profiles, topic, parameter and bag tools, the closed-loop experiments and the graph benchmarks</description>
  <maintainer email="maintainers@croprow.invalid">croprow maintainers</maintainer>
  <license>Apache-2.0</license>
  <!-- every dependency the code and the launch files import (tests/test_architecture.py checks this list);
       croprow_control: its node is started by name (croprow.nodes entry point), not imported -->
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>croprow_control</exec_depend>
  <exec_depend>croprow_msgs_py</exec_depend>
  <exec_depend>croprow_perception</exec_depend>
  <exec_depend>croprow_sim</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip: foxglove-sdk (croprow view; no rosdep key: pip install foxglove-sdk) -->
  <!-- pip: ray (optional, croprow experiment endurance --cluster: pip install ray) -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
