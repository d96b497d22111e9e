"""Exception classes of the measurement pipeline.

Every failure the pipeline can diagnose raises a subclass of
:class:`MeasurementError` (itself a ``ValueError``) whose message is a single
line naming the problem; the CLI prints it to stderr and exits with code 2.
"""

__all__ = [
    "MeasurementError",
    "InputError",
    "FloorNotFoundError",
    "NoPileError",
    "PileCutError",
    "NoFlowError",
    "FlowNotStoppedError",
    "ScaleNotFoundError",
]


class MeasurementError(ValueError):
    """Base class: the input cannot be measured (one-line message)."""


class InputError(MeasurementError):
    """Missing, unreadable, empty or undecodable file; zero frames; bad fps."""


class FloorNotFoundError(MeasurementError):
    """No horizontal-ish floor line could be detected."""


class NoPileError(MeasurementError):
    """No pile standing on the floor could be segmented."""


class PileCutError(MeasurementError):
    """The pile touches the image border, so its flank is incomplete."""


class NoFlowError(MeasurementError):
    """Nothing flows in the video (the frames never depart from the background)."""


class FlowNotStoppedError(MeasurementError):
    """Material is still moving in the last frame: no settled pile to measure."""


class ScaleNotFoundError(MeasurementError):
    """A metric scale was required but could not be determined."""
