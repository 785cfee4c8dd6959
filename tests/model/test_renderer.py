"""The differentiable renderer against independent numpy references (analytic cameras, a brute-force
ray/triangle z-buffer, Unsup3D's shading formula) and gradcheck."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from lap_model.config import RendererConfig
from lap_model.renderer import (
    Renderer,
    depth_to_normals,
    depth_to_points,
    intrinsics,
    inverse_transform_points,
    light_from_raw,
    project,
    rasterize_depth,
    shade,
    transform_points,
    unwrap_photo,
    view_to_rt,
    warp_canonical,
)

CFG = RendererConfig()
FOV = CFG.fov_deg


def smooth_depth(size: int, batch: int = 1, dtype=torch.float32) -> torch.Tensor:
    """A face-like bump, symmetric left-right, [B, size, size]."""
    y, x = torch.meshgrid(
        torch.linspace(-1, 1, size, dtype=dtype), torch.linspace(-1, 1, size, dtype=dtype), indexing="ij"
    )
    bump = torch.exp(-(x**2 + (1.3 * y + 0.2) ** 2) * 2.5)
    return (1.05 - 0.1 * bump - 0.02 * y).expand(batch, size, size).clone()


def symmetric_albedo(size: int, dtype=torch.float32) -> torch.Tensor:
    y, x = torch.meshgrid(
        torch.linspace(-1, 1, size, dtype=dtype), torch.linspace(-1, 1, size, dtype=dtype), indexing="ij"
    )
    channels = [torch.cos(3 * x.abs() + y), torch.sin(5 * y) * x.abs(), 0.5 * torch.cos(7 * x * x - 2 * y)]
    return torch.stack(channels).unsqueeze(0)


def raw_view(pitch=0.0, yaw=0.0, roll=0.0, tx=0.0, ty=0.0, tz=0.0, dtype=torch.float32) -> torch.Tensor:
    """The raw tanh viewpoint that gives these angles (degrees) and translations under CFG."""
    r, t = CFG.xyz_rotation_range_deg, CFG.xy_translation_range
    return torch.tensor([[pitch / r, yaw / r, roll / r, tx / t, ty / t, tz]], dtype=dtype)


# ---------------------------------------------------------------- numpy references


def np_rotation(pitch_deg, yaw_deg, roll_deg):
    a, b, c = np.radians([pitch_deg, yaw_deg, roll_deg])
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return rz @ ry @ rx


def np_focal(size):
    return (size - 1) / (2 * np.tan(np.radians(FOV) / 2))


def np_ray(u, v, size):
    c, f = (size - 1) / 2, np_focal(size)
    return np.array([(u - c) / f, (v - c) / f, 1.0])


def np_ray_triangle(direction, a, b, c):
    """Moller-Trumbore from the camera centre: (depth along z, smallest barycentric) or None if parallel."""
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = e1 @ p
    if abs(det) < 1e-14:
        return None
    s = -a
    w1 = (s @ p) / det
    q = np.cross(s, e1)
    w2 = (direction @ q) / det
    t = (e2 @ q) / det
    return t * direction[2], min(w1, w2, 1 - w1 - w2)


def np_zbuffer(points, size, tolerance):
    """Brute-force z-buffer: loops over pixels and triangles.  points [H, W, 3] float64.

    Returns the depth of the nearest triangle whose smallest barycentric is >= -tolerance (inf if none).
    """
    h, w, _ = points.shape
    triangles = []
    for i in range(h - 1):
        for j in range(w - 1):
            triangles.append((points[i, j], points[i + 1, j], points[i, j + 1]))
            triangles.append((points[i, j + 1], points[i + 1, j], points[i + 1, j + 1]))
    depth = np.full((size, size), np.inf)
    for v in range(size):
        for u in range(size):
            ray = np_ray(u, v, size)
            for a, b, c in triangles:
                hit = np_ray_triangle(ray, a, b, c)
                if hit is not None and hit[1] >= -tolerance and hit[0] > 0:
                    depth[v, u] = min(depth[v, u], hit[0])
    return depth


# ---------------------------------------------------------------- camera


def test_intrinsics_and_points_follow_results_convention():
    K = intrinsics(64, FOV)
    assert torch.allclose(
        K, torch.tensor([[np_focal(64), 0, 31.5], [0, np_focal(64), 31.5], [0, 0, 1]]).float()
    )
    depth = 0.9 + 0.2 * torch.rand(2, 5, 5, generator=torch.Generator().manual_seed(1))
    points = depth_to_points(depth, FOV)
    pixels = points @ intrinsics(5, FOV).T  # homogeneous: (u z, v z, z)
    v, u = torch.meshgrid(torch.arange(5.0), torch.arange(5.0), indexing="ij")
    assert torch.allclose(pixels[..., 0] / pixels[..., 2], u.expand(2, 5, 5), atol=1e-4)
    assert torch.allclose(pixels[..., 1] / pixels[..., 2], v.expand(2, 5, 5), atol=1e-4)
    uv, z = project(points, FOV, 5)
    assert torch.allclose(uv, torch.stack([u, v], -1).expand(2, 5, 5, 2), atol=1e-4)
    assert torch.allclose(z, depth)


def test_view_to_rt_matches_numpy_euler_composition():
    raw = torch.tensor([[0.3, -0.5, 0.2, 0.4, -0.7, 0.9]], dtype=torch.float64)
    R, T = view_to_rt(raw, CFG)
    expected = np_rotation(0.3 * 60, -0.5 * 60, 0.2 * 60)
    np.testing.assert_allclose(R[0].numpy(), expected, atol=1e-12)
    np.testing.assert_allclose(T[0].numpy(), [0.04, -0.07, 0.9 * CFG.z_translation_range], atol=1e-12)


def test_yaw_20_projection_matches_analytic_numpy():
    pts = np.array([[0.0, 0.0, 1.0], [0.05, -0.03, 0.95], [-0.04, 0.06, 1.08], [0.02, 0.01, 0.9]])
    R, T = view_to_rt(raw_view(yaw=20.0, tx=0.03, ty=-0.02, dtype=torch.float64), CFG)
    moved = transform_points(torch.from_numpy(pts)[None], R, T, CFG.rot_center_depth)
    uv, z = project(moved, FOV, 64)

    yaw = np.radians(20.0)
    centre = np.array([0.0, 0.0, CFG.rot_center_depth])
    rel = pts - centre
    # Rotation about y by +yaw: x' = x cos + z sin, z' = -x sin + z cos.
    x = rel[:, 0] * np.cos(yaw) + rel[:, 2] * np.sin(yaw) + 0.03
    y = rel[:, 1] - 0.02
    zz = -rel[:, 0] * np.sin(yaw) + rel[:, 2] * np.cos(yaw) + centre[2]
    f, c = np_focal(64), 31.5
    np.testing.assert_allclose(uv[0].numpy(), np.stack([f * x / zz + c, f * y / zz + c], 1), atol=1e-9)
    np.testing.assert_allclose(z[0].numpy(), zz, atol=1e-12)
    back = inverse_transform_points(moved, R, T, CFG.rot_center_depth)
    np.testing.assert_allclose(back[0].numpy(), pts, atol=1e-12)


def test_rasterised_rotated_plane_matches_ray_plane_intersection():
    """The plane z = 1 turned by yaw 20 and pitch -10 deg about (0, 0, 1): its depth is known everywhere."""
    size = 32
    depth = torch.ones(1, size, size, dtype=torch.float64)
    R, T = view_to_rt(raw_view(pitch=-10.0, yaw=20.0, dtype=torch.float64), CFG)
    points = transform_points(depth_to_points(depth, FOV), R, T, CFG.rot_center_depth)
    view_depth, mask = rasterize_depth(points, FOV, size)

    normal = np_rotation(-10.0, 20.0, 0.0) @ np.array([0.0, 0.0, 1.0])
    expected = np.full((size, size), np.nan)
    for v in range(size):
        for u in range(size):
            ray = np_ray(u, v, size)
            expected[v, u] = (normal @ np.array([0, 0, 1.0])) / (normal @ ray)
    m = mask[0].numpy()
    assert 0.5 < m.mean() < 1.0  # the rotated plane leaves part of the image empty
    # Exact inside; pixels within the 1e-3 px edge margin get the nearest edge point's depth (~1e-6 off).
    np.testing.assert_allclose(view_depth[0].numpy()[m], expected[m], atol=1e-5)
    assert np.mean(np.abs(view_depth[0].numpy()[m] - expected[m]) < 1e-12) > 0.95
    # The vertices themselves project somewhere on the plane: their depth is the rendered depth there.
    uv, z = project(points, FOV, size)
    centre_vertex = uv[0, size // 2, size // 2].numpy()
    assert np.abs(centre_vertex - np.round(centre_vertex)).max() > 1e-3  # not trivially on a pixel


def test_identity_view_depth_equals_canonical_depth_even_when_rough():
    depth = 0.9 + 0.2 * torch.rand(2, 16, 16, generator=torch.Generator().manual_seed(3))
    points = depth_to_points(depth, FOV)
    view_depth, mask = rasterize_depth(points, FOV, 16)
    assert bool(mask.all())
    # Every pixel centre is a vertex of the canonical mesh, so the z-buffer returns that vertex's depth.
    assert torch.allclose(view_depth, depth, atol=1e-6)


# ---------------------------------------------------------------- rasteriser vs brute force


@pytest.mark.parametrize(
    "seed, grid, out_size, angles",
    [(0, 6, 16, (15.0, 30.0, 5.0)), (1, 5, 12, (-20.0, -40.0, 10.0)), (2, 6, 9, (0.0, 55.0, 0.0))],
)
def test_rasteriser_matches_brute_force_zbuffer_on_rough_depth(seed, grid, out_size, angles):
    gen = torch.Generator().manual_seed(seed)
    depth = 0.9 + 0.2 * torch.rand(1, grid, grid, generator=gen, dtype=torch.float64)
    depth[0, :, grid // 2] -= 0.15  # a steep ridge: triangles seen almost edge-on, and self-occlusion
    R, T = view_to_rt(raw_view(*angles, tx=0.01, dtype=torch.float64), CFG)
    points = transform_points(depth_to_points(depth, FOV), R, T, CFG.rot_center_depth)
    ours_depth, ours_mask = rasterize_depth(points, FOV, out_size)
    ours_depth, ours_mask = ours_depth[0].numpy(), ours_mask[0].numpy()

    # A pixel within a hair of a silhouette edge may go either way; everything else must agree.
    lenient = np_zbuffer(points[0].numpy(), out_size, tolerance=2e-3)
    strict = np_zbuffer(points[0].numpy(), out_size, tolerance=-2e-3)
    strict_hit, lenient_hit = np.isfinite(strict), np.isfinite(lenient)
    assert strict_hit.sum() > 0.3 * out_size**2
    assert np.all(ours_mask[strict_hit]), "pixels clearly inside the mesh were missed"
    assert not np.any(ours_mask[~lenient_hit]), "pixels clearly outside the mesh were drawn"
    unambiguous = strict_hit & np.isclose(strict, lenient, atol=1e-12)
    assert unambiguous.sum() > 0.7 * strict_hit.sum()
    np.testing.assert_allclose(ours_depth[unambiguous], strict[unambiguous], atol=1e-9)
    assert np.all(ours_depth[~ours_mask] == pytest.approx(1.2))


def test_rasteriser_chunks_give_the_same_z_buffer(monkeypatch):
    import lap_model.renderer.zbuffer as zbuffer_module

    gen = torch.Generator().manual_seed(4)
    depth = 0.9 + 0.2 * torch.rand(2, 12, 12, generator=gen)
    R, T = view_to_rt(torch.tensor([[0.3, -0.4, 0.1, 0.2, 0.0, 0.0], [-0.2, 0.5, 0.0, 0.0, 0.3, 0.0]]), CFG)
    points = transform_points(depth_to_points(depth, FOV), R, T, CFG.rot_center_depth)
    whole_depth, whole_mask = rasterize_depth(points, FOV, 20)
    monkeypatch.setattr(zbuffer_module, "SPANS_PER_CHUNK_CPU", 7)  # dozens of chunks
    bounds = zbuffer_module.chunk_bounds(torch.full((100,), 3), 7)
    assert len(bounds) > 10 and bounds[0][0] == 0 and bounds[-1][1] == 100
    assert all(a[1] == b[0] for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    assert all(3 * (hi - lo) <= 7 + 3 for lo, hi in bounds)
    chunked_depth, chunked_mask = rasterize_depth(points, FOV, 20)
    assert torch.equal(whole_mask, chunked_mask) and torch.equal(whole_depth, chunked_depth)


def test_rasteriser_float32_agrees_with_float64():
    gen = torch.Generator().manual_seed(5)
    depth = 0.9 + 0.2 * torch.rand(3, 24, 24, generator=gen, dtype=torch.float64)
    R, T = view_to_rt(torch.rand(3, 6, generator=gen, dtype=torch.float64) * 1.2 - 0.6, CFG)
    points = transform_points(depth_to_points(depth, FOV), R, T, CFG.rot_center_depth)
    d64, m64 = rasterize_depth(points, FOV, 40)
    d32, m32 = rasterize_depth(points.float(), FOV, 40)
    assert d32.dtype == torch.float32 and d64.dtype == torch.float64
    assert (m32 != m64).float().mean() < 0.005
    both = m32 & m64
    # Nearly all pixels pick the same surface; a few sit on a silhouette within float32 rounding.
    assert ((d32.double() - d64).abs()[both] < 1e-5).float().mean() > 0.99


# ---------------------------------------------------------------- warp


@pytest.mark.parametrize("scale", [1, 2])
def test_identity_view_reproduces_canonical_image(scale):
    size = 16
    depth = smooth_depth(size, batch=2)
    image = torch.rand(2, 3, size, size, generator=torch.Generator().manual_seed(0)) * 2 - 1
    recon, mask, view_depth = warp_canonical(image, depth, torch.zeros(2, 6), CFG, size * scale)
    assert recon.shape == (2, 3, size * scale, size * scale)
    assert bool(mask.all())
    # Same field of view: the view pixel u' looks along the ray of canonical pixel u' (H-1)/(So-1).
    expected = F.interpolate(image, size=size * scale, mode="bilinear", align_corners=True)
    assert (recon - expected).abs().max() < 1e-4
    if scale == 1:
        assert torch.allclose(view_depth, depth, atol=1e-6)


def test_warp_moves_content_the_way_the_view_says():
    """Yawing a plane by +20 deg: the canonical centre pixel moves to the analytic projection of its point."""
    size = 32
    depth = torch.full((1, size, size), 1.0)
    image = torch.zeros(1, 1, size, size)
    image[0, 0, 15:17, 15:17] = 1.0  # a bright square around the centre (0, 0, 1) = the rotation centre
    image[0, 0, 15:17, 24:26] = 1.0  # and one to the right of it
    recon, mask, _ = warp_canonical(image, depth, raw_view(yaw=20.0, tx=0.02), CFG)
    # The right square's centre point, moved by numpy: project it into the view.
    f, c = np_focal(size), 15.5
    p = np.array([(24.5 - c) / f, 0.0, 1.0]) - [0, 0, 1.0]
    p = np_rotation(0, 20.0, 0) @ p + [0.02, 0, 1.0]
    u_expected = f * p[0] / p[2] + c
    centre_u = f * 0.02 / 1.0 + c
    cols = recon[0, 0].sum(0).numpy()
    bright = np.nonzero(cols > 0.5)[0]
    left, right = bright[bright < (centre_u + u_expected) / 2], bright[bright > (centre_u + u_expected) / 2]
    assert abs(np.average(left, weights=cols[left]) - centre_u) < 0.5
    assert abs(np.average(right, weights=cols[right]) - u_expected) < 0.5


def render_flip_pair(depth, albedo, pitch, yaw, roll, tx, ty):
    """Renders of a view and of its mirror image (yaw, roll and x translation negated), the latter flipped."""
    light = torch.tensor([[0.2, 0.4, 0.0, -0.3]])  # no x component: the lighting is symmetric too
    renderer = Renderer(CFG)
    plus = renderer.render(albedo, depth, light, raw_view(pitch, yaw, roll, tx, ty))
    minus = renderer.render(albedo, depth, light, raw_view(pitch, -yaw, -roll, -tx, ty))
    flipped = (minus.image.flip(-1), minus.mask.flip(-1), minus.view_depth.flip(-1))
    return (plus.image, plus.mask, plus.view_depth), flipped


def test_flip_symmetry_is_exact_when_the_mesh_is_mirror_symmetric():
    """Depth varying only along x makes every grid cell planar (a trapezoid), so the triangulation's diagonal
    direction does not matter and the mirrored view must give the mirrored image exactly."""
    size = 32
    x = torch.linspace(-1, 1, size)
    depth = (1.0 - 0.08 * torch.cos(2.0 * x)).expand(1, size, size).clone()
    albedo = symmetric_albedo(size)
    (image, mask, vdepth), (f_image, f_mask, f_vdepth) = render_flip_pair(
        depth, albedo, 8.0, 25.0, 5.0, 0.02, 0.01
    )
    assert 0.5 < mask.float().mean() < 1.0
    assert (mask != f_mask).sum() <= 2  # at most a silhouette pixel within rounding of an edge
    both = mask & f_mask
    assert (image - f_image).abs().amax(1)[both].max() < 1e-4
    assert (vdepth - f_vdepth).abs()[both].max() < 1e-5


def test_flip_symmetry_of_a_symmetric_face():
    size = 32
    depth, albedo = smooth_depth(size), symmetric_albedo(size)
    assert torch.equal(depth, depth.flip(-1))
    (image, mask, vdepth), (f_image, f_mask, f_vdepth) = render_flip_pair(
        depth, albedo, 8.0, 25.0, 5.0, 0.02, 0.01
    )
    assert (mask != f_mask).float().mean() < 0.01
    both = mask & f_mask
    # Curved cells are split along one diagonal, which mirroring turns into the other; at 32 px on a face-like
    # bump that moves the surface by at most ~1e-3 (about 1% of the bump's height).
    diff = (image - f_image).abs().amax(1)[both]
    assert diff.max() < 0.03 and diff.mean() < 2e-3
    depth_diff = (vdepth - f_vdepth).abs()[both]
    assert depth_diff.max() < 2e-3 and depth_diff.mean() < 2e-4


def test_out_of_view_parts_are_masked_and_zero():
    size = 16
    depth = smooth_depth(size)
    image = torch.rand(1, 3, size, size) + 0.5
    recon, mask, view_depth = warp_canonical(image, depth, raw_view(yaw=35.0, tx=0.05), CFG, 24)
    assert 0.3 < mask.float().mean() < 0.95
    assert bool((recon[0, :, ~mask[0]] == 0).all())
    assert bool((recon[0, :, mask[0]] > 0).all())
    assert bool((view_depth[~mask] <= 1.2 + 1e-6).all()) and bool((view_depth[mask] >= 0.8).all())


# ---------------------------------------------------------------- normals and light


def test_normals_face_the_camera_and_match_unsup3d_up_to_sign():
    depth = smooth_depth(12, dtype=torch.float64)
    normals = depth_to_normals(depth, FOV)
    assert torch.allclose(normals.norm(dim=-1), torch.ones(1, 12, 12, dtype=torch.float64), atol=1e-6)
    assert bool((normals[..., 2] < 0).all())
    # Unsup3D: tu x tv with tu, tv central differences of the 3D points; its normals point away from us.
    p = depth_to_points(depth, FOV)[0].numpy()
    tu = p[1:-1, 2:] - p[1:-1, :-2]
    tv = p[2:, 1:-1] - p[:-2, 1:-1]
    unsup = np.cross(tu, tv)
    unsup /= np.linalg.norm(unsup, axis=-1, keepdims=True)
    np.testing.assert_allclose(normals[0, 1:-1, 1:-1].numpy(), -unsup, atol=1e-6)
    np.testing.assert_allclose(normals[0, 0, 0].numpy(), [0, 0, -1], atol=1e-12)


def test_tilted_surface_normal_points_the_right_way():
    # Depth grows to the right: the right side recedes, so the surface is turned towards +x (image right).
    x = torch.linspace(0, 1, 8)
    depth = (1.0 + 0.05 * x).expand(1, 8, 8)
    n = depth_to_normals(depth, FOV)[0, 4, 4]
    assert n[0] > 0.1 and abs(float(n[1])) < 1e-3 and n[2] < 0


def test_light_from_raw_values_and_direction_convention():
    raw = torch.tensor([[0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 1.0, -0.5]])
    ambient, diffuse, direction = light_from_raw(raw, CFG)
    assert torch.allclose(ambient, torch.tensor([[0.5], [0.0]]))
    assert torch.allclose(diffuse, torch.tensor([[1.0], [0.5]]))
    assert torch.allclose(direction.norm(dim=1), torch.ones(2))
    # Unsup3D's frontal light d = (0, 0, 1) is, from the surface, towards the camera.
    assert torch.allclose(direction[0], torch.tensor([0.0, 0.0, -1.0]))
    d = np.array([1.0, -0.5, 1.0]) / np.linalg.norm([1.0, -0.5, 1.0])
    np.testing.assert_allclose(direction[1].numpy(), -d, atol=1e-6)


def test_shading_matches_unsup3d_formula():
    depth = smooth_depth(10)
    albedo = symmetric_albedo(10)
    raw = torch.tensor([[0.1, -0.2, 0.7, -0.4]])
    image, shading = Renderer(CFG).shade(albedo, depth, raw)
    # Unsup3D, in its own signs: n = normalize(tu x tv), d = normalize(lx, ly, 1), shading a + b relu(n . d).
    p = depth_to_points(depth, FOV)[0].numpy()
    n = np.tile([0.0, 0.0, 1.0], (10, 10, 1))
    n[1:-1, 1:-1] = np.cross(p[1:-1, 2:] - p[1:-1, :-2], p[2:, 1:-1] - p[:-2, 1:-1])
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    d = np.array([0.7, -0.4, 1.0]) / np.linalg.norm([0.7, -0.4, 1.0])
    expected_shading = 0.55 + 0.4 * np.clip(n @ d, 0, None)
    np.testing.assert_allclose(shading[0, 0].numpy(), expected_shading, atol=1e-5)
    expected_image = (albedo[0].numpy() / 2 + 0.5) * expected_shading * 2 - 1
    np.testing.assert_allclose(image[0].numpy(), expected_image, atol=1e-5)


def test_frontal_plane_full_diffuse_from_front_ambient_only_from_behind():
    depth = torch.full((1, 8, 8), 1.0)
    normals = depth_to_normals(depth, FOV)
    albedo = torch.full((1, 3, 8, 8), 0.2)
    ambient, diffuse = torch.tensor([[0.3]]), torch.tensor([[0.6]])
    _, _, frontal = light_from_raw(torch.tensor([[0.0, 0.0, 0.0, 0.0]]), CFG)
    image, shading = shade(albedo, normals, ambient, diffuse, frontal)
    assert torch.allclose(shading, torch.full_like(shading, 0.9), atol=1e-6)
    assert torch.allclose(image, (0.2 / 2 + 0.5) * 0.9 * 2 - 1 + torch.zeros_like(image), atol=1e-6)
    behind = torch.tensor([[0.0, 0.0, 1.0]])  # the light is beyond the surface, seen from the camera
    _, shading = shade(albedo, normals, ambient, diffuse, behind)
    assert torch.allclose(shading, torch.full_like(shading, 0.3))
    grazing = torch.tensor([[1.0, 0.0, 0.0]])
    _, shading = shade(albedo, normals, ambient, diffuse, grazing)
    assert torch.allclose(shading, torch.full_like(shading, 0.3), atol=1e-6)


# ---------------------------------------------------------------- gradients


def test_gradcheck_shading_and_normals():
    gen = torch.Generator().manual_seed(0)
    depth = smooth_depth(6, dtype=torch.float64) + 0.01 * torch.rand(
        1, 6, 6, generator=gen, dtype=torch.float64
    )
    depth.requires_grad_()
    assert torch.autograd.gradcheck(lambda d: depth_to_normals(d, FOV), (depth,))
    albedo = (torch.rand(1, 3, 6, 6, generator=gen, dtype=torch.float64) * 2 - 1).requires_grad_()
    light = torch.tensor([[0.2, -0.3, 0.4, 0.25]], dtype=torch.float64, requires_grad=True)

    def shaded(a, d, lr):
        ambient, diffuse, direction = light_from_raw(lr, CFG)
        return shade(a, depth_to_normals(d, FOV), ambient, diffuse, direction)

    assert torch.autograd.gradcheck(shaded, (albedo, depth, light))


def test_gradcheck_rasterised_depth_wrt_vertices():
    gen = torch.Generator().manual_seed(1)
    depth = 0.95 + 0.1 * torch.rand(1, 5, 5, generator=gen, dtype=torch.float64)
    R, T = view_to_rt(raw_view(pitch=7.0, yaw=-18.0, roll=3.0, tx=0.01, dtype=torch.float64), CFG)
    points = (
        transform_points(depth_to_points(depth, FOV), R, T, CFG.rot_center_depth).detach().requires_grad_()
    )
    depth_out, mask = rasterize_depth(points, FOV, 7)
    assert 10 < int(mask.sum()) < 49
    assert torch.autograd.gradcheck(lambda p: rasterize_depth(p, FOV, 7)[0], (points,))


def test_gradcheck_warp_wrt_image_depth_and_view():
    gen = torch.Generator().manual_seed(2)
    depth = smooth_depth(6, dtype=torch.float64) + 0.02 * torch.rand(
        1, 6, 6, generator=gen, dtype=torch.float64
    )
    image = torch.rand(1, 2, 6, 6, generator=gen, dtype=torch.float64)
    view = raw_view(pitch=4.0, yaw=11.0, roll=2.0, tx=0.01, ty=-0.005, dtype=torch.float64)
    for out_size in (6, 9):
        _, mask, _ = warp_canonical(image, depth, view, CFG, out_size)
        assert mask.float().mean() > 0.5
        assert torch.autograd.gradcheck(
            lambda i, d, v, size=out_size: warp_canonical(i, d, v, CFG, size)[0],
            (image.requires_grad_(), depth.requires_grad_(), view.requires_grad_()),
        )


def test_unwrap_photo_inverts_the_warp_where_the_face_is_seen():
    """A canonical image warped into a turned view and unwrapped back is the same image where seen;
    the side turned away is marked unseen and zeroed."""
    y, x = torch.meshgrid(torch.linspace(-1, 1, 32), torch.linspace(-1, 1, 32), indexing="ij")
    image = torch.stack([0.5 + 0.4 * torch.sin(3 * x), 0.5 + 0.4 * torch.cos(2 * y), 0.5 + 0.3 * x * y])[None]
    depth = 1.0 - 0.08 * torch.exp(-(x**2 + y**2) * 2.0)[None]
    for yaw in (0.0, 25.0, 45.0):
        view = raw_view(pitch=5.0, yaw=yaw, roll=3.0, tx=0.01, ty=-0.01)
        photo, _, _ = warp_canonical(image, depth, view, CFG)
        back, visible = unwrap_photo(photo, depth, view, CFG)
        seen = visible[0] > 0
        inner = (x.abs() < 0.7) & (y.abs() < 0.7)
        assert float(seen[inner].float().mean()) > (0.99 if yaw == 0 else 0.6)
        error = (back - image).abs().amax(1)[0]
        assert float(error[seen & inner].median()) < 0.01
        assert float(back[0][:, ~seen].abs().sum()) == 0.0
    # turned 45 deg, a steep bump hides part of the far side: unseen there
    assert float(visible[0][:, :8].mean()) < float(visible[0][:, -8:].mean())


def test_unwrap_photo_shapes_and_photo_size():
    """Any photo size: the camera keeps the field of view, so a 2x photo unwraps to the same image."""
    depth = smooth_depth(16)
    view = raw_view(pitch=3.0, yaw=-12.0)
    photo = torch.rand(2, 3, 16, 16)
    big = F.interpolate(photo, size=(32, 32), mode="bilinear", align_corners=True)
    small_out, small_vis = unwrap_photo(photo, depth.expand(2, 16, 16), view.expand(2, 6), CFG)
    big_out, big_vis = unwrap_photo(big, depth.expand(2, 16, 16), view.expand(2, 6), CFG)
    assert small_out.shape == (2, 3, 16, 16) and small_vis.shape == (2, 16, 16)
    both = (small_vis > 0) & (big_vis > 0)
    assert float(both.float().mean()) > 0.7
    assert float((small_out - big_out).abs().amax(1)[both].median()) < 0.15


def test_gradcheck_unwrap_wrt_photo():
    gen = torch.Generator().manual_seed(3)
    depth = smooth_depth(6, dtype=torch.float64)
    photo = torch.rand(1, 2, 6, 6, generator=gen, dtype=torch.float64, requires_grad=True)
    view = raw_view(pitch=3.0, yaw=9.0, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda p: unwrap_photo(p, depth, view, CFG)[0], (photo,))


def test_render_backward_reaches_every_input():
    size = 16
    depth = smooth_depth(size, batch=2).requires_grad_()
    albedo = symmetric_albedo(size).repeat(2, 1, 1, 1).requires_grad_()
    light = torch.tensor([[0.1, 0.2, 0.3, -0.1], [0.0, 0.5, -0.4, 0.2]], requires_grad=True)
    view = torch.tensor(
        [[0.1, 0.3, 0.0, 0.2, 0.1, 0.0], [-0.1, -0.2, 0.1, 0.0, 0.0, 0.0]], requires_grad=True
    )
    result = Renderer(CFG).render(albedo, depth, light, view, out_size=24)
    assert result.image.shape == (2, 3, 24, 24) and result.mask.shape == (2, 24, 24)
    assert result.shading.shape == (2, 1, size, size) and result.normals.shape == (2, size, size, 3)
    result.image.square().mean().backward()
    for name, t in {"depth": depth, "albedo": albedo, "light": light, "view": view[:, :5]}.items():
        grad = t.grad if name != "view" else view.grad[:, :5]
        assert torch.isfinite(grad).all() and grad.abs().sum() > 0, name


def test_backward_is_finite_on_flat_trapezoids_of_the_identity_view():
    """At the identity view every triangle has a horizontal edge (a zero-height trapezoid) and every pixel
    sits on a vertex: the masked divisions must keep float32 gradients finite there."""
    depth = smooth_depth(16).requires_grad_()
    image = torch.rand(1, 3, 16, 16, requires_grad=True)
    view = torch.zeros(1, 6, requires_grad=True)
    for out_size in (16, 64):
        recon, _, view_depth = warp_canonical(image, depth, view, CFG, out_size)
        (recon.square().mean() + view_depth.mean()).backward()
        for t in (depth, image, view):
            assert torch.isfinite(t.grad).all()
            t.grad = None


# ---------------------------------------------------------------- dtype / device


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_outputs_follow_input_dtype(dtype):
    depth = smooth_depth(8, dtype=dtype)
    result = Renderer(CFG).render(
        symmetric_albedo(8, dtype), depth, torch.zeros(1, 4, dtype=dtype), raw_view(yaw=10.0, dtype=dtype)
    )
    for t in (result.image, result.view_depth, result.shading, result.normals):
        assert t.dtype == dtype
    assert result.mask.dtype == torch.bool


def test_renderer_source_has_no_hard_coded_device():
    sources = (Path(__file__).resolve().parents[2] / "lap_model" / "renderer").glob("*.py")
    for path in sources:
        text = path.read_text()
        assert not re.search(r"[\"']cpu[\"']|[\"']cuda|\.cuda\(|\.cpu\(", text), path.name


@pytest.mark.gpu  # deselected in CI (no GPU there); run `pytest -m gpu` on a machine with CUDA
def test_cuda_matches_cpu():
    depth = smooth_depth(32, batch=2)
    albedo = symmetric_albedo(32).repeat(2, 1, 1, 1)
    light = torch.tensor([[0.1, 0.2, 0.3, -0.1], [0.0, 0.5, -0.4, 0.2]])
    view = torch.tensor([[0.1, 0.3, 0.0, 0.2, 0.1, 0.0], [-0.1, -0.2, 0.1, 0.0, 0.0, 0.0]])
    cpu = Renderer(CFG).render(albedo, depth, light, view, out_size=64)
    gpu = Renderer(CFG).render(albedo.cuda(), depth.cuda(), light.cuda(), view.cuda(), out_size=64)
    assert (gpu.mask.cpu() != cpu.mask).float().mean() < 0.002
    both = gpu.mask.cpu() & cpu.mask
    assert (gpu.image.cpu() - cpu.image).abs().amax(1)[both].max() < 1e-3


def test_view_angles_are_degrees_times_range():
    R, _ = view_to_rt(raw_view(yaw=30.0), CFG)
    assert math.isclose(float(R[0, 0, 2]), math.sin(math.radians(30.0)), abs_tol=1e-6)


def test_sample_canonical_on_a_renders_view_depth_equals_a_second_warp():
    """The face region after the render (inference.conversion) reuses the render's z-buffer: another
    canonical map sampled through its view depth and coverage is what a second warp would give (the
    warp mixes the winning triangle's corners in closed form, sample_canonical back-projects the depth:
    the same point up to float32 rounding)."""
    from lap_model.renderer.warp import sample_canonical

    depth = smooth_depth(24)
    view = raw_view(pitch=6.0, yaw=-18.0, roll=4.0, tx=0.01)
    other = torch.rand(1, 1, 24, 24)
    result = Renderer(CFG).render(torch.zeros(1, 3, 24, 24), depth, torch.zeros(1, 4), view, 32)
    rotation, translation = view_to_rt(view, CFG)
    sampled, mask = sample_canonical(other, result.view_depth, result.mask, rotation, translation, CFG)
    warped, warped_mask, _ = warp_canonical(other, depth, view, CFG, 32)
    assert torch.equal(mask, warped_mask) and torch.allclose(sampled, warped, atol=1e-5)
    assert float(mask.float().mean()) > 0.5


def test_cauchy_weights_keep_typical_pixels_and_silence_outliers():
    from lap_model.renderer.photometric import cauchy_weights

    error = torch.full((2, 1, 8, 8), 0.02)
    error[0, 0, :2, :2] = 0.5  # an occluder in photo 0, 25 times its median error
    error[1] *= 3  # photo 1 fits worse everywhere: its scale is its own median
    region = torch.ones(2, 1, 8, 8)
    region[0, 0, 7] = 0  # outside the region: it does not count towards the median
    error[0, 0, 7] = 9.0
    weights = cauchy_weights(error, region, 4.0)
    assert weights.shape == error.shape and not weights.requires_grad
    assert torch.allclose(weights[0, 0, 4, 4], torch.tensor(1 / (1 + 1 / 16)))
    assert torch.allclose(weights[1], torch.full((1, 8, 8), 1 / (1 + 1 / 16)))
    assert torch.allclose(weights[0, 0, 0, 0], torch.tensor(1 / (1 + (0.5 / 0.08) ** 2)))
    assert float(weights[0, 0, 0, 0]) < 0.03


def test_robust_rebuild_error_discounts_an_occluder_that_the_plain_error_counts_in_full():
    from lap_model.renderer.photometric import rebuild_error

    size, cfg = 16, RendererConfig(fov_deg=10.0, rot_center_depth=1.0).in_view_units()
    albedo = torch.full((1, 3, size, size), 0.5)
    normals = torch.tensor([0.0, 0.0, -1.0]).expand(1, size, size, 3)  # facing the camera
    depth = torch.ones(1, size, size)
    light = (torch.ones(1, 1), torch.zeros(1, 1), torch.tensor([[0.0, 0.0, -1.0]]))
    views, region = torch.zeros(1, 6), torch.ones(1, 1, size, size)
    photo = torch.full((1, 3, size, size), 0.51)
    args = (albedo, normals, depth, light, torch.ones(1, 3), views, cfg)
    clean = float(rebuild_error(*args, photo, region))
    occluded = photo.clone()
    occluded[..., 4:8, 4:8] = 1.0  # a bright patch on 1/16 of the face
    plain = float(rebuild_error(*args, occluded, region))
    robust = float(rebuild_error(*args, occluded, region, 4.0))
    assert clean == pytest.approx(0.01, abs=2e-3)
    assert plain > 3 * clean  # the patch dominates the plain error
    assert robust < 1.2 * clean  # and barely moves the robust one


def test_the_warps_closed_form_is_the_back_projection_through_the_inverse_view():
    """warp_canonical takes each photo pixel's canonical position from its winning triangle's screen
    barycentrics; Unsup3D back-projects the rendered depth and moves it back by the inverse view
    (sample_canonical).  In float64 the two agree, values and gradients w.r.t. the depth and the view."""
    from lap_model.renderer.rasterize import rasterize_depth
    from lap_model.renderer.warp import clamp_view_depth, points_in_view, sample_canonical

    dtype = torch.float64
    image = torch.rand(2, 3, 20, 20, dtype=dtype)
    weights = torch.rand(2, 3, 28, 28, dtype=dtype)
    views = torch.cat([raw_view(5.0, -20.0, 3.0, 0.01, dtype=dtype),
                       raw_view(-8.0, 15.0, -2.0, ty=0.02, dtype=dtype)])  # fmt: skip

    def loss(warp) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        depth = smooth_depth(20, batch=2, dtype=dtype).requires_grad_(True)
        view = views.clone().requires_grad_(True)
        recon, _ = warp(depth, view)
        (recon * weights).sum().backward()
        return recon.detach(), depth.grad, view.grad

    def closed_form(depth, view):
        recon, mask, _ = warp_canonical(image, depth, view, CFG, 28)
        return recon, mask

    def back_projected(depth, view):
        view_depth, hit = rasterize_depth(points_in_view(depth, view, CFG), CFG.fov_deg, 28)
        rotation, translation = view_to_rt(view, CFG)
        return sample_canonical(image, clamp_view_depth(view_depth, CFG), hit, rotation, translation, CFG)

    for ours, theirs in zip(loss(closed_form), loss(back_projected), strict=True):
        assert torch.allclose(ours, theirs, atol=1e-9, rtol=1e-7)
