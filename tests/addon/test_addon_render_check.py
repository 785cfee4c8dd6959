"""The re-render check: Cycles from the placed camera reproduces the model's own re-rendering."""

import bpy
import pytest
from helpers import add_photo, datablock_names
from mathutils import Matrix
from synthetic import make_reconstruction
from test_addon_scene import _computed

from lap_blender_addon import api, render_check


def test_synthetic_face_is_reproduced_exactly(addon):
    """A known answer: frontal view, the model's image is albedo * (ambient + diffuse * max(0, n.l))."""
    rec = make_reconstruction(64, light_dir=(-0.5, -0.3, -0.8), ambient=0.25, diffuse=0.75)
    coll = api.build(_computed(rec), bpy.context.scene)
    result = render_check.check(coll, samples=16)
    assert result.ssim_rerender > 0.97 and result.psnr_rerender > 32, result.summary()
    assert result.passed


def test_a_wrong_light_or_camera_is_caught(addon):
    rec = make_reconstruction(64, light_dir=(-0.7, -0.3, -0.65), ambient=0.2, diffuse=0.8)
    coll = api.build(_computed(rec), bpy.context.scene)
    good = render_check.check(coll, samples=8)
    sun = coll["lap_sun"]
    sun.matrix_world = Matrix.Rotation(1.4, 4, "Z") @ sun.matrix_world  # light from the other side
    wrong_light = render_check.check(coll, samples=8)
    assert wrong_light.psnr_rerender < good.psnr_rerender - 8
    sun.matrix_world = Matrix.Rotation(-1.4, 4, "Z") @ sun.matrix_world
    cam = coll["lap_camera"]
    cam.matrix_world = Matrix.Translation((0.02, 0, 0)) @ cam.matrix_world  # 2 cm off
    moved = render_check.check(coll, samples=8)
    assert moved.ssim_rerender < good.ssim_rerender - 0.1


def test_real_photo_meets_the_threshold_and_leaves_the_file_alone(prefs, astronaut_png):
    add_photo(astronaut_png)
    bpy.ops.lap.reconstruct()
    coll = bpy.data.collections[bpy.context.scene.lap.last_collection]
    before = datablock_names()
    scene_camera, engine = bpy.context.scene.camera, bpy.context.scene.render.engine
    assert bpy.ops.lap.render_check(samples=16) == {"FINISHED"}
    assert datablock_names() == before
    assert bpy.context.scene.camera == scene_camera and bpy.context.scene.render.engine == engine
    # The material is the photo texture, de-lit: the render reproduces the photo (issue 10), not the
    # model's blurred re-rendering.
    ssim, psnr = coll["lap_check_photo_ssim"], coll["lap_check_photo_psnr"]
    assert ssim >= render_check.PHOTO_SSIM_THRESHOLD, f"SSIM {ssim:.3f} against the photo"
    assert psnr > 23, f"PSNR {psnr:.2f} dB against the photo"


def test_check_reports_a_broken_collection(addon):
    coll = api.build(_computed(make_reconstruction(32)), bpy.context.scene)
    bpy.data.objects.remove(coll["lap_camera"])
    with pytest.raises(RuntimeError, match="lost its camera"):
        bpy.ops.lap.render_check(collection=coll.name)
