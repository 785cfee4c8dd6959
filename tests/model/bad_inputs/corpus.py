"""Writes the bad-input corpus into a folder: one file per way a photo can go wrong or be unusual.

Every photo derives from scikit-image's ``astronaut`` (NASA, public domain), so the "handled"
cases still hold a real face.  ``CASES`` says what LAP Face must answer for each file: either an
error whose message contains the given words, or ``None``: loaded (and, with a face, reconstructed).
"""

from __future__ import annotations

import io
import os
import socket
import struct
import zlib
from pathlib import Path

import numpy as np
from PIL import Image
from skimage import data

from .heif import add_rotation

# file name -> None (must load) or a phrase the one-line error must contain
CASES: dict[str, str | None] = {
    "truncated.jpg": "truncated or corrupt",
    "empty.jpg": "empty",
    "text.jpg": "not an image",
    "tiny.png": "at least 32x32",
    "faceless.png": "no face found",
    "huge_header.png": "megapixel limit",
    "missing.jpg": "file not found",
    "folder.jpg": "is a folder",
    "cmyk.jpg": None,
    "grey16.png": None,
    "rgb16.png": None,
    "palette.png": None,
    "rgba.png": None,
    "greyscale.jpg": None,
    "exif_rotated.jpg": None,
    "exif_rotated.heic": None,
    "exif_rotated.avif": None,
    "anim.gif": "not a photo format",
    "drawing.svg": "not a photo format",
    "scan.pdf": "not a photo format",
}
# Not regular files: each must be refused by its stat, never opened (a pipe's open blocks forever)
SPECIAL_FILES: dict[str, str] = {
    "fifo.jpg": "is a named pipe",
    "socket.png": "is a socket",
    "zero.jpg": "is a device",  # a link to /dev/zero, which never ends
    "loop.jpg": "symbolic link that loops",
}
NEEDS_DETECTION = {"faceless.png"}  # loads fine, but has no face


def astronaut() -> np.ndarray:
    return data.astronaut()  # (512, 512, 3) uint8, a frontal face near (226, 115)


def _png_chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def huge_header_png() -> bytes:
    """A tiny PNG whose header claims 20000 x 20000 pixels: a decompression bomb in miniature."""
    header = struct.pack(">IIBBBBB", 20000, 20000, 8, 2, 0, 0, 0)
    pixels = zlib.compress(b"\x00" * 64)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", header)
        + _png_chunk(b"IDAT", pixels)
        + _png_chunk(b"IEND", b"")
    )


def exif_rotated_jpeg(path: Path) -> None:
    """The astronaut stored lying on its side, with EXIF Orientation=6 ("rotate 90 CW to view")."""
    upright = Image.fromarray(astronaut())
    stored = upright.transpose(Image.Transpose.ROTATE_90)  # what a sideways phone sensor records
    exif = Image.Exif()
    exif[0x0112] = 6
    stored.save(path, quality=95, exif=exif)


def _sideways_with_exif() -> tuple[Image.Image, Image.Exif]:
    stored = Image.fromarray(astronaut()).transpose(Image.Transpose.ROTATE_90)
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 CW to view"
    return stored, exif


def exif_rotated_heic(path: Path) -> None:
    """The astronaut as an iPhone stores a portrait: pixels sideways, EXIF Orientation=6, and the
    container's ``irot`` (three quarter turns anticlockwise) that says the same."""
    stored, exif = _sideways_with_exif()
    buffer = io.BytesIO()
    stored.save(buffer, format="HEIF", quality=95, exif=exif)
    path.write_bytes(add_rotation(buffer.getvalue(), 3))


def exif_rotated_avif(path: Path) -> None:
    """The astronaut stored sideways as AVIF with EXIF Orientation=6 (Pillow's own AVIF writer)."""
    stored, exif = _sideways_with_exif()
    stored.save(path, format="AVIF", quality=95, exif=exif)


def make_special_files(folder: Path) -> dict[str, Path]:
    """Write every case of ``SPECIAL_FILES`` into ``folder``: a FIFO, a Unix socket, a link to /dev/zero
    and a symbolic link to itself; return name -> path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    os.mkfifo(folder / "fifo.jpg")
    here = os.getcwd()
    os.chdir(folder)  # a socket's path must be short: bind it by its bare name
    try:
        with socket.socket(socket.AF_UNIX) as sock:
            sock.bind("socket.png")
    finally:
        os.chdir(here)
    os.symlink("/dev/zero", folder / "zero.jpg")
    os.symlink("loop.jpg", folder / "loop.jpg")
    return {name: folder / name for name in SPECIAL_FILES}


def make_corpus(folder: Path) -> dict[str, Path]:
    """Write every case of ``CASES`` into ``folder``; return name -> path (missing.jpg is not created)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    image = Image.fromarray(astronaut())
    image.save(folder / "whole.jpg", quality=92)
    whole = (folder / "whole.jpg").read_bytes()
    (folder / "truncated.jpg").write_bytes(whole[: len(whole) // 3])
    (folder / "empty.jpg").write_bytes(b"")
    (folder / "text.jpg").write_text("this is not a photo, it is a text file with the wrong name\n")
    image.resize((10, 10)).save(folder / "tiny.png")
    ramp = np.linspace(0, 255, 256, dtype=np.uint8)
    Image.fromarray(np.tile(ramp, (256, 1))).convert("RGB").save(folder / "faceless.png")
    (folder / "huge_header.png").write_bytes(huge_header_png())
    (folder / "folder.jpg").mkdir(exist_ok=True)
    image.convert("CMYK").save(folder / "cmyk.jpg", quality=95)
    grey = np.asarray(image.convert("L"), dtype=np.uint16) * 257
    Image.fromarray(grey).save(folder / "grey16.png")
    import cv2  # PIL writes no 16-bit RGB PNG; OpenCV does (in BGR order)

    cv2.imwrite(str(folder / "rgb16.png"), (astronaut()[:, :, ::-1].astype(np.uint16) * 257))
    image.convert("P", palette=Image.Palette.ADAPTIVE, colors=64).save(folder / "palette.png")
    rgba = np.dstack([astronaut(), np.full((512, 512), 255, np.uint8)])
    rgba[:64, :64, 3] = 0  # a transparent corner, away from the face
    Image.fromarray(rgba).save(folder / "rgba.png")
    image.convert("L").save(folder / "greyscale.jpg", quality=92)
    exif_rotated_jpeg(folder / "exif_rotated.jpg")
    exif_rotated_heic(folder / "exif_rotated.heic")
    exif_rotated_avif(folder / "exif_rotated.avif")
    image.save(folder / "anim.gif")  # a real GIF with a face: refused for its format, not its pixels
    (folder / "drawing.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg" width="8" height="8"/>\n')
    image.save(folder / "scan.pdf")
    (folder / "whole.jpg").unlink()
    return {name: folder / name for name in CASES}
