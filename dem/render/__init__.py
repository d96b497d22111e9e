"""Rendering: a camera, a rasteriser of spheres and walls, frames and video files."""
from dem.render.render import *  # noqa: F401,F403
from dem.render.render import Camera, VideoRecorder  # noqa: F401
