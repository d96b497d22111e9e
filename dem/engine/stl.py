"""Minimal STL reader/writer (ASCII and binary), numpy only.

``read_stl(path)`` / ``parse_stl(data)`` return the triangle vertices as a
float64 array of shape (ntri, 3, 3) in the file's length unit (apply
``scale`` to convert, e.g. ``scale=1e-3`` for a file in mm).  Facet normals in
the file are ignored (they are often wrong); orientation follows the vertex
order.  A file that is neither a valid binary nor a valid ASCII STL, holds no
triangles or holds non-finite coordinates raises ``ValueError``.

Format detection: a file whose size is exactly 84 + 50 * n (n = the uint32
triangle count at byte 80) is binary, even if its header starts with
``solid``; otherwise a file starting with ``solid`` is parsed as ASCII.
"""
from __future__ import annotations

import os
import re

import numpy as np

_BIN_DTYPE = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)),
                       ("attr", "<u2")])
assert _BIN_DTYPE.itemsize == 50

_FLOAT = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan)"
_VERTEX_RE = re.compile(
    rb"vertex\s+(" + _FLOAT.encode() + rb")\s+(" + _FLOAT.encode()
    + rb")\s+(" + _FLOAT.encode() + rb")", re.IGNORECASE)


def _finish(tris, what, scale):
    if tris.shape[0] == 0:
        raise ValueError(f"STL {what} contains no triangles")
    tris = tris.astype(np.float64) * float(scale)
    if not np.all(np.isfinite(tris)):
        raise ValueError(f"STL {what} contains non-finite vertex coordinates")
    return tris


def _parse_binary(data, what):
    n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    rec = np.frombuffer(data, dtype=_BIN_DTYPE, count=n, offset=84)
    return rec["v"].reshape(n, 3, 3)


def _parse_ascii(data, what):
    text = data
    nfacet = len(re.findall(rb"\bfacet\b", text, re.IGNORECASE))
    nend = len(re.findall(rb"\bendfacet\b", text, re.IGNORECASE))
    verts = _VERTEX_RE.findall(text)
    nvert_words = len(re.findall(rb"\bvertex\b", text, re.IGNORECASE))
    if nvert_words != len(verts):
        raise ValueError(f"STL {what}: malformed 'vertex' line "
                         f"({nvert_words - len(verts)} unparsable)")
    if len(verts) % 3 != 0:
        raise ValueError(f"STL {what}: vertex count {len(verts)} is not a multiple of 3")
    ntri = len(verts) // 3
    if nend != ntri or nfacet != ntri:
        raise ValueError(f"STL {what}: {nfacet} 'facet' / {nend} 'endfacet' "
                         f"lines but {len(verts)} vertices "
                         "(expected 3 per facet)")
    arr = np.array(verts, dtype=np.float64).reshape(ntri, 3, 3) if ntri else \
        np.zeros((0, 3, 3))
    return arr


def parse_stl(data, scale=1.0, what="data"):
    """Parse STL bytes (binary or ASCII) -> (ntri, 3, 3) float64 vertices."""
    if isinstance(data, str):
        data = data.encode("ascii", errors="replace")
    data = bytes(data)
    if len(data) >= 84:
        n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
        if len(data) == 84 + 50 * n:
            return _finish(_parse_binary(data, what), what, scale)
    if data.lstrip()[:5].lower() == b"solid":
        return _finish(_parse_ascii(data, what), what, scale)
    if len(data) < 84:
        raise ValueError(f"STL {what} is too short ({len(data)} bytes) and not ASCII STL")
    raise ValueError(f"STL {what} is not a valid STL: binary size mismatch "
                     f"({len(data)} bytes for {n} triangles, expected "
                     f"{84 + 50 * n}) and no ASCII 'solid' header")


def read_stl(path, scale=1.0):
    """Read an STL file (binary or ASCII) -> (ntri, 3, 3) float64 vertices.

    ``scale`` multiplies all coordinates (e.g. 1e-3 for a file in mm -> m).
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        data = f.read()
    return parse_stl(data, scale=scale, what=repr(path))


def write_stl(path, triangles, header=b"dem binary STL"):
    """Write triangles (n,3,3) as a binary STL (float32, normals from the
    vertex order, right-hand rule)."""
    t = np.asarray(triangles, dtype=np.float64)
    if t.ndim != 3 or t.shape[1:] != (3, 3):
        raise ValueError(f"triangles must have shape (n,3,3), got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("triangles must be finite")
    rec = np.zeros(t.shape[0], dtype=_BIN_DTYPE)
    nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, ln, out=np.zeros_like(nrm), where=ln > 0)
    rec["normal"] = nrm
    rec["v"] = t
    if isinstance(header, str):
        header = header.encode("ascii", errors="replace")
    head = bytes(header)[:80].ljust(80, b" ")
    if head[:5].lower() == b"solid":  # avoid confusing naive ASCII detectors
        head = b"x" + head[1:]
    with open(os.fspath(path), "wb") as f:
        f.write(head)
        f.write(np.uint32(t.shape[0]).tobytes())
        f.write(rec.tobytes())


def write_ascii_stl(path, triangles, name: str = "dem") -> None:
    """Write triangles (n,3,3) m as an ASCII STL at full double precision (17 significant
    digits; for peers that read ASCII, e.g. LIGGGHTS' ``mesh/surface``), atomically."""
    from dem.util.files import write_text

    t = np.asarray(triangles, dtype=np.float64)
    if t.ndim != 3 or t.shape[1:] != (3, 3) or not np.all(np.isfinite(t)):
        raise ValueError(f"triangles must be a finite (n,3,3) array, got shape {t.shape}")
    lines = [f"solid {name}"]
    for a, b, c in t:
        nrm = np.cross(b - a, c - a)
        nrm = nrm / np.linalg.norm(nrm)
        lines += [f"facet normal {nrm[0]:.17g} {nrm[1]:.17g} {nrm[2]:.17g}", "outer loop"]
        lines += [f"vertex {v[0]:.17g} {v[1]:.17g} {v[2]:.17g}" for v in (a, b, c)]
        lines += ["endloop", "endfacet"]
    write_text(os.fspath(path), "\n".join(lines + [f"endsolid {name}"]) + "\n")
