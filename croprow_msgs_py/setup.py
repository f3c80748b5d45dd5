"""colcon build of croprow_msgs_py (ROS 2 Jazzy from apt); see ../ament_setup.py."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ament_setup import setup_package  # noqa: E402

setup_package("croprow_msgs_py", "croprow graph contract: topics, QoS, line message, image conversion, parameters, "
              "errors, node runner, bag files", {})
