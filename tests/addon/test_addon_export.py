"""Exports (.blend, .glb, .obj + .mtl + texture, .fbx) and their re-import."""

import json
import os
import struct

import bpy
import cv2
import numpy as np
import pytest

from lap_blender_addon import api, export
from lap_blender_addon.scene import image_to_array


@pytest.fixture
def coll(computed):
    return api.build(computed, bpy.context.scene)


def _world_verts(obj):
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3).astype(np.float64)
    mw = np.array(obj.matrix_world)
    return co @ mw[:3, :3].T + mw[:3, 3]


def _bbox(v):
    return np.concatenate([v.min(0), v.max(0)])


def parse_glb(path):
    """A minimal GLB reader (glTF 2.0 binary container): header, JSON chunk, BIN chunk."""
    data = open(path, "rb").read()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data)
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    assert json_type == b"JSON"
    doc = json.loads(data[20 : 20 + json_len])
    off = 20 + json_len
    bin_len, bin_type = struct.unpack_from("<I4s", data, off)
    assert bin_type == b"BIN\x00"
    return doc, data[off + 8 : off + 8 + bin_len]


def test_export_all_formats_and_reimport(coll, computed, tmp_path):
    face = coll["lap_face_object"]
    n_verts = len(face.data.vertices)
    original = _world_verts(face)
    written = export.export_collection(coll, tmp_path, stem="face")
    names = sorted(os.listdir(tmp_path))
    assert names == ["face.blend", "face.fbx", "face.glb", "face.mtl", "face.obj", "face_albedo.png"]
    assert set(written["timings"]) == {"BLEND", "GLB", "OBJ", "FBX"}
    # the artist's image datablock is unchanged (still packed, no file path)
    assert coll["lap_albedo"].packed_file is not None and coll["lap_albedo"].filepath_raw == ""

    # .glb: a valid glTF 2.0 binary with the mesh, its UVs and the embedded texture
    doc, binary = parse_glb(tmp_path / "face.glb")
    assert doc["asset"]["version"] == "2.0"
    prim = doc["meshes"][0]["primitives"][0]
    pos = doc["accessors"][prim["attributes"]["POSITION"]]
    assert pos["count"] == n_verts and "TEXCOORD_0" in prim["attributes"]
    # glTF is Y up with the face towards +Z: (x, y, z)_blender -> (x, z, -y)
    expected = np.stack([original[:, 0], original[:, 2], -original[:, 1]], -1)
    np.testing.assert_allclose(pos["min"], expected.min(0), atol=1e-5)
    np.testing.assert_allclose(pos["max"], expected.max(0), atol=1e-5)
    mat = doc["materials"][prim["material"]]
    tex = doc["textures"][mat["pbrMetallicRoughness"]["baseColorTexture"]["index"]]
    image = doc["images"][tex["source"]]
    view = doc["bufferViews"][image["bufferView"]]
    png = np.frombuffer(
        binary[view.get("byteOffset", 0) : view.get("byteOffset", 0) + view["byteLength"]], np.uint8
    )
    decoded = cv2.imdecode(png, cv2.IMREAD_COLOR)
    assert decoded.shape == (512, 512, 3)  # the photo texture, 512 px by default

    # .obj + .mtl: the texture next to it, referenced by name
    mtl = (tmp_path / "face.mtl").read_text()
    assert "map_Kd face_albedo.png" in mtl
    assert cv2.imread(str(tmp_path / "face_albedo.png")).shape == (512, 512, 3)
    assert (tmp_path / "face_albedo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # not the packed BMP
    albedo_pixels = image_to_array(coll["lap_albedo"])

    # re-import each format into an empty file
    for fmt, load in (
        ("glb", lambda p: bpy.ops.import_scene.gltf(filepath=p)),
        ("obj", lambda p: bpy.ops.wm.obj_import(filepath=p)),
        ("fbx", lambda p: bpy.ops.import_scene.fbx(filepath=p)),
    ):
        bpy.ops.wm.read_homefile(use_empty=True)
        load(str(tmp_path / f"face.{fmt}"))
        meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
        assert len(meshes) == 1, fmt
        assert len(meshes[0].data.vertices) == n_verts, fmt
        np.testing.assert_allclose(_bbox(_world_verts(meshes[0])), _bbox(original), atol=1e-4, err_msg=fmt)
        images = [i for i in bpy.data.images if i.size[0] == 512]
        assert images, f"{fmt}: the texture did not come back"

    # .blend: the collection with everything packed
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(tmp_path / "face.blend")) as (src, dst):
        dst.collections = list(src.collections)
    (c,) = dst.collections
    assert c["lap_face_object"] is not None and len(c["lap_face_object"].data.vertices) == n_verts
    assert c["lap_albedo"].packed_file is not None
    for key in ("lap_albedo", "lap_rerender", "lap_photo_crop", "lap_mask_view"):
        assert c[key].packed_file.data[:4] == b"\x89PNG", key
    np.testing.assert_array_equal(image_to_array(c["lap_albedo"]), albedo_pixels)  # the same pixels


def test_export_never_overwrites(coll, tmp_path):
    (tmp_path / "face.glb").write_bytes(b"precious")
    with pytest.raises(export.ExportError, match="not overwriting"):
        export.export_collection(coll, tmp_path, stem="face")
    assert (tmp_path / "face.glb").read_bytes() == b"precious"
    assert sorted(os.listdir(tmp_path)) == ["face.glb"]  # nothing else was written either
    mine = tmp_path / f"{bpy.path.clean_name(coll.name)}.glb"
    mine.write_bytes(b"mine")
    with pytest.raises(RuntimeError, match="not overwriting"):
        bpy.ops.lap.export_asset(directory=str(tmp_path), collection=coll.name, formats={"GLB"})
    assert mine.read_bytes() == b"mine"
    export.export_collection(coll, tmp_path, formats=["GLB"], stem="face", overwrite=True)
    assert (tmp_path / "face.glb").read_bytes()[:4] == b"glTF"


def test_export_operator(coll, tmp_path):
    assert bpy.ops.lap.export_asset(directory=str(tmp_path), formats={"OBJ", "GLB"}) == {"FINISHED"}
    stem = bpy.path.clean_name(coll.name)
    assert sorted(os.listdir(tmp_path)) == sorted(
        [f"{stem}.glb", f"{stem}.obj", f"{stem}.mtl", f"{stem}_albedo.png"]
    )


def test_the_collection_carries_every_key_the_readers_use(coll):
    from lap_blender_addon import keys

    assert keys.is_reconstruction(coll) and not keys.is_reconstruction(None)
    for key in (keys.FACE_OBJECT, keys.CAMERA, keys.SUN, keys.ALBEDO, *keys.BLEND_EXTRAS):
        assert coll.get(key) is not None, key
    face = coll[keys.FACE_OBJECT]
    assert keys.material_node(face, keys.NODE_ALBEDO).image == coll[keys.ALBEDO]
    assert keys.material_node(None, keys.NODE_ALBEDO) is None
    keys.set_check_scores(coll, 0.9, 30.0)
    assert coll[keys.CHECK_SSIM] == pytest.approx(0.9) and coll[keys.CHECK_PSNR] == pytest.approx(30.0)


def test_warnings_round_trip_through_one_string_property():
    from lap_blender_addon.properties import join_warnings, split_warnings

    warnings = ["a.jpg: 2 faces found; using the largest", "b.jpg: the face is only 20 pixels wide"]
    assert split_warnings(join_warnings(warnings)) == warnings
    assert split_warnings("") == []


def test_the_cli_asset_and_the_blender_export_coincide(coll, computed, tmp_path):
    """One reconstruction, two writers: lap_model's (what lap-reconstruct writes) and the add-on's OBJ
    export (what the batch writes).  The same vertices in the same frame, the same texture."""
    trimesh = pytest.importorskip("trimesh")
    from lap_model.export import write_asset

    cli = write_asset(computed.reconstruction, tmp_path / "cli")
    blender = export.export_collection(coll, tmp_path / "blender", ["OBJ"], stem="face")
    ours = trimesh.load(cli["mesh.obj"], process=False, force="mesh")
    theirs = trimesh.load(blender["OBJ"][0], process=False, force="mesh")
    assert ours.vertices.shape == theirs.vertices.shape
    np.testing.assert_allclose(theirs.vertices, ours.vertices, atol=1e-5)  # OBJ writes 6 decimals
    a = cv2.imread(str(cli["albedo.png"])).astype(int)
    b = cv2.imread(str(tmp_path / "blender" / "face_albedo.png")).astype(int)
    assert a.shape == b.shape and np.abs(a - b).max() <= 1  # 8-bit rounding of one float texture
