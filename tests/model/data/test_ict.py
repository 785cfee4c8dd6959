"""The ICT-FaceKit generator: its people, their ground truth, framing, expressions, and the mix."""

import math

import numpy as np
import pytest
from ground_truth import normal_angles_to_the_depth

from lap_model import face_mesh as lm
from lap_model.camera import FRAMING_EYE_HEIGHT, FRAMING_OVAL_WIDTH, project
from lap_model.config import SyntheticConfig
from lap_model.data.ict import IctFaces, MixedFaces, expression_weights, make_faces
from lap_model.data.ict_topology import ict_basis, ict_topology, landmarks
from lap_model.data.synthetic import SyntheticFaces
from lap_model.data.texture import REGION_BROWS, REGION_EYES, REGION_MOUTH, REGION_SKIN
from lap_model.errors import ConfigError

S = 64


@pytest.fixture(scope="module")
def faces():
    return IctFaces(SyntheticConfig(image_size=S), seed=0)


def test_identities_are_ict_shapes_reproducible_and_distinct(faces):
    a = faces.identity(3)
    again = IctFaces(SyntheticConfig(image_size=S), seed=0).identity(3)
    assert np.array_equal(a.positions, again.positions)
    assert np.array_equal(a.look.textures, again.look.textures)
    assert a.positions.shape == ict_basis().neutral.shape and a.shape_coefficients.shape == (100,)
    assert np.abs(faces.identity(4).positions - a.positions).max() > 0.3  # cm
    # Not the canonical generator's person of the same index.
    canonical = SyntheticFaces(SyntheticConfig(image_size=S), seed=0).identity(3)
    assert np.nanmean(np.abs(canonical.canonical_depth - a.canonical_depth)) > 0.002


def test_canonical_framing_is_the_canonical_generators(faces):
    half_tan = math.tan(math.radians(5.0))
    for index in (0, 1, 2):
        identity = faces.identity(index)
        marks = landmarks(identity.canonical_vertices())
        uv = project(marks, S) / (S - 1)
        assert abs(uv[lm.LEFT_CHEEK_EDGE, 0] - uv[lm.RIGHT_CHEEK_EDGE, 0] - FRAMING_OVAL_WIDTH) < 1e-6
        eyes = project(marks[list(lm.RIGHT_EYE) + list(lm.LEFT_EYE)].mean(0, keepdims=True), S)[0] / (S - 1)
        assert abs(eyes[1] - FRAMING_EYE_HEIGHT) < 1e-6
        d = identity.canonical_depth
        assert 0.9 < np.nanmin(d) < 0.96 and np.nanmax(d) < 1.1  # nose tip, cheeks: the same units
        assert 0.35 < identity.canonical_mask.mean() < 0.7
        width = marks[lm.LEFT_CHEEK_EDGE, 0] - marks[lm.RIGHT_CHEEK_EDGE, 0]
        assert abs(width / (2 * half_tan * marks[lm.LEFT_CHEEK_EDGE, 2]) - FRAMING_OVAL_WIDTH) < 0.02


def test_depth_is_the_nearest_surface_of_the_posed_mesh(faces):
    photo = faces.render_photo(5, 3, 0.6)
    topo = ict_topology()
    face_vertices = np.unique(topo.geometry_triangles[topo.is_face])
    v = photo.vertices[face_vertices]
    uv = project(v, S)
    cols, rows = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    inside = (cols >= 0) & (cols < S) & (rows >= 0) & (rows < S)
    depth = photo.depth_view[rows[inside], cols[inside]]
    finite = np.isfinite(depth)
    # Nothing is drawn behind a face vertex: every vertex is on or behind the visible surface.
    assert np.mean(depth[finite] - v[inside][finite, 2] < 0.004) > 0.97
    assert np.nanmin(photo.depth_view) > 0.85 and np.nanmax(photo.depth_view) < 1.15
    assert np.array_equal(photo.mask, np.isfinite(photo.depth_view))


def test_normals_are_unit_and_match_the_depth(faces):
    photo = faces.render_photo(2, 4, 0.3)
    n = photo.normals[photo.mask]
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    assert np.mean(n[:, 2] < 0) > 0.97
    assert np.median(normal_angles_to_the_depth(photo)) < 8


def test_regions_lie_where_a_face_has_them(faces):
    photo = faces.render_photo(6, 1, 0.0)
    rows, cols = np.mgrid[0:S, 0:S]
    centroid = {k: (rows[photo.regions == k].mean(), cols[photo.regions == k].mean())
                for k in (REGION_SKIN, REGION_EYES, REGION_BROWS, REGION_MOUTH)}  # fmt: skip
    assert all((photo.regions == k).sum() > 2 for k in centroid)
    assert centroid[REGION_BROWS][0] < centroid[REGION_EYES][0] < S / 2 < centroid[REGION_MOUTH][0]
    eye_cols = cols[photo.regions == REGION_EYES]
    assert (eye_cols < S / 2 - 3).sum() > 1 and (eye_cols > S / 2 + 2).sum() > 1


def test_expressions_drive_ict_shapes_and_move_the_face(faces):
    names = ict_basis().names
    params = [faces.photo_params(faces.photo_generators(1, k), 1.0) for k in range(60)]
    weights = np.stack([p.shape_weights for p in params])
    assert weights.shape == (60, 53) and weights.min() >= 0 and weights.max() <= 1
    assert (weights[:, names.index("jawOpen")] > 0.2).any()
    easy = faces.photo_params(faces.photo_generators(1, 0), 0.0)
    assert not easy.shape_weights.any()
    # An open jaw moves the chin down in the template (y up).
    p = next(q for q in params if q.shape_weights[names.index("jawOpen")] > 0.3)
    identity = faces.identity(1)
    chin = landmarks(identity.positions)[152]
    assert landmarks(faces.posed(identity, p))[152][1] < chin[1] - 0.3
    assert expression_weights(easy, np.ones(6), 0.0).sum() == 0


def test_mediapipe_finds_the_ict_faces(faces):
    from lap_model.landmarker import find_landmarks

    collection = faces.render_collection(9, 6, 0.6, 0)
    assert sum(bool(find_landmarks(image)) for image in collection.images) == 6


def test_mixed_generator_routes_each_identity_to_one_generator_for_good():
    cfg = SyntheticConfig(image_size=S, generator="mixed", ict_fraction=0.5)
    mixed = make_faces(cfg, seed=0)
    assert isinstance(mixed, MixedFaces)
    sources = [mixed.source(i) for i in range(200)]
    share = np.mean([s is mixed.ict for s in sources])
    assert 0.4 < share < 0.6
    i = next(k for k in range(200) if sources[k] is mixed.ict)
    assert np.array_equal(mixed.identity(i).positions, mixed.ict.identity(i).positions)
    assert isinstance(make_faces(SyntheticConfig(generator="ict")), IctFaces)
    assert type(make_faces(SyntheticConfig())) is SyntheticFaces
    with pytest.raises(ConfigError, match="generator"):
        make_faces(SyntheticConfig(generator="bfm"))
