"""Which files are photos LAP Face reads, decided without opening them.

The one list of photo extensions (``PHOTO_EXTENSIONS``) is here, for the library, ``lap-reconstruct``,
the Blender batch and the panel's file browser alike.  :func:`file_problem` says why a path is not a
photo by its ``os.stat`` alone: opening a named pipe blocks until someone writes to it, and reading a
device such as ``/dev/zero`` never ends, so anything but a regular file is refused before it is opened.

Only the standard library is imported, so that the Blender add-on can ask before PyTorch is loaded.
"""

from __future__ import annotations

import errno
import os
import stat

# What Pillow reads here (AVIF natively, HEIC through pillow-heif), as photos come from cameras and phones.
PHOTO_EXTENSIONS = (
    ".jpg", ".jpeg", ".jpe", ".jfif", ".png", ".bmp", ".tif", ".tiff", ".webp", ".avif", ".heic", ".heif",
)  # fmt: skip
HEIF_EXTENSIONS = (".heic", ".heif")


def file_type_problem(path) -> str | None:
    """Why ``path`` is not a regular file with data in it (from ``os.stat``, nothing is opened); None
    when it is one."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        return "is a link to a missing file" if os.path.islink(path) else "file not found"
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "is a symbolic link that loops (too many levels of links)"
        return f"cannot be read ({exc.strerror or exc})"
    return mode_problem(info.st_mode) or ("the file is empty (0 bytes)" if info.st_size == 0 else None)


def mode_problem(mode: int) -> str | None:
    """Why a file of this ``st_mode`` is not a photo (it is not a regular file); None for a regular file."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a folder, not a photo"
    if stat.S_ISFIFO(mode):
        return "is a named pipe (FIFO), not a regular file"
    if stat.S_ISSOCK(mode):
        return "is a socket, not a regular file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device, not a regular file"
    return "is not a regular file"


def extension_problem(path) -> str | None:
    """Why ``path``'s name is not one of a photo LAP Face reads; None when it is."""
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix in PHOTO_EXTENSIONS:
        return None
    kind = f"a {suffix} file" if suffix else "a file without an extension"
    return f"not a photo format LAP Face reads ({kind}; it reads {', '.join(PHOTO_EXTENSIONS)})"


def file_problem(path) -> str | None:
    """Why ``path`` cannot be a photo (not a regular file, empty, or not a photo's extension), found
    without opening it; None when it may be read."""
    return file_type_problem(path) or extension_problem(path)
