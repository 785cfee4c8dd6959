"""MediaPipe finding on real and synthetic photos (the real MediaPipe, never a mock): issue 9's targets."""

import cv2
import numpy as np
import pytest

from lap_model.data.pasted import paste_face
from lap_model.data.synthetic import SyntheticFaces
from lap_model.landmarker import find_landmarks, mediapipe_available
from lap_model.photos import load_photo

SAMPLES = ("samples/astronaut.png", "samples/grace_hopper.jpg")


@pytest.fixture(scope="module")
def samples():
    return {p: load_photo(p) for p in SAMPLES}


def _rotated(image: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    h, w = image.shape[:2]
    m = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), angle, 1.0)
    return cv2.warpAffine(image, m, (w, h), borderMode=cv2.BORDER_REFLECT), m


def test_mediapipe_is_part_of_the_install():
    assert mediapipe_available()


@pytest.mark.parametrize("path", SAMPLES)
def test_sample_photos_give_478_landmarks_on_the_face(path, samples):
    faces = find_landmarks(samples[path])
    assert len(faces) == 1 and faces[0].shape == (478, 3)
    marks = faces[0]
    h, w = samples[path].shape[:2]
    assert (marks[:, 0] > 0).all() and (marks[:, 0] < w).all() and (marks[:, 1] < h).all()
    # the subject's right eye is on the image left, the nose tip nearer than the cheek edges
    assert marks[33, 0] < marks[263, 0] and marks[4, 2] < marks[234, 2] and marks[4, 2] < marks[454, 2]


@pytest.mark.parametrize("path", SAMPLES)
@pytest.mark.parametrize("angle", [-60, -45, 45, 60])
def test_rolled_photos_are_found_and_the_landmarks_follow_the_roll(path, angle, samples):
    upright = find_landmarks(samples[path])[0]
    turned, matrix = _rotated(samples[path], angle)
    faces = find_landmarks(turned)
    assert faces, f"{path} rolled by {angle} deg: no face"
    expected = upright[:468, :2] @ matrix[:, :2].T + matrix[:, 2]
    eye_gap = np.linalg.norm(upright[263, :2] - upright[33, :2])
    assert np.median(np.linalg.norm(faces[0][:468, :2] - expected, axis=1)) < 0.15 * eye_gap


def test_synthetic_faces_at_difficulty_one_are_found_on_at_least_97_percent():
    faces = SyntheticFaces(seed=0)
    found = total = 0
    for k in range(20):
        collection = faces.render_collection(faces.heldout_index(k), 4, 1.0)
        for image in collection.images:
            total += 1
            found += bool(find_landmarks(image))
    assert found / total >= 0.97, f"found {found} of {total}"


def test_turned_synthetic_heads_are_found_up_to_60_degrees():
    """Yaw cannot be applied to a photo after the fact; the synthetic heads are turned for real."""
    from lap_model.camera import view_transform
    from lap_model.data.render import render_head

    faces = SyntheticFaces(seed=0)
    for k, yaw in enumerate((-60, -45, 45, 60)):
        photo = faces.render_photo(faces.heldout_index(k), 3, 0.0)
        identity = faces.identity(faces.heldout_index(k))
        vertices = view_transform(identity.canonical_vertices(), (0.0, yaw, 0.0), (0.0, 0.0, 0.0))
        out = render_head(identity.look, vertices, photo.params.light, np.full((64, 64, 3), 0.4), 64, 1)
        assert find_landmarks(np.clip(out.colour, 0, 1)), f"yaw {yaw}: no face"


def test_a_wall_has_no_landmarks_and_two_faces_come_largest_first(samples):
    ramp = np.tile(np.linspace(0, 1, 300, dtype=np.float32), (300, 1))
    assert find_landmarks(np.dstack([ramp] * 3)) == []
    astronaut, hopper = samples[SAMPLES[0]], samples[SAMPLES[1]]
    small = cv2.resize(hopper, (hopper.shape[1] // 2, hopper.shape[0] // 2), interpolation=cv2.INTER_AREA)
    canvas = np.full((512, 512 + small.shape[1], 3), 0.5, np.float32)
    canvas[:, :512], canvas[: small.shape[0], 512:] = astronaut, small
    faces = find_landmarks(canvas)
    assert len(faces) == 2 and faces[0][:468, 0].mean() < 512 < faces[1][:468, 0].mean()


@pytest.fixture(scope="module")
def astronaut_face(samples):
    photo = (samples[SAMPLES[0]] * 255 + 0.5).astype(np.uint8)
    return photo, find_landmarks(photo)[0]


@pytest.mark.parametrize("size, width", [((4000, 3000), 213), ((3000, 2000), 90), ((6000, 4000), 60)])
def test_small_faces_in_big_photos_are_found_on_the_face(astronaut_face, size, width):
    """A real face pasted this wide (cheek to cheek) into a big photo, as in a group or full-body shot:
    its landmarks are found where the face is."""
    pasted = paste_face(*astronaut_face, size, width)
    faces = find_landmarks(pasted.image)
    assert len(faces) == 1, f"{width} px face in {size}: found {len(faces)}"
    error = np.linalg.norm(faces[0][:468, :2] - pasted.landmarks[:468, :2], axis=1)
    assert np.median(error) < 0.05 * width and np.percentile(error, 95) < 0.15 * width
    found_width = np.linalg.norm(faces[0][454, :2] - faces[0][234, :2])
    assert abs(found_width - width) < 0.1 * width


def test_the_second_pass_is_what_finds_a_small_face(astronaut_face):
    pasted = paste_face(*astronaut_face, (3000, 2000), 90, centre=(2400, 1500), seed=1)
    assert find_landmarks(pasted.image, small_faces=False) == []  # the 640 px photo shows 19 px of face
    (face,) = find_landmarks(pasted.image)
    assert np.median(np.linalg.norm(face[:468, :2] - pasted.landmarks[:468, :2], axis=1)) < 4.5


def test_two_threads_search_photos_side_by_side_with_the_answers_of_one(samples):
    """The landmarker lends each thread a graph of its own (at most GRAPHS of each kind): photos
    searched on two threads at once get exactly the landmarks they get one at a time."""
    from concurrent.futures import ThreadPoolExecutor

    photos = [samples[p] for p in SAMPLES] * 3
    alone = [find_landmarks(photo) for photo in photos]
    with ThreadPoolExecutor(max_workers=4) as pool:
        together = list(pool.map(find_landmarks, photos))
    for one, both in zip(alone, together, strict=True):
        assert len(one) == len(both) == 1 and np.array_equal(one[0], both[0])


def test_the_graph_pool_makes_at_most_graphs_and_shares_them():
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    from lap_model.landmarker import GRAPHS, GraphPool

    pool, busy, most = GraphPool(object), set(), [0]
    guard = threading.Lock()

    def use(_):
        with pool.borrowed() as graph:
            with guard:
                assert graph not in busy  # never lent to two threads at once
                busy.add(graph)
                most[0] = max(most[0], len(busy))
            time.sleep(0.01)
            with guard:
                busy.discard(graph)

    with ThreadPoolExecutor(max_workers=6) as threads:
        list(threads.map(use, range(24)))
    assert pool.made() == GRAPHS and most[0] == GRAPHS


def test_a_graph_that_cannot_be_made_frees_its_place():
    """MediaPipe missing (a graph's maker raises): the next caller tries again instead of waiting for a
    graph that never comes."""
    from lap_model.landmarker import GraphPool

    tries = []

    def make():
        tries.append(1)
        if len(tries) <= 2:
            raise RuntimeError("no MediaPipe")
        return "graph"

    pool = GraphPool(make)
    for _ in range(2):
        with pytest.raises(RuntimeError), pool.borrowed():
            pass
    with pool.borrowed() as graph:
        assert graph == "graph"
