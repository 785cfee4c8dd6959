"""The full head in Blender: one object with the ARKit shape keys, and its .glb / .fbx round trips."""

import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from scipy.spatial import cKDTree

from lap_blender_addon import api, export, keys
from lap_model.head.lod import low_mesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "model" / "head"))
from head_synthetic import random_person, synthetic_reconstruction  # noqa: E402
from helpers import add_photo  # noqa: E402

EXPRESSION = {"jawOpen": 0.4, "mouthSmileLeft": 0.7, "eyeBlinkRight": 0.5}


@pytest.fixture(scope="module")
def reconstruction():
    return synthetic_reconstruction(*random_person(11, EXPRESSION))


def build(rec, asset="head", expression="PHOTO", detail="full"):
    request = api.Request(photos=("<synthetic>",), asset=asset, head_expression=expression,
                          head_texture_size=64, set_world=False, head_detail=detail)  # fmt: skip
    return api.build(api.assemble(rec, request), bpy.context.scene)


def key_data(obj):
    """{name: (V, 3) world-frame key positions} of ``obj``'s shape keys."""
    mw = np.array(obj.matrix_world)
    out = {}
    for block in obj.data.shape_keys.key_blocks:
        co = np.empty(len(block.data) * 3, np.float32)
        block.data.foreach_get("co", co)
        out[block.name] = co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]
    return out


def test_the_head_carries_51_arkit_keys_at_the_photo_expression(addon, reconstruction):
    coll = build(reconstruction, asset="both")
    head, face = coll[keys.HEAD_OBJECT], coll[keys.FACE_OBJECT]
    assert head is not face and head.name in coll.objects and face.name in coll.objects
    assert len(head.data.vertices) == 24591 and len(head.data.polygons) == 24692
    blocks = head.data.shape_keys.key_blocks
    assert len(blocks) == 52 and blocks[0].name == "Basis"
    assert "tongueOut" not in blocks and "browInnerUp" in blocks and "cheekPuff" in blocks
    assert blocks["mouthSmileLeft"].value > 0.4 and blocks["jawOpen"].value > 0.2
    materials = [m.name.split()[-1] for m in head.data.materials]
    assert materials == ["skin", "sclera", "iris", "pupil", "teeth", "gums"]
    assert coll[keys.HEAD_ALBEDO].size[:] == (128, 64)


def test_neutral_setting_leaves_every_key_at_zero(addon, reconstruction):
    head = build(reconstruction, expression="NEUTRAL")[keys.HEAD_OBJECT]
    assert all(b.value == 0.0 for b in head.data.shape_keys.key_blocks[1:])
    assert head[keys.HEAD_EXPRESSION] == "NEUTRAL"


def test_head_only_asset_is_the_collection_face(addon, reconstruction):
    coll = build(reconstruction, asset="head")
    assert coll[keys.FACE_OBJECT] == coll[keys.HEAD_OBJECT]
    assert coll[keys.ASSET] == "head"
    assert [o.type for o in coll.objects].count("MESH") == 1


def _imported_head(before):
    new = [o for o in bpy.data.objects if o.name not in before and o.type == "MESH"]
    heads = [o for o in new if o.data.shape_keys is not None]
    assert len(heads) == 1
    return heads[0]


def _assert_same_keys(original, imported, tolerance=1e-4):
    """Same names and counts; every imported vertex's deltas match its original vertex's."""
    a, b = key_data(original), key_data(imported)
    assert sorted(a) == sorted(b) and len(b) == 52
    tree = cKDTree(a["Basis"])
    dist, index = tree.query(b["Basis"])
    assert dist.max() < 1e-5  # the basis came back (vertices split at UV seams map onto their original)
    assert len(np.unique(index)) == len(a["Basis"])
    worst = max(np.abs((b[n] - b["Basis"]) - (a[n] - a["Basis"])[index]).max() for n in a if n != "Basis")
    assert worst < tolerance


@pytest.mark.parametrize("fmt", ["GLB", "FBX"])
def test_shape_keys_survive_the_round_trip(addon, reconstruction, tmp_path, fmt):
    coll = build(reconstruction, asset="head")
    original = coll[keys.HEAD_OBJECT]
    written = export.export_collection(coll, tmp_path, [fmt], stem="head")
    before = {o.name for o in bpy.data.objects}
    path = str(written[fmt][0])
    if fmt == "GLB":
        bpy.ops.import_scene.gltf(filepath=path)
    else:
        bpy.ops.import_scene.fbx(filepath=path)
    _assert_same_keys(original, _imported_head(before))


def test_batch_and_panel_settings_choose_the_asset(addon):
    from lap_blender_addon import batch

    args = batch.parser().parse_args(["in", "out", "--asset", "both", "--head-detail", "low"])
    request = batch.settings_of(args, ("GLB",)).request
    assert request.asset == "both" and request.head_detail == "low"
    defaults = batch.parser().parse_args(["in", "out"])
    assert defaults.asset == "face" and defaults.head_detail == "full"
    settings = bpy.context.scene.lap
    assert settings.asset == "FACE" and settings.head_expression == "PHOTO" and settings.head_detail == "FULL"
    names = [item.identifier for item in settings.bl_rna.properties["asset"].enum_items]
    assert names == ["FACE", "HEAD", "BOTH"]
    details = [item.identifier for item in settings.bl_rna.properties["head_detail"].enum_items]
    assert details == ["FULL", "LOW"]


def test_the_panel_detail_setting_reaches_the_request(prefs, astronaut_png):
    from lap_blender_addon.operators._common import request_from_settings

    add_photo(astronaut_png)
    bpy.context.scene.lap.head_detail = "LOW"
    assert request_from_settings(bpy.context).head_detail == "low"


@pytest.mark.parametrize("fmt", ["GLB", "FBX"])
def test_the_low_head_carries_the_sub_mesh_and_its_keys_through_export(addon, reconstruction, tmp_path, fmt):
    coll = build(reconstruction, asset="head", detail="low")
    original = coll[keys.HEAD_OBJECT]
    assert len(original.data.vertices) == 8502 and len(original.data.polygons) == 10466
    full = build(reconstruction, asset="head")[keys.HEAD_OBJECT]
    low_vertices = low_mesh().vertices
    jaw_low, jaw_full = key_data(original)["jawOpen"], key_data(full)["jawOpen"]
    np.testing.assert_allclose(jaw_low, jaw_full[low_vertices], atol=1e-5)
    written = export.export_collection(coll, tmp_path, [fmt], stem="head")
    before = {o.name for o in bpy.data.objects}
    if fmt == "GLB":
        bpy.ops.import_scene.gltf(filepath=str(written[fmt][0]))
    else:
        bpy.ops.import_scene.fbx(filepath=str(written[fmt][0]))
    _assert_same_keys(original, _imported_head(before))


def test_the_render_check_runs_on_the_head(addon, reconstruction, tmp_path):
    from lap_blender_addon import render_check

    coll = build(reconstruction, asset="head")
    result = render_check.check(coll, samples=4, out_path=str(tmp_path / "check.png"))
    assert np.isfinite(result.ssim_rerender) and np.isfinite(result.ssim_photo)
    assert result.render.shape == (64, 64, 3) and result.render.max() > 0.05  # the head is in view


def _datablock_counts() -> dict[str, int]:
    return {name: len(getattr(bpy.data, name)) for name in dir(bpy.data)
            if isinstance(getattr(bpy.data, name, None), bpy.types.bpy_prop_collection)
            and name != "window_managers"}  # fmt: skip


@pytest.mark.parametrize("asset", ["head", "both"])
def test_removing_a_reconstruction_with_a_head_leaves_no_datablock_behind(addon, reconstruction, asset):
    from lap_blender_addon import scene as scene_mod

    before = _datablock_counts()
    coll = build(reconstruction, asset=asset)
    assert _datablock_counts()["images"] > before["images"]
    scene_mod.remove_reconstruction(coll)
    assert _datablock_counts() == before


def test_the_eye_materials_carry_the_eye_texture(addon, reconstruction):
    coll = build(reconstruction, asset="head")
    head, eyes = coll[keys.HEAD_OBJECT], coll[keys.HEAD_EYES]
    assert eyes.size[:] == (256, 128)
    for slot in head.material_slots:
        node = keys.material_node_of(slot.material, keys.NODE_EYES)
        on_eyes = slot.material.name.split()[-1] in ("sclera", "iris", "pupil")
        assert (node is not None and node.image == eyes) if on_eyes else node is None


def test_the_exported_head_atlas_is_a_png(addon, reconstruction, tmp_path):
    coll = build(reconstruction, asset="both")
    export.export_collection(coll, tmp_path, ["OBJ"], stem="asset")
    assert (tmp_path / "asset_head_eyes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    atlas = tmp_path / "asset_head_albedo.png"
    assert atlas.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # not the BMP the scene packs while it is built
    import cv2

    pixels = cv2.imread(str(atlas))
    assert pixels is not None and pixels.shape[1] == 2 * pixels.shape[0]


def test_the_render_check_gives_the_eyes_their_own_colours(addon, reconstruction):
    from lap_blender_addon import render_check
    from lap_blender_addon import scene as scene_mod
    from lap_blender_addon.builders.images import linear_to_srgb

    coll = build(reconstruction, asset="head")
    head = coll[keys.FACE_OBJECT]
    temp: list = []
    try:
        check_scene = render_check.check_scene(coll, 0.0, temp)
        copy = next(o for o in check_scene.collection.objects if o.type == "MESH")
        assert check_scene.view_layers[0].material_override is None
        assert [s.link for s in copy.material_slots] == ["OBJECT"] * len(head.material_slots)
        skin = copy.material_slots[0].material
        assert any(n.type == "TEX_IMAGE" for n in skin.node_tree.nodes)  # the atlas on the skin
        eyes = coll[keys.HEAD_EYES]
        for own, checked in zip(head.material_slots[1:], copy.material_slots[1:], strict=True):
            nodes = checked.material.node_tree.nodes
            if own.material.name.split()[-1] in ("sclera", "iris", "pupil"):  # on the eye texture
                image = next(n for n in nodes if n.type == "TEX_IMAGE").image
                assert image.size[:] == eyes.size[:] and image.colorspace_settings.name == "Non-Color"
                continue
            rgb = next(n for n in nodes if n.type == "RGB")
            expected = linear_to_srgb(np.asarray(own.material.diffuse_color[:3]))
            np.testing.assert_allclose(rgb.outputs["Color"].default_value[:3], expected, atol=1e-5)
        assert [s.material for s in head.material_slots][0].name.endswith("skin")  # the mesh's own kept
    finally:
        for datablock in temp:
            scene_mod.remove_datablock(datablock)
