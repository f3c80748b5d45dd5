"""From the network's mask to the central row line: the Triangle Scan (and its compiled loops), tracking and
gating over video, the row end, the per-frame stream, the debug overlay; no ROS."""
