"""The photo texture: projection through depth and view, de-lighting, blending, completion; the
surface (destriping) and the artist-ready mesh; the held-out-photo API."""

import cv2
import numpy as np
import pytest
import torch

from lap_model import surface
from lap_model.errors import ConfigError
from lap_model.inference.face_region import canonical_face_mask
from lap_model.mesh import face_mesh
from lap_model.phototexture import blend, project, render_photo
from lap_model.reconstruct import load_model, prepare_photo, reconstruct
from lap_model.results import Light, View

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model():
    return load_model()


def dome(size, height=0.04):
    v, u = np.mgrid[0:size, 0:size]
    r2 = ((u - (size - 1) / 2) ** 2 + (v - (size - 1) / 2) ** 2) / (size / 3) ** 2
    return (1.0 - height * np.exp(-r2 / 2)).astype(np.float32)


def test_destripe_removes_the_decoders_period_two_pattern_and_keeps_the_shape():
    base = dome(128)
    stripes = 2e-4 * np.cos(np.pi * np.arange(128) / 2)[None, :]  # period 4 at 128 = period 2 at 64 px
    cleaned = surface.destripe(base + stripes)
    inner = slice(8, -8)
    assert np.abs(cleaned - surface.destripe(base))[inner, inner].max() < 2e-6  # the pattern is gone
    assert np.abs(cleaned - base)[inner, inner].max() < 5e-5  # the dome (4e-2 high) stays
    assert np.abs((base + stripes) - base)[inner, inner].max() > 1.9e-4


def test_push_pull_fill_keeps_known_pixels_and_fills_smoothly():
    values = np.full((64, 64), 2.0, np.float32)
    weight = np.zeros((64, 64), np.float32)
    weight[20:40, 20:40] = 1
    values[~(weight > 0)] = 0
    filled = surface.push_pull_fill(values, weight)
    assert np.allclose(filled[20:40, 20:40], 2.0)
    assert np.allclose(filled, 2.0, atol=1e-4)  # one constant known region extends as that constant


def test_face_mesh_rim_lies_on_the_oval_and_the_closed_mesh_is_watertight():
    import trimesh

    face = canonical_face_mask(128)
    mesh = face_mesh(dome(128), 10.0, face)
    cx, cy, ax, ay = surface.face_oval(face)
    uv = np.stack([mesh.uvs[:, 0] * 128 - 0.5, (1 - mesh.uvs[:, 1]) * 128 - 0.5], axis=-1)
    r = np.sqrt(((uv[:, 0] - cx) / ax) ** 2 + ((uv[:, 1] - cy) / ay) ** 2)
    rim = np.abs(r - 1) < 1e-4
    assert r.max() < 1 + 1e-4 and rim.sum() > 100  # no vertex outside; a dense rim on the ellipse
    assert mesh.feather[rim].max() < 1e-3 and mesh.feather.max() == 1.0
    assert mesh.vertices.dtype == np.float32 and len(np.unique(np.round(mesh.vertices[:, 2], 7))) > 1000
    closed = face_mesh(dome(128), 10.0, face, density=64, closed=True)
    tm = trimesh.Trimesh(closed.vertices, np.concatenate([closed.quads[:, :3], closed.quads[:, [0, 2, 3]]]))
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    assert closed.grid_shape == (64, 64)


def test_blend_of_one_photo_is_that_photo_and_two_photos_keep_the_best_detail():
    rng = np.random.default_rng(0)
    a = rng.uniform(0.2, 0.8, (64, 64, 3)).astype(np.float32)
    w = np.ones((64, 64), np.float32)
    out, total = blend.blend([a], [w])
    assert np.allclose(out, a, atol=1e-5) and np.allclose(total, 1)
    blurred = np.full_like(a, a.mean())
    out, _ = blend.blend([a, blurred], [w, 0.5 * w])  # the sharp photo faces the texels best
    assert np.corrcoef((out - out.mean()).ravel(), (a - a.mean()).ravel())[0, 1] > 0.95


def test_equalise_brings_a_darker_photo_onto_the_reference():
    a = np.full((32, 32, 3), 0.5, np.float32)
    dark = a * np.array([0.6, 0.7, 0.8], np.float32)
    w = np.ones((32, 32), np.float32)
    _, fixed = blend.equalise([a, dark], [w, w], reference=0)
    assert np.allclose(fixed, 0.5, atol=1e-4)


def test_completion_mirrors_unseen_texels_then_falls_back():
    albedo = np.zeros((32, 32, 3), np.float32)
    albedo[:, :16] = [0.8, 0.4, 0.3]  # only the left half was seen
    alpha = np.zeros((32, 32), np.float32)
    alpha[:, :16] = 1
    out, seen = blend.complete(albedo, alpha, np.full_like(albedo, 0.1), np.ones((32, 32), np.float32))
    assert np.allclose(out[:, 16:], [0.8, 0.4, 0.3], atol=1e-4) and np.allclose(seen, 1)


def test_texture_from_a_real_photo_reproduces_the_crop(model):
    rec = reconstruct("samples/astronaut.png", resolution=128, model=model)
    assert rec.texture_source == "photos" and rec.texture.shape == (512, 512, 3)
    assert rec.texture_photos == (0,) and len(rec.views) == 1 and rec.views[0] == rec.view
    image, covered = render_photo(rec.texture, rec.texture_normal, rec.depth, rec.face_mask, rec.light,
                                  rec.view, rec.fov_deg, rec.rot_center_depth)
    mask = rec.face_mask_view & covered
    psnr = 10 * np.log10(1 / ((image - rec.image) ** 2).mean(-1)[mask].mean())
    model_psnr = 10 * np.log10(1 / ((rec.rerender - rec.image) ** 2).mean(-1)[mask].mean())
    # 0.9.0's model: just over 30 dB; 0.10.0's (retrained on two generators): 29.75 dB.  The bar is the
    # texture reproducing the crop far better than the network's albedo (15.5 dB) does.
    assert psnr > 29.5 and psnr > model_psnr + 10, (psnr, model_psnr)


def test_texture_options_model_size_and_exclude(model):
    photo = prepare_photo("samples/grace_hopper.jpg", 128)
    rec = reconstruct([photo, photo], resolution=128, model=model, texture="model", texture_size=256)
    assert rec.texture_source == "model" and rec.texture.shape == (256, 256, 3)
    left_out = reconstruct([photo, photo], resolution=128, model=model, texture_exclude=(0,))
    assert left_out.texture_photos == (1,) and len(left_out.views) == 2
    with pytest.raises(ConfigError, match="texture must be"):
        reconstruct(photo, resolution=128, model=model, texture="paint")
    with pytest.raises(ConfigError, match="texture_exclude"):
        reconstruct(photo, resolution=128, model=model, texture_exclude=(3,))
    for bad in (-1.0, 9.0, True, "strong"):
        with pytest.raises(ConfigError, match="texture_denoise"):
            reconstruct(photo, resolution=128, model=model, texture_denoise=bad)


def test_texture_denoise_sets_how_hard_the_photos_grain_is_filtered(model):
    """``texture_denoise`` reaches the texture: 0 keeps the photo as it is, the default filters the
    astronaut scan's film grain a little, 4 more; the face itself stays (a small mean change)."""
    photo = prepare_photo("samples/astronaut.png", 128)
    textures = {strength: reconstruct(photo, resolution=128, model=model, texture_denoise=strength).texture
                for strength in (0.0, None, 4.0)}  # fmt: skip
    change = {s: float(np.abs(t - textures[0.0]).mean()) for s, t in textures.items()}
    assert 0.0 < change[None] < change[4.0] < 0.02, change


def test_render_photo_follows_the_view_and_light():
    depth, face = dome(64), canonical_face_mask(64)
    tex = np.full((128, 128, 3), 0.5, np.float32)
    from lap_model.phototexture import make_surface

    normal = make_surface(depth, face, 128, 10.0).normals
    front = View((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    lit, mask = render_photo(tex, normal, depth, face, Light(1.0, 0.0, (0, 0, -1)), front, 10.0, 1.0)
    assert np.allclose(lit[mask], 0.5, atol=1e-3) and mask.mean() > 0.9
    turned, turned_mask = render_photo(tex, normal, depth, face, Light(0.2, 0.8, (0, 0, -1)),
                                       View((0.0, 30.0, 0.0), (0.0, 0.0, 0.0)), 10.0, 1.0)
    assert not np.array_equal(turned_mask, mask) and turned[turned_mask].mean() < 0.5


def test_visibility_keeps_steep_slopes_and_hides_what_lies_behind_a_step():
    from lap_model.phototexture.project import project, to_view, visibility, zbuffer

    resolution, grid, fov = 64, 128, 10.0
    u = surface.canonical_pixels(grid, resolution)
    pixel = 2 * np.tan(np.radians(fov) / 2) / resolution  # the width of a crop pixel at depth 1
    slope = np.tile(1.0 + np.tan(np.radians(65)) * pixel * (u - u.mean()), (grid, 1))  # 65 deg to the rays
    points = surface.texel_points(slope.astype(np.float32), resolution, fov).reshape(-1, 3)
    uv, z = project(points, resolution, fov)
    assert visibility(zbuffer(uv, z, resolution), uv, z).mean() > 0.99

    step = np.ones((grid, grid), np.float32)
    block = (u > 24) & (u < 40)
    step[:, block] = 0.9  # a block standing 0.1 in front of the plane
    turned = to_view(surface.texel_points(step, resolution, fov).reshape(-1, 3),
                     np.array([[np.cos(0.3), 0, np.sin(0.3)], [0, 1, 0], [-np.sin(0.3), 0, np.cos(0.3)]]),
                     np.zeros(3), 1.0)
    uv, z = project(turned, resolution, fov)
    seen = visibility(zbuffer(uv, z, resolution), uv, z).reshape(grid, grid)
    x, y = uv[:, 0].reshape(grid, grid), uv[:, 1].reshape(grid, grid)
    framed = (x > 0) & (x < resolution - 1) & (y > 0) & (y < resolution - 1)
    shadow = x[:, block].min(), x[:, block].max()  # the block's columns in the turned image
    far = ~np.broadcast_to(block, (grid, grid)) & framed
    inside = far & (x > shadow[0] + 1) & (x < shadow[1] - 1)
    outside = far & ((x < shadow[0] - 1) | (x > shadow[1] + 1))
    assert inside.sum() > 500 and not seen[inside].any()  # behind the block: hidden
    assert seen[outside].all() and seen[~far & framed].all()  # beside it, and the block itself: seen


def test_the_face_oval_contains_the_whole_face_prior():
    face = canonical_face_mask(128)
    cx, cy, ax, ay = surface.face_oval(face)
    ys, xs = np.nonzero(face)
    r = np.sqrt(((xs - cx) / ax) ** 2 + ((ys - cy) / ay) ** 2)
    assert r.max() < 1.0  # a mesh cut along it covers every pixel of the face region
    assert np.pi * ax * ay < 1.25 * face.sum()  # and not much more


def test_the_texture_surface_is_the_meshs_surface_in_the_rim_band():
    face = canonical_face_mask(64)
    depth = dome(64, height=0.08)
    mesh = face_mesh(depth, 10.0, face)
    relaxed = surface.relaxed_grid(surface.surface_depth(depth, face), face, 64).ravel()
    z = mesh.vertices[:, 2].astype(np.float64) / mesh.scale
    inner = (mesh.feather > 0) & (mesh.feather < 1)  # the rim band, where the relief is relaxed
    assert inner.sum() > 50
    assert np.abs(z - relaxed[mesh.grid_index])[mesh.feather > 0].max() < 1e-5
    assert np.abs(z - surface.upsample(surface.surface_depth(depth, face), 64).ravel()[mesh.grid_index])[
        inner].max() > 1e-4  # the band really differs from the unrelaxed surface


def test_colours_are_pushed_past_the_region_so_mipmaps_do_not_bleed_background():
    size = 256
    yy, xx = np.mgrid[0:size, 0:size]
    r = np.sqrt((xx - 127.5) ** 2 + (yy - 127.5) ** 2) / 80
    region = np.clip((1 - r) * 8, 0, 1).astype(np.float32)
    skin, green = [0.8, 0.5, 0.4], [0.0, 1.0, 0.0]  # the photo shows a green background outside
    values = np.where((r < 1)[..., None], skin, green).astype(np.float32)
    out = blend.fill_outside_region(values, region)
    assert np.allclose(out[r < 0.85], [0.8, 0.5, 0.4], atol=1e-4)
    assert np.abs(out - [0.8, 0.5, 0.4]).max() < 0.02  # no green anywhere
    mip = cv2.resize(out, (size // 16, size // 16), interpolation=cv2.INTER_AREA)  # mip level 4
    assert np.abs(mip - [0.8, 0.5, 0.4]).max() < 0.02


def test_uv_alignment_finds_a_misplaced_photo_and_removes_the_ghost():
    rng = np.random.default_rng(0)
    base = cv2.GaussianBlur(rng.uniform(0, 1, (128, 128, 3)).astype(np.float32), (0, 0), 2)
    moved = blend.translate(base, -2.5, 1.5)  # the second photo's features land 2.5 / 1.5 texels off
    w = np.ones((128, 128), np.float32)
    dx, dy = blend.uv_shift(base, w, moved, w)
    assert abs(dx - 2.5) < 0.35 and abs(dy + 1.5) < 0.35, (dx, dy)
    inner = (slice(8, -8), slice(8, -8))
    aligned = blend.translate(moved, dx, dy)
    ghost, _ = blend.blend([base, moved], [w, w])  # equal weights: a double image
    fixed, _ = blend.blend([base, aligned], [w, w])
    err_ghost, err_fixed = (np.abs(x - base)[inner].mean() for x in (ghost, fixed))
    assert err_fixed < 0.5 * err_ghost, (err_fixed, err_ghost)
    assert blend.uv_shift(base, w, base, w) == pytest.approx((0.0, 0.0), abs=0.05)
    noise = rng.uniform(0, 1, (128, 128, 3)).astype(np.float32)  # unrelated: no trusted peak, no shift
    assert blend.uv_shift(base, w, noise, w) == (0.0, 0.0)


def test_the_consensus_votes_out_an_occluder_that_one_photo_of_four_shows():
    rng = np.random.default_rng(1)
    skin = cv2.GaussianBlur(rng.uniform(0.3, 0.7, (64, 64, 3)).astype(np.float32), (0, 0), 3)
    photos = [np.clip(skin * rng.uniform(0.97, 1.03, 3), 0, 1).astype(np.float32) for _ in range(4)]
    photos[2][20:40, 10:30] = [0.1, 0.6, 0.1]  # a green hand in front of one photo
    w = np.ones((64, 64), np.float32)
    factors = blend.consensus(photos, [w] * 4)
    assert factors[2][24:36, 14:26].max() < 0.1  # voted out inside the occluder
    assert min(f[50:, 40:].min() for f in factors) > 0.9  # everyone keeps their weight elsewhere
    assert np.max(factors, axis=0).min() > 0.9  # the best-agreeing photo keeps (about) full weight
    mean, _ = blend.blend(photos, [w * f for f in factors])
    plain, _ = blend.blend(photos, [w] * 4)
    inside = (slice(24, 36), slice(14, 26))
    assert np.abs(mean - skin)[inside].max() < 0.05 < np.abs(plain - skin)[inside].max()
    two = blend.consensus(photos[:2], [w] * 2)  # two photos: no majority, no vote
    assert all(np.array_equal(f, w) for f in two)
    unseen = [w, w, np.zeros_like(w), w]  # a photo that sees nothing takes no part
    assert blend.consensus(photos, unseen)[2].max() == 0.0


def test_a_collection_texture_keeps_an_occluder_of_one_photo_out(model):
    from lap_model.data.synthetic import SyntheticFaces

    faces = SyntheticFaces()
    coll = faces.render_collection(faces.heldout_index(3), 5, 0.3, rng_or_seed=3)
    photos = [np.ascontiguousarray(im) for im in coll.images]
    photos[2] = photos[2].copy()
    photos[2][20:36, 18:34] = [0.05, 0.8, 0.1]  # over the nose and cheek of the target, one photo of five
    rec = reconstruct(photos, target=2, resolution=64, detect=False, model=model, texture_size=128)
    green = (rec.texture[..., 1] - rec.texture[..., [0, 2]].max(-1)) > 0.25
    assert green.sum() < 10, green.sum()
    assert rec.texture_photos == (0, 1, 2, 3, 4)


def test_a_photos_depth_shift_moves_it_as_the_renderers_z_translation_does():
    """The collection fit gives each photo a depth shift (the networks' z range is 0), carried in its
    View's z (added once, in ``conversion.photo_views``); the projection applies a View exactly as the
    renderer applies a raw view in its own units, and a farther photo sees a smaller face."""
    import dataclasses

    from lap_model.config import RendererConfig
    from lap_model.phototexture import make_surface
    from lap_model.phototexture.project import photo_weight, rotation_translation
    from lap_model.pose import view_of_raw
    from lap_model.renderer import view_to_rt

    cfg = RendererConfig()
    depth, face = dome(64), canonical_face_mask(64)
    surf = make_surface(depth, face, 128, cfg.fov_deg)
    raw = torch.tensor([0.05, -0.1, 0.02, 0.1, -0.2, 0.7])  # the raw z counts for nothing: range 0
    sigma = np.ones((64, 64), np.float32)
    view = view_of_raw(raw, cfg, 0.05)
    assert view.translation[2] == pytest.approx(0.05)
    shifted = photo_weight(surf, *rotation_translation(view), cfg, sigma)[0]
    in_units = dataclasses.replace(cfg, z_translation_range=1.0)
    rot, trans = view_to_rt(torch.cat([raw[:5], torch.tensor([0.05])])[None].double(), in_units)
    renderer = photo_weight(surf, rot[0].numpy(), trans[0].numpy(), cfg, sigma)[0]
    assert np.allclose(shifted, renderer, atol=1e-4)
    near = photo_weight(surf, *rotation_translation(view_of_raw(raw, cfg)), cfg, sigma)[0]
    spread = lambda uv: uv[16:48, 16:48].reshape(-1, 2).std(0).mean()  # noqa: E731
    assert spread(shifted) < 0.97 * spread(near)


def test_the_noise_estimate_finds_sensor_noise_and_ignores_edges():
    rng = np.random.default_rng(3)
    v, u = np.mgrid[0:96, 0:96] / 96.0
    smooth = np.repeat((0.3 + 0.4 * u * v)[..., None], 3, axis=2).astype(np.float32)
    noise = rng.normal(0.0, 0.02, (96, 96, 1)).astype(np.float32)  # the same in each channel: grey std 0.02
    assert project.noise_sigma(smooth + noise) == pytest.approx(0.02, rel=0.1)
    squares = (((np.arange(96) // 8)[:, None] + (np.arange(96) // 8)[None, :]) % 2).astype(np.float32)
    edges = np.repeat((0.2 + 0.6 * squares)[..., None], 3, axis=2)  # clean, with strong edges
    assert project.noise_sigma(edges) < 1e-3


def test_denoise_removes_the_noise_and_keeps_an_edge():
    rng = np.random.default_rng(4)
    step = np.where(np.arange(64) < 32, 0.3, 0.7).astype(np.float32)[None, :].repeat(64, 0)
    clean = np.repeat(step[..., None], 3, axis=2)
    noisy = clean + rng.normal(0.0, 0.02, clean.shape).astype(np.float32)
    out = project.denoise(noisy)
    flat = np.s_[8:-8, 4:26]
    assert (out - clean)[flat].std() < 0.6 * (noisy - clean)[flat].std()
    assert np.abs(out - clean)[8:-8, 29:35].mean() < 0.02  # the edge two pixels either side is kept
    assert np.array_equal(project.denoise(clean), clean)  # no noise, nothing filtered
    assert np.array_equal(project.denoise(noisy, 0.0), noisy)  # strength 0: the photo as it is


def test_sampling_a_photos_window_is_sampling_the_photo():
    rng = np.random.default_rng(5)
    image = rng.uniform(0, 1, (40, 50, 3)).astype(np.float32)
    xy = rng.uniform(-6, 30, (16, 16, 2)).astype(np.float32)  # some past the left and top edges
    window, moved = project.sampled_window(image, xy)
    assert window.shape[0] < 40 and window.shape[1] < 50
    whole = cv2.remap(image, xy, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    part = cv2.remap(window, moved, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    assert np.allclose(whole, part, atol=1e-6)


def test_the_photos_noise_stays_out_of_a_collection_texture(model, monkeypatch):
    """Each photo is denoised before it is projected, and the detail is taken from more than one photo:
    where the true albedo is smooth, the texture is much less rough than with neither (0.7's blend)."""
    from lap_model.data.synthetic import SyntheticFaces

    faces = SyntheticFaces()
    coll = faces.render_collection(faces.heldout_index(5), 5, 0.3, rng_or_seed=5)
    rng = np.random.default_rng(0)
    photos = [np.clip(im + rng.normal(0, 0.03, im.shape), 0, 1).astype(np.float32) for im in coll.images]
    truth = coll.canonical_albedo
    high = lambda x: x - cv2.GaussianBlur(x, (0, 0), 1.0)  # noqa: E731
    face = cv2.erode(coll.canonical_mask.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
    smooth = face & (np.abs(high(truth)).max(-1) < 0.01)  # no fine detail in the truth here
    assert smooth.sum() > 500

    def roughness(denoise):
        rec = reconstruct(photos, target=0, resolution=64, detect=False, model=model, texture_size=256,
                          collection_fit=False, texture_denoise=denoise)  # fmt: skip
        texture = cv2.resize(rec.texture, truth.shape[:2][::-1], interpolation=cv2.INTER_AREA)
        return float(high(texture)[smooth].std())

    now = roughness(None)
    monkeypatch.setattr(blend, "DETAIL_POWER", 8)
    before = roughness(0.0)
    assert now < 0.75 * before, (now, before)  # measured: 0.0088 against 0.0147


def test_the_fast_median_projection_and_extent_give_numpys_results():
    """The six-photo speed-ups of 0.8.1 (consensus median, projection, sampled window's extent) change
    nothing: each is checked against the numpy expression it replaced."""
    import warnings

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 6):
        colours = rng.uniform(0, 1, (n, 24, 24, 3)).astype(np.float32)
        seen = rng.uniform(size=(n, 24, 24)) < 0.6
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            expected = np.nan_to_num(np.nanmedian(np.where(seen[..., None], colours, np.nan), axis=0))
        np.testing.assert_array_equal(blend.seen_median(colours, seen), expected.astype(np.float32))
    points = rng.uniform(-0.3, 0.3, (50, 40, 3)).astype(np.float32)
    points[..., 2] += 1.5
    uv, z = project.project(points, 128, 10.0)
    f, c = project.focal_length(128, 10.0), project.principal_point(128)
    np.testing.assert_allclose(uv, points[..., :2] * (f / points[..., 2:]) + c, atol=1e-4)
    assert uv.shape == (50, 40, 2) and np.array_equal(z, points[..., 2])
    xy = rng.uniform(-5, 300, (32, 32, 2)).astype(np.float32)
    low, high = project.finite_extent(xy)
    assert np.array_equal(low, xy.reshape(-1, 2).min(0)) and np.array_equal(high, xy.reshape(-1, 2).max(0))
    xy[3, 4, 1] = np.inf
    assert np.isnan(project.finite_extent(xy)[0]).all()
