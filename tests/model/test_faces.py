"""Face finding (MediaPipe, Haar as the fallback) and the crop rule, on the real public-domain photos
that ship inside packages.  MediaPipe runs for real, never mocked."""

import cv2
import numpy as np
import pytest
from matplotlib import cbook
from skimage import data

from lap_model import faces as faces_module
from lap_model.errors import NoFaceError
from lap_model.faces import CROP_SCALE, crop_matrix, cut_square, detect_and_crop
from lap_model.photos import load_photo

# Eye centres (x, y) in original pixels, read off the photos by eye.
ASTRONAUT_EYES = ((205, 102), (248, 103))  # skimage.data.astronaut(), NASA, public domain
HOPPER_EYES = ((215, 198), (311, 198))  # matplotlib's grace_hopper.jpg, US Navy, public domain


@pytest.fixture(scope="module")
def astronaut():
    return load_photo(data.astronaut())


@pytest.fixture(scope="module")
def hopper_path():
    return cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)


def _inside(point, box, margin=0.0):
    x0, y0, x1, y1 = box
    m = margin * (x1 - x0)
    return x0 + m <= point[0] <= x1 - m and y0 + m <= point[1] <= y1 - m


@pytest.mark.parametrize("which", ["astronaut", "hopper"])
def test_crop_frames_the_face_like_the_training_data(which, astronaut, hopper_path):
    image, eyes = (
        (astronaut, ASTRONAUT_EYES) if which == "astronaut" else (load_photo(hopper_path), HOPPER_EYES)
    )
    crop, info = detect_and_crop(image, 64, path=which)
    assert crop.shape == (64, 64, 3) and crop.dtype == np.float32
    x0, y0, x1, y1 = info.box
    assert x1 - x0 == y1 - y0 and info.detected and info.warnings == () and info.detector == "mediapipe"
    assert all(_inside(eye, info.box, margin=0.15) for eye in eyes)
    # The training framing rule, computed on the landmarks: the oval 234..454 spans 0.75 of the crop.
    marks = info.landmarks_crop
    oval = np.linalg.norm(marks[454] - marks[234]) / 63
    assert marks.shape == (478, 3) and info.landmarks.shape == (478, 3) and abs(oval - 0.75) < 0.03
    # Eyes a little above the middle, and the eye distance ~ 0.4 of the crop.
    eye_y = (np.mean([e[1] for e in eyes]) - y0) / (y1 - y0)
    assert 0.3 < eye_y < 0.5
    eye_gap = (eyes[1][0] - eyes[0][0]) / (x1 - x0)
    assert 0.25 < eye_gap < 0.45
    centre_x = (np.mean([e[0] for e in eyes]) - x0) / (x1 - x0)
    assert abs(centre_x - 0.5) < 0.06


def test_path_and_size_are_recorded(hopper_path):
    image = load_photo(hopper_path)
    _, info = detect_and_crop(image, 128, path=hopper_path)
    assert info.path == hopper_path and info.original_size == (512, 600)


def test_several_faces_take_the_largest_with_a_warning(astronaut, hopper_path):
    hopper = load_photo(hopper_path)
    small = cv2.resize(hopper, (hopper.shape[1] // 2, hopper.shape[0] // 2), interpolation=cv2.INTER_AREA)
    canvas = np.full((512, 512 + small.shape[1], 3), 0.5, np.float32)
    canvas[:, :512], canvas[: small.shape[0], 512:] = astronaut, small
    _, info = detect_and_crop(canvas, 64, path="group.jpg")
    assert len(info.warnings) == 1 and "faces found; using the largest" in info.warnings[0]
    assert info.warnings[0].startswith("group.jpg:")
    assert all(_inside(eye, info.box) for eye in ASTRONAUT_EYES)


def test_no_face_names_the_file():
    ramp = np.tile(np.linspace(0, 1, 300, dtype=np.float32), (300, 1))
    with pytest.raises(NoFaceError, match=r"^wall\.png: no face found \(a face must be at least 60 px"):
        detect_and_crop(np.dstack([ramp] * 3), 64, path="wall.png")


def test_no_detect_uses_the_centre_square(hopper_path):
    image = load_photo(hopper_path)  # 512 wide, 600 high
    crop, info = detect_and_crop(image, 64, detect=False)
    assert info.box == (0, 44, 512, 556) and not info.detected
    expected = cv2.resize(image[44:556], (64, 64), interpolation=cv2.INTER_AREA)
    assert np.allclose(crop, expected, atol=1e-5)


def test_face_at_the_border_is_padded_by_repeating_edges(astronaut):
    cut = np.ascontiguousarray(astronaut[:, 180:])  # the face now touches the left border
    crop, info = detect_and_crop(cut, 64)
    x0 = info.box[0]
    assert x0 < 0 and all(_inside((x - 180, y), info.box) for x, y in ASTRONAUT_EYES)
    # Crop columns wholly left of the image repeat its first column (edge replication, no black).
    k = info.crop_to_original[0, 0]
    padded_columns = int(np.floor(-x0 / k))
    assert padded_columns >= 2
    assert np.allclose(crop[:, :padded_columns], crop[:, :1], atol=1e-5)
    y0, y1 = info.box[1], info.box[3]
    first_column = cv2.resize(np.ascontiguousarray(cut[y0:y1, :1]), (1, 64), interpolation=cv2.INTER_AREA)
    assert np.allclose(crop[:, :1], first_column.reshape(64, 1, 3), atol=1e-4)


def test_crop_to_original_round_trips(astronaut):
    crop, info = detect_and_crop(astronaut, 256)  # upscaling: bilinear-ish, comparable to remap
    matrix = info.crop_to_original
    v, u = np.mgrid[0:256, 0:256].astype(np.float64)
    crop_pixels = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    original = matrix @ crop_pixels
    back = np.linalg.inv(matrix) @ original
    assert np.allclose(back, crop_pixels)
    # Sampling the original where the matrix says reproduces the crop.
    map_x = original[0].reshape(256, 256).astype(np.float32)
    map_y = original[1].reshape(256, 256).astype(np.float32)
    resampled = cv2.remap(astronaut, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    assert np.abs(resampled - crop).mean() < 0.01
    # The crop corners map to the box corners (pixel edges at -0.5 and S - 0.5).
    x0, y0, x1, y1 = info.box
    corners = matrix @ np.array([[-0.5, 255.5], [-0.5, 255.5], [1, 1]])
    assert np.allclose(corners[:2, 0] + 0.5, (x0, y0)) and np.allclose(corners[:2, 1] + 0.5, (x1, y1))


def test_crop_matrix_and_cut_square_agree_on_a_dot():
    image = np.zeros((100, 100, 3), np.float32)
    image[30, 70] = 1.0
    box, size = (50, 10, 90, 50), 40  # 40 px box at 40 px: one to one
    crop = cut_square(image, box, size)
    v, u = np.unravel_index(np.argmax(crop[..., 0]), crop.shape[:2])
    x, y, _ = crop_matrix(box, size) @ np.array([u, v, 1.0])
    assert (x, y) == (70, 30)


def test_crop_scale_is_a_sane_constant():
    assert 1.0 < CROP_SCALE < 2.0


def test_landmarks_in_the_crop_match_the_original_through_the_crop_matrix(astronaut):
    _, info = detect_and_crop(astronaut, 128)
    uv1 = np.c_[info.landmarks_crop[:, :2], np.ones(478)]
    back = uv1 @ info.crop_to_original.T
    assert np.allclose(back[:, :2], info.landmarks[:, :2], atol=1e-3)
    k = info.crop_to_original[0, 0]
    assert np.allclose(info.landmarks_crop[:, 2] * k, info.landmarks[:, 2], atol=1e-3)


def test_haar_is_the_fallback_when_mediapipe_cannot_be_loaded(astronaut, monkeypatch):
    monkeypatch.setattr(faces_module, "use_mediapipe", lambda: False)
    crop, info = detect_and_crop(astronaut, 64, path="a.png")
    assert info.detector == "haar" and info.landmarks is None and crop.shape == (64, 64, 3)
    assert any("MediaPipe cannot be loaded; using the Haar fallback" in w for w in info.warnings)
    assert all(_inside(eye, info.box, margin=0.1) for eye in ASTRONAUT_EYES)


def test_haar_finds_synthetic_faces_and_the_crop_holds_them(monkeypatch):
    monkeypatch.setattr(faces_module, "use_mediapipe", lambda: False)
    synthetic = pytest.importorskip("lap_model.data.synthetic")
    from lap_model.config import SyntheticConfig

    faces = synthetic.SyntheticFaces(SyntheticConfig(image_size=128), seed=0)
    photo = faces.render_photo(faces.heldout_index(0), 0, 0.0)
    # Give the cascade context around the tightly framed render, as a real photo would.
    padded = cv2.copyMakeBorder(photo.image, 64, 64, 64, 64, cv2.BORDER_REPLICATE)
    _, info = detect_and_crop(padded, 128)
    rows, cols = np.nonzero(photo.mask)
    x0, y0, x1, y1 = info.box
    assert (
        x0 <= cols.min() + 64
        and cols.max() + 64 < x1
        and y0 <= rows.min() + 64 + 8
        and rows.max() + 64 < y1 + 8
    )
