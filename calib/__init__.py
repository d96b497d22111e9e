"""Hopper-test calibration: OpenCV measurement of filmed (or rendered) tests.

Public API::

    from calib import measure_image, measure_video, MeasurementResult, MeasurementError
    res = measure_image(bgr_uint8_array)      # hook for DEM-rendered frames
    res.to_dict()  /  res.to_json()
"""

from calib.errors import (
    FloorNotFoundError,
    FlowNotStoppedError,
    InputError,
    MeasurementError,
    NoFlowError,
    NoPileError,
    PileCutError,
    ScaleNotFoundError,
)
from calib.vision.measure import MeasurementResult, measure_file, measure_image, measure_video, render_audit, write_audit

__all__ = [
    "MeasurementResult", "measure_image", "measure_video", "measure_file", "render_audit", "write_audit",
    "MeasurementError", "InputError", "FloorNotFoundError", "NoPileError", "PileCutError",
    "NoFlowError", "FlowNotStoppedError", "ScaleNotFoundError",
]
