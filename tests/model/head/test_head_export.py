"""The head's files: OBJ (+ MTL, atlas) and the shape keys, and lap-reconstruct's --asset."""

import numpy as np
import pytest
import trimesh
from head_synthetic import random_person, synthetic_reconstruction

from lap_model.cli import reconstruct_parser
from lap_model.errors import LapError
from lap_model.head.build import build_head
from lap_model.head.export import HEAD_FILES, write_head


def test_the_head_files_read_back(tmp_path):
    head = build_head(synthetic_reconstruction(*random_person(4, {"jawOpen": 0.5})), 1.0, texture_size=64)
    paths = write_head(head, tmp_path, pivot=1.0)
    assert sorted(p.name for p in paths.values()) == sorted(HEAD_FILES)
    mesh = trimesh.load(paths["head.obj"], process=False, force="mesh")
    expected = np.stack([head.vertices[:, 0], -head.vertices[:, 1], 1.0 - head.vertices[:, 2]], 1)
    assert mesh.bounds == pytest.approx(np.array([expected.min(0), expected.max(0)]), abs=1e-5)
    keys = np.load(paths["head_shape_keys.npz"])
    assert keys["deltas"].shape == (51, len(head.vertices), 3) and len(keys["names"]) == 51
    np.testing.assert_allclose(keys["deltas"][:, :, 1], -head.shape_key_deltas[:, :, 1], atol=1e-6)
    text = paths["head.obj"].read_text()
    assert text.count("\nf ") == len(head.face_sizes) and text.count("\nusemtl ") == 6
    mtl = paths["head.mtl"].read_text()
    assert mtl.count("map_Kd head_eyes.png") == 3 and mtl.count("map_Kd head_albedo.png") == 1
    with pytest.raises(LapError, match="already exists"):
        write_head(head, tmp_path)


def test_lap_reconstruct_takes_the_asset():
    parser = reconstruct_parser()
    assert parser.parse_args(["a.png", "-o", "out"]).asset == "face"
    assert parser.parse_args(["a.png", "-o", "out", "--asset", "both"]).asset == "both"
