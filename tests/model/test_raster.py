"""The ground-truth rasteriser against brute force: coverage, depth and the z-buffer."""

import numpy as np

from lap_model.raster import box_downsample, interpolate, rasterize


def _inside(points, tri, px, py):
    """Brute-force point-in-triangle (either winding) at pixel centres."""
    (ax, ay), (bx, by), (cx, cy) = points[tri]
    d1 = (px - bx) * (ay - by) - (ax - bx) * (py - by)
    d2 = (px - cx) * (by - cy) - (bx - cx) * (py - cy)
    d3 = (px - ax) * (cy - ay) - (cx - ax) * (py - ay)
    neg = (d1 < 0) | (d2 < 0) | (d3 < 0)
    pos = (d1 > 0) | (d2 > 0) | (d3 > 0)
    return ~(neg & pos)


def test_coverage_matches_brute_force_point_in_triangle():
    rng = np.random.default_rng(3)
    size = 24
    ys, xs = np.mgrid[0:size, 0:size].astype(float)
    for _ in range(20):
        pts = rng.uniform(-3, size + 3, (3, 2))
        frag = rasterize(pts, np.ones(3), np.array([[0, 1, 2]]), size, cull=0)
        expected = _inside(pts, np.array([0, 1, 2]), xs, ys)
        # Samples exactly on an edge may go either way; none of these random triangles has one.
        assert np.array_equal(frag.covered, expected)


def test_perspective_depth_is_the_plane_through_the_corners():
    """A tilted plane z = a x + b y + c seen by a pinhole: every covered pixel's depth lies on it."""
    size, f, c = 32, 30.0, 15.5
    corners = np.array([[-0.3, -0.3], [0.35, -0.25], [0.0, 0.4]])
    plane = (0.4, -0.2, 1.0)
    z = plane[0] * corners[:, 0] + plane[1] * corners[:, 1] + plane[2]
    cam = np.column_stack([corners, z])
    px = cam[:, :2] / cam[:, 2:] * f + c
    frag = rasterize(px, cam[:, 2], np.array([[0, 1, 2]]), size, cull=0)
    v, u = np.nonzero(frag.covered)
    ray = np.stack([(u - c) / f, (v - c) / f], axis=1)
    # Intersect each pixel's ray (x, y) = t * ray, z = t with the plane.
    t = plane[2] / (1 - plane[0] * ray[:, 0] - plane[1] * ray[:, 1])
    assert np.allclose(frag.depth[v, u], t, atol=1e-9)
    # Perspective-correct barycentrics reproduce the 3D point too.
    point = interpolate(frag, np.array([[0, 1, 2]]), cam)[v, u]
    assert np.allclose(point[:, 2], t, atol=1e-9)
    assert np.allclose(point[:, :2], ray * t[:, None], atol=1e-9)


def test_nearest_triangle_wins_and_back_faces_are_culled():
    size = 16
    pts = np.array([[1, 1], [14, 1], [1, 14], [1, 1], [14, 1], [1, 14.0]])
    depth = np.array([2.0, 2.0, 2.0, 1.0, 1.0, 1.0])
    front = np.array([[0, 1, 2], [3, 4, 5]])  # both counter-clockwise in (u, v-down): cross > 0
    frag = rasterize(pts, depth, front, size)
    assert set(np.unique(frag.triangle[frag.covered])) == {1}
    assert np.allclose(frag.depth[frag.covered], 1.0)
    flipped = np.array([[0, 1, 2], [3, 5, 4]])  # the near one now faces away
    frag = rasterize(pts, depth, flipped, size)
    assert set(np.unique(frag.triangle[frag.covered])) == {0}


def test_subsamples_cover_the_same_area_on_average():
    pts = np.array([[2.2, 3.1], [13.7, 5.4], [6.3, 14.2]])
    tri = np.array([[0, 1, 2]])
    area = 0.5 * abs(np.cross(pts[1] - pts[0], pts[2] - pts[0]))
    fine = rasterize(pts, np.ones(3), tri, 16, subsamples=4, cull=0)
    coverage = box_downsample(fine.covered.astype(float), 4)
    assert coverage.shape == (16, 16)
    assert abs(coverage.sum() - area) < 0.02 * area
