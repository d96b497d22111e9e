"""Rendering: frames of a DEM run that look like the lab's hopper video (SI units: m, s).

Frames show a light background (the wall), dark-grey shaded spheres for the granular material,
darker walls and a table band below the floor line; the vision pipeline (:mod:`calib`)
measures them exactly like real video.  One job per module, each importing only those listed
before it:

- :mod:`dem.render.camera`  :class:`Camera` (projection, pixel convention) and the framings;
- :mod:`dem.render.colors`  the palette and the per-grain colours;
- :mod:`dem.render.walls`   walls (primitive table, polygon dicts) as drawable triangles;
- :mod:`dem.render.raster`  the Numba rasterisers (spheres, triangles, table band);
- :mod:`dem.render.frame`   :func:`render_frame`, :func:`render_simulation`;
- :mod:`dem.render.video`   :class:`VideoRecorder` (MP4, PNG frames, sidecar JSON).
"""
from dem.render.camera import Camera, hopper_side_view
from dem.render.colors import BACKGROUND_BGR, FLOOR_BGR, HOPPER_BGR, MATERIAL_BGR
from dem.render.frame import render_frame, render_simulation
from dem.render.video import VideoRecorder, sidecar_path

__all__ = ["Camera", "render_frame", "render_simulation", "VideoRecorder", "sidecar_path",
           "hopper_side_view", "MATERIAL_BGR", "HOPPER_BGR", "FLOOR_BGR", "BACKGROUND_BGR"]
