"""The network and its training: the U-Net, checkpoints, data folders and splits, training and self-training
(``croprow adapt``), the network's input (colour checks and lift, compiled input loops) and its CPU threads; no ROS."""
