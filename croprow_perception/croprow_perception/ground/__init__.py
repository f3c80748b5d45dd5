"""Ground geometry: the camera's pixels on the ground plane, the row fitted there as a curve (and its
compiled loops), the mount's calibration from IMU and depth; no ROS."""
