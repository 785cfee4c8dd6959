"""The contact sheet renders real photos of the generator into one picture."""

import numpy as np

from lap_model.config import SyntheticConfig
from lap_model.data import SyntheticFaces, contact_sheet
from lap_model.data.sheet import LABEL_HEIGHT, depth_to_image


def test_contact_sheet_layout_and_file(tmp_path):
    faces = SyntheticFaces(SyntheticConfig(image_size=64), seed=0)
    path = tmp_path / "sheet.png"
    sheet = contact_sheet(faces, identities=(0, 1), photos=2, difficulty=0.5, path=path, zoom=1)
    tile = 64 + LABEL_HEIGHT
    # Rows: 2 identities x (photos, depth) + regions of the first + easy and hard.
    assert sheet.shape == (tile * 7, 64 * 4, 3) and sheet.dtype == np.uint8
    assert path.exists() and path.stat().st_size > 1000
    first_photo = sheet[LABEL_HEIGHT:tile, 128:192].astype(float) / 255
    expected = faces.render_collection(0, 2, 0.5, 0).images[0]
    assert np.abs(first_photo - expected).max() <= 1 / 255 + 1e-6


def test_depth_image_is_brighter_where_nearer():
    depth = np.full((4, 4), np.nan, np.float32)
    depth[1, 1], depth[2, 2] = 0.95, 1.05
    img = depth_to_image(depth)
    assert img[1, 1, 0] > img[2, 2, 0] > 0 and img[0, 0, 0] == 0
