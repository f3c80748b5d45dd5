"""colcon build of croprow_bringup (ROS 2 Jazzy from apt); see ../ament_setup.py."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ament_setup import setup_package  # noqa: E402

setup_package("croprow_bringup", "the croprow command, launcher, lifecycle manager, live view, DDS profiles, topic, "
              "parameter and bag tools, and the closed-loop experiments and graph benchmarks",
              {"croprow": "croprow_bringup.cli:main", "croprow_bag_replay": "croprow_bringup.bag_replay:main",
               "replay_node": "croprow_bringup.bag_replay:main",
               "lifecycle_manager": "croprow_bringup.lifecycle_manager:main"},
              {"croprow.verbs": ["bringup = croprow_bringup.commands:register"],
               "croprow.nodes": ["replay = croprow_bringup.bag_replay"]},
              {"launch": "launch/*.launch.py", "params": "params/*.yaml"})
