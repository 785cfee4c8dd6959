"""Scene building from hand-made Reconstructions (real dataclasses, known answers)."""

import math

import bpy
import numpy as np
import pytest
from helpers import add_photo, datablock_names
from synthetic import make_reconstruction

from lap_blender_addon import api, geometry
from lap_blender_addon import scene as scene_mod


def _computed(rec, **request):
    """The add-on's own mesh step (``api.assemble``) on a hand-made reconstruction."""
    request.setdefault("photos", ("/photos/a.png", "/photos/b.png"))
    return api.assemble(rec, api.Request(**request))


def _world_verts(obj) -> np.ndarray:
    me = obj.data
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3).astype(np.float64)
    mw = np.array(obj.matrix_world)
    return co @ mw[:3, :3].T + mw[:3, 3]


def test_collection_contents(addon):
    rec = make_reconstruction(64, rotation=(5, -10, 3), translation=(0.01, 0.0, 0.0))
    comp = _computed(rec, name="Face")
    coll = api.build(comp, bpy.context.scene)
    assert coll.name == "Face" and coll.name in bpy.context.scene.collection.children
    kinds = sorted(o.type for o in coll.objects)
    assert kinds == ["CAMERA", "LIGHT", "MESH"]

    face = coll["lap_face_object"]
    me = face.data
    assert len(me.vertices) == len(comp.mesh.vertices)
    assert len(me.polygons) == len(comp.mesh.quads)
    assert all(p.loop_total == 4 for p in me.polygons)
    assert all(p.use_smooth for p in me.polygons)
    assert me.uv_layers.active is not None and me.uv_layers.active.name == "UVMap"
    # vertices are the mesh arrays moved into the world frame (rotation centre at the origin)
    expected = geometry.model_to_world(comp.mesh.vertices, rec.rot_center_depth * comp.scale)
    np.testing.assert_allclose(_world_verts(face), expected, atol=1e-6)
    # faces point at the front view (-Y), like the face looks at the camera
    normals = np.array([p.normal[:] for p in me.polygons])
    assert np.median(normals[:, 1]) < -0.9

    # material: the albedo image, rows stored bottom-up
    mat = face.active_material
    tex = mat.node_tree.nodes["LAP Albedo"]
    img = tex.image
    assert tuple(img.size) == (64, 64) and img.packed_file is not None
    assert img.colorspace_settings.name == "sRGB"
    px = np.array(img.pixels[:]).reshape(64, 64, 4)
    np.testing.assert_allclose(px[::-1, :, :3], rec.albedo, atol=1 / 255 + 1e-6)
    links = {(link.from_node.name, link.to_socket.name) for link in mat.node_tree.links}
    assert ("LAP Albedo", "Base Color") in links


def test_light_world_and_camera(addon):
    rec = make_reconstruction(
        64,
        light_dir=(0.5, -0.3, -0.8),
        ambient=0.3,
        diffuse=0.7,
        rotation=(-8, 20, 0),
        translation=(0.02, -0.01, 0.0),
    )
    comp = _computed(rec)
    coll = api.build(comp, bpy.context.scene)
    sun = coll["lap_sun"]
    assert sun.data.type == "SUN"
    assert math.isclose(sun.data.energy, math.pi * 0.7, rel_tol=1e-6)
    shines = np.array((sun.matrix_world.to_3x3() @ __import__("mathutils").Vector((0, 0, -1)))[:])
    towards_light = geometry.direction_to_world(rec.light.direction)
    np.testing.assert_allclose(shines, -towards_light / np.linalg.norm(towards_light), atol=1e-6)

    world = coll["lap_world"]
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    assert math.isclose(bg.inputs["Strength"].default_value, 0.3, rel_tol=1e-6)
    assert bpy.context.scene.world == world

    cam = coll["lap_camera"]
    assert bpy.context.scene.camera == cam
    assert cam.data.lens_unit == "FOV" and cam.data.sensor_fit == "VERTICAL"
    assert math.isclose(cam.data.angle, geometry.blender_fov(rec.fov_deg, 64), rel_tol=1e-6)
    assert bpy.context.scene.render.resolution_x == bpy.context.scene.render.resolution_y
    np.testing.assert_allclose(
        np.array(cam.matrix_world),
        geometry.camera_matrix_world(
            rec.view.rotation_deg, rec.view.translation, rec.rot_center_depth, comp.scale
        ),
        atol=1e-6,
    )
    # the camera background is the photo crop
    assert cam.data.background_images[0].image == coll["lap_photo_crop"]


def test_reconstructing_again_adds_a_collection_and_keeps_the_artists_things(addon):
    scene = bpy.context.scene
    mine = bpy.data.objects.new("Artist Cube", bpy.data.meshes.new("cube"))
    scene.collection.objects.link(mine)
    my_world = bpy.data.worlds.new("Artist World")
    scene.world = my_world
    rec = make_reconstruction(32)
    first = api.build(_computed(rec, name="Face"), scene)
    second = api.build(_computed(rec, name="Face"), scene)
    assert first.name == "Face" and second.name == "Face.001"
    assert first["lap_face_object"] != second["lap_face_object"]
    assert "Artist Cube" in scene.objects and mine.data.name == "cube"
    assert "Artist World" in bpy.data.worlds and my_world.use_fake_user  # kept in the file


def test_no_camera_no_world_options(addon):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 1920, 1080
    api.build(_computed(make_reconstruction(32), set_camera=False, set_world=False), scene)
    assert scene.camera is None and scene.world is None
    assert (scene.render.resolution_x, scene.render.resolution_y) == (1920, 1080)


def test_failed_build_leaves_the_scene_as_it_was(addon, monkeypatch):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 1920, 1080
    before = datablock_names()

    def broken(*args, **kwargs):
        raise RuntimeError("simulated failure half-way")

    monkeypatch.setattr(scene_mod, "_store_results", broken)  # fails after everything was created
    with pytest.raises(RuntimeError, match="half-way"):
        api.build(_computed(make_reconstruction(32)), scene)
    assert datablock_names() == before
    assert scene.camera is None and scene.world is None
    assert (scene.render.resolution_x, scene.render.resolution_y) == (1920, 1080)


def test_results_are_stored_per_photo(addon):
    scene = bpy.context.scene
    add_photo("/photos/a.png")
    add_photo("/photos/b.png")
    rec = make_reconstruction(32, n_photos=2)
    api.build(_computed(rec), scene)
    a, b = scene.lap.photos
    assert a.has_result and b.has_result
    assert math.isclose(a.weight, 0.5, rel_tol=1e-6)
    assert tuple(b.crop_box) == (10, 20, 110, 120)
    assert b.warnings == "small face" and a.warnings == ""
    assert scene.lap.last_collection == "LAP Face"


def test_warnings_with_semicolons_come_back_whole(addon):
    # The stored warnings used to be joined with "; ", so a warning holding "; " came back in two.
    from dataclasses import replace

    from lap_blender_addon.properties import split_warnings

    scene = bpy.context.scene
    add_photo("/photos/a.png")
    warnings = ("a.png: 2 faces found; using the largest", "the light is harsh")
    rec = make_reconstruction(32, n_photos=1)
    rec = replace(rec, warnings=warnings, crops=(replace(rec.crops[0], warnings=warnings),))
    api.build(_computed(rec, photos=("/photos/a.png",)), scene)
    assert split_warnings(scene.lap.warnings) == list(warnings)
    assert split_warnings(scene.lap.photos[0].warnings) == list(warnings)


def test_density_and_depth_scale(addon):
    rec = make_reconstruction(64)
    full = _computed(rec)
    half = _computed(rec, step=2)
    assert len(half.mesh.vertices) < len(full.mesh.vertices) / 3
    deep = _computed(rec, depth_scale=2.0)
    coll_full, coll_deep = api.build(full, bpy.context.scene), api.build(deep, bpy.context.scene)
    relief = lambda c: np.ptp(_world_verts(c["lap_face_object"])[:, 1])  # noqa: E731
    assert relief(coll_deep) == pytest.approx(2 * relief(coll_full), rel=0.05)


def test_normal_map_option(addon):
    coll = api.build(_computed(make_reconstruction(32), normal_map=True, step=2), bpy.context.scene)
    nodes = coll["lap_face_object"].active_material.node_tree.nodes
    img = nodes["LAP Normal"].image
    assert img.colorspace_settings.name == "Non-Color"
    nmap = next(n for n in nodes if n.type == "NORMAL_MAP")
    assert nmap.space == "TANGENT" and nmap.inputs["Color"].is_linked
