"""The synthetic generator: identities, ground truth, determinism, difficulty, batches, pool."""

import math

import numpy as np
import pytest
from ground_truth import normal_angles_to_the_depth

from lap_model import face_mesh as lm
from lap_model.camera import FRAMING_EYE_HEIGHT, FRAMING_OVAL_WIDTH, project, rotation_matrix
from lap_model.config import SyntheticConfig
from lap_model.data.pool import SyntheticPool
from lap_model.data.synthetic import SyntheticFaces, sample_photo_params
from lap_model.data.texture import REGION_BROWS, REGION_EYES, REGION_MOUTH, REGION_SKIN
from lap_model.errors import ConfigError

S = 64


@pytest.fixture(scope="module")
def faces():
    return SyntheticFaces(SyntheticConfig(image_size=S), seed=0)


def _to_canonical(vertices, rotation_deg, translation):
    o = np.array([0.0, 0.0, 1.0])
    return (vertices - translation - o) @ rotation_matrix(rotation_deg) + o


def test_every_photo_shows_the_identitys_one_shape_and_albedo(faces):
    identity = faces.identity(7)
    for photo_id in (1, 2, 3):
        photo = faces.render_photo(7, photo_id, 0.0)  # difficulty 0: neutral expression
        back = _to_canonical(photo.vertices, photo.params.rotation_deg, photo.params.translation)
        assert np.allclose(back, identity.canonical_vertices(), atol=1e-9)
    # A second generator with the same seed rebuilds the same person; other people differ.
    again = SyntheticFaces(SyntheticConfig(image_size=S), seed=0).identity(7)
    assert np.array_equal(again.positions, identity.positions)
    assert np.array_equal(again.look.textures, identity.look.textures)
    assert np.array_equal(again.canonical_albedo, identity.canonical_albedo)
    other = faces.identity(8)
    assert np.abs(other.positions - identity.positions).max() > 0.3  # cm
    assert np.abs(other.canonical_albedo - identity.canonical_albedo).mean() > 0.01
    # Collections drawn with different seeds share the canonical ground truth.
    a, b = faces.render_collection(7, 2, 0.5, 1), faces.render_collection(7, 2, 0.5, 2)
    assert np.array_equal(a.canonical_depth, b.canonical_depth, equal_nan=True)
    assert not np.array_equal(a.images, b.images)


def test_depth_agrees_with_the_projected_mesh_vertices(faces):
    photo = faces.render_photo(3, 11, 0.6)
    vertices = photo.vertices[: lm.NUM_VERTICES]
    uv = project(vertices, S)
    cols, rows = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    inside = (cols >= 0) & (cols < S) & (rows >= 0) & (rows < S)
    # Independent normals from the face mesh itself, to find vertices facing the camera.
    from lap_model.data.topology import vertex_normals

    normals = vertex_normals(photo.vertices)[: lm.NUM_VERTICES]
    view = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
    facing = np.sum(normals * view, axis=1) < -0.5
    sel = inside & facing
    depth = photo.depth_view[rows[sel], cols[sel]]
    z = vertices[sel, 2]
    finite = np.isfinite(depth)
    assert finite.mean() > 0.95
    error = depth[finite] - z[finite]
    # Nothing visible lies behind a vertex the camera sees: the z-buffer kept the nearest surface.
    assert np.mean(error < 0.004) > 0.97
    # And most such vertices are the visible surface (a half-pixel offset costs < 0.004 here).
    assert np.mean(np.abs(error) < 0.004) > 0.85
    assert np.nanmin(photo.depth_view) > 0.85 and np.nanmax(photo.depth_view) < 1.15


def test_masks_and_regions_cover_the_right_pixels(faces):
    photo = faces.render_photo(5, 2, 0.0)
    assert np.array_equal(photo.mask, np.isfinite(photo.depth_view))
    assert not photo.occluded.any()
    assert np.all(photo.mask[photo.regions > 0])  # every labelled pixel is face
    rows, cols = np.mgrid[0:S, 0:S]
    centroid = {k: (rows[photo.regions == k].mean(), cols[photo.regions == k].mean())
                for k in (REGION_SKIN, REGION_EYES, REGION_BROWS, REGION_MOUTH)}  # fmt: skip
    assert all((photo.regions == k).sum() > 2 for k in centroid)
    assert centroid[REGION_EYES][0] < S / 2 < centroid[REGION_MOUTH][0]
    assert centroid[REGION_BROWS][0] < centroid[REGION_EYES][0]
    eye_cols = cols[photo.regions == REGION_EYES]
    assert (eye_cols < S / 2 - 3).sum() > 1 and (eye_cols > S / 2 + 2).sum() > 1  # two eyes
    assert abs(centroid[REGION_MOUTH][1] - S / 2) < 6
    # The projected eye landmarks land on eye-labelled pixels.
    for loop in (lm.RIGHT_EYE, lm.LEFT_EYE):
        u, v = project(photo.vertices[list(loop)].mean(axis=0, keepdims=True), S)[0]
        window = photo.regions[int(v) - 1 : int(v) + 2, int(u) - 1 : int(u) + 2]
        assert (window == REGION_EYES).any()


def test_normals_are_unit_face_the_camera_and_match_the_depth(faces):
    photo = faces.render_photo(2, 4, 0.3)
    n = photo.normals[photo.mask]
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    assert np.mean(n[:, 2] < 0) > 0.97
    assert np.median(normal_angles_to_the_depth(photo)) < 8


def test_same_seed_reproduces_exactly_and_other_seeds_differ(faces):
    a = faces.render_photo(4, 9, 0.7)
    b = SyntheticFaces(SyntheticConfig(image_size=S), seed=0).render_photo(4, 9, 0.7)
    assert np.array_equal(a.image, b.image)
    assert np.array_equal(a.depth_view, b.depth_view, equal_nan=True)
    assert np.array_equal(a.regions, b.regions)
    c = SyntheticFaces(SyntheticConfig(image_size=S), seed=1).render_photo(4, 9, 0.7)
    assert np.abs(a.image - c.image).mean() > 0.02
    assert not np.array_equal(a.image, faces.render_photo(4, 10, 0.7).image)
    # The same photo at two difficulties is one pose widened, not another photo.
    easy, hard = faces.render_photo(4, 9, 0.2).params, faces.render_photo(4, 9, 0.9).params
    assert np.all(np.sign(easy.rotation_deg) == np.sign(hard.rotation_deg))
    assert np.all(np.abs(hard.rotation_deg) > np.abs(easy.rotation_deg))


def test_difficulty_widens_pose_light_expression_and_occlusion(faces):
    def params(d):
        return [sample_photo_params(faces.photo_generators(1, k), d) for k in range(300)]

    easy, hard = params(0.0), params(1.0)
    yaw_e = np.array([p.rotation_deg[1] for p in easy])
    yaw_h = np.array([p.rotation_deg[1] for p in hard])
    assert np.abs(yaw_e).max() <= 15 and np.abs(yaw_h).max() > 50 and np.abs(yaw_h).max() <= 60
    pitch_h = np.array([p.rotation_deg[0] for p in hard])
    roll_h = np.array([p.rotation_deg[2] for p in hard])
    assert 20 < np.abs(pitch_h).max() <= 25 and 12 < np.abs(roll_h).max() <= 15
    side_e = np.array([math.atan2(abs(p.light.direction[0]), -p.light.direction[2]) for p in easy])
    side_h = np.array([math.atan2(abs(p.light.direction[0]), -p.light.direction[2]) for p in hard])
    assert np.degrees(side_e.max()) < 20 and np.degrees(side_h.max()) > 50
    assert all(p.expression.as_array().any() == 0 for p in easy)
    assert np.mean([p.expression.jaw_open > 0.2 or p.expression.smile > 0.3 for p in hard]) > 0.3
    occluded = [faces.render_photo(1, k, 1.0).occluded.any() for k in range(8)]
    assert any(occluded)
    assert not any(faces.render_photo(1, k, 0.0).occluded.any() for k in range(3))


def test_canonical_framing_and_depth_range(faces):
    half_tan = math.tan(math.radians(5.0))
    for index in (0, 1, 2):
        identity = faces.identity(index)
        cam = identity.canonical_vertices()
        uv = project(cam, S) / (S - 1)
        assert abs(uv[lm.LEFT_CHEEK_EDGE, 0] - uv[lm.RIGHT_CHEEK_EDGE, 0] - FRAMING_OVAL_WIDTH) < 1e-6
        assert abs((uv[lm.LEFT_CHEEK_EDGE, 0] + uv[lm.RIGHT_CHEEK_EDGE, 0]) / 2 - 0.5) < 1e-6
        eyes = project(cam[list(lm.RIGHT_EYE) + list(lm.LEFT_EYE)].mean(axis=0, keepdims=True), S)[0] / (
            S - 1
        )
        assert abs(eyes[1] - FRAMING_EYE_HEIGHT) < 1e-6  # the projected mean of the eye contours
        d = identity.canonical_depth
        assert 0.9 < np.nanmin(d) < 0.96  # the nose tip
        assert np.nanmax(d) < 1.1
        assert 0.35 < identity.canonical_mask.mean() < 0.7
        assert np.array_equal(identity.canonical_mask, np.isfinite(d))
        # In model units the face oval is ~0.13 wide at ~1.0 depth: 75% of the 10-degree frame.
        width = cam[lm.LEFT_CHEEK_EDGE, 0] - cam[lm.RIGHT_CHEEK_EDGE, 0]
        assert abs(width / (2 * half_tan * cam[lm.LEFT_CHEEK_EDGE, 2]) - FRAMING_OVAL_WIDTH) < 0.02


def test_128_pixel_photos_frame_the_face_the_same_way(faces):
    big = SyntheticFaces(SyntheticConfig(image_size=128), seed=0)
    photo = big.render_photo(6, 0, 0.5)
    assert photo.image.shape == (128, 128, 3) and photo.depth_view.shape == (128, 128)
    small = faces.identity(6)
    assert abs(big.identity(6).canonical_mask.mean() - small.canonical_mask.mean()) < 0.02


def test_config_is_checked():
    with pytest.raises(ConfigError, match="heldout_offset"):
        SyntheticFaces(SyntheticConfig(num_identities=100, heldout_offset=50))
    with pytest.raises(ConfigError, match="image_size"):
        SyntheticFaces(SyntheticConfig(image_size=96))


def test_sample_batch_shapes_padding_and_heldout_range(faces):
    torch = pytest.importorskip("torch")
    batch = faces.sample_batch(3, (1, 3), 0.4, rng=5)
    b, nmax = batch["set_mask"].shape
    assert b == 3 and 1 <= nmax <= 3
    assert batch["photos"].shape == (3, nmax, 3, S, S) and batch["photos"].dtype == torch.float32
    assert batch["photos"].min() >= -1 and batch["photos"].max() <= 1
    assert batch["depth_view"].shape == (3, nmax, S, S)
    assert batch["canonical_depth"].shape == (3, S, S)
    assert batch["regions"].dtype == torch.uint8 and batch["mask"].dtype == torch.bool
    for i in range(3):
        n = int(batch["set_mask"][i].sum())
        assert torch.all(batch["photos"][i, n:] == 0)
        assert torch.all(torch.isnan(batch["depth_view"][i, n:]))
        assert torch.equal(batch["mask"][i, :n], torch.isfinite(batch["depth_view"][i, :n]))
    assert torch.all(batch["identity"] < faces.cfg.num_identities)
    held = faces.sample_batch(2, (1, 1), 0.0, rng=5, heldout=True)
    assert torch.all(held["identity"] >= faces.cfg.heldout_offset)
    again = faces.sample_batch(3, (1, 3), 0.4, rng=5)
    assert torch.equal(again["photos"], batch["photos"])


def test_pool_serves_the_rendered_photos(faces, tmp_path):
    torch = pytest.importorskip("torch")
    pool = SyntheticPool(faces, tmp_path, identities=2, photos_per_identity=2, levels=(0.0, 1.0))
    assert not pool.complete
    pool.build()
    assert pool.complete
    expected = faces.render_collection(1, 2, 1.0, 1)  # pool identity 1, level 1
    images = np.load(pool.dir / "images.npy", mmap_mode="r")
    assert np.abs(images[1, 1].astype(float) / 255 - expected.images).max() <= 0.5 / 255 + 1e-6
    batch = pool.sample_batch(4, (1, 5), 1.0, rng=0)
    assert batch["photos"].shape[1] == 2  # sets are cut to the pool's photos per identity
    assert torch.all(batch["difficulty"] == 1.0)
    assert torch.equal(batch["mask"], torch.isfinite(batch["depth_view"]))
    mixed = pool.sample_batch(64, (1, 1), 0.5, rng=1)["difficulty"]
    assert set(mixed.tolist()) == {0.0, 1.0}
    # A second pool object over the same folder reuses the files instead of rendering again.
    again = SyntheticPool(faces, tmp_path, identities=2, photos_per_identity=2, levels=(0.0, 1.0))
    assert again.dir == pool.dir and again.complete
