"""Arrays <-> packed Blender images.

An image is packed as an uncompressed 24-bit BMP made here in numpy.  Blender packs a generated image
by encoding a PNG, most of the scene build's time for a 512 px texture (``benchmarks/bench_blender.py
--baseline``), while the BMP costs a copy.  The pixels are the bytes Blender itself stores for
``pixels.foreach_set`` on an 8-bit image (``unit_float_to_uchar_clamp``: round(255 v), clamped), so
nothing the image holds changes.  The BMP is repacked as a PNG of the same pixels (:func:`compress`)
only when it is about to be written: before the file is saved (:func:`compress_before_save`, a
``save_pre`` handler) and before an export.
"""

from __future__ import annotations

import struct

import bpy
import numpy as np

from .. import keys

BMP_HEADER = struct.Struct("<2sIHHIIiiHHIIiiII")  # BITMAPFILEHEADER + BITMAPINFOHEADER, 54 bytes
BMP_PIXELS_PER_METRE = 2835  # 72 dpi, what Blender writes


def bmp_pixels(array: np.ndarray) -> np.ndarray:
    """(H, W, 3) or (H, W) float in [0, 1], row 0 at the top -> (H, W, 3) uint8 in BMP order (rows
    bottom-up, BGR), quantised exactly as Blender quantises a float written to an 8-bit image: 255 v + 0.5
    truncated in float32, NaN and below 0 -> 0, above 1 -> 255 (clamping after the scale gives the same
    bytes: only out-of-range values reach the bounds)."""
    array = np.asarray(array, dtype=np.float32)
    scaled = np.multiply(array, np.float32(255.0))
    scaled += np.float32(0.5)
    np.fmax(scaled, np.float32(0.5), out=scaled)  # fmax / fmin send NaN to the bound
    np.fmin(scaled, np.float32(255.5), out=scaled)
    values = scaled.astype(np.uint8)
    if values.ndim == 2:
        values = values[..., None]
    out = np.empty(values.shape[:2] + (3,), np.uint8)
    for channel in range(3):  # one strided copy per channel: a reversed 3-long last axis copies slowly
        out[..., channel] = values[::-1, :, min(2 - channel, values.shape[-1] - 1)]
    return out


def bmp_file(pixels: np.ndarray) -> bytes:
    """(H, W, 3) uint8 in BMP order (:func:`bmp_pixels`) -> the bytes of a 24-bit BMP (4-byte rows)."""
    h, w = pixels.shape[:2]
    row = 3 * w
    pad = (-row) % 4
    body = pixels.tobytes() if pad == 0 else np.pad(pixels.reshape(h, row), ((0, 0), (0, pad))).tobytes()
    header = BMP_HEADER.pack(
        b"BM", BMP_HEADER.size + len(body), 0, 0, BMP_HEADER.size, 40, w, h, 1, 24, 0, len(body),
        BMP_PIXELS_PER_METRE, BMP_PIXELS_PER_METRE, 0, 0,
    )  # fmt: skip
    return header + body


def image_from_array(name: str, array: np.ndarray, non_color: bool, created: list) -> bpy.types.Image:
    """A packed Blender image from an (H, W, 3) or (H, W) float array in [0, 1], row 0 at the top."""
    data = bmp_file(bmp_pixels(array))
    img = bpy.data.images.new(name, width=1, height=1, alpha=False)  # its size comes from the packed file
    created.append(img)
    img.pack(data=data, data_len=len(data))
    img.source = "FILE"  # read from the packed file (decoded on first use)
    img[keys.PACKED_BMP] = True
    if non_color:
        img.colorspace_settings.name = "Non-Color"
    return img


def bmp_to_bgr(data: bytes) -> np.ndarray:
    """The (H, W, 3) BGR uint8 pixels, row 0 at the top, of a BMP made by :func:`bmp_file`."""
    w, h = BMP_HEADER.unpack_from(data)[6:8]
    row = 3 * w + (-3 * w) % 4
    rows = np.frombuffer(data, np.uint8, count=h * row, offset=BMP_HEADER.size).reshape(h, row)
    return rows[::-1, : 3 * w].reshape(h, w, 3)


def compress(img: bpy.types.Image) -> bool:
    """Repack an image :func:`image_from_array` packed as BMP as a PNG of the same pixels (what Blender's
    own packing writes: zlib level 1).  Returns whether it was repacked."""
    if not img.get(keys.PACKED_BMP) or img.packed_file is None:
        return False
    import cv2  # lazily: the add-on registers without the model's packages

    ok, png = cv2.imencode(".png", bmp_to_bgr(img.packed_file.data), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        return False
    data = png.tobytes()
    img.pack(data=data, data_len=len(data))
    img.file_format = "PNG"
    del img[keys.PACKED_BMP]
    return True


@bpy.app.handlers.persistent
def compress_before_save(*_args) -> None:
    """``save_pre`` handler: every image still packed as BMP is repacked as PNG before the file is written."""
    for img in bpy.data.images:
        if img.get(keys.PACKED_BMP):
            compress(img)


def image_to_array(img: bpy.types.Image) -> np.ndarray:
    """(H, W, 3) float32, row 0 at the top, from a Blender image (its stored values, no colour transform)."""
    w, h = img.size
    buf = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(buf)
    return buf.reshape(h, w, 4)[::-1, :, :3].copy()


def srgb_to_linear(x) -> np.ndarray:
    """Inverse of the sRGB curve (IEC 61966-2-1): display values to Blender's linear colours."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x) -> np.ndarray:
    """The sRGB curve (IEC 61966-2-1): Blender's linear colours to display values."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, None)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)

