"""colcon build of croprow_perception (ROS 2 Jazzy from apt); see ../ament_setup.py."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ament_setup import setup_package  # noqa: E402

setup_package("croprow_perception", "U-Net + Triangle Scan Method crop-row detection and its ROS 2 node",
              {"perception_node": "croprow_perception.ros.node:main",
               "croprow_perception_node": "croprow_perception.ros.node:main"},
              {"croprow.verbs": ["perception = croprow_perception.commands:register"],
               "croprow.nodes": ["perception = croprow_perception.ros.node"]})
