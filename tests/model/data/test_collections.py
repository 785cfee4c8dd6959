"""Real collections from the public-domain photos that ship in packages (astronaut, Grace Hopper).

Augmented copies (mirror, crop jitter, colour) stand in for more photos of each person.
"""

import numpy as np
import pytest
from PIL import Image

from lap_model.data.collections import RealCollections
from lap_model.data.region_parsing import mediapipe_available, regions_from_landmarks
from lap_model.data.texture import REGION_EYES, REGION_MOUTH
from lap_model.errors import LapError

skimage_data = pytest.importorskip("skimage.data")
cbook = pytest.importorskip("matplotlib.cbook")


def _photos():
    astronaut = skimage_data.astronaut()
    with Image.open(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)) as img:
        hopper = np.asarray(img.convert("RGB"))
    return astronaut, hopper


def _augmented(image: np.ndarray, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """The photo and ``count - 1`` variations: mirrored, shifted crops, other colour balance."""
    out = [image]
    h, w = image.shape[:2]
    for k in range(1, count):
        img = image[:, ::-1] if k % 2 else image
        dx, dy = rng.integers(0, w // 12), rng.integers(0, h // 12)
        img = img[dy : h - (w // 12 - dy), dx : w - (w // 12 - dx)]
        gain = rng.uniform(0.85, 1.15, 3)
        out.append(np.clip(img * gain, 0, 255).astype(np.uint8))
    return out


def _save(folder, images, prefix="photo"):
    folder.mkdir(parents=True, exist_ok=True)
    for i, img in enumerate(images):
        small = Image.fromarray(img).resize((img.shape[1] * 300 // img.shape[0], 300))
        small.save(folder / f"{prefix}{i:02d}.jpg", quality=92)


@pytest.fixture(scope="module")
def collection_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("real")
    rng = np.random.default_rng(0)
    astronaut, hopper = _photos()
    _save(root / "astronaut", _augmented(astronaut, 7, rng))
    _save(root / "hopper", _augmented(hopper, 7, rng))
    (root / "hopper" / "broken.jpg").write_bytes(b"\xff\xd8 this is not a jpeg")
    wall = (np.indices((300, 300)).sum(axis=0) % 40 < 20)[..., None] * np.array([180, 170, 160], np.uint8)
    Image.fromarray(wall.astype(np.uint8)).save(root / "hopper" / "wall.png")
    _save(root / "few", _augmented(astronaut, 3, rng))  # fewer than 6 files: dropped unread
    _save(root / "mostly_faceless", _augmented(hopper, 4, rng))
    for i in range(2):
        Image.fromarray(wall.astype(np.uint8)).save(root / "mostly_faceless" / f"wall{i}.png")
    return root


def test_loader_keeps_identities_with_six_usable_photos_and_counts_the_rest(collection_root):
    loader = RealCollections(collection_root, image_size=64, min_photos=6, parser="haar")
    assert set(loader.identities()) == {"astronaut", "hopper", "mostly_faceless"}
    kept, report = loader.load_all()
    assert sorted(c.identity for c in kept) == ["astronaut", "hopper"]
    assert sorted(report.dropped_identities) == ["few", "mostly_faceless"]
    assert report.identities_found == 4 and report.identities_kept == 2
    assert report.count("unreadable") == 1  # broken.jpg
    assert report.count("no_face") == 3  # the wall, twice in mostly_faceless and once in hopper
    assert any("broken.jpg" in message for _, _, message in report.skipped)
    # MediaPipe frames the astronaut in every augmented copy (the Haar detector used to pick the
    # space shuttle in one, which the hard-sample filter then dropped): no hard samples here.
    assert report.count("hard_sample") == 0
    assert report.photos_used == 7 + 7  # mostly_faceless's 4 good photos went with their identity
    assert report.photos_found == 7 + 9 + 3 + 6
    hopper = next(c for c in kept if c.identity == "hopper")
    assert len(hopper) == 7 and all(p.suffix == ".jpg" and "broken" not in p.name for p in hopper.paths)
    assert hopper.images.shape == (7, 64, 64, 3) and hopper.images.dtype == np.float32
    assert hopper.regions.shape == (7, 64, 64)
    assert hopper.crops[0].crop_to_original.shape == (3, 3)


def test_haar_regions_put_eyes_above_the_mouth_in_each_crop(collection_root):
    loader = RealCollections(collection_root, image_size=64, parser="haar")
    collection, _ = loader.load("astronaut")
    rows = np.mgrid[0:64, 0:64][0]
    for regions in collection.regions:
        assert (regions > 0).mean() > 0.3
        eyes, mouth = rows[regions == REGION_EYES], rows[regions == REGION_MOUTH]
        assert len(eyes) and len(mouth) and eyes.mean() < 32 < mouth.mean()


def test_hard_samples_are_dropped_by_their_face_fraction(collection_root):
    strict = RealCollections(collection_root, min_photos=6, parser="haar", min_face_fraction=0.99)
    collection, report = strict.load("astronaut")
    assert collection is None and report.count("hard_sample") == 7
    assert report.dropped_identities == ["astronaut"]


def test_mediapipe_regions_follow_the_landmarks(collection_root):
    assert mediapipe_available()  # a required part of the install
    loader = RealCollections(collection_root, image_size=64, parser="mediapipe")
    collection, report = loader.load("astronaut")
    assert collection is not None and len(collection) == 7
    assert report.count("hard_sample") == 0
    rows = np.mgrid[0:64, 0:64][0]
    for regions in collection.regions:
        eyes, mouth = rows[regions == REGION_EYES], rows[regions == REGION_MOUTH]
        assert eyes.mean() < 32 < mouth.mean()


def test_regions_from_landmarks_and_bad_arguments(tmp_path):
    from lap_model.data.region_parsing import template_landmarks

    regions = regions_from_landmarks(template_landmarks() * 63, 64)
    assert set(np.unique(regions)) == {0, 1, 2, 3, 4}
    with pytest.raises(LapError, match="not a folder"):
        RealCollections(tmp_path / "nowhere")
    with pytest.raises(LapError, match="unknown region parser"):
        RealCollections(tmp_path, parser="bisenet")
