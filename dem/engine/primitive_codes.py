"""The primitive table's codes: row width, type codes, cap and feature codes, tolerances.

Every wall / tool primitive is one float64 row of width ``PARAM_WIDTH`` plus an int type
code (SI units: metres).  Unused slots are zero.

``PLANE = 0``
    ``[0:3]`` point p0, ``[3:6]`` unit normal n.  Infinite and one-sided: the
    signed distance is ``d = (x - p0) . n`` (negative behind the plane) and the
    contact normal is always ``n``.
``TRIANGLE = 1``
    ``[0:3]`` v0, ``[3:6]`` v1, ``[6:9]`` v2.  Two-sided; the distance is to the
    closest point of the closed triangle (face, edge or vertex) and is >= 0.
``CYLINDER = 2``
    ``[0:3]`` base centre a, ``[3:6]`` unit axis u, ``[6]`` length L, ``[7]``
    radius Rc, ``[8]`` cap type: ``CAP_FLAT = 0`` (solid finite cylinder between
    a and a + L u) or ``CAP_ROUND = 1`` (capsule: hemispheres of radius Rc
    centred at a and a + L u, total length L + 2 Rc).  Solid; particles live
    outside.
``BOX = 3``
    ``[0:3]`` centre c, ``[3:12]`` the three unit box axes e0, e1, e2 as rows
    of a rotation matrix (row-major), ``[12:15]`` half extents h0, h1, h2.
    Solid; particles live outside.

Built by the validated row builders of :mod:`dem.engine.geometry`.
"""
PARAM_WIDTH = 16

PLANE = 0
TRIANGLE = 1
CYLINDER = 2
BOX = 3

CAP_FLAT = 0
CAP_ROUND = 1

FEATURE_FACE = 0
FEATURE_EDGE = 1
FEATURE_VERTEX = 2

TRI_ON_SURFACE_TOL = 1e-15  # m; below this a point counts as lying on a triangle

#: relative tolerance for convex_polygon_triangles planarity / convexity checks
POLYGON_REL_TOL = 1e-9
