"""The evaluation-set format: a synthetic held-out set written and read back."""

import json

import numpy as np
import pytest

from lap_model.config import SyntheticConfig
from lap_model.data.evalset import EVAL_PHOTO_SEED, read_evalset, write_photo, write_synthetic_evalset
from lap_model.data.synthetic import SyntheticFaces
from lap_model.errors import LapError


@pytest.fixture(scope="module")
def faces():
    return SyntheticFaces(SyntheticConfig(image_size=64), seed=0)


def test_round_trip_of_a_synthetic_heldout_set(faces, tmp_path):
    set_dir = write_synthetic_evalset(tmp_path, "synth_test", faces, identities=2, photos_per_identity=2)
    photos = list(read_evalset(set_dir))
    assert [(p.identity, p.name) for p in photos] == [
        (f"id{faces.heldout_index(k):09d}", name) for k in (0, 1) for name in ("00", "01")
    ]
    expected = faces.render_collection(faces.heldout_index(1), 2, 0.5, EVAL_PHOTO_SEED)
    identity, name, image, depth = photos[3]  # unpacks as (identity, name, image, depth)
    assert name == "01"
    assert np.abs(image - expected.images[1]).max() <= 0.5 / 255 + 1e-6
    assert np.array_equal(depth, expected.depth_view[1], equal_nan=True)
    assert depth.dtype == np.float32
    assert np.array_equal(photos[3].mask, expected.mask[1])
    manifest = json.loads((set_dir / "manifest.json").read_text())
    assert manifest["heldout_indices"][0] >= faces.cfg.heldout_offset
    assert len(manifest["photos"]) == 4 and len(manifest["photos"][0]["pose_deg"]) == 3
    # A folder of sets reads the same photos, named by set and identity.
    from_root = list(read_evalset(tmp_path))
    assert from_root[0].identity == f"synth_test/id{faces.heldout_index(0):09d}"
    assert len(from_root) == 4


def test_mask_defaults_to_finite_depth_and_errors_name_the_file(tmp_path):
    folder = tmp_path / "set" / "someone"
    depth = np.full((8, 8), np.nan, np.float32)
    depth[2:6, 2:6] = 1.0
    write_photo(folder, "a", np.zeros((8, 8, 3)), depth)
    (photo,) = read_evalset(tmp_path / "set")
    assert np.array_equal(photo.mask, np.isfinite(depth))
    (folder / "b.png").write_bytes((folder / "a.png").read_bytes())
    with pytest.raises(LapError, match=r"b\.png: no depth file b\.depth\.npy"):
        list(read_evalset(tmp_path / "set"))
    np.save(folder / "b.depth.npy", np.zeros((4, 4), np.float32))
    with pytest.raises(LapError, match=r"b\.depth\.npy: depth of shape \(4, 4\)"):
        list(read_evalset(tmp_path / "set"))
    with pytest.raises(LapError, match="not a folder"):
        list(read_evalset(tmp_path / "missing"))
