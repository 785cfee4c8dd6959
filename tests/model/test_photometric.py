"""The test-time fits' shared parts (lap_model.renderer.photometric): the Adam engine, the step table,
the error in the photo and in the canonical frame, and the z-buffer kept between steps."""

import math

import pytest
import torch

from lap_model.config import RendererConfig
from lap_model.renderer import warp_canonical
from lap_model.renderer.photometric import FIT_STEPS, canonical_weight, descend, rebuild_error, unwrap_error
from lap_model.renderer.rasterize import depth_at_winners, rasterize_depth, zbuffer_winners
from lap_model.renderer.warp import points_in_view, view_winners


def test_descend_minimises_and_projects():
    x = torch.tensor([3.0, -2.0], requires_grad=True)
    descend(lambda: ((x - 1.0) ** 2).sum(), [x], 300, lr=0.1, project=lambda: x.clamp_(max=0.5))
    assert torch.allclose(x.detach(), torch.tensor([0.5, 0.5]), atol=1e-3)  # the box's corner nearest 1


# ---------------------------------------------------------------- the fits' step table and error terms

CFG = RendererConfig()


def _bump(size: int, dtype=torch.float32) -> torch.Tensor:
    y, x = torch.meshgrid(torch.linspace(-1, 1, size, dtype=dtype), torch.linspace(-1, 1, size, dtype=dtype),
                          indexing="ij")  # fmt: skip
    return (1.05 - 0.1 * torch.exp(-(x**2 + (1.3 * y + 0.2) ** 2) * 2.5))[None]


def _views(dtype=torch.float32) -> torch.Tensor:
    degrees = torch.tensor([[3.0, 20.0, -2.0], [-4.0, -12.0, 1.0]], dtype=dtype) / CFG.xyz_rotation_range_deg
    return torch.cat([degrees, torch.tensor([[0.1, -0.05, 0.0], [0.0, 0.1, 0.0]], dtype=dtype)], 1)


def test_the_step_table_in_raw_view_and_slope_units():
    # raw (tanh) units: 1 degree of a 60-degree range, 0.01 of a 0.1 translation range, 0.01 of depth
    assert FIT_STEPS.view(CFG).tolist() == pytest.approx([1 / 60] * 3 + [0.1, 0.1, 0.01])
    assert FIT_STEPS.view(CFG.in_view_units()).tolist() == pytest.approx([1.0] * 3 + [0.01] * 3)
    assert FIT_STEPS.light().tolist() == pytest.approx([0.1, 0.1, 0.3, 0.3])


def test_depth_at_fresh_winners_is_the_rasterisers_depth_and_stale_ones_stay_close():
    depth, views = _bump(24).expand(2, 24, 24), _views()
    points = points_in_view(depth, views, CFG)
    reference, hit = rasterize_depth(points, CFG.fov_deg, 32)
    winners = zbuffer_winners(points, CFG.fov_deg, 32)
    assert torch.equal(depth_at_winners(points, CFG.fov_deg, winners), reference)
    assert torch.equal(winners.hit, hit)
    # a quarter of a degree later the old winners still give the new depth to 1e-4 on the pixels they cover
    moved = points_in_view(depth, views + torch.tensor([0.25 / 60, 0.25 / 60, 0, 0, 0, 0]), CFG)
    fresh, fresh_hit = rasterize_depth(moved, CFG.fov_deg, 32)
    stale = depth_at_winners(moved, CFG.fov_deg, winners)
    both = fresh_hit & hit
    assert both.float().mean() > 0.5 and (stale - fresh)[both].abs().quantile(0.95) < 1e-4


def test_depth_at_winners_gradcheck():
    depth = _bump(5, torch.float64).clone().requires_grad_(True)
    views = _views(torch.float64)[:1]
    winners = view_winners(depth.detach(), views, CFG, 6)
    assert winners.hit.any()
    assert torch.autograd.gradcheck(lambda d: depth_at_winners(points_in_view(d, views, CFG), CFG.fov_deg,
                                                               winners), (depth,))  # fmt: skip


def _surface(size: int):
    from lap_model.renderer import depth_to_normals, light_from_raw

    depth = _bump(size)
    stripes = 0.5 + 0.3 * torch.cos(torch.linspace(0, 6, size))[None].expand(size, size)
    albedo = torch.stack([stripes] * 3)[None]
    light = light_from_raw(torch.tensor([[0.2, 0.4, 0.3, -0.2], [0.0, 0.5, -0.4, 0.1]]), CFG)
    return albedo, depth_to_normals(depth, CFG.fov_deg), depth, light


def test_both_error_terms_vanish_on_the_photos_a_render_made_and_grow_off_them():
    from lap_model.renderer.shading import lambertian_shading

    size, views, tint = 32, _views(), torch.tensor([[1.05, 1.0, 0.95], [1.0, 1.0, 1.0]])
    albedo, normals, depth, light = _surface(size)
    image = albedo * lambertian_shading(normals.expand(2, size, size, 3), *light) * tint[:, :, None, None]
    photos, covered, _ = warp_canonical(image, depth.expand(2, size, size), views, CFG)
    region = covered[:, None].float()
    face = torch.zeros(1, 1, size, size)
    face[..., 6:-6, 6:-6] = 1
    weight = canonical_weight(face, depth, views, CFG, size)
    assert 0.3 < weight.mean() < 0.8 and set(weight.unique().tolist()) <= {0.0, 1.0}
    on = (rebuild_error(albedo, normals, depth, light, tint, views, CFG, photos, region),
          unwrap_error(albedo, normals, depth, light, tint, views, CFG, photos, weight))
    off_views = views + torch.tensor([0.0, 2.0 / 60, 0.0, 0.0, 0.0, 0.0])
    off = (rebuild_error(albedo, normals, depth, light, tint, off_views, CFG, photos, region),
           unwrap_error(albedo, normals, depth, light, tint, off_views, CFG, photos, weight))
    assert float(on[0]) < 1e-5 and float(on[1]) < 0.01  # the canonical frame resamples the photo once more
    assert all(float(b) > 2 * float(a) + 1e-3 for a, b in zip(on, off, strict=True)), (on, off)
    assert math.isfinite(float(off[1]))


def test_unwrap_error_gradcheck():
    size = 6
    albedo, normals, depth, light = (t.double() if torch.is_tensor(t) else tuple(x.double() for x in t)
                                     for t in _surface(size))  # fmt: skip
    views = _views(torch.float64)
    photos = torch.rand(2, 3, size, size, dtype=torch.float64)
    weight = torch.ones(2, 1, size, size, dtype=torch.float64)
    tint = torch.ones(2, 3, dtype=torch.float64)
    inputs = (albedo.clone().requires_grad_(True), views.clone().requires_grad_(True))
    assert torch.autograd.gradcheck(lambda a, v: unwrap_error(a, normals, depth, light, tint, v, CFG, photos,
                                                              weight), inputs)  # fmt: skip
