"""The head's eyes and teeth from the photo: the eye texture, its UVs and the plain colours."""

from dataclasses import replace

import numpy as np
import pytest
from head_synthetic import random_person, synthetic_reconstruction

from lap_model.head.build import build_head
from lap_model.head.eyes import DEFAULT_COLOURS, EYE_TEXTURE_SIZE, eye_texels
from lap_model.head.lod import at_detail, low_mesh
from lap_model.head.template import EYE_PARTS, MOUTH_PARTS, SKIN_PARTS, load_template

COLOUR = np.array([0.2, 0.6, 0.3], np.float32)


@pytest.fixture(scope="module")
def seen_head():
    """A head whose reconstruction's depth shows its eyeballs and teeth, its texture one colour."""
    rec = synthetic_reconstruction(*random_person(7, {"jawOpen": 0.5}),
                                   seen_parts=SKIN_PARTS + EYE_PARTS + MOUTH_PARTS)  # fmt: skip
    rec = replace(rec, texture=np.broadcast_to(COLOUR, rec.texture.shape).copy())
    return build_head(rec, scale=1.0, texture_size=64)


def test_each_eye_has_its_own_half_of_the_eye_texture():
    template = load_template()
    for side, (lo, hi) in (("l", (0.0, 0.5)), ("r", (0.5, 1.0))):
        uv = template.eye_vertex_uvs[template.part_mask((f"sclera_{side}", f"iris_{side}"))]
        assert (uv[:, 0] >= lo).all() and (uv[:, 0] <= hi).all()
        assert (uv[:, 1] >= 0).all() and (uv[:, 1] <= 1).all()
        centre = template.eye_vertex_uvs[template.part_mask((f"iris_{side}",))].mean(0)
        np.testing.assert_allclose(centre, [(lo + hi) / 2, 0.5], atol=0.02)  # the pupil in the middle
    skin = ~np.isin(np.repeat(template.face_part, template.face_sizes),
                    [template.part_names.index(n) for n in EYE_PARTS])  # fmt: skip
    np.testing.assert_array_equal(template.head_corner_uvs[skin], template.corner_uvs[skin])  # skin untouched
    texels = eye_texels(32)
    assert len(np.unique(texels.flat)) == len(texels.flat) and texels.angle.min() < 5.0


def test_the_eyes_and_teeth_take_their_colour_where_the_photo_shows_them(seen_head):
    for material in ("sclera", "teeth", "iris"):
        np.testing.assert_allclose(seen_head.colours[material], COLOUR, atol=1e-5)
    assert seen_head.colours["pupil"] == DEFAULT_COLOURS["pupil"]
    assert seen_head.colours["gums"] == DEFAULT_COLOURS["gums"]


def test_the_eye_texture_shows_the_photo_between_the_lids_and_a_plain_eye_elsewhere(seen_head):
    eyes = seen_head.eye_texture
    assert eyes.shape == (EYE_TEXTURE_SIZE, 2 * EYE_TEXTURE_SIZE, 3)
    texels = eye_texels(EYE_TEXTURE_SIZE)
    values = eyes.reshape(-1, 3)[texels.flat]
    front = texels.angle < 20.0  # the iris, which the photo shows
    assert np.abs(values[front] - COLOUR).max(1).mean() < 0.05
    back = texels.angle > 80.0  # behind the lids: the plain sclera (here the photo's colour too)
    assert np.abs(values[back] - np.asarray(seen_head.colours["sclera"])).max() < 1e-5


def test_no_photo_no_texture_and_the_plain_colours():
    rec = synthetic_reconstruction(*random_person(7))
    head = build_head(rec, scale=1.0, texture_size=None)
    assert head.colours == DEFAULT_COLOURS and head.eye_texture is None and head.texture is None


def test_both_levels_share_the_eye_uvs(seen_head):
    low, template = at_detail(seen_head, "low"), load_template()
    eye = np.isin(np.repeat(low.face_part, low.face_sizes), [template.part_names.index(n) for n in EYE_PARTS])
    verts = low_mesh().vertices[low.corner_verts[eye]]
    np.testing.assert_allclose(low.corner_uvs[eye], template.eye_vertex_uvs[verts], atol=1e-6)
    assert low.eye_texture is seen_head.eye_texture
