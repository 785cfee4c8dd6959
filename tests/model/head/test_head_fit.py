"""The head fit on synthetic ICT heads: topology, expression apart from identity, depth followed."""

import numpy as np
import pytest
from head_synthetic import random_person, synthetic_reconstruction

from lap_model import camera
from lap_model.head.arkit import shape_key_names
from lap_model.head.build import build_head, depth_map, fit_reconstruction
from lap_model.head.fit import fit_head, vertices
from lap_model.head.template import NARROW_FACE_VERTICES, load_template

KEYS = ("jawOpen", "mouthSmileLeft", "mouthSmileRight", "eyeBlinkLeft", "eyeBlinkRight")


@pytest.fixture(scope="module")
def two_heads():
    people = [random_person(1, {"jawOpen": 0.3}), random_person(2, {"mouthSmileLeft": 0.6})]
    return [build_head(synthetic_reconstruction(a, b), scale=1.5, texture_size=128) for a, b in people]


def test_known_weights_hold_and_the_identity_is_fitted_under_them():
    """With the photo's weights given (MediaPipe's blendshapes), they are the head's expression and
    the identity comes out as without them."""
    alpha, beta = random_person(9, {"jawOpen": 0.5, "mouthSmileLeft": 0.4})
    target = _camera_landmarks(vertices(load_template(), alpha, beta))
    given = fit_head([target], expression=beta)
    free = fit_head([target])
    np.testing.assert_allclose(given.expressions[0], beta)
    assert given.landmark_rms <= free.landmark_rms + 0.02
    assert np.corrcoef(given.identity, alpha)[0, 1] > 0.3


def test_synthetic_crops_fall_back_to_the_landmark_fit(two_heads):
    assert two_heads[0].expression_source == "landmarks"  # FaceLandmarker finds no face in a grey crop
    from lap_model.errors import ConfigError
    from lap_model.head.build import photo_expression

    with pytest.raises(ConfigError, match="expression source"):
        photo_expression(None, "guess")


def test_two_people_share_one_topology(two_heads):
    first, second = two_heads
    assert first.vertices.shape == second.vertices.shape == (load_template().num_vertices, 3)
    for name in ("face_sizes", "corner_verts", "corner_uvs", "face_part"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    assert first.shape_key_names == second.shape_key_names and len(first.shape_key_names) == 51
    assert first.shape_key_deltas.shape == (51,) + first.vertices.shape
    assert np.abs(first.vertices - second.vertices).max() > 0.01  # different people, different shapes
    assert first.texture.shape == (128, 256, 3)


def test_expression_weights_are_recovered_from_the_landmarks():
    """Known ARKit weights of synthetic ICT heads come back within 0.15 mean absolute error."""
    names, errors = shape_key_names(), []
    rng = np.random.default_rng(7)
    for seed in range(4):
        truth = {k: float(rng.uniform(0.0, 1.0)) for k in KEYS}
        alpha, beta = random_person(seed, truth)
        fit = fit_head(
            [_camera_landmarks(vertices(load_template(), alpha, beta))], depth_rows=None
        )
        errors += [abs(fit.expressions[0][names.index(k)] - w) for k, w in truth.items()]
    assert np.mean(errors) <= 0.15


def _camera_landmarks(head):
    template = load_template()
    from lap_model.head.correspondence import sample

    points = sample(head, template.mediapipe_triangles, template.mediapipe_barycentric)
    return points * np.array([0.009, -0.009, -0.009]) + np.array([0.0, 0.01, 1.0])


def test_a_smile_goes_into_weights_not_into_the_neutral_head():
    alpha, smiling = random_person(3, {"mouthSmileLeft": 0.9, "mouthSmileRight": 0.9})
    _, neutral = random_person(3)
    fits = [fit_reconstruction(synthetic_reconstruction(alpha, beta), expression="landmarks")
            for beta in (neutral, smiling)]  # fmt: skip
    names = shape_key_names()
    assert fits[1][0].expressions[0][names.index("mouthSmileLeft")] > 0.6
    assert fits[0][0].expressions[0][names.index("mouthSmileLeft")] < 0.3
    face = np.arange(NARROW_FACE_VERTICES)
    gap = np.linalg.norm(fits[0][1][face] - fits[1][1][face], axis=1).mean()
    smile = np.linalg.norm(vertices(load_template(), alpha, smiling) - vertices(load_template(), alpha),
                           axis=1)[face].mean()  # fmt: skip
    assert gap < 0.5 * smile  # the two neutral heads agree far better than a smile moves the face


def test_the_face_follows_the_depth(two_heads):
    """The posed head's face vertices lie on the reconstruction's depth (model units)."""
    alpha, beta = random_person(1, {"jawOpen": 0.3})
    rec = synthetic_reconstruction(alpha, beta)
    head = two_heads[0]
    posed = (head.vertices + np.tensordot(head.expression_weights, head.shape_key_deltas, 1)) / head.scale
    dmap, size = depth_map(rec), rec.resolution
    f, c = camera.focal_length(size, rec.fov_deg), (size - 1) / 2
    face = posed[:NARROW_FACE_VERTICES]
    u = np.round(f * face[:, 0] / face[:, 2] + c).astype(int)
    v = np.round(f * face[:, 1] / face[:, 2] + c).astype(int)
    inside = (u >= 0) & (u < size) & (v >= 0) & (v < size)
    u, v, face = u[inside], v[inside], face[inside]
    seen = dmap.mask[v, u] & (dmap.weight_map()[v, u] >= 1.0)
    error = np.abs(face[seen, 2] - dmap.depth[v[seen], u[seen]])
    assert seen.sum() > 1000
    assert np.median(error) < 0.0015  # about 1.5 mm at the face's 1-unit distance


def test_two_photos_give_two_expressions_and_one_identity():
    """With two photos the aggregated landmarks form a second set with its own weights."""
    from dataclasses import replace

    from lap_model.head.build import landmark_sets

    alpha, smiling = random_person(8, {"mouthSmileLeft": 0.9, "mouthSmileRight": 0.9})
    _, neutral = random_person(8)
    target = synthetic_reconstruction(alpha, smiling)
    other = synthetic_reconstruction(alpha, neutral)
    rec = replace(target, crops=target.crops + other.crops, photo_weights=np.full(2, 0.5, np.float32))
    assert len(landmark_sets(rec)) == 2
    fit, _, _ = fit_reconstruction(rec, expression="landmarks")
    names = shape_key_names()
    smile = [names.index("mouthSmileLeft"), names.index("mouthSmileRight")]
    assert fit.expressions.shape == (2, 51)
    assert fit.expressions[0, smile].mean() > 0.6
    assert fit.expressions[1, smile].mean() < fit.expressions[0, smile].mean()  # the median smiles less
