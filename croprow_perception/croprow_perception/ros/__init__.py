"""Perception's ROS side, thin adapters around the detector: the perception node (and its one-slot
hand-over), ``croprow calibrate`` from live topics or a bag, ``bag detect`` and its benchmark."""
