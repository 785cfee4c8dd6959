"""The photo texture baked into the head's UV atlas."""

import numpy as np
from head_synthetic import random_person, synthetic_reconstruction

from lap_model.head.bake import texel_map
from lap_model.head.build import build_head


def test_the_face_tile_carries_the_photo_texture_and_the_rest_a_skin_tone():
    rec = synthetic_reconstruction(*random_person(5))
    head = build_head(rec, scale=1.0, texture_size=128)
    texture, tm = head.texture, texel_map(128)
    assert texture.shape == (128, 256, 3) and np.isfinite(texture).all()
    face = texture[tm.rows[tm.part == 0], tm.cols[tm.part == 0]]
    back = texture[tm.rows[tm.part == 1], tm.cols[tm.part == 1]]
    assert face.std(0).max() > 0.03  # the pattern of the photo texture shows on the face
    assert back.std(0).max() < 1e-3  # nothing seen there: one skin tone
    # the tone is the face's median colour, inside the range of the photo texture
    lo, hi = rec.texture.reshape(-1, 3).min(0), rec.texture.reshape(-1, 3).max(0)
    assert ((back[0] >= lo) & (back[0] <= hi)).all()


def test_the_texel_map_covers_each_skin_island_once():
    tm = texel_map(64)
    flat = tm.rows * tm.shape[1] + tm.cols
    assert len(np.unique(flat)) == len(flat)
    assert set(np.unique(tm.part)) == {0, 1, 2, 3, 4}
    np.testing.assert_allclose(tm.bary.sum(1), 1.0, atol=1e-5)
    assert (tm.bary > -1e-5).all()
