"""colcon build of croprow_control (ROS 2 Jazzy from apt); see ../ament_setup.py."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ament_setup import setup_package  # noqa: E402

setup_package("croprow_control", "Visual-servoing row-following controller and its ROS 2 node",
              {"controller_node": "croprow_control.node:main",
               "croprow_controller_node": "croprow_control.node:main"},
              {"croprow.nodes": ["controller = croprow_control.node"]})
