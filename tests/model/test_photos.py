"""load_photo: every odd or broken file ends as RGB float32 in [0, 1] or as a PhotoError naming it."""

import numpy as np
import pytest
from bad_inputs.corpus import (
    CASES,
    NEEDS_DETECTION,
    SPECIAL_FILES,
    astronaut,
    make_corpus,
    make_special_files,
)

from lap_model.errors import PhotoError
from lap_model.photo_files import PHOTO_EXTENSIONS
from lap_model.photos import BACKGROUND, load_photo


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_corpus(tmp_path_factory.mktemp("bad_inputs"))


@pytest.fixture(scope="module")
def special(tmp_path_factory):
    return make_special_files(tmp_path_factory.mktemp("special"))


def _assert_rgb_unit(image, shape):
    assert image.dtype == np.float32
    assert image.shape == shape
    assert 0.0 <= image.min() and image.max() <= 1.0


@pytest.mark.parametrize("name", [n for n, e in CASES.items() if e is not None and n not in NEEDS_DETECTION])
def test_broken_files_are_refused_naming_the_file(corpus, name):
    with pytest.raises(PhotoError) as info:
        load_photo(corpus[name])
    message = str(info.value)
    assert str(corpus[name]) in message and CASES[name] in message
    assert "\n" not in message


@pytest.mark.parametrize("name", [n for n, e in CASES.items() if e is None] + sorted(NEEDS_DETECTION))
def test_unusual_files_load_as_rgb(corpus, name):
    _assert_rgb_unit(load_photo(corpus[name]), (512, 512, 3) if name != "faceless.png" else (256, 256, 3))


def test_converted_modes_keep_the_picture(corpus):
    reference = astronaut().astype(np.float32) / 255
    grey_reference = reference @ np.array([0.299, 0.587, 0.114], np.float32)
    assert np.abs(load_photo(corpus["cmyk.jpg"]) - reference).mean() < 0.03
    assert np.abs(load_photo(corpus["palette.png"]) - reference).mean() < 0.04
    assert np.abs(load_photo(corpus["rgb16.png"]) - reference).max() < 1 / 255 + 1e-6
    grey16 = load_photo(corpus["grey16.png"])
    assert (
        np.allclose(grey16[..., 0], grey16[..., 2]) and np.abs(grey16[..., 0] - grey_reference).max() < 0.01
    )
    rgba = load_photo(corpus["rgba.png"])
    assert np.allclose(rgba[:64, :64], BACKGROUND) and np.allclose(rgba[100:, 100:], reference[100:, 100:])


@pytest.mark.parametrize("name", ["exif_rotated.jpg", "exif_rotated.heic", "exif_rotated.avif"])
def test_exif_orientation_is_applied(corpus, name):
    upright = astronaut().astype(np.float32) / 255
    loaded = load_photo(corpus[name])
    assert loaded.shape == upright.shape
    assert np.abs(loaded - upright).mean() < 0.02  # only the codec's loss; a wrong turn differs by ~0.2


def test_the_heic_turn_is_the_containers_and_is_made_once(tmp_path):
    """An iPhone HEIC says its turn twice (the container's irot and the EXIF flag): it is turned once,
    as irot says (here irot and EXIF disagree on purpose, and irot wins)."""
    import io

    from bad_inputs.heif import add_rotation
    from PIL import Image

    stored = np.ascontiguousarray(astronaut()[:, :400])  # not square: a wrong turn changes the shape
    exif = Image.Exif()
    exif[0x0112] = 6
    buffer = io.BytesIO()
    Image.fromarray(stored).save(buffer, format="HEIF", quality=95, exif=exif)
    for quarter_turns in (1, 3):
        path = tmp_path / f"turn{quarter_turns}.heic"
        path.write_bytes(add_rotation(buffer.getvalue(), quarter_turns))
        expected = np.rot90(stored, quarter_turns).astype(np.float32) / 255  # anticlockwise
        loaded = load_photo(path)
        assert loaded.shape == expected.shape and np.abs(loaded - expected).mean() < 0.02


@pytest.mark.parametrize("name, phrase", sorted(SPECIAL_FILES.items()))
def test_special_files_are_refused_without_being_opened(special, name, phrase):
    with pytest.raises(PhotoError) as info:
        load_photo(special[name])  # a FIFO that were opened would block here
    assert str(info.value).startswith(f"{special[name]}: ") and phrase in str(info.value)


def test_a_pipe_swapped_in_after_the_stat_is_still_not_read(special, monkeypatch):
    import lap_model.photos as photos

    monkeypatch.setattr(photos, "file_problem", lambda path: None)  # as if it were a photo at stat time
    with pytest.raises(PhotoError, match="is a named pipe"):
        load_photo(special["fifo.jpg"])  # opened without blocking, then refused by fstat


def test_the_photo_formats_are_one_list():
    from PIL import Image

    Image.init()
    readable = {ext for ext, fmt in Image.registered_extensions().items() if fmt in Image.OPEN}
    assert set(PHOTO_EXTENSIONS) <= readable  # the list promises nothing Pillow cannot open here
    assert {".heic", ".avif", ".jpg", ".png"} <= set(PHOTO_EXTENSIONS) and ".gif" not in PHOTO_EXTENSIONS


def test_arrays_of_each_dtype():
    rgb8 = astronaut()
    _assert_rgb_unit(load_photo(rgb8), (512, 512, 3))
    assert np.allclose(load_photo(rgb8.astype(np.uint16) * 257), load_photo(rgb8), atol=1e-6)
    assert np.allclose(load_photo(rgb8.astype(np.float64) / 255), load_photo(rgb8), atol=1e-6)
    grey = load_photo(rgb8[:, :, 0])
    assert grey.shape == (512, 512, 3) and np.array_equal(grey[..., 0], grey[..., 1])
    transparent = np.zeros((40, 40, 4), np.uint8)
    assert np.allclose(load_photo(transparent), BACKGROUND)


@pytest.mark.parametrize(
    "array, phrase",
    [
        (np.zeros((10, 300, 3), np.uint8), "at least 32x32"),
        (np.zeros((64, 64, 2), np.uint8), "must be (H, W)"),
        (np.full((64, 64, 3), 2.0), "must lie in [0, 1]"),
        (np.full((64, 64, 3), np.nan), "NaN"),
        (np.zeros((64, 64, 3), np.int32), "bool, uint8, uint16 or float"),
    ],
)
def test_bad_arrays_are_refused(array, phrase):
    with pytest.raises(PhotoError, match=r"^photo 3: .*" + __import__("re").escape(phrase)):
        load_photo(array, name="photo 3")


def test_wrong_type_is_refused():
    with pytest.raises(PhotoError, match="expected a file path or a numpy array"):
        load_photo(42)
