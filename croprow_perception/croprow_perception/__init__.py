"""Crop-row perception: U-Net segmentation and the Triangle Scan Method (no ROS in the algorithm modules)."""
