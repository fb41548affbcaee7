"""Stereo reconstruction of fibre bonds: calibration, preprocessing, skeletons, triangulation."""

import logging

logger = logging.getLogger("fiberbond")
