"""Checks of each fitted flank, and the honest uncertainty that follows from them.

A flank line fitted along the edge of a cast shadow instead of the grains' edge is
precise (small fit error) and wrong.  Three checks catch what the fit's own scatter
cannot:

* **edge contrast**: along the fitted line (its 20-70 % window), the median signed
  contrast in a band 2-6 px inside minus that in a band 2-6 px outside, over the
  median contrast of the whole pile.  The grains' edge against the lit or shadowed
  backdrop keeps a clear step (~0.7-1); the outer edge of a soft shadow taken into
  the pile has a weak one.  Below ``WEAK_EDGE`` the flank is flagged, unless the
  hue/texture cue shows grains inside and backdrop outside (a grain score step of
  at least ``CUE_EDGE``): the grains' edge against a deep shadow is faint in
  brightness but not in texture;
* **grain score inside** (when :mod:`calib.vision.shadow` found a usable hue/texture cue):
  the median grain score in the inside band, moved inwards by twice the cue
  window (the score is blurred by it; the outside band likewise outwards); below 0.5 the band looks like the
  backdrop (a shadow), not like the pile's core;
* **a shadow as dark as the grains beside it**: where :mod:`calib.vision.shadow` removed a
  shadow whose contrast equals the grains' (no brightness step to put the border
  on) and more than ``SHADOW_BESIDE`` of the band 2-8 px outside the flank is that
  shadow, the flank's edge is only as good as the cue's window: flagged;
* **flank agreement**: the two flanks of a pile poured from a centred outlet differ
  by the material's scatter, a few degrees; more than ``flank_scatter_deg``
  (default ``FLANK_SCATTER_DEG``) is flagged.

Widening (degrees): flanks that disagree make the mean uncertain by half their
difference, ``u = max(u, |L - R| / 2)``; a flagged flank adds, in quadrature,
``max(|L - R| / 2, FLAGGED_FLANK_DEG)``.  Every flag is a line in ``warnings``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from calib.vision.shadow import MIN_SEPARATION, cue_window

__all__ = ["check_flanks", "widen_uncertainty", "WEAK_EDGE", "FLANK_SCATTER_DEG", "FLAGGED_FLANK_DEG"]

WEAK_EDGE = 0.5  # edge contrast (fraction of the pile's median contrast) below which a flank is weak
FLANK_SCATTER_DEG = 5.0  # normal difference between the two flanks of a pile from a centred outlet
FLAGGED_FLANK_DEG = 1.5  # least added uncertainty of the mean for a flagged flank
SHADOW_BESIDE = 0.25  # share of the band outside a flank removed as shadow that makes it "beside a shadow"
CUE_EDGE = 0.5  # grain-score step (inside - outside) that makes a faint edge a grain edge


def _band_samples(F, geo, floor, img, offsets):
    """Median over the window of ``img`` sampled at ``offsets`` (px, + outward) from flank line ``F``."""
    (cu, cv), (du, dv) = F.point, F.direction
    lo, hi = geo.window
    ts = (np.linspace(lo, hi, 40) * geo.height_px - cv) / dv
    pu, pv = cu + ts * du, cv + ts * dv
    nu, nv = -dv, du  # outward normal in the floor frame (v up) for both flanks
    if (pu[0] - geo.apex_u) * nu < 0:
        nu, nv = -nu, -nv
    o = np.asarray(offsets, float)
    x, y = floor.from_floor_frame(pu[:, None] + o[None, :] * nu, pv[:, None] + o[None, :] * nv)
    s = cv2.remap(img, x.astype(np.float32), y.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return float(np.median(s))


def check_flanks(geo, floor, d, pol, mask, shadow) -> dict:
    """Per flank: ``edge_contrast``, ``grain_score_inside``/``_outside`` (None without a cue)."""
    e = np.ascontiguousarray(pol * d, np.float32)
    ref = float(np.median(e[mask > 0])) if mask.any() else 1.0
    inside, outside = (-6, -5, -4, -3, -2), (2, 3, 4, 5, 6)
    off = 2.0 * cue_window(e.shape)  # the score is blurred by its cue window: sample beyond it
    use_score = shadow is not None and shadow.score is not None and shadow.separation >= MIN_SEPARATION
    out = {}
    for side, F in (("left", geo.left), ("right", geo.right)):
        step = _band_samples(F, geo, floor, e, inside) - _band_samples(F, geo, floor, e, outside)
        gs = _band_samples(F, geo, floor, shadow.score, [o - off for o in inside]) if use_score else None
        go = _band_samples(F, geo, floor, shadow.score, [o + off for o in outside]) if use_score else None
        beside = None
        if shadow is not None and shadow.shadow.any():  # share of the outside band removed as shadow
            sm = np.ascontiguousarray(shadow.shadow, np.float32)
            beside = round(float(np.mean([_band_samples(F, geo, floor, sm, [o]) for o in (2, 4, 6, 8)])), 3)
        out[side] = {"edge_contrast": round(step / max(ref, 1e-6), 3),
                     "grain_score_inside": None if gs is None else round(gs, 3),
                     "grain_score_outside": None if go is None else round(go, 3),
                     "shadow_beside": beside,
                     "shadow_as_dark_as_grains": bool(shadow is not None and shadow.as_dark_as_grains)}
    return out


def widen_uncertainty(unc: float, left_deg: float, right_deg: float, checks: dict,
                      flank_scatter_deg: float = FLANK_SCATTER_DEG):
    """Returns ``(uncertainty_deg, warnings, flagged_sides)``."""
    warnings, flagged = [], []
    diff = abs(left_deg - right_deg)
    if diff > flank_scatter_deg:
        warnings.append(f"flanks differ by {diff:.1f} deg (more than the {flank_scatter_deg:.1f} deg expected of "
                        f"a pile from a centred outlet): one may follow a shadow or a skirt; uncertainty widened")
        unc = max(unc, 0.5 * diff)
    for side in ("left", "right"):
        c = checks[side]
        why = []
        cue_step = None if c["grain_score_inside"] is None else c["grain_score_inside"] - c["grain_score_outside"]
        if c["edge_contrast"] < WEAK_EDGE and (cue_step is None or cue_step < CUE_EDGE):
            why.append(f"weak edge (contrast step {c['edge_contrast']:.2f} of the pile's"
                       + ("" if cue_step is None else f", grain-score step {cue_step:.2f}") + ")")
        if c.get("shadow_as_dark_as_grains") and (c.get("shadow_beside") or 0.0) > SHADOW_BESIDE:
            why.append("the shadow beside it is as dark as the grains: its edge is placed by hue/texture only")
        if c["grain_score_inside"] is not None and c["grain_score_inside"] < 0.5:
            why.append(f"the band inside the line looks like the backdrop, not grains "
                       f"(grain score {c['grain_score_inside']:.2f}): a shadow?")
        if why:
            flagged.append(side)
            warnings.append(f"{side} flank: " + "; ".join(why) + "; uncertainty widened")
            unc = math.hypot(unc, max(0.5 * diff, FLAGGED_FLANK_DEG))
    return unc, warnings, flagged
