"""Operators end to end on a real photo, the Python API, cancel, errors, undo, the worker-thread path."""

import math
import os
import shutil
import threading
import time

import bpy
import numpy as np
import pytest
from helpers import add_photo, datablock_names
from mathutils import Vector

from lap_blender_addon import api, geometry, jobs
from lap_blender_addon.operators.reconstruct import make_job


def _verts(obj):
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def test_reconstruct_operator_end_to_end(prefs, astronaut_png, computed):
    add_photo(astronaut_png)
    assert bpy.ops.lap.reconstruct() == {"FINISHED"}
    scene = bpy.context.scene
    coll = bpy.data.collections[scene.lap.last_collection]
    assert coll.name == "LAP Face astronaut"
    rec = computed.reconstruction

    face = coll["lap_face_object"]
    assert len(face.data.vertices) == len(computed.mesh.vertices) > 1000
    img = face.active_material.node_tree.nodes["LAP Albedo"].image
    # The material carries the photo texture (issue 10), 512 px by default, not the 128 px network albedo.
    side = rec.texture.shape[0]
    assert rec.texture_source == "photos" and tuple(img.size) == (side, side) == (512, 512)
    px = np.array(img.pixels[:]).reshape(side, side, 4)[::-1, :, :3]
    np.testing.assert_allclose(px, rec.texture, atol=1 / 255 + 1e-6)

    sun = coll["lap_sun"]
    shines = np.array((sun.matrix_world.to_3x3() @ Vector((0, 0, -1)))[:])
    np.testing.assert_allclose(shines, -geometry.direction_to_world(rec.light.direction), atol=1e-5)
    assert math.isclose(sun.data.energy, math.pi * rec.light.diffuse, rel_tol=1e-5)

    cam = coll["lap_camera"]
    assert math.isclose(cam.data.angle, geometry.blender_fov(rec.fov_deg, 128), rel_tol=1e-6)
    assert scene.camera == cam

    # per-photo results
    photo = scene.lap.photos[0]
    assert photo.has_result and math.isclose(photo.weight, float(rec.photo_weights[0]), rel_tol=1e-5)
    assert tuple(photo.crop_box) == tuple(rec.crops[0].box)
    assert photo.detected

    # the Python API gives the same result as the operator
    coll2, comp2 = api.reconstruct_photos(
        [astronaut_png], scene=scene, weights_path=prefs.weights_path or None, name="api"
    )
    np.testing.assert_array_equal(_verts(coll2["lap_face_object"]), _verts(face))
    np.testing.assert_allclose(
        np.array(coll2["lap_camera"].matrix_world), np.array(cam.matrix_world), atol=1e-5
    )
    assert comp2.reconstruction.light == rec.light


def test_finished_reconstruction_is_one_undo_step(prefs, astronaut_png):
    add_photo(astronaut_png)
    bpy.ops.ed.undo_push(message="before")
    before = datablock_names()
    bpy.ops.lap.reconstruct()
    assert datablock_names()["collections"] == {"LAP Face astronaut"}
    bpy.ops.ed.undo()
    assert datablock_names()["collections"] == before["collections"] == set()
    assert datablock_names()["objects"] == before["objects"]


def test_errors_reach_the_artist_as_reports(prefs, astronaut_png, tmp_path):
    with pytest.raises(RuntimeError, match="Add at least one photo"):
        bpy.ops.lap.reconstruct()
    add_photo(str(tmp_path / "gone.jpg"))
    with pytest.raises(RuntimeError, match="not found: gone.jpg"):
        bpy.ops.lap.reconstruct()
    bpy.ops.lap.clear_photos()
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"this is not a jpeg")
    add_photo(str(broken))
    before = datablock_names()
    with pytest.raises(RuntimeError, match="broken.jpg: not an image"):
        bpy.ops.lap.reconstruct()
    assert datablock_names() == before
    assert jobs.last().state == jobs.FAILED and "Traceback" not in jobs.last().message


def test_cancel_leaves_the_scene_unchanged(prefs, astronaut_png):
    add_photo(astronaut_png)
    from lap_blender_addon.operators._common import request_from_settings

    request = request_from_settings(bpy.context)
    before = datablock_names()
    job = make_job(request, bpy.context.scene.name)
    inner = job.work

    def work(progress, cancel):  # the artist presses Cancel as soon as the model starts
        def spy(fraction, message):
            if "model" in message.lower():
                cancel.set()
            progress(fraction, message)

        return inner(spy, cancel)

    job.work = work
    jobs.run(job)
    assert job.state == jobs.CANCELLED and "unchanged" in job.message
    assert datablock_names() == before
    assert not bpy.context.scene.lap.photos[0].has_result


def test_worker_thread_path_and_cancel_operator(prefs, astronaut_png):
    """The UI path: the worker runs on a thread, the timer function drains its queue on the main thread."""
    add_photo(astronaut_png)
    from lap_blender_addon.operators._common import request_from_settings

    request = request_from_settings(bpy.context)
    gate = threading.Event()
    job = make_job(request, bpy.context.scene.name)
    inner = job.work

    def slow_start(progress, cancel):
        gate.wait(10)
        return inner(progress, cancel)

    job.work = slow_start
    jobs.start(job)
    assert jobs.current() is job and not job.finished
    assert bpy.ops.lap.reconstruct.poll() is False  # one job at a time
    jobs.tick()
    assert datablock_names()["collections"] == set()  # nothing built while it runs
    gate.set()
    deadline = time.time() + 60
    while jobs.tick() is not None and time.time() < deadline:
        time.sleep(0.05)
    assert jobs.current() is None and jobs.last() is job and job.state == jobs.DONE, job.message
    assert "LAP Face astronaut" in bpy.data.collections

    # and the Cancel operator stops a running job; nothing is built
    before = datablock_names()
    gate.clear()
    job2 = make_job(request, bpy.context.scene.name)
    inner2 = job2.work
    job2.work = lambda progress, cancel: (gate.wait(10), inner2(progress, cancel))[1]
    jobs.start(job2)
    assert bpy.ops.lap.cancel() == {"FINISHED"}
    gate.set()
    deadline = time.time() + 60
    while jobs.tick() is not None and time.time() < deadline:
        time.sleep(0.05)
    assert job2.state == jobs.CANCELLED
    assert datablock_names() == before


def test_photo_list_operators(addon, astronaut_png, tmp_path):
    s = bpy.context.scene.lap
    other = tmp_path / "second.png"
    shutil.copy(astronaut_png, other)
    notes = tmp_path / "notes.txt"
    notes.write_text("hello")
    d = os.path.dirname(astronaut_png)
    bpy.ops.lap.add_photos(directory=d, files=[{"name": "astronaut.png"}])
    bpy.ops.lap.add_photos(directory=str(tmp_path), files=[{"name": "second.png"}, {"name": "notes.txt"}])
    bpy.ops.lap.add_photos(directory=d, files=[{"name": "astronaut.png"}])  # a duplicate is skipped
    assert [p.name for p in s.photos] == ["astronaut.png", "second.png"]
    assert s.photos[0].is_target and not s.photos[1].is_target
    s.photos[1].is_target = True
    assert s.target_index == 1 and not s.photos[0].is_target
    s.photos[1].is_target = False  # a target cannot be un-set, only moved
    assert s.target_index == 1
    bpy.ops.lap.remove_photo(index=0)
    assert [p.name for p in s.photos] == ["second.png"] and s.target_index == 0
    bpy.ops.lap.clear_photos()
    assert len(s.photos) == 0
    assert bpy.ops.lap.remove_photo.poll() is False


def test_add_photos_takes_heic_and_avif_and_skips_what_is_not_a_photo(addon, tmp_path, capfd):
    """The panel's list takes lap_model's formats (one list) and judges files by stat: a FIFO, a socket,
    /dev/zero and a link loop are skipped with why, never opened (a FIFO's open would hang Blender)."""
    from bad_inputs.corpus import SPECIAL_FILES, exif_rotated_avif, exif_rotated_heic, make_special_files

    from lap_blender_addon.paths import photo_extensions
    from lap_model.photo_files import PHOTO_EXTENSIONS

    assert photo_extensions() == PHOTO_EXTENSIONS and {".heic", ".avif"} <= set(PHOTO_EXTENSIONS)
    make_special_files(tmp_path)
    exif_rotated_heic(tmp_path / "iphone.heic")
    exif_rotated_avif(tmp_path / "phone.avif")
    (tmp_path / "anim.gif").write_bytes(b"GIF89a")
    names = ["iphone.heic", "phone.avif", "anim.gif", *SPECIAL_FILES]
    assert bpy.ops.lap.add_photos(directory=str(tmp_path), files=[{"name": n} for n in names]) == {"FINISHED"}
    assert [p.name for p in bpy.context.scene.lap.photos] == ["iphone.heic", "phone.avif"]
    report = capfd.readouterr()
    shown = report.out + report.err
    for name, phrase in {**SPECIAL_FILES, "anim.gif": "not a photo format"}.items():
        assert f"{name} (" in shown and phrase in shown.split(f"{name} (")[1].split(")")[0], name


def test_device_that_is_missing_is_reported(prefs, astronaut_png):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    add_photo(astronaut_png)
    bpy.context.scene.lap.device = "cuda"
    with pytest.raises(RuntimeError, match="set Device to CPU"):
        bpy.ops.lap.reconstruct()


def test_missing_dependencies_are_reported(prefs, astronaut_png, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    hide_torch = lambda name, *a: None if name == "torch" else real(name, *a)  # noqa: E731
    monkeypatch.setattr(importlib.util, "find_spec", hide_torch)
    add_photo(astronaut_png)
    with pytest.raises(RuntimeError, match="cannot find PyTorch"):
        bpy.ops.lap.reconstruct()


def test_the_collection_fit_setting_reaches_the_request_and_the_batch(prefs, astronaut_png):
    from lap_blender_addon import batch
    from lap_blender_addon.operators._common import request_from_settings

    add_photo(astronaut_png)
    assert request_from_settings(bpy.context).options.collection_fit is True
    bpy.context.scene.lap.collection_fit = False
    assert request_from_settings(bpy.context).options.collection_fit is False
    args = batch.parser().parse_args(["in", "out", "--no-collection-fit"])
    assert batch.settings_of(args, ("blend",)).request.options.collection_fit is False
    default = batch.settings_of(batch.parser().parse_args(["in", "out"]), ("blend",))
    assert default.request.options.collection_fit


def test_the_texture_settings_reach_the_request_and_the_batch(prefs, astronaut_png, tmp_path):
    from lap_blender_addon import batch, properties
    from lap_blender_addon.operators._common import request_from_settings
    from lap_model import phototexture
    from lap_model.phototexture import project

    # the add-on repeats the model's defaults so that enabling it does not import PyTorch
    assert properties.DEFAULT_TEXTURE_DENOISE == project.DENOISE_STRENGTH
    assert properties.MAX_TEXTURE_DENOISE == phototexture.MAX_DENOISE
    add_photo(astronaut_png)
    request = request_from_settings(bpy.context).options
    assert (request.texture, request.texture_size, request.texture_denoise) == ("photos", 512, 2.0)
    s = bpy.context.scene.lap
    s.texture_source, s.texture_size, s.texture_denoise = "MODEL", "2048", 0.0
    request = request_from_settings(bpy.context).options
    assert (request.texture, request.texture_size, request.texture_denoise) == ("model", 2048, 0.0)

    parse = batch.parser().parse_args
    default = batch.settings_of(parse(["in", "out"]), ("blend",)).request.options
    assert (default.texture, default.texture_size, default.texture_denoise) == ("photos", 512, None)
    args = parse(["in", "out", "--texture", "model", "--texture-size", "1024", "--texture-denoise", "0"])
    chosen = batch.settings_of(args, ("blend",)).request.options
    assert (chosen.texture, chosen.texture_size, chosen.texture_denoise) == ("model", 1024, 0.0)

    # bad values are usage errors found before anything is written
    (tmp_path / "in").mkdir()
    shutil.copy(astronaut_png, tmp_path / "in" / "a.png")
    for flags in (["--texture-size", "4096"], ["--texture-size", "8"], ["--texture-denoise", "-1"],
                  ["--texture-denoise", "nan"], ["--texture", "paint"]):  # fmt: skip
        out = tmp_path / "out"
        assert batch.run([str(tmp_path / "in"), str(out), *flags]) == batch.EXIT_USAGE, flags
        assert not out.exists(), flags


def test_the_texture_settings_reach_the_material(prefs, astronaut_png):
    """A 256 px texture without denoising: the operator's material carries it, the API gives the same."""
    add_photo(astronaut_png)
    s = bpy.context.scene.lap
    s.texture_size, s.texture_denoise, s.resolution = "256", 0.0, "64"
    assert bpy.ops.lap.reconstruct() == {"FINISHED"}
    coll = bpy.data.collections[s.last_collection]
    img = coll["lap_face_object"].active_material.node_tree.nodes["LAP Albedo"].image
    assert tuple(img.size) == (256, 256)
    px = np.array(img.pixels[:]).reshape(256, 256, 4)[::-1, :, :3]

    _, computed = api.reconstruct_photos([astronaut_png], scene=bpy.context.scene, resolution=64,
                                         texture_size=256, texture_denoise=0.0,
                                         weights_path=prefs.weights_path or None, name="api")  # fmt: skip
    rec = computed.reconstruction
    assert rec.texture.shape == (256, 256, 3) and rec.texture_source == "photos"
    np.testing.assert_allclose(px, rec.texture, atol=1 / 255 + 1e-6)
    _, grainless = api.reconstruct_photos([astronaut_png], scene=bpy.context.scene, resolution=64,
                                          texture_size=256, weights_path=prefs.weights_path or None,
                                          name="api denoised")  # fmt: skip
    # the default denoising changes the texture: the setting really reached the model
    assert np.abs(grainless.reconstruction.texture - rec.texture).max() > 0.01


def test_the_batch_and_lap_reconstruct_share_their_flags(addon):
    # defined once (lap_model.flags): the same names, the same defaults, the same choices
    from lap_blender_addon import batch
    from lap_model.cli import reconstruct_parser
    from lap_model.config import ReconstructOptions

    def flags(parser):
        return {o: (a.default, a.choices) for a in parser._actions for o in a.option_strings}

    shared = ["--resolution", "-r", "--no-detect", "--refine-steps", "--no-collection-fit", "--texture",
              "--texture-size", "--texture-denoise", "--asset", "--weights", "--device"]  # fmt: skip
    cli, headless = flags(reconstruct_parser()), flags(batch.parser())
    assert {f: cli[f] for f in shared} == {f: headless[f] for f in shared}
    argv = ["in", "out", "-r", "64", "--refine-steps", "2", "--texture-size", "256"]
    request = batch.settings_of(batch.parser().parse_args(argv), ("blend",)).request
    assert request.options == ReconstructOptions(resolution=64, refine_steps=2, texture_size=256)
