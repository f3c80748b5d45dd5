"""colcon build of croprow_sim (ROS 2 Jazzy from apt); see ../ament_setup.py."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ament_setup import setup_package  # noqa: E402

setup_package("croprow_sim", "MuJoCo sugar-beet field simulator node",
              {"sim_node": "croprow_sim.node:main", "croprow_sim_node": "croprow_sim.node:main"},
              {"croprow.verbs": ["sim = croprow_sim.commands:register"],
               "croprow.nodes": ["sim = croprow_sim.node"]})
