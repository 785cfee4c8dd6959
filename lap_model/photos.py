"""Load a photo (a file or an array) as float32 RGB in [0, 1], or refuse it with a :class:`PhotoError`.

Everything a camera or an editor may hand us is brought to one form here, so the detector and the
model never see a mode, a bit depth or an orientation flag:

* Only regular files with a photo's extension (:mod:`lap_model.photo_files`) are opened: a named pipe,
  a socket or a device is refused by its ``stat``, before an ``open`` that could block or never end.
* HEIC/HEIF (iPhones' format) is read through pillow-heif, AVIF by Pillow itself.
* EXIF orientation is applied (phones store portraits sideways and set a flag).  In HEIC the
  rotation is the container's own (``irot``/``imir``), which libheif applies; pillow-heif then resets
  the EXIF flag, so that the turn is never made twice.
* Greyscale, palette, CMYK, YCbCr and 16-bit images are converted to 8/16-bit RGB, then to float.
* Transparent pixels are composited on mid-grey (``BACKGROUND``): a neutral value biases neither the
  albedo nor the light estimate, which white or black would.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

from .errors import PhotoError
from .photo_files import HEIF_EXTENSIONS, file_problem, mode_problem


def _register_heif() -> bool:
    try:
        from pillow_heif import register_heif_opener
    except ImportError:  # a partial install: HEIC photos get a message naming the missing package
        return False
    register_heif_opener()
    return True


HEIF_READABLE = _register_heif()

MIN_SIDE = 32  # below this a face cannot be found, let alone reconstructed
MAX_PIXELS = 100_000_000  # 100 MP: larger is a decompression bomb or a scan, not a portrait
BACKGROUND = 0.5  # grey under transparent pixels

_SIXTEEN_BIT_MODES = ("I;16", "I;16B", "I;16L", "I;16N", "I")
_ALPHA_MODES = ("RGBA", "LA", "PA", "RGBa", "La")


def load_photo(source, name: str | None = None) -> np.ndarray:
    """Return ``source`` (a path or an array) as an (H, W, 3) float32 array in [0, 1].

    ``name`` is what errors call an array (default ``"<array>"``); a path names itself.
    Raises :class:`PhotoError` naming the photo and the problem.
    """
    if isinstance(source, np.ndarray):
        return _array_to_rgb(source, name or "<array>")
    if isinstance(source, (str, Path)):
        return _load_file(Path(source))
    raise PhotoError(name, f"expected a file path or a numpy array, got {type(source).__name__}")


def _load_file(path: Path) -> np.ndarray:
    problem = file_problem(path)
    if problem:
        raise PhotoError(path, problem)
    if path.suffix.lower() in HEIF_EXTENSIONS and not HEIF_READABLE:
        raise PhotoError(path, "reading HEIC needs the pillow-heif package (pip install pillow-heif)")
    try:
        # PIL warns above 89 MP and raises above 179 MP; our own limit (checked on the header,
        # before any pixel is decoded) is the one that speaks to the user.
        with warnings.catch_warnings(), _open_regular(path) as stream:
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(stream) as img:
                _check_size(path, img.size)
                img.load()
                img = _apply_exif_orientation(img)
                rgb = _pil_to_rgb(img)
    except PhotoError:
        raise
    except Image.DecompressionBombError:
        raise PhotoError(path, f"the image is over the {MAX_PIXELS // 1_000_000} megapixel limit") from None
    except UnidentifiedImageError:
        raise PhotoError(path, "not an image (the file format is not recognised)") from None
    except (OSError, SyntaxError, ValueError, EOFError) as exc:
        raise PhotoError(path, f"the image data is truncated or corrupt ({exc})") from None
    return rgb


def _open_regular(path: Path):
    """``path`` opened for reading, without blocking, and checked again on the open file (it may have
    been swapped for a pipe since the ``stat``); PhotoError when it cannot be read."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as exc:
        raise PhotoError(path, f"cannot be read ({exc.strerror or exc})") from None
    problem = mode_problem(os.fstat(fd).st_mode)
    if problem:
        os.close(fd)
        raise PhotoError(path, problem)
    return os.fdopen(fd, "rb")


def _check_size(name, size: tuple[int, int]) -> None:
    width, height = size
    if min(width, height) < MIN_SIDE:
        raise PhotoError(
            name, f"the image is {width}x{height} pixels; at least {MIN_SIDE}x{MIN_SIDE} is needed"
        )
    if width * height > MAX_PIXELS:
        raise PhotoError(
            name, f"the image is {width}x{height} pixels, over the {MAX_PIXELS // 1_000_000} megapixel limit"
        )


def _apply_exif_orientation(img: Image.Image) -> Image.Image:
    try:
        return ImageOps.exif_transpose(img)
    except Exception:  # noqa: BLE001 - a malformed EXIF block must not cost the photo: keep stored pixels
        return img


def _pil_to_rgb(img: Image.Image) -> np.ndarray:
    mode = img.mode
    if mode in _SIXTEEN_BIT_MODES:
        grey = np.asarray(img, dtype=np.float32) / 65535.0
        return _grey_to_rgb(np.clip(grey, 0.0, 1.0))
    if mode == "F":
        grey = np.asarray(img, dtype=np.float32)
        top = float(np.nanmax(grey)) if grey.size else 1.0
        return _grey_to_rgb(np.clip(np.nan_to_num(grey / max(top, 1.0)), 0.0, 1.0))
    if mode in _ALPHA_MODES or "transparency" in img.info:
        rgba = np.asarray(img.convert("RGBA"), dtype=np.float32) / 255.0
        return _composite_on_background(rgba)
    return np.ascontiguousarray(np.asarray(img.convert("RGB"), dtype=np.float32) / 255.0)


def _grey_to_rgb(grey: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.repeat(grey[:, :, None], 3, axis=2), dtype=np.float32)


def _composite_on_background(rgba: np.ndarray) -> np.ndarray:
    alpha = rgba[:, :, 3:4]
    rgb = rgba[:, :, :3] * alpha + BACKGROUND * (1.0 - alpha)
    return np.ascontiguousarray(rgb, dtype=np.float32)


def _array_to_rgb(array: np.ndarray, name: str) -> np.ndarray:
    if array.ndim == 2:
        array = array[:, :, None]
    if array.ndim != 3 or array.shape[2] not in (1, 3, 4):
        raise PhotoError(
            name, f"an image array must be (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), not {array.shape}"
        )
    _check_size(name, (array.shape[1], array.shape[0]))
    values = _array_to_unit_float(array, name)
    if values.shape[2] == 4:
        return _composite_on_background(values)
    if values.shape[2] == 1:
        return _grey_to_rgb(values[:, :, 0])
    return np.ascontiguousarray(values, dtype=np.float32)


def _array_to_unit_float(array: np.ndarray, name: str) -> np.ndarray:
    if array.dtype == np.bool_:
        return array.astype(np.float32)
    if array.dtype == np.uint8:
        return array.astype(np.float32) / 255.0
    if array.dtype == np.uint16:
        return array.astype(np.float32) / 65535.0
    if np.issubdtype(array.dtype, np.floating):
        values = array.astype(np.float32)
        if not np.all(np.isfinite(values)):
            raise PhotoError(name, "the image array contains NaN or infinite values")
        low, high = float(values.min()), float(values.max())
        if low < -1e-3 or high > 1.0 + 1e-3:
            raise PhotoError(name, f"a float image array must lie in [0, 1], not [{low:.3g}, {high:.3g}]")
        return np.clip(values, 0.0, 1.0)
    raise PhotoError(name, f"an image array must be bool, uint8, uint16 or float, not {array.dtype}")
