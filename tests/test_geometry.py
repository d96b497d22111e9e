"""Tests for dem.engine.geometry (analytic primitives) and dem.engine.stl."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dem import geometry as g
from dem.engine.stl import parse_stl, read_stl, write_stl

SQ2 = np.sqrt(2.0)
SQ3 = np.sqrt(3.0)


def dist(ptype, row, x):
    d, nx, ny, nz, f = g.primitive_distance(ptype, row, float(x[0]), float(x[1]),
                                            float(x[2]))
    return d, np.array([nx, ny, nz]), f


def check(ptype, row, x, d_ref, n_ref, feat_ref):
    d, n, f = dist(ptype, row, x)
    assert d == pytest.approx(d_ref, abs=1e-12)
    np.testing.assert_allclose(n, n_ref, atol=1e-12)
    assert f == feat_ref


# ---------------------------------------------------------------- hand values
TRI = g.triangle_rows([[[0, 0, 0], [2, 0, 0], [0, 2, 0]]])[0]
F, E, V = g.FEATURE_FACE, g.FEATURE_EDGE, g.FEATURE_VERTEX


@pytest.mark.parametrize("x,d,n,f", [
    ((0.5, 0.5, 0.3), 0.3, (0, 0, 1), F),            # face, above
    ((0.5, 0.5, -0.3), 0.3, (0, 0, -1), F),          # face, below (two-sided)
    ((1, -1, 0.5), np.sqrt(1.25), np.array([0, -1, 0.5]) / np.sqrt(1.25), E),  # v0v1
    ((-1, 1, 0), 1.0, (-1, 0, 0), E),                # edge v0v2
    ((2, 2, 0), SQ2, (1 / SQ2, 1 / SQ2, 0), E),      # edge v1v2
    ((-1, -1, 1), SQ3, np.array([-1, -1, 1]) / SQ3, V),  # vertex v0
    ((3, -1, 0), SQ2, (1 / SQ2, -1 / SQ2, 0), V),    # vertex v1
    ((-1, 3, 0), SQ2, (-1 / SQ2, 1 / SQ2, 0), V),    # vertex v2
    ((0.5, 0.5, 0.0), 0.0, (0, 0, 1), F),            # on the face: triangle normal
])
def test_triangle_hand_values(x, d, n, f):
    check(g.TRIANGLE, TRI, x, d, n, f)


def test_triangle_on_surface_uses_winding_normal():
    row = g.triangle_rows([[[0, 0, 0], [0, 2, 0], [2, 0, 0]]])[0]  # reversed
    check(g.TRIANGLE, row, (0.5, 0.5, 0.0), 0.0, (0, 0, -1), F)
    # on an edge, in plane: still the triangle normal
    check(g.TRIANGLE, row, (1.0, 0.0, 0.0), 0.0, (0, 0, -1), E)


CYL = g.cylinder_row([0, 0, 0], [0, 0, 3], 2.0, 1.0)  # axis normalised


@pytest.mark.parametrize("x,d,n,f", [
    ((3, 0, 1), 2.0, (1, 0, 0), F),                      # side wall
    ((0, -1.5, 0.2), 0.5, (0, -1, 0), F),                # side wall
    ((0.5, 0, -0.5), 0.5, (0, 0, -1), F),                # bottom cap
    ((0, 0.3, 2.7), 0.7, (0, 0, 1), F),                  # top cap
    ((2, 0, 3), SQ2, (1 / SQ2, 0, 1 / SQ2), E),          # top rim
    ((0, -4, -3), 3 * SQ2, (0, -1 / SQ2, -1 / SQ2), E),  # bottom rim
    ((0.9, 0, 1), -0.1, (1, 0, 0), F),                   # inside, near side
    ((0, 0.1, 0.2), -0.2, (0, 0, -1), F),                # inside, near bottom
    ((0, 0.1, 1.95), -0.05, (0, 0, 1), F),               # inside, near top
])
def test_cylinder_flat_hand_values(x, d, n, f):
    check(g.CYLINDER, CYL, x, d, n, f)


CAP = g.cylinder_row([0, 0, 0], [0, 0, 1], 2.0, 0.5, caps="round")


@pytest.mark.parametrize("x,d,n,f", [
    ((1, 0, 1), 0.5, (1, 0, 0), F),                      # side
    ((0, 0, 3), 0.5, (0, 0, 1), F),                      # top hemisphere pole
    ((1, 0, 3), SQ2 - 0.5, (1 / SQ2, 0, 1 / SQ2), F),    # top hemisphere
    ((0, 0, -1), 0.5, (0, 0, -1), F),                    # bottom hemisphere
    ((0.2, 0, 1), -0.3, (1, 0, 0), F),                   # inside
    ((0, 0, -0.4), -0.1, (0, 0, -1), F),                 # inside bottom cap
])
def test_capsule_hand_values(x, d, n, f):
    check(g.CYLINDER, CAP, x, d, n, f)


BOX = g.box_row([0, 0, 0], [1, 2, 3])


@pytest.mark.parametrize("x,d,n,f", [
    ((2, 0, 0), 1.0, (1, 0, 0), F),
    ((0, -5, 1), 3.0, (0, -1, 0), F),
    ((2, 3, 0), SQ2, (1 / SQ2, 1 / SQ2, 0), E),
    ((0, -3, -4), SQ2, (0, -1 / SQ2, -1 / SQ2), E),
    ((2, 3, 4), SQ3, (1 / SQ3, 1 / SQ3, 1 / SQ3), V),
    ((-2, -3, -4), SQ3, (-1 / SQ3, -1 / SQ3, -1 / SQ3), V),
    ((0.5, 0, 0), -0.5, (1, 0, 0), F),                   # inside
    ((0, -1.8, 0), -0.2, (0, -1, 0), F),
    ((0, 0, 2.9), -0.1, (0, 0, 1), F),
])
def test_box_hand_values(x, d, n, f):
    check(g.BOX, BOX, x, d, n, f)


def test_plane_signed_distance():
    row = g.plane_row([0, 0, 1], [0, 0, 2])
    check(g.PLANE, row, (5, 3, 4), 3.0, (0, 0, 1), F)
    check(g.PLANE, row, (1, 1, 0), -1.0, (0, 0, 1), F)   # behind: negative, same n
    tilted = g.plane_row([1, 0, 0], [1, 1, 0])
    check(g.PLANE, tilted, (2, 1, 7), SQ2, (1 / SQ2, 1 / SQ2, 0), F)


# ----------------------------------------------------------- brute force
def _frame(u):
    u = np.asarray(u, float) / np.linalg.norm(u)
    a = np.array([1.0, 0, 0]) if abs(u[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(u, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1), u


def surface_samples(ptype, row, h=4e-3):
    """Dense surface samples (including edges/rims/corners), spacing ~h."""
    if ptype == g.TRIANGLE:
        v0, v1, v2 = row[0:3], row[3:6], row[6:9]
        lmax = max(np.linalg.norm(v1 - v0), np.linalg.norm(v2 - v0),
                   np.linalg.norm(v2 - v1))
        n = int(lmax / h) + 1
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        m = i + j <= n
        a, b = i[m] / n, j[m] / n
        return v0 + a[:, None] * (v1 - v0) + b[:, None] * (v2 - v0)
    if ptype == g.CYLINDER:
        a, u, L, R = row[0:3], row[3:6], row[6], row[7]
        e1, e2, u = _frame(u)
        nt = int(2 * np.pi * R / h) + 1
        th = np.linspace(0, 2 * np.pi, nt, endpoint=False)
        ring = np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2
        hs = np.linspace(0, L, int(L / h) + 2)
        side = a + R * ring[None] + hs[:, None, None] * u
        parts = [side.reshape(-1, 3)]
        if row[8] < 0.5:
            rs = np.linspace(0, R, int(R / h) + 2)
            disc = (rs[:, None, None] * ring[None]).reshape(-1, 3)
            parts += [a + disc, a + L * u + disc]
        else:
            ph = np.linspace(0, np.pi / 2, int(np.pi / 2 * R / h) + 2)
            for c, s in ((a, -1.0), (a + L * u, 1.0)):
                sph = (R * np.sin(ph)[:, None, None] * ring[None]
                       + s * R * np.cos(ph)[:, None, None] * u)
                parts.append(c + sph.reshape(-1, 3))
        return np.concatenate(parts)
    if ptype == g.BOX:
        c, E, hh = row[0:3], row[3:12].reshape(3, 3), row[12:15]
        pts = []
        for ax in range(3):
            o1, o2 = [k for k in range(3) if k != ax]
            s1 = np.linspace(-hh[o1], hh[o1], int(2 * hh[o1] / h) + 2)
            s2 = np.linspace(-hh[o2], hh[o2], int(2 * hh[o2] / h) + 2)
            A, B = np.meshgrid(s1, s2, indexing="ij")
            for sg in (-1, 1):
                loc = np.zeros((A.size, 3))
                loc[:, ax] = sg * hh[ax]
                loc[:, o1] = A.ravel()
                loc[:, o2] = B.ravel()
                pts.append(c + loc @ E)
        return np.concatenate(pts)
    raise AssertionError


def _min_dist(samples, xs):
    out = np.empty(len(xs))
    for k, x in enumerate(xs):
        out[k] = np.sqrt(np.min(np.sum((samples - x) ** 2, axis=1)))
    return out


ROT = Rotation.from_rotvec([0.4, -0.7, 0.3]).as_matrix()
BRUTE_CASES = {
    "triangle": (g.TRIANGLE, g.triangle_rows([[[0.1, -0.2, 0.3], [1.2, 0.1, -0.1],
                                               [0.3, 0.9, 0.5]]])[0]),
    "cylinder": (g.CYLINDER, g.cylinder_row([0.1, 0.2, -0.3], [1, 2, 2], 1.2, 0.4)),
    "capsule": (g.CYLINDER, g.cylinder_row([0.1, 0.2, -0.3], [-1, 0.5, 2], 0.8, 0.3,
                                           caps="round")),
    "box": (g.BOX, g.box_row([0.2, -0.1, 0.1], [0.5, 0.3, 0.4], ROT)),
}


@pytest.mark.parametrize("name", list(BRUTE_CASES))
def test_distance_matches_brute_force(name):
    ptype, row = BRUTE_CASES[name]
    rng = np.random.default_rng(1)
    samples = surface_samples(ptype, row)
    lo, hi = np.array(g.primitive_aabb(ptype, row)).reshape(2, 3)
    xs = np.concatenate([rng.uniform(lo - 0.6, hi + 0.6, size=(300, 3)),
                         rng.uniform(lo, hi, size=(200, 3))])
    res = [dist(ptype, row, x) for x in xs]
    d = np.array([r[0] for r in res])
    keep = np.abs(d) > 0.1  # relative sampling error ~ h^2 / (2 d^2) < 1e-3
    xs, d = xs[keep], d[keep]
    assert len(d) > 100
    if name != "triangle":
        assert np.sum(d < 0) >= 3, "want some inside points"
    brute = _min_dist(samples, xs)
    # the analytic distance is the exact minimum: never above the sampled one
    assert np.all(np.abs(d) <= brute + 1e-12)
    np.testing.assert_allclose(np.abs(d), brute, rtol=1e-3)


@pytest.mark.parametrize("name", list(BRUTE_CASES) + ["plane"])
def test_normal_unit_and_closest_point_on_surface(name):
    if name == "plane":
        ptype, row = g.PLANE, g.plane_row([0.1, 0.2, 0.3], [1, -2, 0.5])
    else:
        ptype, row = BRUTE_CASES[name]
    rng = np.random.default_rng(2)
    for x in rng.uniform(-1.5, 1.5, size=(400, 3)):
        d, n, f = dist(ptype, row, x)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-12)
        q = x - d * n
        dq, nq, _ = dist(ptype, row, q)
        assert abs(dq) < 1e-9
        # moving from the closest point along n increases the distance by that step
        d2, _, _ = dist(ptype, row, q + 1e-3 * n)
        assert d2 == pytest.approx(1e-3, abs=1e-9)
        if ptype == g.TRIANGLE:
            assert d >= 0.0
        assert f in (F, E, V)


def test_capsule_and_box_features_classified():
    # rotated box: edge and corner regions reported
    _, row = BRUTE_CASES["box"]
    c, Em, h = row[0:3], row[3:12].reshape(3, 3), row[12:15]
    corner = c + (h * np.array([1, -1, 1])) @ Em
    _, _, f = dist(g.BOX, row, corner + 0.1 * (np.array([1, -1, 1]) @ Em))
    assert f == V
    edge = c + (h * np.array([1, -1, 0])) @ Em
    _, _, f = dist(g.BOX, row, edge + 0.1 * (np.array([1, -1, 0]) @ Em))
    assert f == E


# --------------------------------------------------------------------- AABB
def test_aabb_exact_and_contains_surface():
    # a plane normal to an axis is bounded on that axis only; a tilted plane nowhere
    assert g.primitive_aabb(g.PLANE, g.plane_row([0, 0, 0.25], [0, 0, 1])) == \
        (-np.inf, -np.inf, 0.25, np.inf, np.inf, 0.25)
    assert g.primitive_aabb(g.PLANE, g.plane_row([-0.5, 0, 0], [-1, 0, 0])) == \
        (-0.5, -np.inf, -np.inf, -0.5, np.inf, np.inf)
    assert g.primitive_aabb(g.PLANE, g.plane_row([0, 0, 0], [0, 1, 1])) == \
        (-np.inf, -np.inf, -np.inf, np.inf, np.inf, np.inf)
    np.testing.assert_allclose(g.primitive_aabb(g.TRIANGLE, TRI), [0, 0, 0, 2, 2, 0])
    np.testing.assert_allclose(g.primitive_aabb(g.CYLINDER, CYL), [-1, -1, 0, 1, 1, 2])
    np.testing.assert_allclose(g.primitive_aabb(g.CYLINDER, CAP),
                               [-.5, -.5, -.5, .5, .5, 2.5])
    np.testing.assert_allclose(g.primitive_aabb(g.BOX, BOX), [-1, -2, -3, 1, 2, 3])
    for name, (ptype, row) in BRUTE_CASES.items():
        s = surface_samples(ptype, row, h=1e-2)
        box = np.array(g.primitive_aabb(ptype, row))
        assert np.all(s.min(0) >= box[:3] - 1e-12), name
        assert np.all(s.max(0) <= box[3:] + 1e-12), name
        # tight: sampled extremes within the sampling error
        np.testing.assert_allclose(s.min(0), box[:3], atol=2e-3)
        np.testing.assert_allclose(s.max(0), box[3:], atol=2e-3)


# ---------------------------------------------------------------- transform
@pytest.mark.parametrize("name", list(BRUTE_CASES) + ["plane"])
def test_transform_primitive_matches_inverse_query(name):
    if name == "plane":
        ptype, body = g.PLANE, g.plane_row([0.1, 0.2, 0.3], [1, -2, 0.5])
    else:
        ptype, body = BRUTE_CASES[name]
    R = Rotation.from_rotvec([1.1, 0.3, -0.8]).as_matrix()
    t = np.array([0.5, -2.0, 3.0])
    world = np.zeros(g.PARAM_WIDTH)
    g.transform_primitive(ptype, body, R, t, world)
    rng = np.random.default_rng(3)
    for xw in rng.uniform(-2, 4, size=(100, 3)):
        dw, nw, fw = dist(ptype, world, xw)
        db, nb, fb = dist(ptype, body, R.T @ (xw - t))
        assert dw == pytest.approx(db, abs=1e-10)
        np.testing.assert_allclose(nw, R @ nb, atol=1e-9)
        assert fw == fb
    # batched version agrees
    out = np.zeros((1, g.PARAM_WIDTH))
    g.transform_primitives(np.array([ptype]), body[None], R, t, out)
    np.testing.assert_allclose(out[0], world)


# ------------------------------------------------------ mesh contact rules
def contacts(tris, centre, r):
    rows = g.triangle_rows(tris)
    cp, dd, idx = [], [], []
    for i, row in enumerate(rows):
        d, n, _ = dist(g.TRIANGLE, row, centre)
        if d <= r * (1 + 1e-9):
            cp.append(np.asarray(centre) - d * n)
            dd.append(d)
            idx.append(i)
    return (np.array(cp).reshape(-1, 3), np.array(dd), rows[idx],
            np.array(idx, dtype=np.int64))


def n_kept(tris, centre, r):
    cp, dd, rows, idx = contacts(tris, centre, r)
    tol = 1e-6 * r
    k1 = g.dedupe_mesh_contacts(cp, idx, tol)
    k2 = g.filter_mesh_contacts(cp, dd, rows, idx, tol)
    return len(idx), int(k1.sum()), int(k2.sum()), idx[k1]


TWO = [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0], [0, 1, 0]]]


def test_mesh_shared_edge_one_contact():
    n, k1, k2, kept = n_kept(TWO, (0.5, 0.5, 0.1), 0.1)
    assert (n, k1, k2) == (2, 1, 1)
    assert kept.tolist() == [0]  # lowest triangle index kept


def test_mesh_shared_vertex_fan_one_contact():
    ang = np.arange(7) * np.pi / 3
    ring = np.stack([np.cos(ang), np.sin(ang), 0 * ang], 1)
    fan = [[[0, 0, 0], ring[k], ring[k + 1]] for k in range(6)]
    n, k1, k2, _ = n_kept(fan, (0, 0, 0.05), 0.05)
    assert (n, k1, k2) == (6, 1, 1)


def test_mesh_concave_corner_two_contacts():
    floor = [[0, -1, 0], [1, 0, 0], [0, 1, 0]]     # z = 0, edge on x = 0
    wall = [[0, -1, 0], [0, 1, 0], [0, 0, 1]]      # x = 0
    n, k1, k2, _ = n_kept([floor, wall], (0.1, 0.0, 0.1), 0.1)
    assert (n, k1, k2) == (2, 2, 2)


def test_mesh_overlap_near_shared_edge_filter():
    # overlapping sphere whose contact disc crosses the shared edge: the edge
    # contact on the neighbour triangle is spurious (only the strong rule drops it)
    n, k1, k2, _ = n_kept(TWO, (0.48, 0.48, 0.08), 0.1)
    assert (n, k1, k2) == (2, 2, 1)
    # convex ridge (roof), sphere exactly above the ridge: one contact
    roof = [[[0, -1, 0], [0, 1, 0], [-1, 0, -1]], [[0, 1, 0], [0, -1, 0], [1, 0, -1]]]
    n, k1, k2, _ = n_kept(roof, (0, 0, 0.2), 0.2)
    assert (n, k1, k2) == (2, 1, 1)


def test_mesh_step_edge_next_to_floor_kept():
    floor = [[-2, -1, 0], [0, -1, 0], [0, 1, 0]]
    riser = [[0, -1, 0], [0, 1, 0], [0, 0, 0.05]]
    top = [[0, -1, 0.05], [1, 0, 0.05], [0, 1, 0.05]]
    n, k1, k2, _ = n_kept([floor, riser, top], (-0.06, 0.0, 0.099), 0.1)
    assert n == 3 and k1 == 2 and k2 == 2  # floor + one step-edge contact


# ---------------------------------------------------------- row builders
def test_polygon_and_rectangle_triangulation():
    sq = np.array([[0, 0, 1], [2, 0, 1], [2, 1, 1], [0, 1, 1]], float)
    tris = g.convex_polygon_triangles(sq)
    assert tris.shape == (2, 3, 3)
    cr = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    assert np.sum(np.linalg.norm(cr, axis=1)) / 2 == pytest.approx(2.0)
    assert np.all(cr[:, 2] > 0)  # right-hand rule with vertex order
    ang = np.arange(6) * np.pi / 3
    hexa = np.stack([np.cos(ang), np.sin(ang), 0 * ang], 1) @ ROT.T
    t6 = g.convex_polygon_triangles(hexa)
    cr = np.cross(t6[:, 1] - t6[:, 0], t6[:, 2] - t6[:, 0])
    assert np.sum(np.linalg.norm(cr, axis=1)) / 2 == pytest.approx(1.5 * SQ3)
    with pytest.raises(ValueError, match="planar"):
        g.convex_polygon_triangles(sq + np.array([[0, 0, 0]] * 3 + [[0, 0, 1e-3]]))
    with pytest.raises(ValueError, match="convex"):
        g.convex_polygon_triangles([[0, 0, 0], [2, 0, 0], [1, 0.2, 0], [2, 2, 0],
                                    [0, 2, 0]])
    with pytest.raises(ValueError, match="convex"):
        g.convex_polygon_triangles([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 1, 0]])
    rect = g.rectangle_triangles([0, 0, 0], [0.5, 0, 0], [0, 0, 0.25])
    cr = np.cross(rect[:, 1] - rect[:, 0], rect[:, 2] - rect[:, 0])
    assert np.sum(np.linalg.norm(cr, axis=1)) / 2 == pytest.approx(0.5)
    np.testing.assert_allclose(cr / np.linalg.norm(cr, axis=1)[:, None],
                               [[0, -1, 0]] * 2)  # u x v
    with pytest.raises(ValueError, match="perpendicular"):
        g.rectangle_triangles([0, 0, 0], [1, 0, 0], [1, 1, 0])


def test_row_builders_validate():
    with pytest.raises(ValueError, match=r"cylinder radius must be > 0 m, got -1"):
        g.cylinder_row([0, 0, 0], [0, 0, 1], 1.0, -1)
    with pytest.raises(ValueError, match="cylinder length"):
        g.cylinder_row([0, 0, 0], [0, 0, 1], 0.0, 1.0)
    with pytest.raises(ValueError, match="cylinder axis"):
        g.cylinder_row([0, 0, 0], [0, 0, 0], 1.0, 1.0)
    with pytest.raises(ValueError, match="caps"):
        g.cylinder_row([0, 0, 0], [0, 0, 1], 1.0, 1.0, caps="dome")
    with pytest.raises(ValueError, match="plane normal"):
        g.plane_row([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="plane point"):
        g.plane_row([0, np.nan, 0], [0, 0, 1])
    with pytest.raises(ValueError, match="box half_extents must be > 0 m"):
        g.box_row([0, 0, 0], [1, 0, 1])
    with pytest.raises(ValueError, match="box rotation"):
        g.box_row([0, 0, 0], [1, 1, 1], np.diag([1, 1, -1]))
    with pytest.raises(ValueError, match="triangle area"):
        g.triangle_rows([[[0, 0, 0], [1, 1, 1], [2, 2, 2]]])
    with pytest.raises(ValueError, match=r"shape \(n,3,3\)"):
        g.triangle_rows(np.zeros((2, 4, 3)))
    # capsule with zero length is a sphere
    sph = g.cylinder_row([1, 0, 0], [0, 0, 1], 0.0, 0.5, caps="round")
    check(g.CYLINDER, sph, (1, 2, 0), 1.5, (0, 1, 0), F)
    # box rotation columns are the box axes
    Rz = Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix()
    b = g.box_row([0, 0, 0], [2, 1, 1], Rz)  # long axis now along world y
    check(g.BOX, b, (0, 3, 0), 1.0, (0, 1, 0), F)


# ------------------------------------------------------------------- STL
def test_stl_binary_round_trip(tmp_path):
    rng = np.random.default_rng(4)
    tris = np.round(rng.uniform(-1, 1, size=(17, 3, 3)) * 64) / 64  # float32 exact
    p = tmp_path / "mesh.stl"
    write_stl(p, tris, header="solid-looking header")
    assert p.stat().st_size == 84 + 50 * 17
    back = read_stl(p)
    assert back.dtype == np.float64 and back.shape == (17, 3, 3)
    np.testing.assert_array_equal(back, tris)
    np.testing.assert_array_equal(read_stl(str(p), scale=1e-3), tris * 1e-3)


def test_stl_binary_with_solid_header_is_binary():
    tris = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], np.float32)
    rec = b"\0" * 12 + tris.tobytes() + b"\0\0"
    data = b"solid fooled".ljust(80, b" ") + np.uint32(1).tobytes() + rec
    np.testing.assert_array_equal(parse_stl(data), tris)


ASCII = """solid part
  facet normal 0 0 1
    outer loop
      vertex 0 0 0
      vertex 1.5 0 0
      vertex 0 2.5E+0 -1e-3
    endloop
  endfacet
  facet normal 0 0 1
    outer loop
      vertex 1 1 1
      vertex -.5 1 1
      vertex 1 +2 1
    endloop
  endfacet
endsolid part
"""


def test_stl_ascii_parse(tmp_path):
    tris = parse_stl(ASCII)
    np.testing.assert_array_equal(tris, [[[0, 0, 0], [1.5, 0, 0], [0, 2.5, -1e-3]],
                                         [[1, 1, 1], [-0.5, 1, 1], [1, 2, 1]]])
    p = tmp_path / "a.stl"
    p.write_text(ASCII)
    np.testing.assert_array_equal(read_stl(p, scale=2.0), 2 * tris)
    rows = g.triangle_rows(read_stl(p))
    assert rows.shape == (2, g.PARAM_WIDTH)


def test_stl_bad_files(tmp_path):
    p = tmp_path / "empty.stl"
    p.write_bytes(b"")
    with pytest.raises(ValueError, match="STL"):
        read_stl(p)
    with pytest.raises(ValueError, match="no triangles"):
        parse_stl("solid x\nendsolid x\n")
    with pytest.raises(ValueError, match="no triangles"):
        parse_stl(b"\0" * 80 + np.uint32(0).tobytes())
    with pytest.raises(ValueError, match="not a valid STL"):
        parse_stl(b"\1" * 200)
    good = b"\0" * 80 + np.uint32(2).tobytes() + b"\0" * 100
    with pytest.raises(ValueError, match="not a valid STL"):
        parse_stl(good[:-7])  # truncated binary
    with pytest.raises(ValueError, match="vertex"):
        parse_stl(ASCII.replace("vertex 1 1 1", "vertex 1 1"))
    with pytest.raises(ValueError, match="vertex"):
        parse_stl(ASCII.replace("vertex 1 1 1", "vertex 1 x 1"))
    with pytest.raises(ValueError, match="non-finite"):
        parse_stl(ASCII.replace("vertex 1 1 1", "vertex 1 nan 1"))
    with pytest.raises(ValueError, match="shape"):
        write_stl(tmp_path / "x.stl", np.zeros((2, 3)))
