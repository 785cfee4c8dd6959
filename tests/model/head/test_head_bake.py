"""The photo texture baked into the head's UV atlas."""

import numpy as np
from head_synthetic import random_person, synthetic_reconstruction

from lap_model.head.bake import SCALP_SHADE, scalp_weights, texel_map, texel_points
from lap_model.head.build import build_head
from lap_model.head.template import load_template


def test_the_photo_reaches_the_skin_it_sees_the_scalp_a_neutral_and_the_rest_a_skin_tone():
    rec = synthetic_reconstruction(*random_person(5))
    head = build_head(rec, scale=1.0, texture_size=128)
    texture, tm, points = head.texture, texel_map(128), texel_points(128)
    assert texture.shape == (128, 256, 3) and np.isfinite(texture).all()
    scalp = scalp_weights(128).reshape(tm.shape)[tm.rows, tm.cols]
    at = lambda keep: texture[tm.rows[keep], tm.cols[keep]]  # noqa: E731
    face = at(tm.part == 0)
    back = at((tm.part == 1) & (scalp == 0) & (points[:, 2] < -2.0))  # behind the ears: no photo sees it
    assert face.std(0).max() > 0.03  # the pattern of the photo texture shows on the face
    assert back.std(0).max() < 1e-3  # nothing seen there: one skin tone
    # the head part's skin in front of the ears (the temples, the sides of the brow) carries the photo too
    temples = at((tm.part == 1) & (scalp == 0) & (points[:, 2] > 2.0))
    assert (np.abs(temples - back[0]).max(1) > 0.01).sum() > 100
    # the tone is the face's median colour, inside the range of the photo texture
    lo, hi = rec.texture.reshape(-1, 3).min(0), rec.texture.reshape(-1, 3).max(0)
    assert ((back[0] >= lo) & (back[0] <= hi)).all()
    # the scalp out of the photo's sight: one neutral grey, darker than the skin
    top = at((tm.part == 1) & (scalp == 1) & (points[:, 2] < 0.0))
    assert len(top) > 100 and top.std(0).max() < 1e-3
    np.testing.assert_allclose(top[0], SCALP_SHADE * back[0].mean(), atol=1e-5)


def test_the_scalp_is_the_top_and_back_of_the_head_and_not_the_face_or_the_ears():
    template, tm, points = load_template(), texel_map(64), texel_points(64)
    scalp = scalp_weights(64).reshape(tm.shape)[tm.rows, tm.cols]
    landmarks = template.neutral[template.landmarks68]
    brows, chin = landmarks[17:27, 1].max(), landmarks[8, 1]
    front = points[:, 2] > 6.0
    assert (scalp[front & (points[:, 1] < brows + 2.0)] == 0).all()  # the forehead and all below it
    assert (scalp[points[:, 1] < chin] == 0).all()  # nothing under the chin's level, the neck included
    assert scalp[points[:, 2] < -6.0].max() == 1  # the back of the head
    assert (scalp[points[:, 1] > points[:, 1].max() - 1.0] == 1).all()  # the crown
    assert (scalp[tm.part >= 2] == 0).all()  # the mouth and eye sockets


def test_the_texel_map_covers_each_skin_island_once():
    tm = texel_map(64)
    flat = tm.rows * tm.shape[1] + tm.cols
    assert len(np.unique(flat)) == len(flat)
    assert set(np.unique(tm.part)) == {0, 1, 2, 3, 4}
    np.testing.assert_allclose(tm.bary.sum(1), 1.0, atol=1e-5)
    assert (tm.bary > -1e-5).all()
