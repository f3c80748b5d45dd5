"""The typed errors of croprow (no ROS import).

Libraries raise these; the ``croprow`` command turns any of them into one ``croprow: …`` line and
exit code 2 (``cli.main``), and a node turns a :class:`StartupError` into ``[FATAL] …`` and exit 2.
The message is written for the user: it says what was wrong and, where it can, what to do.
"""
from __future__ import annotations


class CroprowError(Exception):
    """Base of every error croprow reports to a user."""


class ConfigError(CroprowError, ValueError):
    """A parameter, flag, scenario key or parameter file is invalid; the message names it."""


class DataError(CroprowError, ValueError):
    """Input data (an image, a data folder, a predictions file, a message) cannot be used."""


class ImageConversionError(DataError):
    """A sensor_msgs image cannot be turned into an array (encoding, size or data problem)."""


class LineMessageError(DataError):
    """A crop-row line message (PolygonStamped encoding or croprow_interfaces/CropRowLine) that cannot be decoded."""


class MissionMessageError(DataError):
    """A mission state message (croprow_interfaces/MissionState or the earlier JSON String) that cannot be decoded."""


class BagError(CroprowError):
    """A rosbag2 bag cannot be read or written."""


class ModelLoadError(CroprowError):
    """A model file is missing, unreadable or not a croprow checkpoint."""


class GraphError(CroprowError):
    """The node graph did not come up, a node died, or a topic is not there."""


class RefusedError(CroprowError):
    """A node refused a request, with its reason (arming while the emergency stop is pressed)."""


class StartupError(CroprowError):
    """A node could not start (missing model, bad parameter)."""


class LifecycleError(StartupError):
    """A managed node's lifecycle transition failed or was not answered (``node``, ``transition``); the
    lifecycle manager has brought the nodes it had started back down."""

    def __init__(self, message: str, node: str = "", transition: str = "") -> None:
        super().__init__(message)
        self.node, self.transition = node, transition


class CalibrationError(CroprowError):
    """``croprow calibrate`` refuses: its data cannot give the camera's mount (the message says why)."""


class RobotMovingError(CalibrationError):
    """The robot moved (or shook) during the calibration window."""


class GroundNotVisibleError(CalibrationError):
    """The depth image shows no ground plane: too few returns, no dominant plane, or one not level."""
