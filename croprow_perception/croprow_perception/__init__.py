"""Crop-row perception: U-Net segmentation and the Triangle Scan Method.

``detector.CropRowDetector`` is the pipeline (image → central row); ``commands`` registers the verbs.
Sub-packages by domain: ``segmentation`` (the network, its input and training), ``rowline`` (mask → row
line, tracking, row end), ``ground`` (ground geometry, the curve, calibration), ``evaluation`` (metrics,
eval, robustness, benchmarks), ``ros`` (the node and the bag and calibration tools: the only modules that
import ROS). Nothing is imported here, so that ``commands`` loads no torch until a verb runs.
"""
