"""depth_to_mesh and write_obj: valid geometry, true proportions, UVs, and an OBJ other tools can read."""


import numpy as np
import pytest

from lap_model.camera import FRAMING_OVAL_WIDTH, focal_length
from lap_model.errors import LapError
from lap_model.mesh import depth_to_mesh, obj_text, to_asset_frame, write_obj

FOV = 10.0


def bump(size, height=0.05):
    """A frontal dome at depth ~1 (the model's units): nearer (smaller z) in the middle."""
    v, u = np.mgrid[0:size, 0:size]
    r2 = ((u - (size - 1) / 2) ** 2 + (v - (size - 1) / 2) ** 2) / (size / 4) ** 2
    return (1.0 - height * np.exp(-r2 / 2)).astype(np.float32)


def triangle_areas(vertices, quads):
    a, b, c, d = (vertices[quads[:, i]].astype(np.float64) for i in range(4))
    first = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    second = 0.5 * np.linalg.norm(np.cross(c - a, d - a), axis=1)
    return first, second


def assert_valid(mesh):
    v, q = mesh.vertices, mesh.quads
    assert v.dtype == np.float32 and q.dtype == np.int32 and mesh.uvs.dtype == np.float32
    assert q.min() >= 0 and q.max() < len(v)
    assert np.all(np.isfinite(v))
    assert all(len(set(row)) == 4 for row in q[:: max(1, len(q) // 500)])
    first, second = triangle_areas(v, q)
    assert first.min() > 0 and second.min() > 0
    assert mesh.uvs.min() > 0 and mesh.uvs.max() < 1
    assert np.array_equal(np.unique(q), np.arange(len(v)))  # every vertex is used


def test_full_grid_mesh_is_valid_and_faces_the_camera():
    mesh = depth_to_mesh(bump(64), FOV)
    assert_valid(mesh)
    assert mesh.vertices.shape == (64 * 64, 3) and mesh.quads.shape == (63 * 63, 4)
    a, b, c = (mesh.vertices[mesh.quads[:, i]].astype(np.float64) for i in range(3))
    normals = np.cross(b - a, c - a)
    assert np.all(normals[:, 2] < 0)  # counter-clockwise seen from the camera: normals point at it (-z)


def test_back_projection_keeps_the_camera_geometry():
    depth = bump(128)
    mesh = depth_to_mesh(depth, FOV, face_width=0.2)
    # Every vertex projects back onto its own pixel with the model's pinhole camera.
    f, c = focal_length(128, FOV), 63.5
    x, y, z = mesh.vertices.astype(np.float64).T
    u, v = mesh.grid_index % 128, mesh.grid_index // 128
    assert np.allclose(x / z * f + c, u, atol=1e-3) and np.allclose(y / z * f + c, v, atol=1e-3)
    # The scale rule: the frame's width at the median depth is face_width / FRAMING_OVAL_WIDTH.
    scale = z / depth.ravel()[mesh.grid_index]
    assert np.allclose(scale, scale[0], rtol=1e-5)
    row = mesh.vertices[mesh.grid_index // 128 == 64]
    frame_width = row[:, 0].max() - row[:, 0].min()
    median_frame = frame_width * np.median(depth) / depth[64, [0, -1]].mean()
    assert median_frame == pytest.approx(0.2 / FRAMING_OVAL_WIDTH, rel=1e-3)
    assert mesh.scale == pytest.approx(scale[0], rel=1e-5)  # the grid mesh reports its scale too


def test_mask_nan_and_step_drop_the_right_quads():
    depth = bump(64)
    depth[10, 10] = np.nan
    mask = np.ones((64, 64), bool)
    mask[:, :8] = False
    mesh = depth_to_mesh(depth, FOV, mask=mask)
    assert_valid(mesh)
    cols = mesh.grid_index % 64
    assert cols.min() == 8 and 10 * 64 + 10 not in set(mesh.grid_index.tolist())
    assert len(mesh.quads) == 63 * 55 - 4  # the NaN pixel's four quads are gone
    coarse = depth_to_mesh(bump(64), FOV, step=4)
    assert_valid(coarse)
    assert coarse.vertices.shape[0] == 17 * 17 and set(np.unique(coarse.grid_index % 64)) >= {0, 60, 63}


def test_uvs_address_the_albedo_pixel_centres():
    mesh = depth_to_mesh(bump(32), FOV)
    u, v = mesh.grid_index % 32, mesh.grid_index // 32
    assert np.allclose(mesh.uvs[:, 0], (u + 0.5) / 32)
    assert np.allclose(mesh.uvs[:, 1], 1 - (v + 0.5) / 32)  # image row 0 (top) is near v = 1


def test_bad_depth_is_refused():
    with pytest.raises(ValueError, match="square"):
        depth_to_mesh(np.ones((4, 5)), FOV)
    with pytest.raises(LapError, match="no valid pixel"):
        depth_to_mesh(np.full((8, 8), np.nan), FOV)


def test_mesh_arrays_at_256_have_every_vertex():
    # its speed is benchmarks/bench_blender.py's "mesh" stage, not a timed test
    mesh = depth_to_mesh(bump(256), FOV)
    assert mesh.vertices.shape == (256 * 256, 3)


def test_asset_frame_is_y_up_facing_plus_z():
    mesh = depth_to_mesh(bump(64), FOV)
    asset = to_asset_frame(mesh, float(np.median(mesh.vertices[:, 2])))
    top = asset.vertices[mesh.grid_index // 64 == 0][:, 1].mean()
    bottom = asset.vertices[mesh.grid_index // 64 == 63][:, 1].mean()
    assert top > bottom  # image row 0 is up
    nose = asset.vertices[np.argmin(mesh.vertices[:, 2])]
    assert nose[2] == asset.vertices[:, 2].max() > 0  # the nearest point comes out along +Z
    a, b, c = (asset.vertices[asset.quads[:, i]].astype(np.float64) for i in range(3))
    assert np.all(np.cross(b - a, c - a)[:, 2] > 0)  # still wound outwards


def test_obj_round_trips_through_trimesh(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    depth = bump(48)
    depth[:, :3] = np.nan
    flat = depth_to_mesh(depth, FOV)
    mesh = to_asset_frame(flat, float(np.median(flat.vertices[:, 2])))
    obj, mtl = write_obj(tmp_path / "mesh.obj", mesh, "mesh.mtl", "albedo.png")
    assert mtl.read_text().splitlines()[-1] == "map_Kd albedo.png"
    loaded = trimesh.load(obj, process=False, force="mesh")
    assert np.allclose(loaded.vertices, mesh.vertices, atol=1e-5)
    assert np.allclose(loaded.visual.uv, mesh.uvs, atol=1e-5)
    quads = mesh.quads.astype(np.int64)
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    as_sets = {tuple(sorted(t)) for t in loaded.faces.tolist()}
    assert as_sets == {tuple(sorted(t)) for t in triangles.tolist()}


def test_obj_text_layout():
    mesh = depth_to_mesh(bump(128), FOV)
    text = obj_text(mesh, "mesh.mtl")
    lines = text.splitlines()
    assert lines[1] == "mtllib mesh.mtl"
    assert sum(line.startswith("v ") for line in lines) == 128 * 128
    assert sum(line.startswith("f ") for line in lines) == 127 * 127
    assert lines[-1].split()[1] == f"{mesh.quads[-1, 0] + 1}/{mesh.quads[-1, 0] + 1}"


def test_write_obj_never_overwrites_silently(tmp_path):
    mesh = depth_to_mesh(bump(16), FOV)
    write_obj(tmp_path / "mesh.obj", mesh, "mesh.mtl", "albedo.png")
    with pytest.raises(LapError, match=r"mesh\.obj: already exists"):
        write_obj(tmp_path / "mesh.obj", mesh, "mesh.mtl", "albedo.png")
    write_obj(tmp_path / "mesh.obj", mesh, "mesh.mtl", "albedo.png", overwrite=True)


def test_synthetic_face_mesh_has_the_face_width():
    synthetic = pytest.importorskip("lap_model.data.synthetic")
    from lap_model import camera
    from lap_model.config import SyntheticConfig

    faces = synthetic.SyntheticFaces(SyntheticConfig(image_size=64), seed=0)
    identity = faces.identity(faces.heldout_index(0))
    depth = identity.canonical_depth  # NaN outside the face
    mesh = depth_to_mesh(depth, camera.FOV_DEG, face_width=0.2)
    assert_valid(mesh)
    assert set(mesh.grid_index.tolist()) <= set(np.flatnonzero(np.isfinite(depth)).tolist())
    # The generator frames the face oval at 75% of the crop (FRAMING_OVAL_WIDTH), which the scale
    # rule assumes: the face mesh comes out about face_width across.
    width = np.ptp(mesh.vertices[:, 0])
    assert 0.18 < width < 0.23
