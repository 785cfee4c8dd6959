"""Arrays <-> packed Blender images."""

from __future__ import annotations

import bpy
import numpy as np


def image_from_array(name: str, array: np.ndarray, non_color: bool, created: list) -> bpy.types.Image:
    """A packed Blender image from an (H, W, 3) or (H, W) float array in [0, 1], row 0 at the top."""
    array = np.asarray(array, dtype=np.float32)
    if array.ndim == 2:
        array = np.repeat(array[..., None], 3, axis=-1)
    h, w = array.shape[:2]
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = np.clip(np.nan_to_num(array, nan=0.0), 0.0, 1.0)
    img = bpy.data.images.new(name, width=w, height=h, alpha=False)
    created.append(img)
    if non_color:
        img.colorspace_settings.name = "Non-Color"
    img.pixels.foreach_set(rgba[::-1].ravel())  # Blender stores rows bottom-up
    img.pack()
    return img


def image_to_array(img: bpy.types.Image) -> np.ndarray:
    """(H, W, 3) float32, row 0 at the top, from a Blender image (its stored values, no colour transform)."""
    w, h = img.size
    buf = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(buf)
    return buf.reshape(h, w, 4)[::-1, :, :3].copy()
