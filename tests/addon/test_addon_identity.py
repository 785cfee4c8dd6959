"""Likeness (issue 10): dlib's face recogniser finds the person of the photo in Cycles renders of the
scene the add-on builds, from the placed camera and turned 30 deg to each side.

The sample photos (samples/SOURCES.md) go through the whole path: reconstruct, build the scene, render
with Cycles (the re-render check's set-up, 512 px), detect and describe the face with dlib (HOG detector,
its CNN detector where HOG finds none, ResNet descriptor) and compare it with the descriptor of the
original photo.  Issue 10's bar: a face is found in every render, the distance is below 0.6 (dlib's
"same person") from the front on every photo and at 30 deg on at least half of them.
"""

from pathlib import Path

import bpy
import pytest

from lap_blender_addon import api, render_check
from lap_model.identity import SAME_PERSON, distance, face_descriptor
from lap_model.photos import load_photo

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
PHOTOS = ("astronaut.png", "grace_hopper.jpg")
YAWS = (0.0, -30.0, 30.0)
RENDER_SIZE = 512
RENDER_SAMPLES = 16


@pytest.fixture(scope="module")
def distances(addon, weights_path) -> dict[str, list[float | None]]:
    """{photo: [distance at each of YAWS, None where dlib finds no face]}."""
    out = {}
    for name in PHOTOS:
        bpy.ops.wm.read_homefile(use_empty=True)
        path = str(SAMPLES / name)
        coll, _ = api.reconstruct_photos([path], scene=bpy.context.scene, resolution=128,
                                         weights_path=weights_path)
        reference = face_descriptor(load_photo(path))
        assert reference is not None, f"dlib finds no face in the photo {name} itself"
        row = []
        for yaw in YAWS:
            render, _ = render_check.render_collection(coll, samples=RENDER_SAMPLES, size=RENDER_SIZE,
                                                       yaw_deg=yaw)
            found = face_descriptor(render)
            row.append(None if found is None else distance(found, reference))
        out[name] = row
    return out


def test_dlib_finds_the_face_in_every_render(distances):
    missing = [(name, YAWS[i]) for name, row in distances.items() for i, d in enumerate(row) if d is None]
    assert not missing, f"no face found in the render of {missing}; distances {distances}"


def test_the_front_render_is_the_same_person(distances):
    front = {name: row[0] for name, row in distances.items()}
    assert all(d is not None and d < SAME_PERSON for d in front.values()), front


def test_the_thirty_degree_renders_are_the_same_person_on_at_least_half_the_photos(distances):
    for side in (1, 2):
        same = [name for name, row in distances.items() if row[side] is not None and row[side] < SAME_PERSON]
        assert 2 * len(same) >= len(PHOTOS), (YAWS[side], distances)


def test_a_face_turned_fifty_degrees_is_found_by_the_cnn_detector_where_hog_finds_none(addon, weights_path):
    """The frontal HOG detector misses the relief of Grace Hopper turned 50 deg; the CNN fallback of
    lap_model.identity.find_faces finds it, so the likeness at 50-70 deg is measured, not skipped."""
    from lap_model import identity

    bpy.ops.wm.read_homefile(use_empty=True)
    coll, _ = api.reconstruct_photos([str(SAMPLES / "grace_hopper.jpg")], scene=bpy.context.scene,
                                     resolution=128, weights_path=weights_path)
    render, _ = render_check.render_collection(coll, samples=RENDER_SAMPLES, size=RENDER_SIZE, yaw_deg=50.0)
    pixels = identity.as_uint8(render)
    assert identity.frontal_faces(pixels) == []  # HOG alone: no face
    faces = identity.find_faces(pixels)
    assert len(faces) == 1 and faces[0].width() > 100
    assert face_descriptor(render) is not None
