"""Scoring and measuring perception: ``croprow eval`` and ``robustness`` (the paper's metrics, ground truth
from labels, image categories, camera corruptions), ``bench perception``, CPU accounting, synthetic frames."""
