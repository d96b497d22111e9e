"""Numba rasterisers: spheres, triangles and the table band drawn into a frame's buffers.

Buffers (all (H, W)): ``img`` uint8 BGR (H, W, 3), ``zbuf`` float32 depth (m along the view,
inf where nothing is drawn), ``label`` int32: the sphere index, -1 nothing, ``-1 - g`` wall
group g.  Pixel ``(i, j)`` has its centre at ``(u, v) = (j, i)`` (see :mod:`dem.render.camera`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

BAND = 8   # image rows per parallel work item of the sphere splatting


@njit(cache=True, parallel=True)
def splat_spheres(u, v, depth, rpx, rw, index, zbuf, label):
    """Z-buffer pass: nearest sphere per pixel (spheres pre-sorted nearest first).

    Writes ``zbuf`` (depth of the visible surface) and ``label`` (``index[k]``) where a sphere
    is nearer than what is there.  Row bands of ``BAND`` rows run in parallel; the result
    does not depend on the thread count (each pixel sees the spheres in the same order,
    strict depth test).  Occlusion culling: each band keeps, per tile of BAND x BAND px, an
    upper bound of the depths in the tile (the centre depth of a sphere whose disc covered
    the whole tile; its surface there is nearer than its centre), and skips tiles a sphere
    cannot reach (its nearest point is behind the bound)."""
    H, W = zbuf.shape
    n = u.shape[0]
    nb = (H + BAND - 1) // BAND
    nt = (W + BAND - 1) // BAND
    for b in prange(nb):
        r0 = b * BAND
        r1 = min(r0 + BAND, H) - 1
        tmax = np.full(nt, np.inf)
        for k in range(n):
            r = rpx[k]
            cv = v[k]
            if not (r > 0.0) or cv + r < r0 or cv - r > r1:
                continue
            cu = u[k]
            if not math.isfinite(cu) or cu + r < 0.0 or cu - r > W - 1:
                continue
            zc = depth[k]
            rk = rw[k]
            zmin = zc - rk
            i0 = max(int(math.ceil(cv - r)), r0)
            i1 = min(int(math.floor(cv + r)), r1)
            t0 = max(int(math.ceil(cu - r)), 0) // BAND
            t1 = min(int(math.floor(cu + r)), W - 1) // BAND
            inv = 1.0 / r
            r2 = r * r
            for t in range(t0, t1 + 1):
                if zmin >= tmax[t]:
                    continue
                c0 = t * BAND
                c1 = min(c0 + BAND, W) - 1
                for i in range(i0, i1 + 1):
                    dyp = i - cv
                    rem = r2 - dyp * dyp
                    if rem < 0.0:
                        continue
                    half = math.sqrt(rem)
                    j0 = max(int(math.ceil(cu - half)), c0)
                    j1 = min(int(math.floor(cu + half)), c1)
                    dy2 = dyp * dyp * inv * inv
                    for j in range(j0, j1 + 1):
                        if zmin >= zbuf[i, j]:
                            continue
                        dx = (j - cu) * inv
                        q = dx * dx + dy2
                        if q > 1.0:
                            q = 1.0
                        z = zc - rk * math.sqrt(1.0 - q)
                        if z < zbuf[i, j]:
                            zbuf[i, j] = z
                            label[i, j] = index[k]
                # whole tile inside the disc (its 4 corner pixel centres are): bound its depth
                if zc < tmax[t]:
                    ea = (c0 - cu) * (c0 - cu)
                    eb = (c1 - cu) * (c1 - cu)
                    fa = (r0 - cv) * (r0 - cv)
                    fb = (r1 - cv) * (r1 - cv)
                    if max(ea, eb) + max(fa, fb) <= r2:
                        tmax[t] = zc


@njit(cache=True, parallel=True)
def shade_spheres(u, v, rpx, col, lx, ly, lz, ambient, label, img):
    """Deferred Lambert shading of the pixels whose visible surface is a sphere."""
    H, W = label.shape
    for i in prange(H):
        for j in range(W):
            k = label[i, j]
            if k < 0:
                continue
            inv = 1.0 / rpx[k]
            dx = (j - u[k]) * inv
            dy = (i - v[k]) * inv
            q = dx * dx + dy * dy
            nz = math.sqrt(1.0 - q) if q < 1.0 else 0.0
            s = dx * lx - dy * ly + nz * lz
            if s < 0.0:
                s = 0.0
            f = ambient + (1.0 - ambient) * s
            img[i, j, 0] = min(int(col[k, 0] * f + 0.5), 255)
            img[i, j, 1] = min(int(col[k, 1] * f + 0.5), 255)
            img[i, j, 2] = min(int(col[k, 2] * f + 0.5), 255)


@njit(cache=True)
def raster_triangles(tu, tv, tz, col, alpha, gid, persp, zbuf, img, label, opaque_pass):
    """Z-buffered flat triangles (pixel centres inside; depth interpolated, 1/z if persp)."""
    H, W = zbuf.shape
    for k in range(tu.shape[0]):
        a = alpha[k]
        if opaque_pass:
            if a < 1.0:
                continue
        elif a >= 1.0:
            continue
        u0, u1, u2 = tu[k, 0], tu[k, 1], tu[k, 2]
        v0, v1, v2 = tv[k, 0], tv[k, 1], tv[k, 2]
        if not (math.isfinite(u0) and math.isfinite(u1) and math.isfinite(u2)
                and math.isfinite(v0) and math.isfinite(v1) and math.isfinite(v2)):
            continue
        area = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
        if abs(area) < 1e-12:
            continue
        inva = 1.0 / area
        i0 = max(int(math.ceil(min(v0, v1, v2))), 0)
        i1 = min(int(math.floor(max(v0, v1, v2))), H - 1)
        j0 = max(int(math.ceil(min(u0, u1, u2))), 0)
        j1 = min(int(math.floor(max(u0, u1, u2))), W - 1)
        z0, z1, z2 = tz[k, 0], tz[k, 1], tz[k, 2]
        c0, c1, c2 = col[k, 0], col[k, 1], col[k, 2]
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                w0 = ((u1 - j) * (v2 - i) - (u2 - j) * (v1 - i)) * inva
                w1 = ((u2 - j) * (v0 - i) - (u0 - j) * (v2 - i)) * inva
                w2 = 1.0 - w0 - w1
                if w0 < -1e-9 or w1 < -1e-9 or w2 < -1e-9:
                    continue
                if persp:
                    z = 1.0 / (w0 / z0 + w1 / z1 + w2 / z2)
                else:
                    z = w0 * z0 + w1 * z1 + w2 * z2
                if z < zbuf[i, j]:
                    if opaque_pass:
                        zbuf[i, j] = z
                        label[i, j] = -1 - gid[k]
                        img[i, j, 0] = int(c0 + 0.5)
                        img[i, j, 1] = int(c1 + 0.5)
                        img[i, j, 2] = int(c2 + 0.5)
                    else:
                        img[i, j, 0] = int(img[i, j, 0] * (1.0 - a) + c0 * a + 0.5)
                        img[i, j, 1] = int(img[i, j, 1] * (1.0 - a) + c1 * a + 0.5)
                        img[i, j, 2] = int(img[i, j, 2] * (1.0 - a) + c2 * a + 0.5)
                        label[i, j] = -1 - gid[k]


@njit(cache=True)
def floor_band(img, zbuf, vline, fc):
    """Paint the table below the floor row vline[j] (pixel centre rows; edge pixel blended by
    its covered fraction); covered pixels get depth -inf (the table is in front)."""
    H, W = zbuf.shape
    for j in range(W):
        start = max(int(math.floor(vline[j] - 0.5)), 0)
        for i in range(start, H):
            c = i - vline[j] + 0.5
            if c <= 0.0:
                continue
            if c >= 1.0:
                img[i, j, 0] = int(fc[0] + 0.5)
                img[i, j, 1] = int(fc[1] + 0.5)
                img[i, j, 2] = int(fc[2] + 0.5)
            else:
                for ch in range(3):
                    img[i, j, ch] = int(img[i, j, ch] * (1.0 - c) + fc[ch] * c + 0.5)
            if c >= 0.5:
                zbuf[i, j] = -np.inf

