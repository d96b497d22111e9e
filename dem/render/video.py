"""Video of a run: :class:`VideoRecorder` grabs rendered frames into an MP4, PNG frames and a
sidecar JSON (SI units: metres, seconds).

``rec = VideoRecorder("out/run.mp4", camera, fps=30, every_s=0.01, frames_dir="out/frames")``;
``rec(sim)`` (once before ``sim.run`` for the t = 0 frame) then ``sim.run(..., callback=rec)``;
``rec.close()`` (or use it as a context manager).  ``sim.run`` calls the callback after each
record (every ``record_every`` steps), so a frame is taken at the first record at or after
each due time ``t_0 + k every_s`` (no drift; the actual times are kept).  The MP4 is written
with fourcc ``mp4v`` (``.avi``: ``MJPG``) to a temporary name in the same folder and moved
into place by ``close()`` (``os.replace``); PNG frames ``frame_00000.png`` ... are lossless
copies.  The sidecar ``<video>.json`` (e.g. ``run.mp4.json``) holds ``fps``, ``every_s``,
``frame_times_s`` (simulated time of each frame), ``px_per_m``, the camera, the floor row
and the file names, so the vision pipeline can relate frames to simulated time.
"""
from __future__ import annotations

import json
import math
import os
import tempfile

import cv2
import numpy as np

from dem.render.camera import Camera
from dem.render.frame import render_simulation
from dem.render.walls import floor_plane_z
from dem.util.files import write_bytes

__all__ = ["VideoRecorder", "sidecar_path"]


def sidecar_path(video_path: str) -> str:
    """The sidecar JSON of a video: ``<video>.json`` (``run.mp4`` -> ``run.mp4.json``)."""
    return os.fspath(video_path) + ".json"


def _positive(name: str, value, unit: str) -> float:
    """``value`` as a finite float > 0, else a ValueError naming ``name`` and its unit."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0 {unit}, got {value!r}")
    return v


class VideoRecorder:
    """Grab rendered frames during a run into an MP4 (+ PNGs, + sidecar JSON).

    ``VideoRecorder(path, camera, fps, every_s, frames_dir=None, **render_kw)``; ``render_kw``
    go to :func:`render_simulation` (``walls``, ``color_by``, ``floor_z``, ...).  Call the
    object with the simulation (it is a ``sim.run`` callback and never stops the run), or
    :meth:`add_frame` with an image and a time.  :meth:`close` finalises the files.
    """

    def __init__(self, path, camera: Camera, fps: float, every_s: float, frames_dir=None,
                 **render_kw):
        if not isinstance(camera, Camera):
            raise ValueError("camera must be a dem.render.Camera")
        fps_v = _positive("fps", fps, "frames/s")
        every = _positive("every_s", every_s, "s")
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        fourcc = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG"}.get(ext)
        if fourcc is None:
            raise ValueError(f"path must end in .mp4 (or .avi), got {path!r}")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK | os.X_OK):
            raise ValueError(f"path: folder {folder!r} does not exist or is not writable")
        if frames_dir is not None:
            frames_dir = os.fspath(frames_dir)
            try:
                os.makedirs(frames_dir, exist_ok=True)
            except OSError as e:
                raise ValueError(f"frames_dir: cannot create {frames_dir!r}: {e}") from None
            if not os.access(frames_dir, os.W_OK | os.X_OK):
                raise ValueError(f"frames_dir: {frames_dir!r} is not writable")
        self.path, self.camera, self.fps, self.every_s = path, camera, fps_v, every
        self.frames_dir, self.render_kw = frames_dir, render_kw
        self.frame_times: list[float] = []
        self.frame_files: list[str] = []
        self._next_due = None
        self.floor_z = render_kw.get("floor_z")
        fd, self._tmp = tempfile.mkstemp(dir=folder, prefix=".tmp_", suffix=ext)
        os.close(fd)
        W, H = camera.image_size
        self._writer = cv2.VideoWriter(self._tmp, cv2.VideoWriter_fourcc(*fourcc), fps_v, (W, H))
        if not self._writer.isOpened():
            self._writer.release()
            os.unlink(self._tmp)
            raise ValueError(f"path: OpenCV cannot open a {fourcc!r} video writer for {path!r} "
                             f"at {W}x{H} px")
        self.closed = False

    @property
    def n_frames(self) -> int:
        return len(self.frame_times)

    def __call__(self, sim) -> bool:
        t = float(sim.time)
        if self._next_due is None or t >= self._next_due - 1e-9 * self.every_s:
            if self._next_due is None:
                self._next_due = t
            while self._next_due <= t + 1e-9 * self.every_s:
                self._next_due += self.every_s
            if self.floor_z is None and self.render_kw.get("walls", True) is True:
                z = floor_plane_z(sim.walls, active_only=False)
                self.floor_z = None if z is None else float(z)
            self.add_frame(render_simulation(sim, self.camera, **self.render_kw), t)
        return False

    def add_frame(self, image, t: float) -> None:
        """Append one BGR uint8 frame of the camera's size, taken at simulated time t (s)."""
        if self.closed:
            raise ValueError("recorder is closed")
        W, H = self.camera.image_size
        img = np.asarray(image)
        if img.shape != (H, W, 3) or img.dtype != np.uint8:
            raise ValueError(f"image must be uint8 of shape {(H, W, 3)}, got {img.dtype} {img.shape}")
        self._writer.write(np.ascontiguousarray(img))
        if self.frames_dir is not None:
            name = f"frame_{len(self.frame_times):05d}.png"
            ok, buf = cv2.imencode(".png", img)
            if not ok:
                raise RuntimeError("PNG encoding failed")
            write_bytes(os.path.join(self.frames_dir, name), buf.tobytes())
            self.frame_files.append(name)
        self.frame_times.append(float(t))

    def metadata(self) -> dict:
        cam = self.camera
        floor_row = None
        if self.floor_z is not None:
            floor_row = float(cam.floor_row(self.floor_z, [0.5 * (cam.width - 1)])[0])
        return {
            "video": os.path.basename(self.path),
            "fps": self.fps,
            "every_s": self.every_s,
            "n_frames": self.n_frames,
            "frame_times_s": self.frame_times,
            "px_per_m": cam.px_per_m,
            "image_size": list(cam.image_size),
            "camera": cam.to_dict(),
            "floor_z_m": self.floor_z,
            "floor_row_px": floor_row,
            "frames_dir": None if self.frames_dir is None else os.path.abspath(self.frames_dir),
            "frame_files": self.frame_files,
            "pixel_convention": "pixel (row i, col j) centre at (u, v) = (j, i); view centre at "
                                "((W-1)/2, (H-1)/2)",
        }

    def close(self) -> None:
        """Finalise: move the video into place and write the sidecar JSON (both atomically)."""
        if self.closed:
            return
        self.closed = True
        self._writer.release()
        if not self.frame_times:
            os.unlink(self._tmp)
            raise ValueError(f"no frames were recorded for {self.path!r}; nothing written")
        os.chmod(self._tmp, 0o644)
        os.replace(self._tmp, self.path)
        write_bytes(sidecar_path(self.path), (json.dumps(self.metadata(), indent=1) + "\n").encode())

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.closed = True
            self._writer.release()
            if os.path.exists(self._tmp):
                os.unlink(self._tmp)
        return False

    def __del__(self):
        try:
            if not self.closed:
                self._writer.release()
                if os.path.exists(self._tmp):
                    os.unlink(self._tmp)
        except Exception:
            pass

