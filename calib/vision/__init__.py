"""The vision pipeline: repose angle, pile size and discharge from footage (OpenCV). Imports
nothing of the DEM engine."""
