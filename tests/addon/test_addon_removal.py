"""Removing a reconstruction: every datablock its build made goes, nothing is left as an orphan."""

import bpy
import numpy as np
from helpers import add_photo
from synthetic import make_reconstruction

from lap_blender_addon import api
from lap_blender_addon import scene as scene_mod


def datablock_counts() -> dict[str, int]:
    """How many datablocks of every kind ``bpy.data`` holds (meshes, images, materials, lights, ...)."""
    out = {}
    for name in dir(bpy.data):
        value = getattr(bpy.data, name, None)
        if isinstance(value, bpy.types.bpy_prop_collection) and name != "window_managers":
            out[name] = len(value)
    return out


def _build(rec, **request):
    request.setdefault("photos", ("/photos/a.png", "/photos/b.png"))
    return api.build(api.assemble(rec, api.Request(**request)), bpy.context.scene)


def test_building_and_removing_leaves_no_datablock_behind(addon):
    add_photo("/photos/a.png")
    rec = make_reconstruction(32)
    before = datablock_counts()
    assert {"meshes", "images", "materials", "lights", "cameras", "objects", "collections"} <= set(before)
    for i in range(4):  # with and without the normal map, the camera and the world
        coll = _build(rec, normal_map=i % 2 == 1, set_camera=i < 2, set_world=i < 2)
        assert datablock_counts()["images"] == before["images"] + 5 + i % 2
        assert bpy.context.scene.lap.last_collection == coll.name
        scene_mod.remove_reconstruction(coll)
        assert datablock_counts() == before, f"round {i}"
    assert bpy.context.scene.camera is None and bpy.context.scene.world is None
    assert bpy.context.scene.lap.last_collection == ""


def test_removing_one_of_two_keeps_the_other_whole(addon):
    rec = make_reconstruction(32)
    first, second = _build(rec, name="Face", normal_map=True), _build(rec, name="Face", normal_map=True)
    kept = {k: second[k] for k in ("lap_face_object", "lap_albedo", "lap_world", "lap_camera")}
    scene_mod.remove_reconstruction(first)
    assert "Face" not in bpy.data.collections and second.name == "Face.001"
    assert all(d.name in getattr(bpy.data, c) for d, c in zip(
        kept.values(), ("objects", "images", "worlds", "objects"), strict=True
    ))  # fmt: skip
    face = kept["lap_face_object"]
    assert face.active_material is not None and face.active_material.node_tree.nodes["LAP Albedo"].image
    pixels = np.empty(4 * kept["lap_albedo"].size[0] * kept["lap_albedo"].size[1], np.float32)
    kept["lap_albedo"].pixels.foreach_get(pixels)  # still readable: its packed file is intact
    assert pixels.max() > 0


def test_what_the_artist_also_uses_stays(addon):
    coll = _build(make_reconstruction(32))
    face, albedo = coll["lap_face_object"], coll["lap_albedo"]
    material, face_name = face.active_material, face.name
    cube = bpy.data.objects.new("Artist Cube", bpy.data.meshes.new("cube"))
    cube.data.materials.append(material)  # the artist reuses the face's material (and so its albedo)
    bpy.context.scene.collection.objects.link(cube)
    scene_mod.remove_reconstruction(coll)
    assert "LAP Face" not in bpy.data.collections and face_name not in bpy.data.objects
    assert material.name in bpy.data.materials and albedo.name in bpy.data.images
    assert material.node_tree.nodes["LAP Albedo"].image == albedo


def test_the_remove_operator_leaves_no_datablock_behind(addon):
    before = datablock_counts()
    coll = _build(make_reconstruction(32), name="Face")
    assert bpy.ops.lap.remove_reconstruction(collection=coll.name) == {"FINISHED"}
    assert datablock_counts() == before
    assert not bpy.ops.lap.remove_reconstruction.poll()  # nothing left to remove
