"""Flow detection on a video: onset, end, relative discharge curve.

Every frame is reduced to grey at <= 320 px (area averaging), gain-normalised
(its median matched to the background's, against exposure drift) and compared
with (a) the background, the median of the first ``n_bg`` frames, and (b) the
previous frame.  A pixel "changes" when it differs by more than
``max(5 sigma, 3)`` grey levels, sigma being the robust frame-to-frame noise
of the background frames; a 3x3 opening of the changed-pixel mask removes
scattered sensor/codec noise (e.g. the noise refresh at an mp4v key frame)
and keeps coherent changes.  A frame changes when more than ``thr_count``
pixels do (3x the largest count among the background frames, at least
0.02 % of the pixels).

* onset  = first frame that differs from the background (and the next too);
* end    = last frame ``k`` with frame ``k+1`` differing from frame ``k``
  (the stream vanishing is the last change), i.e. the last frame in motion;
* discharge curve = area of changed-vs-background pixels inside the final
  pile's (dilated) region, relative between the first and the final frame,
  on frames subsampled to at most 256 samples.  The falling stream inside
  that region is counted as well (a small bias while flowing).

The video must start with at least ``n_bg // 2 + 1`` frames before the flow.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["FlowTracker"]


class FlowTracker:
    def __init__(self, shape, n_bg: int = 5, max_side: int = 320, max_samples: int = 256):
        H, W = shape
        self.s = min(1.0, max_side / max(H, W))
        self.size = (max(8, round(W * self.s)), max(8, round(H * self.s)))
        self.n_bg = n_bg
        self.max_samples = max_samples
        self.bg_frames = []
        self.bg = None
        self.prev = None
        self.k = -1
        self.a_bg = []  # changed-vs-background counts
        self.d_prev = []  # changed-vs-previous counts
        self.samples = []  # (k, small uint8)
        self.stride = 1
        self.thr_pix = None
        self.thr_count = None
        self._k = np.ones((3, 3), np.uint8)

    def _count(self, diff) -> int:
        """Changed pixels, after a 3x3 opening that removes scattered codec and
        sensor noise but keeps coherent changes (stream, growing pile)."""
        m = (np.abs(diff) > self.thr_pix).astype(np.uint8)
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._k)
        return int(cv2.countNonZero(m))

    def _small(self, gray):
        sm = cv2.resize(gray, self.size, interpolation=cv2.INTER_AREA) if self.s < 1 else gray
        return cv2.GaussianBlur(sm.astype(np.float32), (3, 3), 0)

    def push(self, gray) -> bool:
        """Add a frame; returns True when it changed w.r.t. the previous one
        (always True until the noise thresholds are known)."""
        self.k += 1
        sm = self._small(gray)
        if self.bg is None:
            self.bg_frames.append(sm)
            if len(self.bg_frames) == self.n_bg:
                st = np.stack(self.bg_frames)
                self.bg = np.median(st, 0)
                self.bg_med = float(np.median(self.bg))
                diffs = np.abs(np.diff(st, axis=0))
                sig = 1.4826 * float(np.median(diffs)) / np.sqrt(2) if diffs.size else 0.0
                self.thr_pix = max(5 * sig, 3.0)
                cnt = [self._count(dd) for dd in diffs]
                self.thr_count = max(3 * max(cnt + [0]), 2e-4 * sm.size, 5)
                # counts of the background frames themselves
                for f in self.bg_frames:
                    self.a_bg.append(self._count(f - self.bg))
                self.d_prev = [0] + [int(c) for c in cnt]
        else:
            med = float(np.median(sm[:: 4, :: 4]))
            if med > 1:
                sm = sm * (self.bg_med / med)
            self.a_bg.append(self._count(sm - self.bg))
            self.d_prev.append(self._count(sm - self.prev))
        if self.k % self.stride == 0:
            self.samples.append((self.k, sm.astype(np.uint8) if sm.max() < 256 else np.clip(sm, 0, 255).astype(np.uint8)))
            if len(self.samples) > self.max_samples:
                self.samples = self.samples[::2]
                self.stride *= 2
        self.prev = sm
        if self.thr_count is None or self.k < self.n_bg:
            return True
        return self.d_prev[-1] > self.thr_count

    def events(self):
        """(onset_frame or None, end_frame or None)."""
        if self.bg is None:
            return None, None
        a = np.asarray(self.a_bg)
        d = np.asarray(self.d_prev)
        ch = a > self.thr_count
        on = None
        for k in range(len(a)):
            if ch[k] and (k + 1 >= len(a) or ch[k + 1]):
                on = k
                break
        if on is None:
            return None, None
        moving = np.flatnonzero(d > self.thr_count)
        moving = moving[moving > on]
        end = int(moving[-1]) - 1 if len(moving) else on
        return on, max(end, on)

    def discharge_curve(self, pile_mask_full, fps):
        m = cv2.resize(pile_mask_full.astype(np.uint8), self.size, interpolation=cv2.INTER_NEAREST) if self.s < 1 else pile_mask_full.astype(np.uint8)
        m = cv2.dilate(m, np.ones((5, 5), np.uint8)) > 0
        ks, area = [], []
        for k, sm in self.samples:
            ks.append(k)
            area.append(float((np.abs(sm.astype(np.float32) - self.bg)[m] > self.thr_pix).sum()))
        area = np.asarray(area)
        a0, a1 = area[0], float(np.median(area[-3:]))
        rel = (area - a0) / (a1 - a0) if a1 > a0 else np.zeros_like(area)
        return [round(k / fps, 6) for k in ks], [round(float(r), 4) for r in rel]
