"""Packed images: the bytes Blender would store for the same floats, kept through a save and reload."""

import bpy
import numpy as np

from lap_blender_addon.builders.images import bmp_file, bmp_pixels, image_from_array, image_to_array

EDGES = [np.nan, np.inf, -np.inf, -0.1, 1.1, 0.0, 1.0, 0.5 / 255, 1.5 / 255, 1 - 0.5 / 255, 0.9999, 0.5]


def _blender_stored(array: np.ndarray) -> np.ndarray:
    """What Blender itself keeps for these floats: an 8-bit image filled by ``pixels.foreach_set``."""
    array = np.asarray(array, np.float32)
    rgb = np.repeat(array[..., None], 3, -1) if array.ndim == 2 else array
    h, w = rgb.shape[:2]
    rgba = np.ones((h, w, 4), np.float32)
    rgba[..., :3] = rgb
    img = bpy.data.images.new("reference", width=w, height=h, alpha=False)
    img.pixels.foreach_set(rgba[::-1].ravel())
    out = image_to_array(img)
    bpy.data.images.remove(img)
    return out


def _array(h: int, w: int, channels: int | None = 3) -> np.ndarray:
    rng = np.random.default_rng(h * w)
    shape = (h, w) if channels is None else (h, w, channels)
    a = rng.uniform(-0.05, 1.05, shape).astype(np.float32)
    a.reshape(-1)[: len(EDGES)] = EDGES
    return a


def test_pixels_are_the_bytes_blender_stores(addon):
    for array in (_array(64, 48), _array(37, 45), _array(16, 16, None)):  # odd width: padded BMP rows
        img = image_from_array("t", array, non_color=False, created=[])
        assert tuple(img.size) == (array.shape[1], array.shape[0])
        np.testing.assert_array_equal(image_to_array(img), _blender_stored(array))
        assert img.packed_file is not None and img.channels == 4 and img.depth == 24 and not img.is_float


def test_bmp_header_and_rows():
    pixels = bmp_pixels(np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]], np.float32))  # one red, one green
    data = bmp_file(pixels)
    assert data[:2] == b"BM" and int.from_bytes(data[2:6], "little") == len(data) == 54 + 8  # 6 + 2 padding
    assert list(data[54:60]) == [0, 0, 255, 0, 255, 0]  # BGR


def test_packed_images_survive_save_and_reload(addon, tmp_path):
    albedo, mask = _array(40, 40), (_array(24, 24, None) > 0.5).astype(np.float32)
    created: list = []
    image_from_array("albedo", albedo, non_color=False, created=created)
    image_from_array("mask", mask, non_color=True, created=created)
    for img in created:
        img.use_fake_user = True  # saved without a user
    path = tmp_path / "images.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    np.testing.assert_array_equal(image_to_array(bpy.data.images["albedo"]), _blender_stored(albedo))
    np.testing.assert_array_equal(image_to_array(bpy.data.images["mask"]), _blender_stored(mask))
    assert bpy.data.images["albedo"].colorspace_settings.name == "sRGB"
    assert bpy.data.images["mask"].colorspace_settings.name == "Non-Color"


def test_saving_repacks_the_bmps_as_pngs_of_the_same_pixels(addon, tmp_path):
    from lap_blender_addon import keys

    assert [getattr(h, "__name__", "") for h in bpy.app.handlers.save_pre].count("compress_before_save") == 1
    albedo = _array(40, 40)
    img = image_from_array("albedo", albedo, non_color=False, created=[])
    img.use_fake_user = True
    assert img.file_format == "BMP" and img.get(keys.PACKED_BMP)
    path = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    assert img.file_format == "PNG" and img.packed_file.data[:8] == b"\x89PNG\r\n\x1a\n"
    assert not img.get(keys.PACKED_BMP)
    np.testing.assert_array_equal(image_to_array(img), _blender_stored(albedo))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    reopened = bpy.data.images["albedo"]
    assert reopened.file_format == "PNG" and reopened.packed_file.data[:4] == b"\x89PNG"
    np.testing.assert_array_equal(image_to_array(reopened), _blender_stored(albedo))


def test_the_handler_goes_with_the_addon(addon):
    import addon_utils

    def ours():
        return [h for h in bpy.app.handlers.save_pre if getattr(h, "__name__", "") == "compress_before_save"]

    assert len(ours()) == 1
    addon_utils.disable("lap_blender_addon", default_set=True)
    assert ours() == []
    addon_utils.enable("lap_blender_addon", default_set=True, handle_error=None)
    assert len(ours()) == 1
